"""End to end in real headless Chromium (Debian's chromium + chromedriver, via Selenium), one
browser for the whole module: arming and the latched STOP, the pad unplugged -> disarmed ->
vehicle watchdog chain, link lost and found again, proportional control through the
allocation, the instruments, the replay timeline, and clean shutdown of the three programs
with a page open.

The browser has no real gamepad: the test installs a W3C-standard pad object behind
``navigator.getGamepads`` and announces it with a ``gamepadconnected`` event, exactly what
the page listens for.
"""

import argparse
import asyncio
import concurrent.futures
import contextlib
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from geoauv.sensing.estimator import wrap180
from geoauv.station.headless import (
    CHROMIUM,
    DRIVER,
    System,
    chromium,
    free_port,
    serve_vehicle,
    start_station,
    start_system,
    stop_serving,
)
from geoauv.station.maneuvers import load_map
from geoauv.station.virtual import VirtualVehicle
from geoauv.vehicle import Vehicle

pytestmark = pytest.mark.realtime  # make test runs these alone (pyproject.toml)

if not (shutil.which(CHROMIUM) and shutil.which(DRIVER)):
    if os.environ.get("CI"):
        pytest.fail("CI must have chromium and chromium-driver (.ci/run installs them)")
    pytest.skip("chromium/chromedriver not installed (apt-get install chromium "
                "chromium-driver)", allow_module_level=True)

FAKE_PAD = """
const pad = {id: 'test pad (STANDARD GAMEPAD)', index: 0, connected: true, mapping: 'standard',
  timestamp: 0, axes: [0, 0, 0, 0],
  buttons: Array.from({length: 17}, () => ({pressed: false, touched: false, value: 0}))};
window.__pad = pad;
navigator.getGamepads = () => [window.__pad.connected ? window.__pad : null];
const ev = new Event('gamepadconnected'); ev.gamepad = pad; window.dispatchEvent(ev);
"""
START, BACK = 9, 8  # W3C standard: ARM and STOP on the pad


@pytest.fixture(scope="module")
def browser():
    driver = chromium()
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def system(browser):
    running = start_system()
    browser.get(running.url)
    assert _wait(lambda: browser.execute_script("return !!(window.geoauv.config && "
                                                "window.geoauv.snapshot)"))
    browser.execute_script(FAKE_PAD)
    assert _wait(lambda: browser.execute_script("return window.geoauv.source") == "pad")
    yield running, browser
    running.stop()


def _wait(predicate, timeout=10.0):
    """Poll ``predicate`` until it holds (True) or ``timeout`` s pass (False). A page whose
    module script has not run yet (``window.geoauv`` undefined: the driver can hand back a
    page on a loaded machine before its deferred modules ran) counts as "not yet"."""
    from selenium.common.exceptions import JavascriptException

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            if predicate():
                return True
        except JavascriptException as error:
            if "undefined" not in error.msg:
                raise
        time.sleep(0.05)
    return False


def _button(driver, index: int, value: float) -> None:
    driver.execute_script(f"window.__pad.buttons[{index}] = {{pressed: {str(value > 0.5).lower()}"
                          f", touched: true, value: {value}}}")


def _tap(driver, index: int, until=None) -> None:
    """Press and release a pad button, again (at most 5 s) until ``until()`` holds: the page
    samples the pad on its 20 Hz timer, which a loaded machine slows down, and arming is
    refused while a starved station loop has just called the link lost."""
    end = time.monotonic() + 5.0
    while True:
        _button(driver, index, 1)
        done = _wait(until or (lambda: False), 0.3)
        _button(driver, index, 0)
        if until is None or done or time.monotonic() > end:
            return
        time.sleep(0.2)


def _arm(driver, station) -> None:
    """Arm as a pilot does: inputs neutral (the pad's state put aside), pad Start until the
    station is armed, then the inputs back as they were (issue 23: ARM needs neutral input)."""
    held = driver.execute_script(
        "const p = window.__pad, held = JSON.stringify([p.buttons, p.axes]);"
        "p.buttons = p.buttons.map(() => ({pressed: false, touched: false, value: 0}));"
        "p.axes = p.axes.map(() => 0); return held;")
    time.sleep(0.15)  # a neutral command sent first (the page's 20 Hz timer)
    _tap(driver, START, lambda: station.armed)
    driver.execute_script("const [b, a] = JSON.parse(arguments[0]); window.__pad.buttons = b;"
                          " window.__pad.axes = a;", held)


