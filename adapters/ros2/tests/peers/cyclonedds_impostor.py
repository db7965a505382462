"""A Cyclone DDS node that publishes `std_msgs/Float64` on the topic steer reads poses from
(`rt/tracker/tip`), for 20 s or until killed (tests/dds_link.rs: a wrong type is an error at
start)."""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

from cyclonedds_samples import Float64  # noqa: E402

dp = DomainParticipant(0)
writer = DataWriter(dp, Topic(dp, "rt/tracker/tip", Float64))
print("ready", flush=True)
end = time.monotonic() + 20
while time.monotonic() < end:
    writer.write(Float64(0.5))
    time.sleep(0.03)
