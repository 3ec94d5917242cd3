"""Station latency, page to vehicle and vehicle to page, over a minute at 100 Hz.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_station.py [--seconds 60]``
(needs Debian's chromium and chromium-driver). Everything runs on this machine, one clock:
the station and the virtual LAUV as threads of one Python process (``--vehicle process``: the
vehicle in a process of its own, as ``geoauv vehicle-sim`` runs it), headless Chromium.

* command: from the page reading the (fake, W3C-standard) gamepad and sending its maneuver
  (the page's clock, performance.timeOrigin + now) to the Maneuver frame decoded at the
  virtual vehicle (time.time()), over WebSocket -> station -> TCP link;
* telemetry received: from the Telemetry frame decoded at the station (time.time() as the
  station's handler starts) to the page's WebSocket handler (the page's main thread has the
  data; every message);
* telemetry drawn: to the end of the animation frame that shows it, once the page has updated
  the instruments and the browser has laid out and painted that frame (a task queued in the
  frame, run after it; compositing to the screen is not counted); one sample per frame, the
  newest message shown;
* 3-D drawn: to the end of the draw calls of the page's drawing worker (3-D view and
  instruments) for the pose that frame posted; one sample per worker frame.

The page sends commands at ?rate=100 (100 Hz); telemetry is 100 Hz; the instruments and the
3-D view draw at their default 30 frames a second at most (``--fps``), in the page's drawing
worker (``--view page``: on the page's main thread, as before). The pad arms the station
(Start; again whenever it was disarmed, as a starved page timer or link on a loaded machine
disarms it: counted) and toggles D-pad East.
Also saves a screenshot of the page to docs/figures/station.png.
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import os
import statistics
import subprocess
import sys
import time

import numpy as np

from geoauv.station import protocol as p
from geoauv.station.headless import chromium, start_station, start_system
from geoauv.station.maneuvers import load_map
from geoauv.station.virtual import VirtualVehicle, serve
from geoauv.vehicle import Vehicle

PAD = """
const pad = {id: 'bench pad', index: 0, connected: true, mapping: 'standard', timestamp: 0,
  axes: [0, 0, 0, 0], buttons: Array.from({length: 17}, () => ({pressed: false, value: 0}))};
window.__pad = pad; navigator.getGamepads = () => [pad];
const ev = new Event('gamepadconnected'); ev.gamepad = pad; window.dispatchEvent(ev);
window.__rearmed = 0;  // Start: arm, and again whenever the station disarmed (a starved page
let arming = false;    // timer or link on a loaded machine disarms it: counted, reported);
setInterval(() => {    // as a pilot: East released first (ARM needs neutral input)
  const s = window.geoauv.snapshot;
  if (s && !s.armed && !arming) {
    arming = true; pad.buttons[15] = {pressed: false, value: 0}; window.__rearmed += 1;
    setTimeout(() => { pad.buttons[9] = {pressed: true, value: 1}; }, 150);
    setTimeout(() => { pad.buttons[9] = {pressed: false, value: 0}; arming = false; }, 450);
  }
}, 1000);
setInterval(() => {
  if (arming) return;
  const b = pad.buttons[15]; b.pressed = !b.pressed; b.value = +b.pressed;
}, 500);
"""


START = """const g = window.geoauv;  // measure from now
g.telemetryLatency = []; g.drawnLatency = []; g.view.drawnLatency = [];
window.__began = [performance.now(), g.sent, g.view.frames];"""
RESULTS = """const g = window.geoauv, [t0, sent0, frames0] = window.__began;
const s = (performance.now() - t0) / 1000;
return {received: g.telemetryLatency, drawn: g.drawnLatency, drawn3d: g.view.drawnLatency,
        timer_hz: (g.sent - sent0) / s, fps3d: (g.view.frames - frames0) / s, view: g.view.where,
        renderer: g.view.renderer, antialias: g.view.antialias};"""


def _vehicle_process(conn) -> None:
    """The virtual LAUV in a process of its own, as ``geoauv vehicle-sim`` runs it: sends its
    port, then, when told to stop, the arrival times (time.time(), ms) of the Maneuver frames
    by their ``sent_ms``."""
    arrivals: dict[int, float] = {}

    def on_frame(seq: int, msg: p.Message) -> None:
        if isinstance(msg, p.Maneuver):
            arrivals[msg.sent_ms] = time.time() * 1000.0

    async def run() -> None:
        vehicle = Vehicle.load("lauv")
        sim = VirtualVehicle(vehicle, load_map(vehicle=vehicle))
        server = asyncio.ensure_future(serve(sim, "127.0.0.1", 0, conn.send, on_frame))
        await asyncio.to_thread(conn.recv)
        server.cancel()
        conn.send(arrivals)

    asyncio.run(run())


def _start(vehicle_process: bool):
    """The station (a thread here) and the virtual LAUV (its own process, or a thread here);
    the station, its page's URL and a function giving the Maneuver arrivals at the end."""
    if not vehicle_process:
        arrivals: dict[int, float] = {}

        def on_frame(seq: int, msg: p.Message) -> None:
            if isinstance(msg, p.Maneuver):
                arrivals[msg.sent_ms] = time.time() * 1000.0

        system = start_system(on_frame)
        return system.station, system.url, lambda: arrivals
    ours, theirs = multiprocessing.get_context("fork").Pipe()  # forked before any thread
    child = multiprocessing.get_context("fork").Process(target=_vehicle_process,
                                                        args=(theirs,), daemon=True)
    child.start()
    port = ours.recv()
    vehicle = Vehicle.load("lauv")
    station, url, _ = start_station(port, vehicle, load_map(vehicle=vehicle))

    def collect() -> dict[int, float]:
        ours.send("stop")
        return ours.recv()

    return station, url, collect


