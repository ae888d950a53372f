#!/usr/bin/env python3
"""Prints kestrel's live pose (`pose/live`, one per IMU sample) as it arrives.

    python3 tools/clients/python/examples/print_pose.py [--prefix kestrel] [--count N]

Needs `pip install iceoryx2==0.10.0`; run it from anywhere (it finds the kestrel module
beside it). Latency is the time from the IMU sample's stamp to this print, on the same
CLOCK_MONOTONIC the daemons use.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from kestrel import bus, types  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--prefix", default="kestrel", help="service-name prefix (default kestrel)")
    ap.add_argument("--topic", default="pose/live", help="topic to print (default pose/live)")
    ap.add_argument("--count", type=int, default=0, help="exit after N samples (0: run until Ctrl-C)")
    ap.add_argument("--idle-timeout", type=float, default=None, help="exit after S seconds without samples")
    ap.add_argument("--open-timeout", type=float, default=None,
                    help="give up after S seconds when kestrel is not up (default: wait for it)")
    ap.add_argument("--csv", action="store_true", help="machine-readable lines: seq,imu_seq,stamp_ns,x,y,z,qw,qx,qy,qz,state")
    args = ap.parse_args()

    node = bus.node("kestrel-print-pose")
    sub = bus.Subscription(node, args.prefix, args.topic, open_timeout_s=args.open_timeout)
    n = 0
    for _, msg in bus.samples([sub], idle_timeout_s=args.idle_timeout):
        if args.topic == "pose/live" or isinstance(msg, types.Pose):
            p = msg
            if args.csv:
                print(",".join(str(v) for v in [p.seq, p.imu_seq, p.stamp_ns, *p.position_m, *p.world_from_body, p.motion_state]), flush=True)
            else:
                latency_us = (time.clock_gettime_ns(time.CLOCK_MONOTONIC) - p.stamp_ns) / 1e3
                x, y, z = p.position_m
                w, qx, qy, qz = p.world_from_body
                state = types.MOTION_STATES.get(p.motion_state, "unknown")
                print(f"seq {p.seq} imu_seq {p.imu_seq} pos [{x:+.3f} {y:+.3f} {z:+.3f}] m "
                      f"q [{w:+.4f} {qx:+.4f} {qy:+.4f} {qz:+.4f}] {state} epoch {p.correction_epoch} "
                      f"latency {latency_us:.0f} us", flush=True)
        else:
            print(f"{args.topic} seq {getattr(msg, 'seq', None) if not isinstance(msg, tuple) else msg[0].seq}", flush=True)
        n += 1
        if args.count and n >= args.count:
            break


if __name__ == "__main__":
    main()
