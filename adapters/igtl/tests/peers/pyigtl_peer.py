"""pyigtl on the other end of steer's OpenIGTLink link (adapters/igtl/tests/igtl_pyigtl.rs).

Usage: python pyigtl_peer.py PORT ROUNDS

Connects to steer's server on 127.0.0.1:PORT. Phase 1 sends ROUNDS rounds of TRANSFORM, POINT,
STRING, IMAGE and POSITION at 30 Hz (device names carry the round, e.g. PyTool07). Phase 2
receives ROUNDS rounds of TRANSFORM, POINT, STRING and IMAGE from steer (SteerTip07, …). Every
message sent and received is printed as one JSON line with the fields as pyigtl sees them.
"""
import json
import sys
import time

import numpy as np
import pyigtl


def f32(v):
    return [float(x) for x in np.asarray(v, dtype=np.float32).ravel()]


def emit(direction, kind, device, timestamp, **fields):
    print(json.dumps({"direction": direction, "kind": kind, "device": device,
                      "timestamp": timestamp, **fields}), flush=True)


def main():
    port, rounds = int(sys.argv[1]), int(sys.argv[2])
    client = pyigtl.OpenIGTLinkClient(host="127.0.0.1", port=port)
    deadline = time.time() + 10
    while not client.is_connected():
        if time.time() > deadline:
            sys.exit("pyigtl peer: no connection to steer")
        time.sleep(0.01)
    for r in range(rounds):
        t = 1000.0 + r / 30.0
        a = 0.1 * r
        m = np.eye(4, dtype=np.float32)
        m[0:3, 0:3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
        m[0:3, 3] = [r, 2 * r + 0.5, -r]
        dev = f"PyTool{r:02d}"
        client.send_message(pyigtl.TransformMessage(m, timestamp=t, device_name=dev), wait=True)
        emit("sent", "TRANSFORM", dev, t, values=f32(m[0:3, :].T))
        positions = [[r, r + 0.5, r + 0.25], [-r, 0.125, 3.0]]
        names = [f"p{r}a", f"p{r}b"]
        rgba = [(r % 256, (2 * r) % 256, (3 * r) % 256, 255), (1, 2, 3, 4)]
        diameters = [1.5 + r, 0.0]
        dev = f"PyPoints{r:02d}"
        client.send_message(pyigtl.PointMessage(positions=positions, names=names, rgba_colors=rgba,
                                                diameters=diameters, groups=["Fiducial", "Target"],
                                                owners=["PyCam", ""], timestamp=t, device_name=dev),
                            wait=True)
        emit("sent", "POINT", dev, t, points=[
            {"name": names[i], "group": ["Fiducial", "Target"][i], "rgba": list(rgba[i]),
             "position": f32(positions[i]), "radius": f32([diameters[i]])[0],
             "owner": ["PyCam", ""][i]} for i in range(2)])
        # ASCII: pyigtl 0.3.4 cannot send other text (it catches UnicodeDecodeError where
        # encoding raises UnicodeEncodeError)
        text = f"round {r} steer"
        dev = f"PyText{r:02d}"
        client.send_message(pyigtl.StringMessage(text, timestamp=t, device_name=dev), wait=True)
        emit("sent", "STRING", dev, t, text=text)
        image = ((np.arange(24, dtype=np.int32) + r) % 256).astype(np.uint8).reshape(1, 4, 6)
        ijk = np.array([[0.5, 0, 0, 10], [0, 0.25, 0, 20], [0, 0, 2, 30], [0, 0, 0, 1]])
        dev = f"PyCam{r:02d}"
        client.send_message(pyigtl.ImageMessage(image, ijk_to_world_matrix=ijk, timestamp=t,
                                                device_name=dev), wait=True)
        emit("sent", "IMAGE", dev, t, size=[6, 4, 1], data=[int(v) for v in image.ravel()],
             axes=f32(ijk[0:3, 0:3].T))
        dev = f"PyPos{r:02d}"
        client.send_message(pyigtl.PositionMessage([r, 1.0, 2.0], [0, 0, 0, 1], timestamp=t,
                                                   device_name=dev), wait=True)
        emit("sent", "POSITION", dev, t)
        time.sleep(1 / 30)
    for r in range(rounds):
        for kind, dev in (("TRANSFORM", "SteerTip"), ("POINT", "SteerTarget"),
                          ("STRING", "SteerNote"), ("IMAGE", "SteerCam")):
            name = f"{dev}{r:02d}"
            msg = client.wait_for_message(name, timeout=10)
            if msg is None:
                sys.exit(f"pyigtl peer: {name} ({kind}) never arrived")
            if kind == "TRANSFORM":
                fields = {"values": f32(np.asarray(msg.matrix)[0:3, :].T)}
            elif kind == "POINT":
                fields = {"points": [
                    {"name": msg.names[i], "group": msg.groups[i], "rgba": list(msg.rgba_colors[i]),
                     "position": f32(msg.positions[i]), "radius": f32([msg.diameters[i]])[0],
                     "owner": msg.owners[i]} for i in range(len(msg.names))]}
            elif kind == "STRING":
                fields = {"text": msg.string}
            else:
                fields = {"shape": list(msg.image.shape), "data": [int(v) for v in msg.image.ravel()],
                          "axes": f32(np.asarray(msg.ijk_to_world_matrix)[0:3, 0:3].T)}
            emit("received", kind, msg.device_name, msg.timestamp, **fields)
    client.stop()


if __name__ == "__main__":
    main()