def _stats(label: str, values: list[float]) -> None:
    a = np.array(values)
    print(f"  {label:<44} median {statistics.median(a):6.2f} ms, 99th percentile "
          f"{np.percentile(a, 99):6.2f} ms, max {a.max():6.1f} ms ({a.size} samples)")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--fps", type=int, default=30,
                        help="the 3-D view's frame rate (the page's default, 30)")
    parser.add_argument("--view", choices=("worker", "page"), default="worker",
                        help="where the 3-D view draws: its Web Worker (default) or the "
                        "page's main thread")
    parser.add_argument("--vehicle", choices=("thread", "process"), default="thread",
                        help="the virtual LAUV as a thread of the station's process (default, "
                        "as in earlier figures) or in a process of its own (as vehicle-sim "
                        "runs it)")
    parser.add_argument("--no-screenshot", action="store_true")
    parser.add_argument("--busy", type=int, default=0, metavar="N",
                        help="N CPU-bound processes (while 1: pass) beside it during the "
                        "measurement, killed at its end (issue 23: latency under load)")
    args = parser.parse_args()
    load_before = os.getloadavg()
    station, url, collect = _start(args.vehicle == "process")
    driver = chromium()
    try:
        driver.get(url + f"&rate=100&fps={args.fps}&view={args.view}")  # has ?token=
        while not driver.execute_script("return !!window.geoauv.snapshot"):
            time.sleep(0.1)
        driver.execute_script(PAD + START)
        busy = [subprocess.Popen([sys.executable, "-c", "while 1: pass"])
                for _ in range(args.busy)]
        try:
            station.page_times = {}  # start measuring now
            time.sleep(args.seconds)
            page = driver.execute_script(RESULTS)
        finally:
            for proc in busy:
                proc.kill()
                proc.wait()
        quality = station.quality()
        rearmed = driver.execute_script("return window.__rearmed")
        if not args.no_screenshot:
            while not station.armed:  # the screenshot shows the console armed
                time.sleep(0.1)
            time.sleep(1.0)
            driver.save_screenshot("docs/figures/station.png")
    finally:
        driver.quit()
    arrivals = collect()
    commands = [arrivals[k] - t for k, t in list(station.page_times.items()) if k in arrivals]
    print(f"station latency over {args.seconds:g} s (page commands asked at 100 Hz, telemetry "
          f"100 Hz, instruments and 3-D view at {args.fps} fps at most; "
          f"{station.commands} commands forwarded; the vehicle in a {args.vehicle}; "
          f"{args.busy} CPU-bound processes beside it):")
    _stats("command: page gamepad read -> vehicle frame", commands)
    _stats("telemetry: station frame -> page received", page["received"])
    _stats("telemetry: station frame -> page drawn", page["drawn"])
    _stats("telemetry: station frame -> 3-D view drawn", page["drawn3d"])
    print(f"  page command timer {page['timer_hz']:.1f} Hz of 100; 3-D view {page['fps3d']:.1f} "
          f"frames/s drawn in the {page['view']} ({page['renderer']}, antialiasing "
          f"{'on' if page['antialias'] else 'off'})")
    print(f"  link: {quality['rate_hz']} Hz telemetry, {quality['frames']} frames, "
          f"{quality['bad']} bad, {quality['lost']} lost; armed {rearmed} times (Start)")
    print(f"  machine load (1-minute average, {os.cpu_count()} cores): {load_before[0]:.1f} "
          f"before, {os.getloadavg()[0]:.1f} after; {time.strftime('%H:%M UTC', time.gmtime())}")


if __name__ == "__main__":
    main()