def _armed_until(driver, station, predicate, timeout=15.0) -> bool:
    """Wait for ``predicate`` while armed, arming again (``_arm``) whenever the station was
    disarmed meanwhile: on this loaded machine a starved loop now and then trips the 0.5 s
    link or page timers, which disarm as they must (tested on their own)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        if not station.armed:
            _arm(driver, station)
        time.sleep(0.05)
    return False


def _pixels(driver, element_id: str) -> np.ndarray:
    """An element as the screen shows it, RGB 0..255 (the page's canvases are drawn by its
    worker, so their pixels are read from a screenshot)."""
    from io import BytesIO

    from matplotlib.image import imread

    return imread(BytesIO(driver.find_element("id", element_id).screenshot_as_png))[..., :3] * 255


def _drawn(driver, element_id: str) -> float:
    """The share of an element's pixels that differ from the side panel's background."""
    rgb = _pixels(driver, element_id)
    return float((np.abs(rgb - [0x15, 0x1E, 0x27]).max(axis=-1) > 12).mean())


def _text(driver, element_id: str) -> str:
    return driver.find_element("id", element_id).text


def test_motors_run_only_when_armed_and_stop_latches(system) -> None:
    running, driver = system
    sim, table, station = running.sim, running.table, running.station
    east = table.buttons["east"]
    roll_index = [m.name for m in table.maneuvers].index("roll to starboard")
    _button(driver, east, 1)
    time.sleep(0.6)
    assert sim.maneuver == 255 and not any(sim.powers)  # disarmed: the press does nothing
    assert "DISARMED" in _text(driver, "armed")
    _tap(driver, START)  # pad Start while the button is held: refused (not neutral)
    time.sleep(0.3)
    assert not station.armed and "not neutral" in " ".join(
        driver.execute_script("return window.geoauv.notices"))
    _arm(driver, station)  # released, Start, held again
    assert _armed_until(driver, station, lambda: sim.maneuver == roll_index)
    assert _armed_until(driver, station, lambda: "ARMED" == _text(driver, "armed"))
    assert _armed_until(driver, station, lambda: sim.euler_deg[0] > 8.0)  # rolls to starboard
    time.sleep(0.5)
    snap, shown = driver.execute_script("return [window.geoauv.shown, "
                                        "document.getElementById('roll').textContent]")
    assert snap["orientation"]["roll"] == pytest.approx(snap["truth"]["roll"], abs=3.0)
    assert float(shown) == pytest.approx(snap["orientation"]["roll"], abs=0.06)
    assert "roll to starboard" in _text(driver, "maneuver")
    # STOP while the button is still held: motors off and they stay off
    driver.find_element("id", "stop").click()
    assert _wait(lambda: not any(sim.powers), 2)
    time.sleep(1.2)
    assert not any(sim.powers) and not station.armed
    assert "DISARMED: STOP (button)" in _text(driver, "armed")
    assert "STOP sent" in _text(driver, "notice")  # not wiped by the next tick
    driver.find_element("id", "arm").click()  # ARM while the button is still held: refused
    time.sleep(1.0)
    assert not station.armed and not any(sim.powers)
    _button(driver, east, 0)  # released: ARM takes, and the button drives again
    time.sleep(0.15)
    driver.find_element("id", "arm").click()
    assert _wait(lambda: station.armed, 3)
    _button(driver, east, 1)
    assert _armed_until(driver, station, lambda: sim.maneuver == roll_index)
    _tap(driver, BACK, lambda: not station.armed)  # the pad's STOP button
    assert _wait(lambda: not any(sim.powers), 2) and not station.armed
    _button(driver, east, 0)


def test_pad_unplugged_disarms_and_the_watchdog_fires(system) -> None:
    running, driver = system
    sim, table, station = running.sim, running.table, running.station
    _button(driver, table.buttons["cross"], 1)  # dive
    assert _armed_until(driver, station, lambda: sim.powers[0] == -100)
    driver.execute_script("window.__pad.connected = false; const ev = new "
                          "Event('gamepaddisconnected'); ev.gamepad = window.__pad; "
                          "window.dispatchEvent(ev);")
    assert _wait(lambda: not station.armed, 2)
    assert station.disarm_reason == "gamepad disconnected"
    assert _wait(lambda: sim.watchdog, 3) and not any(sim.powers)  # no commands: watchdog
    assert _wait(lambda: driver.execute_script(
        "return window.geoauv.snapshot.telemetry.watchdog"), 5)
    assert "disarmed" in _text(driver, "input")
    driver.execute_script("window.__pad.connected = true; window.__pad.buttons[0] = "
                          "{pressed: false, value: 0}; const ev = new Event('gamepadconnected');"
                          " ev.gamepad = window.__pad; window.dispatchEvent(ev);")
    assert _wait(lambda: not sim.watchdog, 5)


def test_link_lost_is_shown_within_half_a_second_and_found_again(system, capfd) -> None:
    running, driver = system
    station = running.station
    assert _armed_until(driver, station, lambda: station.armed)
    alarms = driver.execute_script("return window.geoauv.alarms")
    capfd.readouterr()
    running.stop_vehicle()
    assert _wait(lambda: "LINK LOST" in driver.execute_script("return window.geoauv.banner"), 3)
    after = driver.execute_script("return window.geoauv.bannerAt - window.geoauv.lastTelemetry")
    assert after <= 550  # ms after the last telemetry (0.5 s, 50 ms timer)
    assert driver.execute_script("return window.geoauv.alarms") >= alarms + 1  # the sound
    assert not station.armed and station.disarm_reason == "link lost"
    assert _text(driver, "banner").startswith("LINK LOST")
    time.sleep(1.5)  # down for a while: the station retries with back-off
    running.start_vehicle()
    assert _wait(lambda: driver.execute_script("return window.geoauv.banner") == "", 10)
    assert station.state["link"] == "up"
    err = capfd.readouterr().err
    assert err.count(": lost (the vehicle closed the connection)") == 1  # no flood
    assert err.count("reconnecting") == 1 and err.count("reconnected after") == 1
    assert "socket.send() raised" not in err


ATTITUDE_JS = ("return ['roll', 'pitch', 'yaw'].map((id) => "
               "parseFloat(document.getElementById(id).textContent))")


def _page_off_truth(driver, sim) -> float:
    """The largest difference (deg) between the attitude the page shows (its roll, pitch and
    heading figures) and the virtual vehicle's truth; inf while the page shows none."""
    shown = driver.execute_script(ATTITUDE_JS)
    truth = sim.euler_deg
    if any(v is None or not math.isfinite(v) for v in shown):
        return math.inf
    return max(abs(shown[0] - truth[0]), abs(shown[1] - truth[1]),
               abs(wrap180(shown[2] - truth[2])))


