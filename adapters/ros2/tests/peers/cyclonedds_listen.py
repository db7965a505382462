"""A Cyclone DDS node that subscribes to one ROS 2 topic, as `ros2 topic echo` would, and counts
what it sees (tests/scenarios/rig_ros2.rs: a viewer beside a run).

It prints `ready` once its reader has matched a writer, then, when no sample has come for
QUIET seconds (or after 300 s), a JSON line {"samples": n, "first": [...], "last": [...]} with
the positions of the first and last pose.

    python cyclonedds_listen.py DDS_TOPIC QUIET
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

from cyclonedds_samples import PoseStamped  # noqa: E402


def main():
    topic, quiet = sys.argv[1], float(sys.argv[2])
    qos = Qos(Policy.Reliability.Reliable(max_blocking_time=0), Policy.History.KeepLast(1024),
              Policy.Durability.Volatile)
    dp = DomainParticipant(0)
    reader = DataReader(dp, Topic(dp, topic, PoseStamped, qos=qos), qos=qos)
    end = time.monotonic() + 300
    while reader.get_subscription_matched_status().current_count == 0:
        if time.monotonic() > end:
            sys.exit(f"no writer on {topic}")
        time.sleep(0.01)
    print("ready", flush=True)
    n, first, last, heard = 0, None, None, time.monotonic()
    while time.monotonic() < end and time.monotonic() - heard < quiet:
        for s in reader.take(N=256):
            if isinstance(s, PoseStamped):
                p = [s.pose.position.x, s.pose.position.y, s.pose.position.z]
                first = first or p
                last = p
                n += 1
                heard = time.monotonic()
        time.sleep(0.002)
    print(json.dumps({"samples": n, "first": first, "last": last}), flush=True)


if __name__ == "__main__":
    main()
