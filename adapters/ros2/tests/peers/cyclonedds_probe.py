"""Eclipse Cyclone DDS as a magnetic field probe (tests/dds_link.rs): it publishes
`sensor_msgs/msg/MagneticField` on `rt/emns/field` at 30 Hz, reliably, once steer's reader has
matched. Sample i (0 <= i < COUNT) carries the field (1e-3 i, -2e-3, 0.035 + 1e-6 i) T at the
stamp 100 s + i/30 s in frame `emns`; after every fifth sample one more in frame `elsewhere`,
which steer must pass over. Then it prints `done` and stays (for reliable delivery) until
stopped, or 120 s.

    python cyclonedds_probe.py COUNT
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from cyclonedds.core import Qos, Policy  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from cyclonedds_samples import Header, MagneticField, Time, Vector3  # noqa: E402


def main():
    count = int(sys.argv[1])
    qos = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
              Policy.History.KeepLast(256), Policy.Durability.Volatile)
    dp = DomainParticipant(0)
    writer = DataWriter(dp, Topic(dp, "rt/emns/field", MagneticField, qos=qos), qos=qos)
    deadline = time.monotonic() + 30
    while writer.get_publication_matched_status().current_count == 0:
        if time.monotonic() > deadline:
            sys.exit("steer's field reader did not match within 30 s")
        time.sleep(0.01)
    print("ready", flush=True)
    covariance = [1e-12 if r == c else 0.0 for r in range(3) for c in range(3)]
    for i in range(count):
        ns = i * 33_333_333
        stamp = Time(100 + ns // 1_000_000_000, ns % 1_000_000_000)
        field = Vector3(1e-3 * i, -2e-3, 0.035 + 1e-6 * i)
        writer.write(MagneticField(Header(stamp, "emns"), field, covariance))
        if i % 5 == 4:
            writer.write(MagneticField(Header(stamp, "elsewhere"), Vector3(1.0, 1.0, 1.0), covariance))
        time.sleep(1 / 30)
    print("done", flush=True)
    time.sleep(120)


if __name__ == "__main__":
    main()