def _turn(driver, running, station, degrees: float = 12.0) -> None:
    """Once the gyro is calibrated (still), turn the vehicle with one XL motor (pad L1) until
    its heading has changed by ``degrees``, then STOP."""
    assert _wait(lambda: station.estimator.calibrated, 10)
    sim = running.sim
    start = sim.euler_deg[2]
    _arm(driver, station)
    _button(driver, running.table.buttons["L1"], 1)
    assert _armed_until(driver, station,
                        lambda: abs(wrap180(sim.euler_deg[2] - start)) > degrees, 20.0)
    _button(driver, running.table.buttons["L1"], 0)
    _tap(driver, BACK, lambda: not station.armed)


def _slow(sim, deg_s: float = 0.3) -> bool:
    """The vehicle turns at most ``deg_s`` (its heading over 0.3 s)."""
    yaw = sim.euler_deg[2]
    time.sleep(0.3)
    return abs(wrap180(sim.euler_deg[2] - yaw)) < 0.3 * deg_s


def _first_telemetry(station) -> list[float]:
    """A list that gets the monotonic time of the next telemetry the station takes in."""
    arrived: list[float] = []
    station.on_telemetry.append(lambda: arrived or arrived.append(time.monotonic()))
    return arrived


def _settles(driver, sims, since: float, seconds: float = 3.0) -> tuple[float, float]:
    """Watch the page against the truth for ``seconds`` from ``since`` (the link's first
    telemetry): (the time from ``since`` after which every sample agreed within 2 deg, the
    worst difference after that time). ``sims()`` is the vehicle now."""
    samples = []
    while (now := time.monotonic()) - since < seconds:
        samples.append((now - since, _page_off_truth(driver, sims())))
        time.sleep(0.05)
    late = [t for t, off in samples if off > 2.0]
    settled = max(late, default=0.0)
    return settled, max((off for t, off in samples if t > settled), default=math.inf)


