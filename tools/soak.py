"""The soak's body (see tools/soak): runs the pipeline, kills daemons, reports."""

import json
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release"
DAEMONS = ["recorder", "mapper", "estimator", "lidar", "imu"]
# Which lossless channel each daemon publishes.
PRODUCER = {"/kestrel/imu/raw": "imu", "/kestrel/lidar/scan": "lidar", "/kestrel/pose/live": "estimator",
            "/kestrel/motion": "estimator", "/kestrel/pose/corrected": "estimator", "/kestrel/points": "estimator",
            "/kestrel/map": "mapper", "/kestrel/imu/health": "imu", "/kestrel/lidar/health": "lidar"}


def configs(work, prefix):
    """The shipped configuration, on its own prefix, writing into `work`."""
    for name in [f"{d}.toml" for d in DAEMONS] + ["kestrel.toml"]:
        text = (ROOT / "config" / name).read_text().replace('prefix = "kestrel"', f'prefix = "{prefix}"')
        if name == "recorder.toml":
            text = text.replace('dir = "recordings"', f'dir = "{work}/recordings"')
        if name == "mapper.toml":
            text = text.replace('save_on_exit = ""', f'save_on_exit = "{work}/map.ply"')
        if name == "estimator.toml":
            text = text.replace('dir = ""', f'dir = "{work}"')
        (work / name).write_text(text)
    return work / "kestrel.toml"


def pid(work, daemon):
    out = subprocess.run(["pgrep", "-f", f"kestrel-{daemon} --config {work}/{daemon}.toml"],
                         capture_output=True, text=True).stdout.split()
    return int(out[0]) if out else None


def usage(p):
    """(RSS MB, CPU seconds) of process `p`."""
    try:
        rss = int(re.search(r"VmRSS:\s+(\d+)", Path(f"/proc/{p}/status").read_text()).group(1)) / 1024
        fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        return rss, cpu
    except (OSError, AttributeError):
        return float("nan"), float("nan")


def table(work, label):
    print(f"{label}:")
    for d in DAEMONS:
        p = pid(work, d)
        rss, cpu = usage(p) if p else (float("nan"), float("nan"))
        print(f"  kestrel-{d:9s} pid {p}  RSS {rss:7.1f} MB  CPU {cpu:8.1f} s")


def rss_line(work, elapsed_s):
    """One line: every daemon's RSS now, MB."""
    cells = []
    for d in DAEMONS:
        p = pid(work, d)
        rss = usage(p)[0] if p else float("nan")
        cells.append(f"{d} {rss:6.1f}")
    print(f"  {elapsed_s / 60:5.1f} min RSS MB: " + ", ".join(cells), flush=True)


def main():
    minutes, kill_every = float(sys.argv[1]), float(sys.argv[2])
    # Daemons never killed (e.g. the mapper, to watch its memory over the whole run).
    victims = [d for d in DAEMONS if d not in sys.argv[3].split(",")] if len(sys.argv) > 3 else DAEMONS
    sample_every = 60.0
    work = Path(tempfile.mkdtemp(prefix="kestrel-soak-"))
    prefix = f"soak_{os.getpid()}"
    run_file = configs(work, prefix)
    log = open(work / "run.log", "w")
    sup = subprocess.Popen([BIN / "kestrel", "--config", run_file, "run"], stderr=log, stdout=log)
    for _ in range(300):
        if "daemons ready" in (work / "run.log").read_text():
            break
        time.sleep(0.1)
    else:
        sys.exit(f"kestrel run not ready; see {work}/run.log")
    print(f"soak: {minutes} min, a kill every {kill_every} s of one of {', '.join(victims)}, in {work}")
    table(work, "start")
    kills = {d: 0 for d in DAEMONS}
    start = time.monotonic()
    end = start + minutes * 60
    next_kill = start + kill_every
    next_sample = start + sample_every
    rng = random.Random(os.getpid())
    while time.monotonic() < end:
        time.sleep(max(0.0, min(next_kill, next_sample, end) - time.monotonic()))
        if time.monotonic() >= next_sample:
            rss_line(work, time.monotonic() - start)
            next_sample += sample_every
        if time.monotonic() >= next_kill and time.monotonic() < end:
            d = rng.choice(victims)
            p = pid(work, d)
            if p:
                os.kill(p, signal.SIGKILL)
                kills[d] += 1
                print(f"  {time.monotonic() - start:7.1f} s: kill -9 kestrel-{d} (pid {p})", flush=True)
            next_kill += kill_every
    table(work, "end (a killed daemon's counters start again at its restart)")
    sup.send_signal(signal.SIGINT)
    sup.wait(timeout=60)
    files = sorted((work / "recordings").glob("*.mcap"))
    totals, gaps, restarts = {}, {}, {}
    for f in files:
        out = subprocess.run([BIN / "kestrel", "info", "--json", "--allow-truncated", f], capture_output=True, text=True)
        if out.returncode != 0:
            print(f"  {f.name}: {out.stderr.strip()}")
            continue
        for c in json.loads(out.stdout)["channels"]:
            if c.get("message_encoding") != "kestrel-repr-c":
                continue
            t = c["topic"]
            totals[t] = totals.get(t, 0) + c["messages"]
            g = c.get("seq_gaps") or {}
            gaps[t] = gaps.get(t, 0) + (g.get("gaps") or 0)
            restarts[t] = restarts.get(t, 0) + (g.get("restarts") or g.get("new_publishers") or 0)
    print(f"recordings: {len(files)} files (the recorder was killed {kills['recorder']} times)")
    for t in sorted(totals):
        producer = next((v for k, v in PRODUCER.items() if t.endswith(k.split("/kestrel")[1])), "?")
        print(f"  {t:32s} {totals[t]:9d} messages, {gaps[t]} seq gaps, {restarts[t]} restarts"
              f" (kestrel-{producer} killed {kills.get(producer, 0)} times)")
    imu = next((v for k, v in totals.items() if k.endswith("/imu/raw")), 0)
    live = next((v for k, v in totals.items() if k.endswith("/pose/live")), 0)
    print(f"imu/raw {imu}, pose/live {live}: {imu - live} IMU samples without a live pose"
          f" (estimator killed {kills['estimator']} times, recorder {kills['recorder']})")
    print(f"kills: {kills}; files kept in {work}")


if __name__ == "__main__":
    main()
