#!/usr/bin/env python3
"""The independent reader of ROS bags (PyPI `rosbags`) for the Rust end-to-end tests.

  bag_oracle.py read BAG
      Reads BAG (ROS 1 .bag, rosbag2 directory or MCAP file) with rosbags' AnyReader and
      prints one JSON object: per topic of sensor_msgs/Imu the count and the first and last
      message (header stamp in ns, angular velocity, linear acceleration); per scan topic
      the count and scan 100 (stamp, angle_min, angle_increment, first-echo ranges); per
      topic of sensor_msgs/Range the count, how many ranges are not finite, and the first
      and last message (stamp, range, min_range, max_range, field_of_view). Floats are
      strings of their exact repr().
  bag_oracle.py ros1 SRC DST.bag
      Writes the Imu, Range and PointCloud2 topics of the rosbag2 SRC as a ROS 1 bag
      (rosbags' own CDR to ROS 1 conversion), as a user converting a ROS 2 recording would.
  bag_oracle.py db3 SRC DST [message|file]
      Writes every topic of the rosbag2 SRC into DST, a rosbag2 with the sqlite3 storage
      (.db3, the default of ROS 2 up to Humble), the CDR bytes as they are; with `message`
      or `file`, compressed with zstd as `ros2 bag record --compression-mode M` does.
  bag_oracle.py skew SRC.bag DST.bag
      Writes a ROS 1 bag with SRC's messages as a badly configured driver would give them:
      gyro in deg/s, accelerations in g, the scans' header stamps 0.5 s behind their
      receive times (another clock), and IMU message 10's angular_velocity.x NaN.
"""

import copy
import json
import math
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores, get_typestore

G = 9.80665


def stamp(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def exact(x):
    # As text: JSON readers may round a number's last digit, repr() gives the exact double.
    return None if x is None else repr(float(x))


def vec(v):
    return [exact(v.x), exact(v.y), exact(v.z)]


def first_echo(beam):
    # LaserScan: a float; MultiEchoLaserScan: a LaserEcho whose first echo counts.
    if hasattr(beam, "echoes"):
        return float(beam.echoes[0]) if len(beam.echoes) else None
    return float(beam)


def read(path):
    out = {}
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn in reader.connections:
            msgs = [reader.deserialize(raw, conn.msgtype) for _, _, raw in reader.messages(connections=[conn])]
            if conn.msgtype.endswith("/Imu"):
                out[conn.topic] = {
                    "count": len(msgs),
                    "first": [stamp(msgs[0].header), vec(msgs[0].angular_velocity), vec(msgs[0].linear_acceleration)],
                    "last": [stamp(msgs[-1].header), vec(msgs[-1].angular_velocity), vec(msgs[-1].linear_acceleration)],
                }
            elif conn.msgtype.endswith("/Range"):
                def fields(m):
                    return [stamp(m.header)] + [exact(x) for x in (m.range, m.min_range, m.max_range, m.field_of_view)]

                out[conn.topic] = {
                    "count": len(msgs),
                    "not_finite": sum(not math.isfinite(m.range) for m in msgs),
                    "first_range": fields(msgs[0]),
                    "last_range": fields(msgs[-1]),
                }
            elif conn.msgtype.endswith("LaserScan"):
                m = msgs[100]
                out[conn.topic] = {
                    "count": len(msgs),
                    "scan100": {
                        "stamp": stamp(m.header),
                        "angle_min": exact(m.angle_min),
                        "angle_increment": exact(m.angle_increment),
                        "ranges": [exact(first_echo(b)) for b in m.ranges],
                    },
                }
    print(json.dumps(out))


def skew(src, dst):
    store = get_typestore(Stores.ROS1_NOETIC)
    with Reader1(Path(src)) as reader, Writer1(Path(dst)) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store) for c in reader.connections}
        index = 0
        for conn, t, raw in reader.messages():
            m = store.deserialize_ros1(raw, conn.msgtype)
            if conn.msgtype.endswith("/Imu"):
                m = copy.deepcopy(m)
                for v in (m.angular_velocity,):
                    v.x, v.y, v.z = (math.degrees(x) for x in (v.x, v.y, v.z))
                a = m.linear_acceleration
                a.x, a.y, a.z = (x / G for x in (a.x, a.y, a.z))
                if index == 10:
                    m.angular_velocity.x = math.nan
                index += 1
            else:
                s = stamp(m.header) - 500_000_000
                m.header.stamp.sec, m.header.stamp.nanosec = divmod(s, 1_000_000_000)
            writer.write(conns[conn.id], t, store.serialize_ros1(m, conn.msgtype))


def ros1(src, dst):
    ros2_store, ros1_store = get_typestore(Stores.ROS2_HUMBLE), get_typestore(Stores.ROS1_NOETIC)
    wanted = ("sensor_msgs/msg/Imu", "sensor_msgs/msg/Range", "sensor_msgs/msg/PointCloud2")
    with AnyReader([Path(src)], default_typestore=ros2_store) as reader, Writer1(Path(dst)) as writer:
        picked = [c for c in reader.connections if c.msgtype in wanted]
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=ros1_store) for c in picked}
        for conn, t, raw in reader.messages(connections=picked):
            writer.write(conns[conn.id], t, ros2_store.cdr_to_ros1(raw, conn.msgtype))


def db3(src, dst, compression=None):
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    store = get_typestore(Stores.ROS2_HUMBLE)
    writer = Writer2(Path(dst), version=8, storage_plugin=StoragePlugin.SQLITE3)
    if compression:
        writer.set_compression(CompressionMode[compression.upper()], CompressionFormat.ZSTD)
    with AnyReader([Path(src)], default_typestore=store) as reader, writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store) for c in reader.connections}
        for conn, t, raw in reader.messages():
            writer.write(conns[conn.id], t, raw)


if __name__ == "__main__":
    if sys.argv[1] == "read":
        read(sys.argv[2])
    elif sys.argv[1] == "skew":
        skew(sys.argv[2], sys.argv[3])
    elif sys.argv[1] == "ros1":
        ros1(sys.argv[2], sys.argv[3])
    elif sys.argv[1] == "db3":
        db3(sys.argv[2], sys.argv[3], sys.argv[4] if len(sys.argv) > 4 and sys.argv[4] else None)
    else:
        sys.exit(f"unknown command {sys.argv[1]}")