def test_after_a_restarted_vehicle_the_page_shows_its_attitude_within_2_s(system) -> None:
    """Issue 23: vehicle-sim stopped and started again on the same port (a new vehicle: clock
    0, heading 0, held at rest until its first command). Before the fix the page kept showing a
    heading of -90.8 deg. (The vehicle is restarted once first, to turn it from a known pose,
    5 m down: the virtual LAUV left free at the surface tumbles, and a one-axis gyro's heading
    cannot follow a tumble.)"""
    running, driver = system
    station = running.station
    running.stop_vehicle()
    running.restart_vehicle(DEEP)
    assert _wait(lambda: _page_off_truth(driver, running.sim) < 2.0, 5)
    _turn(driver, running, station)
    assert _wait(lambda: _page_off_truth(driver, running.sim) < 2.0, 3)  # followed the turn
    assert abs(wrap180(running.sim.euler_deg[2])) > 10.0  # far from a new vehicle's heading
    restarts = station.estimator.restarts
    running.stop_vehicle()
    assert _wait(lambda: "LINK LOST" in driver.execute_script("return window.geoauv.banner"), 3)
    time.sleep(1.0)
    arrived = _first_telemetry(station)
    running.restart_vehicle()  # at 1 m, as the module's vehicle started (the later tests)
    assert _wait(lambda: arrived, 15)
    settled, worst = _settles(driver, lambda: running.sim, arrived[0])
    assert station.estimator.restarts == restarts + 1
    assert settled <= 2.0 and worst <= 2.0, (settled, worst)


def test_proportional_sticks_and_triggers_through_the_allocation(system) -> None:
    running, driver = system
    sim, station, vehicle = running.sim, running.station, running.sim.vehicle
    driver.execute_script("const m = document.getElementById('mode'); m.value = "
                          "'proportional'; m.dispatchEvent(new Event('change'));")
    assert _armed_until(driver, station, lambda: station.armed)
    driver.execute_script("window.__pad.axes = [0, 0.1, 0, 0]")  # inside the dead zone
    time.sleep(0.4)
    assert not any(sim.powers)

    def thrusts():
        return np.array([np.interp(pw, t.motor.curve_power, t.motor.curve_thrust)
                         for pw, t in zip(sim.powers, vehicle.thrusters, strict=True)])

    driver.execute_script("window.__pad.axes = [0, -0.6, 0, 0]")  # left stick forward: dive
    assert _armed_until(driver, station, lambda: any(sim.powers))
    time.sleep(0.2)
    sigma = vehicle.thruster_matrix @ thrusts()
    fraction = (0.6 - 0.15) / (1 - 0.15)  # the default dead zone, 0.15, rescaled
    heave_max = 4 * 1.2  # four vertical thrusters at their 1.2 N limit
    assert sigma[2] == pytest.approx(fraction * heave_max, rel=0.04)  # whole-power steps
    assert np.abs(sigma[[0, 1, 3, 4, 5]]).max() < 0.04 * heave_max
    driver.execute_script("window.__pad.axes = [0, 0, 0, 0]; window.__pad.buttons[7] = "
                          "{pressed: true, value: 0.6}")  # R2 at 0.6: part, not full power
    assert _armed_until(driver, station, lambda: vehicle.thruster_matrix[0] @ thrusts() > 0.1)
    time.sleep(0.2)
    surge = vehicle.thruster_matrix[0] @ thrusts()
    assert surge == pytest.approx((0.6 - 0.05) / 0.95 * 3.0, rel=0.05)  # the surge envelope, 3 N
    assert max(abs(v) for v in sim.powers) < 100
    driver.execute_script("window.__pad.buttons[7] = {pressed: false, value: 0}; "
                          "const m = document.getElementById('mode'); m.value = 'table6'; "
                          "m.dispatchEvent(new Event('change'));")
    _tap(driver, BACK, lambda: not station.armed)


