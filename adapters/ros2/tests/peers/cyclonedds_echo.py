"""Eclipse Cyclone DDS as the other end of steer's ROS 2 link (tests/dds_link.rs).

For every ROS 2 message type of cyclonedds_samples.py it reads `rt/steer_test/to_peer/<type>`
and writes each sample it decodes back on `rt/steer_test/from_peer/<type>`, re-encoded by
Cyclone DDS, with reliable QoS. It prints `ready` once every reader and writer has matched
steer's, then, when each type was echoed COUNT times (or after 60 s), a JSON line
{type: samples echoed}.

    python cyclonedds_echo.py COUNT
"""

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from cyclonedds.core import Qos, Policy  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

import cyclonedds_samples  # noqa: E402


def topic_token(ros_type):
    package, _, name = ros_type.split("/")
    return f"{package}_{name}"


def main():
    count = int(sys.argv[1])
    qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
        Policy.History.KeepLast(64),
        Policy.Durability.Volatile,
    )
    participant = DomainParticipant(0)
    ends = {}
    for ros_type, sample in cyclonedds_samples.samples().items():
        kind = type(sample)
        token = topic_token(ros_type)
        reader = DataReader(participant, Topic(participant, f"rt/steer_test/to_peer/{token}", kind, qos=qos), qos=qos)
        writer = DataWriter(participant, Topic(participant, f"rt/steer_test/from_peer/{token}", kind, qos=qos), qos=qos)
        ends[ros_type] = (kind, reader, writer)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if all(r.get_subscription_matched_status().current_count > 0
               and w.get_publication_matched_status().current_count > 0
               for _, r, w in ends.values()):
            break
        time.sleep(0.01)
    else:
        sys.exit("steer's readers and writers were not all matched within 30 s")
    print("ready", flush=True)
    echoed = {ros_type: 0 for ros_type in ends}
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and any(n < count for n in echoed.values()):
        for ros_type, (kind, reader, writer) in ends.items():
            for sample in reader.take(N=64):
                if isinstance(sample, kind):
                    writer.write(sample)
                    echoed[ros_type] += 1
        time.sleep(0.002)
    # let the last echoes be acknowledged before the writers go
    time.sleep(0.5)
    print(json.dumps(echoed), flush=True)


if __name__ == "__main__":
    main()
