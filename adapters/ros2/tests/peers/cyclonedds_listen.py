"""A Cyclone DDS node that subscribes to one ROS 2 topic, as `ros2 topic echo` would, and counts
what it sees (tests/scenarios/rig_ros2.rs: a viewer beside a run).

It prints `ready` once its reader has matched a writer, then, when no sample has come for
QUIET seconds (or after 300 s), a JSON line {"samples": n, "first": [...], "last": [...]} with
the positions of the first and last sample. TYPE is PoseStamped (the default),
PoseWithCovarianceStamped or PointStamped.

    python cyclonedds_listen.py DDS_TOPIC QUIET [TYPE]
"""

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from cyclonedds.core import Qos, Policy  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

from cyclonedds_samples import PointStamped, PoseStamped, PoseWithCovarianceStamped  # noqa: E402

# each type, and where its position is
TYPES = {
    "PoseStamped": (PoseStamped, lambda s: s.pose.position),
    "PoseWithCovarianceStamped": (PoseWithCovarianceStamped, lambda s: s.pose.pose.position),
    "PointStamped": (PointStamped, lambda s: s.point),
}


def main():
    topic, quiet = sys.argv[1], float(sys.argv[2])
    kind, position = TYPES[sys.argv[3] if len(sys.argv) > 3 else "PoseStamped"]
    qos = Qos(Policy.Reliability.Reliable(max_blocking_time=0), Policy.History.KeepLast(1024),
              Policy.Durability.Volatile)
    dp = DomainParticipant(0)
    reader = DataReader(dp, Topic(dp, topic, kind, qos=qos), qos=qos)
    end = time.monotonic() + 300
    while reader.get_subscription_matched_status().current_count == 0:
        if time.monotonic() > end:
            sys.exit(f"no writer on {topic}")
        time.sleep(0.01)
    print("ready", flush=True)
    n, first, last, heard = 0, None, None, time.monotonic()
    while time.monotonic() < end and time.monotonic() - heard < quiet:
        for s in reader.take(N=256):
            if isinstance(s, kind):
                at = position(s)
                p = [at.x, at.y, at.z]
                first = first or p
                last = p
                n += 1
                heard = time.monotonic()
        time.sleep(0.002)
    print(json.dumps({"samples": n, "first": first, "last": last}), flush=True)


if __name__ == "__main__":
    main()