def test_instruments_and_the_mapping_screen(system, tmp_path) -> None:
    running, driver = system
    running.sim.sensors.battery_mv = 6900.0  # below the 7.2 V warning
    assert _wait(lambda: "LOW" in _text(driver, "battery"), 3)
    running.sim.sensors.battery_mv = 12600.0
    assert _wait(lambda: "LOW" not in _text(driver, "battery"), 3)
    labels = [e.text for e in driver.find_elements("css selector", "#powers .label")]
    assert labels[0] == "u1 vertical front starboard" and all("_" not in t for t in labels)
    assert len(driver.find_elements("css selector", "#powers .centre")) == 6
    assert float(_text(driver, "depth")) == pytest.approx(running.sim.state[2], abs=0.05)
    yaw = float(_text(driver, "yaw"))
    assert -180.0 <= yaw < 180.0
    painted = [_drawn(driver, c) for c in ("horizon", "compass", "plot")]
    assert min(painted) > 0.02, painted  # each instrument is drawn
    before = driver.execute_script("return [window.geoauv.orbit.azimuth, "
                                   "window.geoauv.orbit.distance]")
    from selenium.webdriver.common.action_chains import ActionChains

    scene = driver.find_element("id", "scene")
    ActionChains(driver).click_and_hold(scene).move_by_offset(60, 0).release().perform()
    driver.execute_script("document.getElementById('scene').dispatchEvent(new WheelEvent("
                          "'wheel', {deltaY: 200, bubbles: true, cancelable: true}))")
    after = driver.execute_script("return [window.geoauv.orbit.azimuth, "
                                  "window.geoauv.orbit.distance]")
    assert after[0] == pytest.approx(before[0] - 0.6, abs=0.05)  # orbit: 0.01 rad a pixel
    assert after[1] > before[1]  # wheel down: zoom out
    station = running.station  # mission fly's view (station/fly.py feeds it)
    station.show_mission("mission 1", [("dive", 4.0), ("turn", 6.0)], [[0, 0, 1], [0, 0, 1.2]],
                         "open loop")
    station.mission_started(time.monotonic() - 5.0)
    assert _wait(lambda: "segment turn" in _text(driver, "mission-text"), 3)
    text = _text(driver, "mission-text")
    assert "mission 1: flying" in text and "controller: open loop" in text
    elapsed, left = map(float, re.search(r"([\d.]+) of 10\.0 s, ([\d.]+) s left", text).groups())
    assert elapsed >= 5.0 and elapsed + left == pytest.approx(10.0, abs=0.11)
    station.mission = None
    station.profile_path = tmp_path / "pad.toml"  # the mapping screen saves a TOML profile
    driver.execute_script("document.getElementById('mapping').open = true")
    sign = driver.find_element("css selector", "select[data-axis='yaw'][data-k='sign']")
    from selenium.webdriver.support.select import Select

    Select(sign).select_by_visible_text("-1")
    driver.find_element("id", "save-profile").click()
    assert _wait(lambda: station.profile_path.exists(), 5)
    assert "saved" in _text(driver, "notice")
    from geoauv.station.proportional import load_profile

    assert load_profile(station.profile_path)["yaw"].sign == -1


def test_the_3d_view_is_drawn_by_a_worker(system) -> None:
    running, driver = system
    assert _wait(lambda: driver.execute_script("return window.geoauv.view.frames") > 0, 5)
    view = driver.execute_script("return window.geoauv.view")
    assert view["where"] == "worker" and "error" not in view  # off the page's main thread
    rgb = _pixels(driver, "scene")
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    hull = (r > 150) & (g > 90) & (b < 120) & (r > b + 70)  # the estimate's yellow (f2c14e)
    assert hull.mean() > 0.002, hull.mean()  # the vehicle is on the screen


