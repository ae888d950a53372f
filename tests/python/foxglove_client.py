"""A Foxglove WebSocket client for kestrel-viewer's tests: what Foxglove or Lichtblick does.

It connects with the subprotocol `foxglove.sdk.v1` (offered alone, as a client of that
protocol does), reads `serverInfo` and the advertised channels, subscribes, and decodes each
binary message (opcode 1: subscription id u32, log time u64, payload, little-endian) with
the protobuf descriptors the server advertised (a base64 `FileDescriptorSet` per channel),
not with any compiled-in copy of Foxglove's schemas. It writes what it saw as JSON.

    foxglove_client.py --url ws://127.0.0.1:8765 --out seen.json [--topics /pose,/map]
                       [--until-file STOP | --seconds S] [--stall] [--voxel-m 0.05]

What it saw of the viewer's own pipeline (/pose, /tf, ...) is at the top level of the JSON;
what it saw of a remote vehicle V's (/V/pose, /V/tf, ...) under "vehicles" -> "V". With
--topics it waits (--advertise-timeout) until every channel named is advertised.

--rogue sends what a broken client might (not JSON, unknown ops and channels, a repeated
subscription id, binary junk, an HTTP request that is no WebSocket handshake, a protocol the
server does not speak) and drops its connections without closing them; the server must go on.

--stall subscribes and then never reads: its socket's receive buffer is made small and the
library's queue one message, so the server's queue for it fills (a ground station whose
radio link died).
"""

import argparse
import base64
import json
import math
import os
import socket
import struct
import sys
import time

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"


