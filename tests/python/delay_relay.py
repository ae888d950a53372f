"""A TCP relay that adds a fixed delay to one direction, for kestrel-bridge's lossy-link test
on kernels without the netem qdisc (loss comes from nftables there; this adds the delay).

    delay_relay.py --listen 127.0.0.1:7448 --to 10.231.20.1:7447 --delay-ms 50

Each connection to --listen is relayed to --to. What comes back from --to is held for
--delay-ms before it is sent on (in order, at the rate it arrived); the other direction goes
straight through. On SIGTERM it prints one JSON line of totals to stdout and exits.
"""

import argparse
import asyncio
import json
import signal
import sys
import time

totals = {"connections": 0, "bytes_delayed": 0, "bytes_direct": 0, "chunks_delayed": 0}


async def pump(reader, writer, delay_s, key):
    queue = asyncio.Queue()

    async def send():
        while True:
            due, data = await queue.get()
            if data is None:
                break
            wait = due - time.monotonic()
            if wait > 0:
                await asyncio.sleep(wait)
            writer.write(data)
            await writer.drain()

    sender = asyncio.create_task(send())
    try:
        while True:
            data = await reader.read(65536)
            if not data:
                break
            totals[key] += len(data)
            if delay_s > 0:
                totals["chunks_delayed"] += 1
            queue.put_nowait((time.monotonic() + delay_s, data))
    except (ConnectionError, OSError):
        pass
    queue.put_nowait((0, None))
    try:
        await sender
        writer.close()
    except (ConnectionError, OSError):
        pass


async def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--listen", required=True)
    ap.add_argument("--to", required=True)
    ap.add_argument("--delay-ms", type=float, required=True)
    args = ap.parse_args()
    lhost, lport = args.listen.rsplit(":", 1)
    thost, tport = args.to.rsplit(":", 1)
    delay_s = args.delay_ms / 1000.0

    async def client(creader, cwriter):
        totals["connections"] += 1
        try:
            treader, twriter = await asyncio.open_connection(thost, int(tport))
        except OSError:
            cwriter.close()
            return
        await asyncio.gather(
            pump(creader, twriter, 0.0, "bytes_direct"),
            pump(treader, cwriter, delay_s, "bytes_delayed"),
        )

    server = await asyncio.start_server(client, lhost, int(lport))
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    print("relay listening", flush=True, file=sys.stderr)
    await stop.wait()
    server.close()
    print(json.dumps(totals), flush=True)


asyncio.run(main())