class _Cable:
    """A TCP cable from a port of its own to the vehicle's, that a test pulls out (every
    connection through it closed, the port shut) and plugs in again on the same port, while
    the vehicle runs on. In a thread of its own."""

    def __init__(self, vehicle_port: int) -> None:
        import threading

        self.vehicle_port, self.port = vehicle_port, free_port()
        self.loop = asyncio.new_event_loop()
        threading.Thread(target=self.loop.run_forever, daemon=True).start()
        self.writers: list[asyncio.StreamWriter] = []
        self.server = None
        self.plug()

    async def _client(self, reader, writer) -> None:
        try:
            up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.vehicle_port)
        except OSError:
            writer.close()
            return
        self.writers += [writer, up_writer]
        await asyncio.gather(_pipe(reader, up_writer), _pipe(up_reader, writer))

    def _run(self, coroutine):
        return asyncio.run_coroutine_threadsafe(coroutine, self.loop).result(timeout=5.0)

    def plug(self) -> None:
        async def listen():
            self.server = await asyncio.start_server(self._client, "127.0.0.1", self.port)
        self._run(listen())

    def pull(self) -> None:
        async def cut():
            self.server.close()
            for writer in self.writers:
                writer.close()
            self.writers.clear()
        self._run(cut())

    def close(self) -> None:
        self.pull()
        stop_serving(self.loop)


async def _pipe(reader, writer) -> None:
    try:
        while data := await reader.read(4096):
            writer.write(data)
            await writer.drain()
    except (ConnectionError, asyncio.CancelledError):
        pass
    finally:
        writer.close()


DEEP = (0.0, 0.0, 5.0, 0.0, 0.0, 0.0)  # a start 5 m down: the LAUV, buoyant, rises level for
# 10 s after release (from 1 m it reaches the surface in 3 s, where the virtual one tumbles)


def test_after_a_link_loss_the_page_shows_the_running_vehicles_attitude_within_2_s(
        browser) -> None:
    """Issue 23: the link lost for 1.5 s while the vehicle runs on (its clock too): a gap,
    not integrated and not a restart; once telemetry comes again the page's attitude and
    heading agree with the truth within 2 deg within 2 s."""
    vehicle = Vehicle.load("lauv")
    table = load_map(vehicle=vehicle)
    sim = VirtualVehicle(vehicle, table, start=DEEP)
    port, vehicle_loop, _ = serve_vehicle(sim)
    cable = _Cable(port)
    station, url, station_task = start_station(cable.port, vehicle, table)
    running = argparse.Namespace(sim=sim, table=table)
    try:
        browser.get(url)
        assert _wait(lambda: browser.execute_script("return !!window.geoauv.snapshot"))
        browser.execute_script(FAKE_PAD)
        _turn(browser, running, station)
        assert _wait(lambda: _slow(sim), 5)  # coasting no more (the heading held)
        assert _wait(lambda: _page_off_truth(browser, sim) < 2.0, 3)
        assert abs(wrap180(sim.euler_deg[2])) > 10.0  # a restart's 0 would be far off
        gaps, restarts, clock = station.estimator.gaps, station.estimator.restarts, sim.clock
        cable.pull()
        assert _wait(lambda: "LINK LOST" in browser.execute_script(
            "return window.geoauv.banner"), 3)
        time.sleep(1.0)
        arrived = _first_telemetry(station)
        cable.plug()
        assert _wait(lambda: arrived, 15)
        settled, worst = _settles(browser, lambda: sim, arrived[0])
        assert sim.clock - clock > 1.5  # the vehicle ran on meanwhile
        assert station.estimator.gaps == gaps + 1 and station.estimator.restarts == restarts
        assert settled <= 2.0 and worst <= 2.0, (settled, worst)
    finally:
        station_task.cancel()
        with contextlib.suppress(concurrent.futures.CancelledError, TimeoutError):
            station_task.result(timeout=5.0)
        cable.close()
        stop_serving(vehicle_loop)


