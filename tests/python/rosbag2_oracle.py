#!/usr/bin/env python3
"""The independent reader of `kestrel export --rosbag2` bags (PyPI `rosbags`, `mcap`) for
the Rust end-to-end tests.

  rosbag2_oracle.py read DIR [--scan N]
      Opens DIR with rosbags.rosbag2.Reader (which refuses an MCAP whose profile is not
      ros2) and prints one JSON object: the MCAP header's profile (read with the `mcap`
      package), the metadata version, and per topic its type, the count metadata.yaml gives
      and the number of messages deserialised; for the first sensor_msgs/msg/Imu its header
      stamp (ns) and angular velocity; for sensor_msgs/msg/LaserScan scan N's stamp,
      angle_min, angle_increment, time_increment, scan_time, range_min, range_max and
      ranges; for sensor_msgs/msg/PointCloud2 the first message's width. Floats are strings
      of their exact repr() ("inf" for +inf).
"""

import argparse
import json
from pathlib import Path

from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from ruamel.yaml import YAML
from rosbags.typesys import Stores, get_typestore


def stamp(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def exact(x):
    # As text: JSON readers may round a number's last digit, repr() gives the exact double.
    return repr(float(x))


def read(path, scan_index):
    store = get_typestore(Stores.ROS2_HUMBLE)
    out = {"topics": {}}
    with Reader(Path(path)) as reader:
        meta = YAML(typ="safe").load((Path(path) / "metadata.yaml").read_text())
        out["version"] = meta["rosbag2_bagfile_information"]["version"]
        files = list(Path(path).glob("*.mcap"))
        with files[0].open("rb") as f:
            out["profile"] = make_reader(f).get_header().profile
        for conn in reader.connections:
            msgs = [store.deserialize_cdr(raw, conn.msgtype) for _, _, raw in reader.messages(connections=[conn])]
            topic = {"type": conn.msgtype, "count": conn.msgcount, "read": len(msgs)}
            if conn.msgtype == "sensor_msgs/msg/Imu" and msgs:
                m = msgs[0]
                w = m.angular_velocity
                topic["first"] = {"stamp": stamp(m.header), "gyro": [exact(w.x), exact(w.y), exact(w.z)]}
            elif conn.msgtype == "sensor_msgs/msg/LaserScan" and len(msgs) > scan_index:
                m = msgs[scan_index]
                topic["scan"] = {
                    "stamp": stamp(m.header),
                    "frame_id": m.header.frame_id,
                    **{k: exact(getattr(m, k)) for k in (
                        "angle_min", "angle_max", "angle_increment", "time_increment", "scan_time",
                        "range_min", "range_max")},
                    "ranges": [exact(r) for r in m.ranges],
                }
            elif conn.msgtype == "sensor_msgs/msg/PointCloud2" and msgs:
                topic["first_width"] = msgs[0].width
            out["topics"][conn.topic] = topic
    print(json.dumps(out))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("read")
    r.add_argument("dir")
    r.add_argument("--scan", type=int, default=100)
    args = parser.parse_args()
    read(args.dir, args.scan)


if __name__ == "__main__":
    main()
