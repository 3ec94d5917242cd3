"""The whole system in one process, for tests and benchmarks: the virtual LAUV, the station
and a headless Chromium (Debian's chromium and chromium-driver, driven by Selenium)."""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from geoauv.station import protocol as p
from geoauv.station.links import open_link
from geoauv.station.maneuvers import ManeuverMap, load_map
from geoauv.station.server import Station, run_station
from geoauv.station.virtual import LinkDelay, VirtualVehicle, serve
from geoauv.vehicle import Vehicle

_RUNNING: set[concurrent.futures.Future] = set()  # the stations started here, until they end
CHROMIUM, DRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
CHROMIUM_FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                  "--disable-background-networking", "--disable-component-update",
                  "--no-first-run", "--window-size=1400,850")


@dataclass
class System:
    sim: VirtualVehicle
    station: Station
    table: ManeuverMap
    url: str
    vehicle_port: int
    vehicle_loop: asyncio.AbstractEventLoop
    vehicle_task: asyncio.Future
    station_task: concurrent.futures.Future
    on_frame: Callable[[int, p.Message], None] | None = None

    def stop(self) -> None:
        """End the station (motors off, pages told) and the virtual vehicle, and wait for both:
        nothing of the system keeps running (or logging) after a test."""
        self.station_task.cancel()
        with contextlib.suppress(concurrent.futures.CancelledError, TimeoutError):
            self.station_task.result(timeout=5.0)
        stop_serving(self.vehicle_loop)

    def stop_vehicle(self) -> None:
        """Kill the virtual vehicle's server (its connections close), as a crash would."""
        self.vehicle_task.cancel()

    def restart_vehicle(self, start: tuple[float, ...] = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
                        ) -> None:
        """Serve a new virtual vehicle on the same port (clock 0, at rest at ``start``, m and
        deg), as a vehicle switched off and on again; ``sim`` is the new one."""
        self.sim = VirtualVehicle(self.sim.vehicle, self.table, start)
        self.start_vehicle()

    def start_vehicle(self) -> None:
        """Serve the same virtual vehicle again on the same port."""
        started: list[int] = []
        self.vehicle_task = asyncio.run_coroutine_threadsafe(
            serve(self.sim, "127.0.0.1", self.vehicle_port, started.append, self.on_frame),
            self.vehicle_loop)
        _wait_for(started)


def _loop_thread() -> asyncio.AbstractEventLoop:
    loop = asyncio.new_event_loop()
    threading.Thread(target=loop.run_forever, daemon=True).start()
    return loop


def _wait_for(items: list) -> None:
    while not items:
        time.sleep(0.05)


def free_port() -> int:
    """A localhost TCP port free at the time of asking."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def serve_vehicle(sim: VirtualVehicle, port: int = 0,
                  on_frame: Callable[[int, p.Message], None] | None = None,
                  delay: LinkDelay | None = None
                  ) -> tuple[int, asyncio.AbstractEventLoop, concurrent.futures.Future]:
    """Serve the virtual vehicle on 127.0.0.1:``port`` (0: a free one) in a thread of its own,
    through a link with ``delay``, once it listens: (its port, its loop (end it with
    :func:`stop_serving`), its task)."""
    ports: list[int] = []
    loop = _loop_thread()
    task = asyncio.run_coroutine_threadsafe(serve(sim, "127.0.0.1", port, ports.append,
                                                  on_frame, delay=delay), loop)
    _wait_for(ports)
    return ports[0], loop, task


def stop_serving(loop: asyncio.AbstractEventLoop) -> None:
    """Cancel every task of a :func:`serve_vehicle` loop, wait until they have unwound
    (connections closed), then stop the loop."""
    async def drain() -> None:
        tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    with contextlib.suppress(TimeoutError):
        asyncio.run_coroutine_threadsafe(drain(), loop).result(timeout=5.0)
    loop.call_soon_threadsafe(loop.stop)


def start_system(on_frame: Callable[[int, p.Message], None] | None = None) -> System:
    """Virtual LAUV and station on free localhost ports, each in its own thread."""
    vehicle = Vehicle.load("lauv")
    table = load_map(vehicle=vehicle)
    sim = VirtualVehicle(vehicle, table)
    port, loop, task = serve_vehicle(sim, on_frame=on_frame)
    station, url, station_task = start_station(port, vehicle, table)
    return System(sim, station, table, url, port, loop, task, station_task, on_frame)


def start_station(vehicle_port: int, vehicle: Vehicle, table: ManeuverMap
                  ) -> tuple[Station, str, concurrent.futures.Future]:
    """A station in its own thread, linked to the virtual LAUV on ``vehicle_port``: it, the
    page's URL (with the token) and its task (cancel it to end the station)."""
    urls: list[str] = []
    station = Station(open_link(f"tcp://127.0.0.1:{vehicle_port}"), vehicle, table)
    task = asyncio.run_coroutine_threadsafe(run_station(station, "127.0.0.1", 0, urls.append),
                                            _loop_thread())
    _RUNNING.add(task)  # held until done: a caller that drops it must not end the station
    task.add_done_callback(_RUNNING.discard)
    _wait_for(urls)
    return station, urls[0], task


def chromium():
    """A headless Chromium WebDriver (Selenium, the system's chromedriver)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(DRIVER), options=options)