@pytest.mark.parametrize(("name", "motors"), [("bluerov2-heavy", 8), ("lauv", 6)])
def test_one_power_bar_per_thruster_showing_the_vehicles_powers(browser, name, motors) -> None:
    """Issue 27: the page draws one bar per thruster of the vehicle served, labelled with the
    vehicle file's thruster names (eight for the BlueROV2 Heavy, six for the LAUV), and under
    the pad's dive (its shipped maneuver map: ``default_map_path``) the bars of the motors the
    map names show the powers the vehicle reports, every other bar 0."""
    vehicle = Vehicle.load(name)
    table = load_map(vehicle=vehicle)
    sim = VirtualVehicle(vehicle, table)
    port, vehicle_loop, vehicle_task = serve_vehicle(sim)
    station, url, station_task = start_station(port, vehicle, table)
    running = System(sim, station, table, url, port, vehicle_loop, vehicle_task, station_task)
    try:
        browser.get(url)
        assert _wait(lambda: browser.execute_script("return !!(window.geoauv.config && "
                                                    "window.geoauv.snapshot)"))
        browser.execute_script(FAKE_PAD)
        assert len(vehicle.thrusters) == motors
        labels = [e.text for e in browser.find_elements("css selector", "#powers .label")]
        assert labels == [f"u{k + 1} {t.name.replace('_', ' ')}"
                          for k, t in enumerate(vehicle.thrusters)]
        assert len(browser.find_elements("css selector", "#powers .bar")) == motors
        dive = next(m for m in table.maneuvers if m.name == "dive")
        _arm(browser, station)
        _button(browser, table.buttons[dive.buttons[0]], 1)

        def bars() -> list[tuple[str, str]]:
            return browser.execute_script(
                "return Array.from({length: arguments[0]}, (_, k) => ["
                "document.getElementById('pv' + k).textContent, "
                "document.getElementById('p' + k).style.width])", motors)

        def shown(powers) -> list[tuple[str, str]]:
            return [[f"+{p}" if p > 0 else str(p), f"{abs(p) / 2:g}%"] for p in powers]

        assert _armed_until(browser, station, lambda: any(sim.powers)
                            and bars() == shown(sim.powers))
        named = {t.name for t, p in zip(vehicle.thrusters, sim.powers, strict=True) if p}
        assert named == set(dive.powers)  # exactly the motors the map names run
        assert all(p == dive.powers.get(t.name, 0)
                   for t, p in zip(vehicle.thrusters, sim.powers, strict=True))
        _button(browser, table.buttons[dive.buttons[0]], 0)
        _tap(browser, BACK, lambda: not station.armed)
        assert _wait(lambda: bars() == shown([0] * motors), 3)
    finally:
        running.stop()


def test_replay_timeline(browser, tmp_path) -> None:
    import asyncio
    import threading

    from geoauv.station.maneuvers import load_map
    from geoauv.station.recording import Recorder
    from geoauv.station.replay import ReplayLink
    from geoauv.station.server import Station, run_station
    from geoauv.vehicle import Vehicle

    rec = Recorder(tmp_path / "r.mcap")
    for k in range(2000):  # 20 s at 100 Hz
        rec.write("/telemetry", {"gyro_deg_s": 0.0, "accel": [0, 0, -200], "battery_mv": 12000,
                                 "vehicle_ms": 10 * k, "echo_ms": 0, "powers": [0] * 6,
                                 "maneuver": 255, "watchdog": False}, 10**18 + k * 10**7)
    rec.close()
    vehicle = Vehicle.load("lauv")
    link = ReplayLink(tmp_path / "r.mcap")
    station = Station(link, vehicle, load_map(vehicle=vehicle))
    urls: list[str] = []
    loop = asyncio.new_event_loop()

    def serve() -> None:
        with contextlib.suppress(asyncio.CancelledError):  # the end of the test cancels it
            loop.run_until_complete(run_station(station, "127.0.0.1", 0, urls.append))

    threading.Thread(target=serve, daemon=True).start()
    assert _wait(lambda: urls)
    browser.get(urls[0])
    assert _wait(lambda: browser.execute_script("return !!window.geoauv.shown"))
    assert not browser.find_element("id", "replay").get_attribute("hidden")
    assert not browser.find_element("id", "input").is_displayed()  # no gamepad prompt
    assert not browser.find_element("id", "arm").is_displayed()
    assert "replay" in _text(browser, "notice") and "gamepad" not in _text(browser, "notice")
    browser.find_element("id", "play").click()  # pause
    assert _wait(lambda: not link.playing, 2)
    here = link.now()
    time.sleep(0.5)
    assert link.now() == here
    browser.execute_script("const t = document.getElementById('timeline'); t.value = 15; "
                           "t.dispatchEvent(new Event('change'));")
    assert _wait(lambda: abs(link.now() - 15.0) < 0.01, 2)
    browser.execute_script("const s = document.getElementById('speed'); s.value = '4'; "
                           "s.dispatchEvent(new Event('change'));")
    browser.find_element("id", "play").click()
    assert _wait(lambda: link.playing and link.speed == 4.0, 2)
    t0, w0 = link.now(), time.monotonic()
    time.sleep(0.5)
    assert (link.now() - t0) / (time.monotonic() - w0) == pytest.approx(4.0, rel=0.15)
    assert _wait(lambda: re.match(r"(1[5-9]|20)\.\d / 20\.0 s", _text(browser, "replay-time")),
                 3)
    loop.call_soon_threadsafe(lambda: [t.cancel() for t in asyncio.all_tasks(loop)])


