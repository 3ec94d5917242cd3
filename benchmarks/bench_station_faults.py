"""The station under abuse (issue 23), bounded and on loopback only.

1. **Pages that never read.** A `geoauv station` process (against a virtual vehicle served
   here) and PAGES authenticated WebSockets (raw sockets: the handshake, then nothing is ever
   read, nor a ping answered) for SECONDS: the station's resident memory (VmRSS) sampled
   every 5 s, and how many of those pages it still holds open.
2. **STOP under a flood.** FLOODERS processes open unauthenticated connections as fast as
   they can (requests without the token, and half-sent requests left hanging) while a page
   that holds the token arms the station and presses STOP, again and again: the time from
   the page sending STOP to the Stop frame decoded at the vehicle (one monotonic clock, this
   machine), and how many of the flood's requests were answered.

    .venv/bin/python benchmarks/bench_station_faults.py [--pages 20] [--seconds 120]
        [--flooders 2] [--stops 30]

The machine is shared with other work: the figures are what was measured then.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from aiohttp import ClientSession

from geoauv.station import protocol as p
from geoauv.station.headless import free_port
from geoauv.station.maneuvers import load_map
from geoauv.station.virtual import VirtualVehicle, serve
from geoauv.vehicle import Vehicle

GEOAUV = str(Path(sys.executable).with_name("geoauv"))
TOKEN = "bench-faults-token"
FLOOD = r"""
import socket, sys, time
port, until = int(sys.argv[1]), time.monotonic() + float(sys.argv[2])
answered = hanging = 0
held = []
while time.monotonic() < until:
    try:
        s = socket.create_connection(("127.0.0.1", port), 1.0)
        if answered % 4 == 3:  # a half-sent request, left hanging
            s.sendall(b"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\n")
            held.append(s); hanging += 1
            if len(held) > 200:
                held.pop(0).close()
        else:
            s.sendall(b"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
            s.settimeout(2.0)
            s.recv(256)
            s.close()
        answered += 1
    except OSError:
        pass
print(answered, hanging)
"""


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def start_station(vehicle_port: int) -> tuple[subprocess.Popen, int, str]:
    http = free_port()
    env = {**os.environ, "GEOAUV_STATION_TOKEN": TOKEN}
    proc = subprocess.Popen([GEOAUV, "station", "--link", f"tcp://127.0.0.1:{vehicle_port}",
                             "--http", f"127.0.0.1:{http}", "--record",
                             f"/tmp/bench-faults-{os.getpid()}.mcap", "--force"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True)
    line = proc.stdout.readline()  # "station: link ...; page URL; ..."
    url = line.split("page ")[1].split(";")[0]
    return proc, http, url.split("?")[0]


def raw_page(port: int, path: str) -> socket.socket:
    """An authenticated WebSocket that will never be read (small receive buffer)."""
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect(("127.0.0.1", port))
    s.sendall((f"GET {path}ws?token={TOKEN} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
               "Upgrade: websocket\r\nConnection: Upgrade\r\n"
               "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
               "\r\n").encode())
    return s


def still_open(s: socket.socket) -> bool:
    """The server has not closed its side (TCP state still ESTABLISHED, from TCP_INFO: the
    data it sent and we never read does not count)."""
    try:
        return s.getsockopt(socket.IPPROTO_TCP, socket.TCP_INFO, 8)[0] == 1
    except OSError:
        return False


async def pages_that_never_read(vehicle_port: int, pages: int, seconds: float) -> None:
    proc, http, base = start_station(vehicle_port)
    path = "/" + base.split("/", 3)[3]
    try:
        await asyncio.sleep(3.0)
        before = rss_mb(proc.pid)
        socks = [raw_page(http, path) for _ in range(pages)]
        samples = []
        began = time.monotonic()
        async with ClientSession() as http_client:
            while time.monotonic() - began < seconds:
                await asyncio.sleep(5.0)
                async with http_client.get(base + f"api/state?token={TOKEN}") as r:
                    held = (await r.json())["pages"]
                samples.append((time.monotonic() - began, rss_mb(proc.pid), held))
        peak = max(m for _, m, _ in samples)
        print(f"pages that never read: {pages} pages, {seconds:.0f} s; station RSS "
              f"{before:.1f} MB before, peak {peak:.1f} MB (+{peak - before:.1f} MB), "
              f"end {samples[-1][1]:.1f} MB")
        opened = [(round(t), n) for t, _, n in samples]
        print(f"  pages the station still serves (s, count): {opened[:4]} ... {opened[-1]}; "
              f"their sockets still open here: {sum(still_open(s) for s in socks)}")
        for s in socks:
            s.close()
    finally:
        proc.terminate()
        proc.wait(10)


async def stop_under_flood(vehicle_port: int, arrivals: dict, flooders: int,
                           stops: int) -> None:
    proc, http, base = start_station(vehicle_port)
    latencies = []
    try:
        await asyncio.sleep(3.0)
        duration = stops * 1.2 + 8.0
        flood = [subprocess.Popen([sys.executable, "-c", FLOOD, str(http), str(duration)],
                                  stdout=subprocess.PIPE, text=True) for _ in range(flooders)]
        await asyncio.sleep(2.0)  # the flood is running
        async with ClientSession() as session, \
                session.ws_connect(base + f"ws?token={TOKEN}") as ws:
            asyncio.ensure_future(_drain(ws))
            neutral = asyncio.ensure_future(_neutral(ws))
            for _ in range(stops):
                await ws.send_json({"type": "arm", "by": "bench"})
                await asyncio.sleep(0.6)
                arrivals.clear()
                sent = time.monotonic()
                await ws.send_json({"type": "stop", "by": "bench"})
                end = sent + 1.0
                while "stop" not in arrivals and time.monotonic() < end:
                    await asyncio.sleep(0.001)
                latencies.append(1000.0 * (arrivals.get("stop", float("inf")) - sent))
                await asyncio.sleep(0.3)
            neutral.cancel()
        answered = [tuple(map(int, f.communicate(timeout=60)[0].split())) for f in flood]
        lat = np.array(latencies)
        done = lat[np.isfinite(lat)]
        print(f"STOP under a flood ({flooders} flooding processes, "
              f"{sum(a for a, _ in answered)} requests answered or left hanging, "
              f"{sum(h for _, h in answered)} of them half-sent): {len(done)} of {stops} STOPs "
              f"reached the vehicle; page -> vehicle p50 {np.percentile(done, 50):.1f} ms, "
              f"p99 {np.percentile(done, 99):.1f} ms, max {done.max():.1f} ms "
              f"(target <= 50 ms: {int((done <= 50).sum())} of {stops})")
    finally:
        proc.terminate()
        proc.wait(10)


async def _drain(ws) -> None:
    async for _ in ws:
        pass


async def _neutral(ws) -> None:
    while True:  # the page's command timer: neutral input (ARM needs it)
        await ws.send_json({"type": "command", "maneuver": None})
        await asyncio.sleep(0.05)


async def main(args) -> None:
    vehicle = Vehicle.load("lauv")
    sim = VirtualVehicle(vehicle, load_map(None, vehicle))
    arrivals: dict[str, float] = {}

    def on_frame(_seq: int, msg: p.Message) -> None:
        if isinstance(msg, p.Stop):
            arrivals.setdefault("stop", time.monotonic())

    ports: list[int] = []
    task = asyncio.ensure_future(serve(sim, "127.0.0.1", 0, ports.append, on_frame))
    while not ports:
        await asyncio.sleep(0.01)
    print(f"load: {os.getloadavg()[0]:.1f} (1 min average; the machine is shared)")
    try:
        if args.pages:
            await pages_that_never_read(ports[0], args.pages, args.seconds)
        if args.stops:
            await stop_under_flood(ports[0], arrivals, args.flooders, args.stops)
    finally:
        task.cancel()
    print(f"load: {os.getloadavg()[0]:.1f}")
    print(json.dumps({"pages": args.pages, "seconds": args.seconds,
                      "flooders": args.flooders, "stops": args.stops}))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pages", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--flooders", type=int, default=2)
    ap.add_argument("--stops", type=int, default=30)
    asyncio.run(main(ap.parse_args()))
