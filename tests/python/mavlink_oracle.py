"""An independent MAVLink peer for kestrel-mavlink's tests: pymavlink decodes every frame
kestrel-mavlink sends (checking the CRC with pymavlink's own message definitions) and, unless
`--autopilot none`, plays a scripted autopilot: heartbeats, answers to TIMESYNC requests on a
clock of its own, TIMESYNC requests of its own, GPS_GLOBAL_ORIGIN once the origin was set,
and it can vanish mid-run (silence on UDP; the port itself gone on a pseudo-terminal).

Transports:
  udp --port N      listens on 127.0.0.1:N (kestrel-mavlink's udpout end) and answers the
                    sender of the last datagram;
  pty --link PATH   makes a pseudo-terminal and the symlink PATH to it (as udev's by-id links
                    are), prints `ready PATH`; a vanishing closes the terminal and removes the
                    link, then makes a new terminal behind the same link.

Prints one JSON line per ODOMETRY / VISION_* message and a summary line at the end.
"""

import argparse
import json
import os
import select
import socket
import sys
import time
import tty

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav2  # noqa: E402

AUTOPILOTS = {"ardupilot": mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, "px4": mav2.MAV_AUTOPILOT_PX4}


class Udp:
    def __init__(self, port):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.peer = None

    def fileno(self):
        return self.sock.fileno()

    def read(self):
        data, self.peer = self.sock.recvfrom(65536)
        return data

    def write(self, data):
        if self.peer is not None:
            self.sock.sendto(data, self.peer)

    def vanish(self):
        pass

    def reappear(self):
        pass