def _launch(args: list[str]):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    return subprocess.Popen([sys.executable, "-m", "geoauv", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _ready(proc, wait_for: str) -> str:
    line = ""
    end = time.monotonic() + 60
    while wait_for not in line and time.monotonic() < end:
        line = proc.stdout.readline()
        if not line and proc.poll() is not None:
            break
    assert wait_for in line, proc.stderr.read() if proc.poll() is not None else line
    return line


def _ends_cleanly(proc, sig) -> float:
    """Seconds from the signal to the program's last line ("...: stopped", printed once its
    pages, link and recording are closed); then the process must exit, code 0, no traceback.
    (The interpreter's own teardown of numpy, scipy and aiohttp after that line is not
    counted: it takes 0.4 s on an idle machine and over 2 s on this loaded one.)"""
    began = time.monotonic()
    proc.send_signal(sig)
    while True:
        line = proc.stdout.readline()
        if "stopped" in line or (not line and proc.poll() is not None):
            break
    took = time.monotonic() - began
    out, err = proc.communicate(timeout=20)
    assert "stopped" in line, (line, out, err)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "Error" not in err, err
    return took


def test_clean_shutdown_with_a_page_open(browser, tmp_path) -> None:
    from geoauv.station.recording import Recorder

    log = tmp_path / "r.mcap"
    rec = Recorder(log)
    for k in range(600):  # 10 min: still playing when the page opens it
        rec.write("/event", {"code": 2, "name": "tone played", "value": k}, 10**18 + k * 10**9)
    rec.close()
    port, http = free_port(), free_port()
    # the programs start together (their imports overlap on the shared cores)
    sim = _launch(["vehicle-sim", "--listen", f"127.0.0.1:{port}"])
    replay = _launch(["replay", str(log), "--http", "127.0.0.1:0"])
    _ready(sim, "listening")
    station_args = ["station", "--link", f"tcp://127.0.0.1:{port}", "--http",
                    f"127.0.0.1:{http}", "--token", "fixed-token-1", "--record"]
    station = _launch([*station_args, str(tmp_path / "s.mcap")])
    url = re.search(r"page (\S+);", _ready(station, "page http")).group(1)
    browser.get(url)
    assert _wait(lambda: browser.execute_script("return !!window.geoauv.shown"))
    assert _ends_cleanly(station, signal.SIGINT) < 2.0  # Ctrl-C with a page open
    assert _wait(lambda: "STATION GONE" in browser.execute_script(
        "return window.geoauv.banner"), 3)
    station = _launch([*station_args, str(tmp_path / "t.mcap")])  # restarted: the page
    _ready(station, "page http")  # finds it again by itself (no reload)
    assert _wait(lambda: browser.execute_script("return window.geoauv.banner") == "", 20)
    assert browser.execute_script("return window.geoauv.reconnects") >= 1
    assert _ends_cleanly(sim, signal.SIGINT) < 2.0  # the vehicle, with a station connected
    assert _wait(lambda: "LINK LOST" in browser.execute_script("return window.geoauv.banner"))
    station.kill()  # a station that dies without a word: the page's own timer notices
    station.communicate(timeout=10)
    assert _wait(lambda: "STATION LOST" in browser.execute_script(
        "return window.geoauv.banner"), 3)
    browser.get(re.search(r"page (\S+)", _ready(replay, "page http")).group(1))
    assert _wait(lambda: browser.execute_script("return !!window.geoauv.config"))
    assert _ends_cleanly(replay, signal.SIGTERM) < 2.0
