"""Station latency, page to vehicle and vehicle to page, over a minute at 100 Hz.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_station.py [--seconds 60]``
(needs Debian's chromium and chromium-driver). Everything runs on this machine, one clock:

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
* 3-D drawn: to the end of the 3-D view's draw call in its worker (the pose posted by that
  frame); one sample per 3-D frame.

The page sends commands at ?rate=100 (100 Hz); telemetry is 100 Hz; the instruments and the
3-D view draw at their default 30 frames a second at most (``--fps``), the 3-D view in a Web
Worker (``--view page``: on the page's main thread, as before). The pad arms the station
(Start; again whenever it was disarmed, as a starved page timer or link on a loaded machine
disarms it: counted) and toggles D-pad East.
Also saves a screenshot of the page to docs/figures/station.png.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from geoauv.station import protocol as p
from geoauv.station.headless import chromium, start_system

PAD = """
const pad = {id: 'bench pad', index: 0, connected: true, mapping: 'standard', timestamp: 0,
  axes: [0, 0, 0, 0], buttons: Array.from({length: 17}, () => ({pressed: false, value: 0}))};
window.__pad = pad; navigator.getGamepads = () => [pad];
const ev = new Event('gamepadconnected'); ev.gamepad = pad; window.dispatchEvent(ev);
window.__rearmed = 0;  // Start: arm, and again whenever the station disarmed (a starved page
setInterval(() => {    // timer or link on a loaded machine disarms it: counted, reported)
  const s = window.geoauv.snapshot;
  if (s && !s.armed && !pad.buttons[9].pressed) {
    pad.buttons[9] = {pressed: true, value: 1}; window.__rearmed += 1;
    setTimeout(() => { pad.buttons[9] = {pressed: false, value: 0}; }, 300);
  }
}, 1000);
setInterval(() => {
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
    parser.add_argument("--no-screenshot", action="store_true")
    args = parser.parse_args()
    arrivals: dict[int, float] = {}

    def on_frame(seq: int, msg: p.Message) -> None:
        if isinstance(msg, p.Maneuver):
            arrivals[msg.sent_ms] = time.time() * 1000.0

    load_before = os.getloadavg()
    system = start_system(on_frame)
    station = system.station
    driver = chromium()
    try:
        driver.get(system.url + f"&rate=100&fps={args.fps}&view={args.view}")  # has ?token=
        while not driver.execute_script("return !!window.geoauv.snapshot"):
            time.sleep(0.1)
        driver.execute_script(PAD + START)
        station.page_times = {}  # start measuring now
        time.sleep(args.seconds)
        page = driver.execute_script(RESULTS)
        quality = station.quality()
        rearmed = driver.execute_script("return window.__rearmed")
        if not args.no_screenshot:
            while not station.armed:  # the screenshot shows the console armed
                time.sleep(0.1)
            time.sleep(1.0)
            driver.save_screenshot("docs/figures/station.png")
    finally:
        driver.quit()
    commands = [arrivals[k] - t for k, t in list(station.page_times.items()) if k in arrivals]
    print(f"station latency over {args.seconds:g} s (page commands asked at 100 Hz, telemetry "
          f"100 Hz, instruments and 3-D view at {args.fps} fps at most; "
          f"{station.commands} commands forwarded):")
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
