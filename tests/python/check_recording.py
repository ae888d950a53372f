#!/usr/bin/env python3
"""Reads a kestrel MCAP recording with the independent Python readers (PyPI `mcap` and
`mcap-ros2-support`) and prints what they decode as JSON, for the Rust end-to-end tests to
compare with what was published.

  check_recording.py decode FILE [--max-per-topic N]
      Opens FILE like any MCAP tool would (make_reader + the ROS 2 decoder factory) and prints
      one JSON object per line for each ROS 2 message (decoded fields; point clouds unpacked
      by their PointField table), and one per lossless kestrel message (topic, seq).
  check_recording.py stream FILE
      Reads FILE record by record (the way to read a file whose recorder was killed: it has
      no summary or footer) until the data ends, and prints one JSON summary: messages per
      channel, the seqs of each lossless channel, and how the file ended.
"""

import argparse
import json
import struct
import sys

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

# PointField datatypes -> struct format characters.
POINT_FIELD_FORMATS = {1: "b", 2: "B", 3: "h", 4: "H", 5: "i", 6: "I", 7: "f", 8: "d"}
# Offset of `seq` in every kestrel payload (or chunk header).
SEQ_OFFSET = {
    "imu/raw": 16, "lidar/scan": 16, "pose/live": 8, "motion": 8, "imu/health": 8,
    "lidar/health": 8, "mavlink/health": 8, "bridge/health": 8, "estimator/health": 8, "mapper/health": 8, "recorder/health": 8, "pose/corrected": 0, "points": 0, "map": 0,
    "range/down": 8, "range/health": 8,
}


def stamp(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def cloud_points(msg):
    fields = [(f.name, f.offset, POINT_FIELD_FORMATS[f.datatype]) for f in msg.fields]
    data = bytes(msg.data)
    points = []
    for i in range(msg.width * msg.height):
        base = i * msg.point_step
        points.append({name: struct.unpack_from("<" + fmt, data, base + off)[0] for name, off, fmt in fields})
    return points


def nan_to_none(value):
    return None if isinstance(value, float) and value != value else value


def ros_json(schema_name, msg):
    if schema_name == "sensor_msgs/msg/Imu":
        return {
            "stamp_ns": stamp(msg.header), "frame_id": msg.header.frame_id,
            "gyro": [msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z],
            "accel": [msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z],
            "orientation_covariance0": msg.orientation_covariance[0],
        }
    if schema_name == "geometry_msgs/msg/PoseStamped":
        p, q = msg.pose.position, msg.pose.orientation
        return {
            "stamp_ns": stamp(msg.header), "frame_id": msg.header.frame_id,
            "position": [p.x, p.y, p.z], "orientation_wxyz": [q.w, q.x, q.y, q.z],
        }
    if schema_name == "sensor_msgs/msg/PointCloud2":
        points = cloud_points(msg)
        return {
            "stamp_ns": stamp(msg.header), "frame_id": msg.header.frame_id,
            "width": msg.width, "height": msg.height, "is_dense": bool(msg.is_dense),
            "fields": [f.name for f in msg.fields],
            "points": [{k: nan_to_none(v) for k, v in p.items()} for p in points],
        }
    if schema_name == "sensor_msgs/msg/Range":
        return {
            "stamp_ns": stamp(msg.header), "frame_id": msg.header.frame_id,
            "radiation_type": msg.radiation_type, "field_of_view": msg.field_of_view,
            "min_range": msg.min_range, "max_range": msg.max_range,
            # JSON has no infinities: REP 117's -inf / +inf as strings.
            "range": msg.range if abs(msg.range) != float("inf") else ("-inf" if msg.range < 0 else "inf"),
        }
    raise ValueError(f"unexpected ROS 2 schema {schema_name}")


def lossless_seq(channel, data):
    topic = channel.metadata.get("kestrel.topic")
    return topic, struct.unpack_from("<Q", data, SEQ_OFFSET[topic])[0]


def decode(path, max_per_topic):
    seen = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message in reader.iter_messages():
            n = seen.get(channel.topic, 0)
            seen[channel.topic] = n + 1
            if max_per_topic is not None and n >= max_per_topic:
                continue
            out = {"channel": channel.topic, "encoding": channel.message_encoding,
                   "log_time": message.log_time, "publish_time": message.publish_time,
                   "sequence": message.sequence}
            if channel.message_encoding == "cdr":
                decoder = DecoderFactory().decoder_for(channel.message_encoding, schema)
                out["schema"] = schema.name
                out["msg"] = ros_json(schema.name, decoder(message.data))
            elif channel.message_encoding == "kestrel-repr-c":
                out["schema"] = schema.name
                out["kestrel_topic"], out["seq"] = lossless_seq(channel, message.data)
                out["bytes"] = len(message.data)
            print(json.dumps(out))
    print(json.dumps({"counts": seen}))


def stream(path):
    channels, schemas, counts, seqs = {}, {}, {}, {}
    ended = "complete"
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels[record.channel_id]
                    counts[channel.topic] = counts.get(channel.topic, 0) + 1
                    if channel.message_encoding == "kestrel-repr-c":
                        topic, seq = lossless_seq(channel, record.data)
                        seqs.setdefault(topic, []).append(seq)
        except EndOfFile:
            ended = "end_of_file"
        except McapError as e:
            ended = f"error: {type(e).__name__}: {e}"
    print(json.dumps({"ended": ended, "counts": counts, "seqs": seqs}))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="mode", required=True)
    d = sub.add_parser("decode")
    d.add_argument("file")
    d.add_argument("--max-per-topic", type=int, default=None)
    s = sub.add_parser("stream")
    s.add_argument("file")
    args = parser.parse_args()
    if args.mode == "decode":
        decode(args.file, args.max_per_topic)
    else:
        stream(args.file)
    return 0


if __name__ == "__main__":
    sys.exit(main())
