"""Eclipse Cyclone DDS's serializer as the peer of steer's CDR encoding (tests/cyclonedds.rs).

The ROS 2 message types are declared here as Cyclone DDS IdlStructs with the DDS type names
ROS 2 uses, independently of steer's Rust declarations, and one sample of each is built from
the same values the Rust test builds.

    python cyclonedds_samples.py encode   # prints {type: hex of Cyclone's sample}
    python cyclonedds_samples.py check    # reads {type: hex of steer's sample} on stdin; for
                                          # each, Cyclone decodes it and re-encodes it, and
                                          # prints {type: "same"} or what differed
"""

import json
import sys
from dataclasses import dataclass

import cyclonedds.idl.types as t
from cyclonedds.idl import IdlStruct


def ros(package, name):
    return f"{package}::msg::dds_::{name}_"


@dataclass
class Time(IdlStruct, typename=ros("builtin_interfaces", "Time")):
    sec: t.int32
    nanosec: t.uint32


@dataclass
class Header(IdlStruct, typename=ros("std_msgs", "Header")):
    stamp: Time
    frame_id: str


@dataclass
class Point(IdlStruct, typename=ros("geometry_msgs", "Point")):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Vector3(IdlStruct, typename=ros("geometry_msgs", "Vector3")):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Quaternion(IdlStruct, typename=ros("geometry_msgs", "Quaternion")):
    x: t.float64
    y: t.float64
    z: t.float64
    w: t.float64


@dataclass
class Pose(IdlStruct, typename=ros("geometry_msgs", "Pose")):
    position: Point
    orientation: Quaternion


@dataclass
class PoseStamped(IdlStruct, typename=ros("geometry_msgs", "PoseStamped")):
    header: Header
    pose: Pose


@dataclass
class Vector3Stamped(IdlStruct, typename=ros("geometry_msgs", "Vector3Stamped")):
    header: Header
    vector: Vector3


@dataclass
class PointStamped(IdlStruct, typename=ros("geometry_msgs", "PointStamped")):
    header: Header
    point: Point


@dataclass
class PoseWithCovariance(IdlStruct, typename=ros("geometry_msgs", "PoseWithCovariance")):
    pose: Pose
    covariance: t.array[t.float64, 36]


@dataclass
class PoseWithCovarianceStamped(IdlStruct, typename=ros("geometry_msgs", "PoseWithCovarianceStamped")):
    header: Header
    pose: PoseWithCovariance


@dataclass
class Transform(IdlStruct, typename=ros("geometry_msgs", "Transform")):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename=ros("geometry_msgs", "TransformStamped")):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename=ros("tf2_msgs", "TFMessage")):
    transforms: t.sequence[TransformStamped]


@dataclass
class Path(IdlStruct, typename=ros("nav_msgs", "Path")):
    header: Header
    poses: t.sequence[PoseStamped]


@dataclass
class Float64(IdlStruct, typename=ros("std_msgs", "Float64")):
    data: t.float64


@dataclass
class MultiArrayDimension(IdlStruct, typename=ros("std_msgs", "MultiArrayDimension")):
    label: str
    size: t.uint32
    stride: t.uint32


@dataclass
class MultiArrayLayout(IdlStruct, typename=ros("std_msgs", "MultiArrayLayout")):
    dim: t.sequence[MultiArrayDimension]
    data_offset: t.uint32


@dataclass
class Float64MultiArray(IdlStruct, typename=ros("std_msgs", "Float64MultiArray")):
    layout: MultiArrayLayout
    data: t.sequence[t.float64]


@dataclass
class Image(IdlStruct, typename=ros("sensor_msgs", "Image")):
    header: Header
    height: t.uint32
    width: t.uint32
    encoding: str
    is_bigendian: t.uint8
    step: t.uint32
    data: t.sequence[t.uint8]


@dataclass
class RegionOfInterest(IdlStruct, typename=ros("sensor_msgs", "RegionOfInterest")):
    x_offset: t.uint32
    y_offset: t.uint32
    height: t.uint32
    width: t.uint32
    do_rectify: bool


