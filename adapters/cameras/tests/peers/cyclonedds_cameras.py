"""Eclipse Cyclone DDS as two ROS 2 cameras (tests/ros2_cameras.rs): each publishes its
frames as `sensor_msgs/msg/Image` (mono8) and its calibration as `sensor_msgs/msg/CameraInfo`
with every frame, the two views of one instant under the same stamp, as camera drivers do.

The frames and calibrations come from steer's test (FRAMES.json, FRAMES.bin); the message
types are declared independently of steer in ../../../ros2/tests/peers/cyclonedds_samples.py.
It prints `ready` once steer's readers of all four topics have matched, publishes every pair
at RATE Hz, then prints a JSON line {"pairs": n} and goes on publishing each camera's
calibration five times a second, as camera drivers do, until stopped (or 120 s).

    python cyclonedds_cameras.py FRAMES.json
"""

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "ros2" / "tests" / "peers"))

from cyclonedds.core import Qos, Policy  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from cyclonedds_samples import CameraInfo, Header, Image, RegionOfInterest, Time  # noqa: E402


def calibration(spec, cam, header):
    """The camera's CameraInfo: plumb_bob, R the identity, P = [K | 0]."""
    return CameraInfo(
        header, spec["height"], spec["width"], "plumb_bob", cam["d"], cam["k"],
        [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        cam["k"][:3] + [0.0] + cam["k"][3:6] + [0.0] + cam["k"][6:] + [0.0],
        0, 0, RegionOfInterest(0, 0, 0, 0, False))


def main():
    spec_path = Path(sys.argv[1])
    spec = json.loads(spec_path.read_text())
    pixels = spec_path.with_suffix(".bin").read_bytes()
    qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
        Policy.History.KeepLast(64),
        Policy.Durability.Volatile,
    )
    dp = DomainParticipant(0)
    cameras = []
    for cam in spec["cameras"]:
        image = DataWriter(dp, Topic(dp, cam["image_topic"], Image, qos=qos), qos=qos)
        info = DataWriter(dp, Topic(dp, cam["info_topic"], CameraInfo, qos=qos), qos=qos)
        cameras.append((cam, image, info))
    writers = [w for _, image, info in cameras for w in (image, info)]
    deadline = time.monotonic() + 30
    while not all(w.get_publication_matched_status().current_count > 0 for w in writers):
        if time.monotonic() > deadline:
            sys.exit("steer's camera readers did not match within 30 s")
        time.sleep(0.01)
    print("ready", flush=True)
    period = 1.0 / spec["rate_hz"]
    size = spec["width"] * spec["height"]
    start = time.monotonic()
    for i, (sec, nanosec) in enumerate(spec["stamps"]):
        for side, (cam, image, info) in enumerate(cameras):
            header = Header(Time(sec, nanosec), cam["frame_id"])
            at = (2 * i + side) * size
            info.write(calibration(spec, cam, header))
            image.write(Image(header, spec["height"], spec["width"], "mono8", 0, spec["width"],
                              list(pixels[at:at + size])))
        time.sleep(max(0.0, start + (i + 1) * period - time.monotonic()))
    print(json.dumps({"pairs": len(spec["stamps"])}), flush=True)
    end = time.monotonic() + 120
    while time.monotonic() < end:
        for cam, _, info in cameras:
            info.write(calibration(spec, cam, Header(Time(*spec["stamps"][-1]), cam["frame_id"])))
        time.sleep(0.2)


if __name__ == "__main__":
    main()
