"""Eclipse Cyclone DDS playing a whole rig for steer's runner (tests/dds_link.rs): a tracker and
a velocity stage in lock step (docs/guides/ros2.md, "Lock step").

The plant is a point that moves at the commanded velocity, held between commands. Its
tracker publishes `geometry_msgs/PoseStamped` on `rt/tracker/tip` at RATE_HZ; the stage reads
`geometry_msgs/Vector3Stamped` (m/s) on `rt/stage/velocity_command`. On each lock-step request
[until, inclusive] on `rt/steer/lock_step/release` it first applies the commands received (from
its current time), publishes every pose up to `until`, waits until steer acknowledged them,
and answers on `rt/steer/lock_step/released`. It prints `ready` once steer's ends are matched. When nothing has come for 2 s after the first
request it prints a JSON line: the commands it received, the poses it published, the last
command.

    python cyclonedds_plant.py RATE_HZ X0 Y0 Z0
"""

import json
import math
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

from cyclonedds_samples import (  # noqa: E402
    Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout, Point, Pose, PoseStamped,
    Quaternion, Time, Vector3Stamped,
)


def stamp(seconds):
    sec = math.floor(seconds)
    nanosec = round((seconds - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec, nanosec)


def main():
    rate = float(sys.argv[1])
    x = [float(v) for v in sys.argv[2:5]]
    qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
        Policy.History.KeepLast(256),
        Policy.Durability.Volatile,
    )
    dp = DomainParticipant(0)

    def reader(name, kind):
        return DataReader(dp, Topic(dp, name, kind, qos=qos), qos=qos)

    def writer(name, kind):
        return DataWriter(dp, Topic(dp, name, kind, qos=qos), qos=qos)

    tip = writer("rt/tracker/tip", PoseStamped)
    released = writer("rt/steer/lock_step/released", Float64MultiArray)
    commands = reader("rt/stage/velocity_command", Vector3Stamped)
    requests = reader("rt/steer/lock_step/release", Float64MultiArray)

    # serve only once steer's ends are matched: a pose written before its reader is known
    # would be acknowledged by nobody and never arrive
    wait_until = time.monotonic() + 30
    while not (tip.get_publication_matched_status().current_count > 0
               and released.get_publication_matched_status().current_count > 0
               and commands.get_subscription_matched_status().current_count > 0
               and requests.get_subscription_matched_status().current_count > 0):
        if time.monotonic() > wait_until:
            sys.exit("steer's tracker reader, stage writer and lock-step ends were not matched within 30 s")
        time.sleep(0.01)
    print("ready", flush=True)

    t = 0.0
    u = [0.0, 0.0, 0.0]
    j = 0
    received = []
    published = []
    quiet_since = time.monotonic()
    started = False
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        busy = False
        for c in commands.take(N=256):
            if isinstance(c, Vector3Stamped):
                # held from the plant's time: the last release's, the command's slot
                u = [c.vector.x, c.vector.y, c.vector.z]
                received.append([c.header.stamp.sec, c.header.stamp.nanosec, *u])
                busy = True
        for r in requests.take(N=16):
            if not isinstance(r, Float64MultiArray):
                continue
            until, inclusive = r.data[0], r.data[1] == 1.0
            while True:
                s = j / rate
                if not (s < until or (inclusive and s == until)):
                    break
                x = [x[i] + u[i] * (s - t) for i in range(3)]
                t = s
                tip.write(PoseStamped(Header(stamp(s), "world"),
                                      Pose(Point(*x), Quaternion(0.0, 0.0, 0.0, 1.0))))
                published.append([s, *x])
                j += 1
            # the plant's time is now `until`: the commands of that slot are held from there (a
            # repeated request, or the handshake's before 0, moves nothing)
            if until > t:
                x = [x[i] + u[i] * (until - t) for i in range(3)]
                t = until
            tip.wait_for_acks(duration(seconds=5))
            released.write(Float64MultiArray(
                MultiArrayLayout([MultiArrayDimension("until_s,inclusive", 2, 2)], 0),
                [until, 1.0 if inclusive else 0.0]))
            started = True
            busy = True
        if busy:
            quiet_since = time.monotonic()
        elif started and time.monotonic() - quiet_since > 2.0:
            break
        time.sleep(0.0002)
    print(json.dumps({"commands": received, "poses": published, "last_command": u}), flush=True)


if __name__ == "__main__":
    main()