@dataclass
class CameraInfo(IdlStruct, typename=ros("sensor_msgs", "CameraInfo")):
    header: Header
    height: t.uint32
    width: t.uint32
    distortion_model: str
    d: t.sequence[t.float64]
    k: t.array[t.float64, 9]
    r: t.array[t.float64, 9]
    p: t.array[t.float64, 12]
    binning_x: t.uint32
    binning_y: t.uint32
    roi: RegionOfInterest


@dataclass
class MagneticField(IdlStruct, typename=ros("sensor_msgs", "MagneticField")):
    header: Header
    magnetic_field: Vector3
    magnetic_field_covariance: t.array[t.float64, 9]


# the values, as the Rust test writes them (edge cases: -0.0, the smallest subnormal, the
# largest double, a stamp near the end of i32, non-ASCII text)
STAMP = Time(2_147_483_000, 999_999_999)
TIP = Pose(Point(0.012, -0.0, 1e-3), Quaternion(0.0, 0.7071067811865476, 0.0, 0.7071067811865476))


def header(frame):
    return Header(STAMP, frame)


def samples():
    return {
        "geometry_msgs/msg/PoseStamped": PoseStamped(header("tracker"), TIP),
        "geometry_msgs/msg/Vector3Stamped": Vector3Stamped(header("emns"), Vector3(1e-3, -2.5e-3, 5e-324)),
        "geometry_msgs/msg/PointStamped": PointStamped(header("world"), Point(0.1, 0.2, 1.7976931348623157e308)),
        "geometry_msgs/msg/PoseWithCovarianceStamped": PoseWithCovarianceStamped(
            header("world"), PoseWithCovariance(TIP, [i * 1e-6 for i in range(36)])),
        "std_msgs/msg/Float64": Float64(0.0025),
        "std_msgs/msg/Float64MultiArray": Float64MultiArray(
            MultiArrayLayout([MultiArrayDimension("coils", 8, 8)], 0),
            [0.5, -1.25, 3.0, 0.0, -0.0, 1e-9, 2.5, 7.75]),
        "sensor_msgs/msg/Image": Image(header("camera_a"), 2, 3, "mono8", 0, 3, [0, 1, 2, 253, 254, 255]),
        "sensor_msgs/msg/CameraInfo": CameraInfo(
            header("camera_a"), 480, 640, "plumb_bob", [-0.25, 0.1, 1e-3, -2e-4, 0.0],
            [800.0, 0.0, 320.5, 0.0, 801.0, 240.5, 0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            [800.0, 0.0, 320.5, -40.0, 0.0, 801.0, 240.5, 0.0, 0.0, 0.0, 1.0, 0.0],
            1, 2, RegionOfInterest(4, 8, 100, 200, True)),
        "sensor_msgs/msg/MagneticField": MagneticField(
            header("probe"), Vector3(1e-3, 2e-3, -3e-3), [1e-12, 0.0, 0.0, 0.0, 1e-12, 0.0, 0.0, 0.0, 4e-12]),
        "nav_msgs/msg/Path": Path(header("world"), [
            PoseStamped(header("world"), TIP),
            PoseStamped(Header(Time(-5, 0), "wörld"), Pose(Point(0.0, 0.0, 0.05), Quaternion(0.0, 0.0, 0.0, 1.0))),
        ]),
        "tf2_msgs/msg/TFMessage": TFMessage([
            TransformStamped(header("world"), "tip", Transform(Vector3(0.012, -0.0, 1e-3), TIP.orientation)),
        ]),
    }


def main():
    mode = sys.argv[1] if len(sys.argv) > 1 else "encode"
    mine = samples()
    if mode == "encode":
        print(json.dumps({name: m.serialize().hex() for name, m in mine.items()}))
    elif mode == "check":
        theirs = json.load(sys.stdin)
        verdicts = {}
        for name, sample in mine.items():
            if name not in theirs:
                verdicts[name] = "missing"
                continue
            decoded = type(sample).deserialize(bytes.fromhex(theirs[name]))
            again = decoded.serialize()
            verdicts[name] = "same" if again == sample.serialize() else f"differs: {decoded!r}"
        print(json.dumps(verdicts))
    else:
        sys.exit(f"unknown mode {mode!r} (encode or check)")


if __name__ == "__main__":
    main()
