"""A scripted flight controller on a pseudo-terminal (pymavlink): what a companion computer
sees on its one serial port to the autopilot. It streams HEARTBEAT (ArduPilot) at 1 Hz and
HIGHRES_IMU at the given rate, and reads what the companion sends back.

Prints `ready <pty path>` once the port exists, then at the end one JSON line: the IMU
samples sent, and per (system, component, message) what came back, with the ODOMETRY
frames and the range of their time_usec.
"""

import argparse
import json
import os
import sys
import time
import tty

from pymavlink.dialects.v20 import ardupilotmega as apm


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--duration", type=float, required=True)
    ap.add_argument("--wait", type=float, default=0.0, help="seconds of heartbeats only before the IMU starts")
    args = ap.parse_args()

    fc, companion = os.openpty()
    tty.setraw(companion)
    tty.setraw(fc)
    os.set_blocking(fc, False)
    print(f"ready {os.ttyname(companion)}", flush=True)

    dropped = [0]

    class Port:
        """A UART nobody reads loses bytes, it does not stall the autopilot."""

        def write(self, b):
            try:
                os.write(fc, b)
            except BlockingIOError:
                dropped[0] += 1

    mav = apm.MAVLink(Port(), srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    parser = apm.MAVLink(None)
    parser.robust_parsing = True
    back, odometry, bad = {}, [], 0
    sent = 0
    start = time.monotonic()
    next_hb = start
    next_imu = start + args.wait
    period = 1.0 / args.rate
    while True:
        now = time.monotonic()
        if now - start >= args.duration:
            break
        if now >= next_hb:
            mav.heartbeat_send(apm.MAV_TYPE_QUADROTOR, apm.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, apm.MAV_STATE_ACTIVE)
            next_hb += 1.0
        while now >= next_imu and now - start < args.duration:
            t_us = int(next_imu * 1e6)
            # Level and still, FRD: the accelerometer reads -g on z.
            mav.highres_imu_send(t_us, 0.0, 0.0, -9.80665, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1013.0, 0.0, 0.0, 25.0,
                                 0b1111111111111, 0)
            sent += 1
            next_imu += period
        try:
            data = os.read(fc, 4096)
        except BlockingIOError:
            data = b""
        for byte in data:
            try:
                m = parser.parse_char(bytes([byte]))
            except apm.MAVError:
                bad += 1
                continue
            if m is None:
                continue
            if m.get_type() == "BAD_DATA":
                bad += 1
                continue
            h = m.get_header()
            key = f"{h.srcSystem}/{h.srcComponent}/{m.get_type()}"
            back[key] = back.get(key, 0) + 1
            if m.get_type() == "ODOMETRY":
                odometry.append((m.time_usec, m.frame_id, m.child_frame_id))
        time.sleep(min(period, 0.002))
    print(json.dumps({
        "type": "summary", "imu_sent": sent, "writes_dropped": dropped[0], "back": back, "bad_data": bad,
        "odometry": len(odometry),
        "frames": sorted({(f, c) for _, f, c in odometry}),
        "time_usec": [odometry[0][0], odometry[-1][0]] if odometry else [],
    }), flush=True)


if __name__ == "__main__":
    sys.exit(main())