class Pty:
    def __init__(self, link):
        self.link = link
        self.master = None
        self.slave = None
        self.make()

    def make(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        tty.setraw(self.master)
        name = os.ttyname(self.slave)
        if os.path.lexists(self.link):
            os.remove(self.link)
        os.symlink(name, self.link)

    def fileno(self):
        return self.master

    def read(self):
        try:
            return os.read(self.master, 65536)
        except OSError:
            return b""

    def write(self, data):
        if self.master is not None:
            try:
                os.write(self.master, data)
            except OSError:
                pass

    def vanish(self):
        os.remove(self.link)
        os.close(self.master)
        os.close(self.slave)
        self.master = None

    def reappear(self):
        self.make()


def monotonic_ns():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("transport", choices=["udp", "pty"])
    ap.add_argument("--port", type=int, default=0)
    ap.add_argument("--link", default="")
    ap.add_argument("--duration", type=float, required=True)
    ap.add_argument("--autopilot", choices=["ardupilot", "px4", "none"], default="ardupilot")
    ap.add_argument("--system", type=int, default=1)
    ap.add_argument("--clock-offset-s", type=float, default=0.0, help="autopilot clock minus CLOCK_MONOTONIC")
    ap.add_argument("--vanish-at", type=float, default=-1.0)
    ap.add_argument("--vanish-for", type=float, default=0.0)
    args = ap.parse_args()

    link = Udp(args.port) if args.transport == "udp" else Pty(args.link)
    if args.transport == "pty":
        print(f"ready {args.link}", flush=True)
    else:
        print(f"ready {args.port}", flush=True)
    mav = mav2.MAVLink(None, srcSystem=args.system, srcComponent=1)
    mav.robust_parsing = True
    offset_ns = int(args.clock_offset_s * 1e9)

    def clock_ns():
        return monotonic_ns() + offset_ns

    counts = {}
    bad = 0
    senders = set()
    seq_gaps = 0
    last_seq = None
    our_requests = {}
    timesync_answers = []
    answered = 0
    origin = None
    heartbeats = []
    start = time.monotonic()
    next_hb = start
    next_ts = start + 0.3
    vanished = False
    reappeared = False

    def send(msg):
        link.write(msg.pack(mav))

    while True:
        now = time.monotonic()
        t = now - start
        if t >= args.duration:
            break
        if args.vanish_at >= 0 and not vanished and t >= args.vanish_at:
            vanished = True
            link.vanish()
            print(json.dumps({"type": "vanished", "t": t, "mono_ns": monotonic_ns()}), flush=True)
        if vanished and not reappeared and t >= args.vanish_at + args.vanish_for:
            reappeared = True
            link.reappear()
            print(json.dumps({"type": "reappeared", "t": t, "mono_ns": monotonic_ns()}), flush=True)
        silent = vanished and not reappeared
        if args.autopilot != "none" and not silent:
            if now >= next_hb:
                next_hb += 0.5
                send(mav.heartbeat_encode(mav2.MAV_TYPE_QUADROTOR, AUTOPILOTS[args.autopilot], 0, 0, mav2.MAV_STATE_STANDBY))
            if now >= next_ts:
                next_ts += 1.0
                ts1 = clock_ns()
                our_requests[ts1] = True
                send(mav.timesync_encode(0, ts1))
        fd = link.fileno() if link.fileno() is not None else None
        if fd is None:
            time.sleep(0.01)
            continue
        ready, _, _ = select.select([fd], [], [], 0.02)
        if not ready:
            continue
        data = link.read()
        recv_ns = monotonic_ns()
        if not data:
            continue
        msgs = mav.parse_buffer(data) or []
        for m in msgs:
            name = m.get_type()
            if name == "BAD_DATA":
                bad += 1
                continue
            counts[name] = counts.get(name, 0) + 1
            h = m.get_header()
            senders.add((h.srcSystem, h.srcComponent))
            if last_seq is not None and h.seq != (last_seq + 1) % 256:
                seq_gaps += 1
            last_seq = h.seq
            if name == "ODOMETRY":
                print(json.dumps({
                    "type": "odometry", "recv_ns": recv_ns, "ap_recv_ns": recv_ns + offset_ns,
                    "time_usec": m.time_usec, "frame_id": m.frame_id, "child_frame_id": m.child_frame_id,
                    "x": m.x, "y": m.y, "z": m.z, "q": list(m.q), "vx": m.vx, "vy": m.vy, "vz": m.vz,
                    "rollspeed": m.rollspeed, "pitchspeed": m.pitchspeed, "yawspeed": m.yawspeed,
                    "pose_covariance": list(m.pose_covariance), "velocity_covariance": list(m.velocity_covariance),
                    "reset_counter": m.reset_counter, "estimator_type": m.estimator_type, "quality": m.quality,
                    "system": h.srcSystem, "component": h.srcComponent, "silent": silent,
                }), flush=True)
            elif name in ("VISION_POSITION_ESTIMATE", "VISION_SPEED_ESTIMATE"):
                print(json.dumps({"type": name.lower(), "recv_ns": recv_ns, "usec": m.usec, "x": m.x, "y": m.y,
                                  "z": m.z, "reset_counter": m.reset_counter}), flush=True)
            elif name == "HEARTBEAT":
                heartbeats.append({"type": m.type, "autopilot": m.autopilot, "system_status": m.system_status,
                                   "component": h.srcComponent, "system": h.srcSystem})
            elif name == "TIMESYNC" and not silent and args.autopilot != "none":
                if m.tc1 == 0:
                    send(mav.timesync_encode(clock_ns(), m.ts1))
                    answered += 1
                elif m.ts1 in our_requests:
                    # kestrel-mavlink's answer to ours: its clock (CLOCK_MONOTONIC) at about
                    # the midpoint of the exchange.
                    timesync_answers.append({"ts1": m.ts1, "tc1": m.tc1, "recv_ap_ns": recv_ns + offset_ns})
            elif name == "SET_GPS_GLOBAL_ORIGIN":
                origin = {"latitude": m.latitude, "longitude": m.longitude, "altitude": m.altitude,
                          "target_system": m.target_system}
                if not silent and args.autopilot != "none":
                    send(mav.gps_global_origin_encode(m.latitude, m.longitude, m.altitude, 0))
    print(json.dumps({
        "type": "summary", "counts": counts, "bad_data": bad, "senders": sorted(senders), "seq_gaps": seq_gaps,
        "timesync_requests_answered": answered, "timesync_answers": timesync_answers, "origin": origin,
        "heartbeats": heartbeats[:3], "heartbeat_count": len(heartbeats),
    }), flush=True)


if __name__ == "__main__":
    sys.exit(main())
