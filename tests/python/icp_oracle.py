#!/usr/bin/env python3
"""An independent registration of pairs of 2D scans (Open3D's point-to-point ICP) for the
Rust end-to-end test of kestrel's scan matcher.

  icp_oracle.py BAG PAIRS.json
      Reads BAG's scan topic (sensor_msgs/MultiEchoLaserScan, first echo; or LaserScan)
      with rosbags' AnyReader, and for each pair {"k": K, "j": J, "seed": [x, y, yaw]} of
      PAIRS.json (J's frame in K's, from the IMU) registers scan J onto scan K with
      Open3D ICP from that seed. Prints one JSON list: per pair k, j, x, y, yaw (scan J's
      frame in scan K's), Open3D's fitness and inlier RMSE.

Both scans are the beams' points (r cos a, r sin a, 0) in the LiDAR frame, ranges within
[0.3, 30] m and the message's range limits, as kestrel's matcher takes them. ICP runs
coarse to fine (correspondences within 1.0, 0.5, 0.25 then 0.1 m), each stage from the
last; Open3D solves point-to-point by SVD, so it shares no code and no residual with
kestrel's point-to-line Gauss-Newton.
"""

import ctypes
import glob
import json
import math
import os
import sys
from pathlib import Path

import numpy as np


def load_open3d():
    # Open3D's wheel links libusb-1.0 (for RealSense cameras) that a minimal system lacks;
    # the PyPI package libusb-package ships it. Load it first so the import resolves.
    try:
        import libusb_package

        for lib in glob.glob(os.path.join(os.path.dirname(libusb_package.__file__), "libusb-1.0*.so*")):
            ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
    except ImportError:
        pass
    import open3d

    return open3d


def scans(bag):
    from rosbags.highlevel import AnyReader

    out = []
    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.msgtype.endswith("LaserScan")]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.msgtype.endswith("MultiEchoLaserScan"):
                ranges = [e.echoes[0] if len(e.echoes) else math.inf for e in msg.ranges]
            else:
                ranges = list(msg.ranges)
            r = np.asarray(ranges, dtype=np.float64)
            a = msg.angle_min + msg.angle_increment * np.arange(len(r))
            keep = np.isfinite(r) & (r >= max(msg.range_min, 0.3)) & (r <= min(msg.range_max, 30.0))
            out.append(np.column_stack([r[keep] * np.cos(a[keep]), r[keep] * np.sin(a[keep]), np.zeros(keep.sum())]))
    return out


def planar(x, y, yaw):
    t = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    t[:2, :2] = [[c, -s], [s, c]]
    t[0, 3], t[1, 3] = x, y
    return t


def main():
    bag, pairs_path = sys.argv[1], sys.argv[2]
    o3d = load_open3d()
    reg = o3d.pipelines.registration
    clouds = scans(bag)
    pairs = json.loads(Path(pairs_path).read_text())
    result = []
    for p in pairs:
        k, j = p["k"], p["j"]
        target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(clouds[k]))
        source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(clouds[j]))
        t = planar(*p["seed"])
        for distance in (1.0, 0.5, 0.25, 0.1):
            r = reg.registration_icp(
                source,
                target,
                distance,
                t,
                reg.TransformationEstimationPointToPoint(),
                reg.ICPConvergenceCriteria(relative_fitness=1e-9, relative_rmse=1e-9, max_iteration=200),
            )
            t = r.transformation
        result.append(
            {
                "k": k,
                "j": j,
                "x": float(t[0, 3]),
                "y": float(t[1, 3]),
                "yaw": math.atan2(t[1, 0], t[0, 0]),
                # Planar points stay planar: what ICP did out of the plane, for the test to check.
                "out_of_plane": float(abs(t[2, 3]) + abs(t[2, 0]) + abs(t[2, 1])),
                "fitness": float(r.fitness),
                "rmse": float(r.inlier_rmse),
            }
        )
    print(json.dumps(result))


if __name__ == "__main__":
    main()
