"""The whole system in one process, for tests and benchmarks: the virtual LAUV, the station
and a headless Chromium (Debian's chromium and chromium-driver, driven by Selenium)."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from geoauv.station import protocol as p
from geoauv.station.links import open_link
from geoauv.station.maneuvers import ManeuverMap, load_map
from geoauv.station.server import Station, run_station
from geoauv.station.virtual import VirtualVehicle, serve
from geoauv.vehicle import Vehicle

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
    on_frame: Callable[[int, p.Message], None] | None = None

    def stop_vehicle(self) -> None:
        """Kill the virtual vehicle's server (its connections close), as a crash would."""
        self.vehicle_task.cancel()

    def start_vehicle(self) -> None:
        """Serve the same virtual vehicle again on the same port."""
        started: list[int] = []
        self.vehicle_task = asyncio.run_coroutine_threadsafe(
            serve(self.sim, "127.0.0.1", self.vehicle_port, started.append, self.on_frame),
            self.vehicle_loop)
        _wait_for(started)


def _in_thread(factory) -> asyncio.AbstractEventLoop:
    loop = asyncio.new_event_loop()
    threading.Thread(target=lambda: loop.run_until_complete(factory()), daemon=True).start()
    return loop


def _loop_thread() -> asyncio.AbstractEventLoop:
    loop = asyncio.new_event_loop()
    threading.Thread(target=loop.run_forever, daemon=True).start()
    return loop


def _wait_for(items: list) -> None:
    while not items:
        time.sleep(0.05)


def start_system(on_frame: Callable[[int, p.Message], None] | None = None) -> System:
    """Virtual LAUV and station on free localhost ports, each in its own thread."""
    vehicle = Vehicle.load("lauv")
    table = load_map(vehicle=vehicle)
    sim = VirtualVehicle(vehicle, table)
    ports: list[int] = []
    loop = _loop_thread()
    task = asyncio.run_coroutine_threadsafe(serve(sim, "127.0.0.1", 0, ports.append, on_frame),
                                            loop)
    _wait_for(ports)
    station, url = start_station(ports[0], vehicle, table)
    return System(sim, station, table, url, ports[0], loop, task, on_frame)


def start_station(vehicle_port: int, vehicle: Vehicle, table: ManeuverMap) -> tuple[Station, str]:
    """A station in its own thread, linked to the virtual LAUV on ``vehicle_port``; it and the
    page's URL (with the token)."""
    urls: list[str] = []
    station = Station(open_link(f"tcp://127.0.0.1:{vehicle_port}"), vehicle, table)
    _in_thread(lambda: run_station(station, "127.0.0.1", 0, urls.append))
    _wait_for(urls)
    return station, urls[0]


def chromium():
    """A headless Chromium WebDriver (Selenium, the system's chromedriver)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(DRIVER), options=options)