def message_classes(channel):
    """The decoder of a protobuf channel, built from its advertised descriptor set."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    pending = list(fds.file)
    added = set()
    # Dependencies first, in whatever order the set lists them.
    while pending:
        progress = False
        for f in list(pending):
            if all(d in added for d in f.dependency):
                pool.Add(f)
                added.add(f.name)
                pending.remove(f)
                progress = True
        if not progress:
            raise ValueError(f"{channel['topic']}: unresolvable dependencies {[f.name for f in pending]}")
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def bits64(x):
    # Floats go out as their IEEE bits: JSON readers need not parse them back exactly.
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def bits32(x):
    return struct.unpack("<I", struct.pack("<f", x))[0]


def stamp_ns(ts):
    return ts.seconds * 1_000_000_000 + ts.nanos


def voxel_key(p, voxel_m):
    # As kestrel-mapper files a point: floor(f64(coordinate) / voxel_m) per axis.
    return tuple(math.floor(c / voxel_m) for c in p)


def points_of(cloud):
    stride = cloud.point_stride
    offsets = {f.name: f.offset for f in cloud.fields}
    data = cloud.data
    out = []
    for i in range(0, len(data) - stride + 1, stride):
        x, y, z = (struct.unpack_from("<f", data, i + offsets[k])[0] for k in ("x", "y", "z"))
        intensity = struct.unpack_from("<f", data, i + offsets["intensity"])[0] if "intensity" in offsets else 0.0
        out.append((x, y, z, intensity))
    return out


def rogue(url):
    host, port = url.removeprefix("ws://").rsplit(":", 1)
    # Not a WebSocket handshake at all, then half of one.
    for junk in (b"GET / HTTP/1.1\r\nHost: x\r\n\r\n", b"\x16\x03\x01\x00\xa5garbage", b"GET / HTTP/1.1\r\nUpgrade: websocket\r\n"):
        s = socket.create_connection((host, int(port)))
        s.sendall(junk)
        s.close()
    # The old protocol, which the server refuses.
    try:
        connect(url, subprotocols=["foxglove.websocket.v1"], open_timeout=5).close()
        refused_old = False
    except Exception:  # noqa: BLE001 - a refusal of any kind
        refused_old = True
    ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10)
    for text in ("not json", "{}", '{"op": "nonsense"}', '{"op": "subscribe"}',
                 '{"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 999999}]}',
                 '{"op": "subscribe", "subscriptions": [{"id": 7, "channelId": 1}, {"id": 7, "channelId": 2}]}',
                 '{"op": "unsubscribe", "subscriptionIds": [12345]}', "[" * 10000):
        ws.send(text)
    ws.send(b"\x00\xff" * 1000)
    ws.send(b"\x01" + b"\x00" * 3)
    time.sleep(0.5)
    # Gone without a closing handshake.
    ws.socket.close()
    return {"refused_old_protocol": refused_old}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--topics", default="", help="comma-separated; empty: every advertised channel")
    ap.add_argument("--until-file", default="")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--stall", action="store_true")
    ap.add_argument("--voxel-m", type=float, default=0.05)
    ap.add_argument("--ready-file", default="", help="written once subscribed")
    ap.add_argument("--rogue", action="store_true")
    ap.add_argument("--advertise-timeout", type=float, default=30.0,
                    help="how long to wait for every channel of --topics to be advertised, s")
    args = ap.parse_args()
    if args.rogue:
        with open(args.out, "w") as f:
            json.dump(rogue(args.url), f)
        return

    host, port = args.url.removeprefix("ws://").rsplit(":", 1)
    sock = socket.create_connection((host, int(port)))
    if args.stall:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    ws = connect(args.url, sock=sock, subprotocols=[SUBPROTOCOL], max_size=None, max_queue=1 if args.stall else 4096,
                 open_timeout=10)
    seen = {"subprotocol": ws.subprotocol, "server_info": None, "channels": [], "counts": {}, "errors": []}

    # serverInfo, then the advertisement of every channel (of every wanted one, when they are
    # named: a remote vehicle's channels are advertised once the viewer finds the vehicle).
    channels = {}
    wanted_named = [t for t in args.topics.split(",") if t]
    deadline = time.monotonic() + (args.advertise_timeout if wanted_named else 10)

    def advertised(topics):
        return {c["topic"] for c in channels.values()} >= set(topics)

    while time.monotonic() < deadline and (seen["server_info"] is None or not channels
                                           or not advertised(wanted_named)):
        try:
            msg = json.loads(ws.recv(timeout=max(0.01, deadline - time.monotonic())))
        except TimeoutError:
            break
        if msg.get("op") == "serverInfo":
            seen["server_info"] = msg
        elif msg.get("op") == "advertise":
            for c in msg["channels"]:
                channels[c["id"]] = c
    def list_channels():
        return [{k: v for k, v in c.items() if k != "schema"} | {"schema_bytes": len(c.get("schema", ""))}
                for c in channels.values()]

    seen["channels"] = list_channels()
    missing = sorted(set(wanted_named) - {c["topic"] for c in channels.values()})
    if missing:
        print(f"never advertised: {missing}; advertised: {sorted(c['topic'] for c in channels.values())}",
              file=sys.stderr)
        return 1
    wanted = wanted_named or [c["topic"] for c in channels.values()]
    by_topic = {c["topic"]: c for c in channels.values()}
    subs = {}
    decoders = {}
    for i, topic in enumerate(wanted):
        c = by_topic[topic]
        subs[i + 1] = topic
        if c["encoding"] == "protobuf":
            decoders[topic] = message_classes(c)
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": s, "channelId": by_topic[t]["id"]}
                                                             for s, t in subs.items()]}))
    if args.ready_file:
        with open(args.ready_file, "w") as f:
            f.write("subscribed\n")

    def done():
        if args.until_file:
            return os.path.exists(args.until_file)
        return time.monotonic() >= end

    end = time.monotonic() + args.seconds
    if args.stall:
        while not done():
            time.sleep(0.05)
        seen["stalled"] = True
        with open(args.out, "w") as f:
            json.dump(seen, f)
        return

    # What was seen of each pipeline: "" is the viewer's own prefix (/pose, /tf, ...), "/V"
    # a remote vehicle's (/V/pose, /V/tf, ...).
    def fresh():
        return {"poses": [], "tf": None, "scans": [], "scan_count": 0, "motion": [], "health": None, "path": None,
                "points_chunks": 0, "points_first": None, "map_messages": 0, "voxels": {}, "imu": [],
                "range": []}

    state = {}
    log_times = []
    while not done():
        try:
            raw = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        if isinstance(raw, str):
            msg = json.loads(raw)
            op = msg.get("op")
            seen["counts"]["op:" + str(op)] = seen["counts"].get("op:" + str(op), 0) + 1
            if op == "advertise":
                # Channels advertised after the subscription (a vehicle's last ones) are listed too.
                for c in msg["channels"]:
                    channels[c["id"]] = c
            continue
        opcode = raw[0]
        if opcode != 1:
            continue
        sub_id, log_time = struct.unpack_from("<IQ", raw, 1)
        payload = raw[13:]
        topic = subs.get(sub_id)
        if topic is None:
            seen["errors"].append(f"message for unknown subscription {sub_id}")
            continue
        seen["counts"][topic] = seen["counts"].get(topic, 0) + 1
        log_times.append(log_time)
        vehicle, kind = topic.rsplit("/", 1)
        kind = "/" + kind
        st = state.setdefault(vehicle, fresh())
        if kind == "/health":
            st["health"] = json.loads(payload)
            continue
        if kind in ("/imu", "/range"):
            # JSON channels: every message kept as sent (floats parsed exactly from their repr).
            st[kind[1:]].append(json.loads(payload))
            continue
        try:
            m = decoders[topic].FromString(payload)
        except Exception as e:  # noqa: BLE001 - any decode failure is a finding
            seen["errors"].append(f"{topic}: {e}")
            continue
        if kind == "/pose":
            p, q = m.pose.position, m.pose.orientation
            st["poses"].append([stamp_ns(m.timestamp)] + [bits64(v) for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w)]
                               + [m.frame_id])
        elif kind == "/tf":
            st["tf"] = [{"parent": t.parent_frame_id, "child": t.child_frame_id, "stamp_ns": stamp_ns(t.timestamp),
                         "translation": [t.translation.x, t.translation.y, t.translation.z],
                         "rotation": [t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w]} for t in m.transforms]
        elif kind == "/scan":
            finite = sum(1 for r in m.ranges if math.isfinite(r))
            st["scans"].append({"stamp_ns": stamp_ns(m.timestamp), "frame": m.frame_id, "bins": len(m.ranges),
                                "returns": finite, "start": m.start_angle, "end": m.end_angle})
            st["scan_count"] += 1
        elif kind == "/points":
            st["points_chunks"] += 1
            if st["points_chunks"] == 1:
                st["points_first"] = {"frame": m.frame_id, "stride": m.point_stride,
                                      "fields": [f.name for f in m.fields], "n": len(points_of(m))}
        elif kind == "/map":
            st["map_messages"] += 1
            for p in points_of(m):
                st["voxels"][voxel_key(p[:3], args.voxel_m)] = p
        elif kind == "/motion":
            st["motion"].append({"stamp_ns": stamp_ns(m.timestamp), "level": m.level, "message": m.message,
                                 "name": m.name})
        elif kind == "/path":
            st["path"] = {"frame": m.frame_id, "poses": len(m.poses),
                          "last": [m.poses[-1].position.x, m.poses[-1].position.y, m.poses[-1].position.z]
                          if m.poses else None}

    def summary(st):
        out = {k: v for k, v in st.items() if k not in ("voxels", "points_first")}
        out["scans"] = st["scans"][-5:]
        out["map"] = [[bits32(c) for c in p] for p in sorted(st["voxels"].values())]
        if st["points_first"] is not None:
            out["points_first"] = st["points_first"]
        return out

    seen["channels"] = list_channels()
    seen.update(summary(state.get("", fresh())))
    seen["vehicles"] = {v[1:]: summary(st) for v, st in state.items() if v}
    seen["log_time_first_last"] = [log_times[0], log_times[-1]] if log_times else None
    ws.close()
    with open(args.out, "w") as f:
        json.dump(seen, f)


if __name__ == "__main__":
    sys.exit(main())
