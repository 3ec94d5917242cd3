"""End to end in real headless Chromium (Debian's chromium + chromedriver, via Selenium):
a gamepad press in the page makes the virtual vehicle execute the maneuver, and the page's
orientation follows the vehicle's; unplugging the pad stops the commands and the vehicle's
watchdog fires; the keyboard fallback drives it again.

The browser has no real gamepad: the test installs a W3C-standard pad object behind
``navigator.getGamepads`` and announces it with a ``gamepadconnected`` event, exactly what
the page listens for.
"""

import os
import shutil
import time

import pytest

from geoauv.station.headless import CHROMIUM, DRIVER, chromium, start_system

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


@pytest.fixture(scope="module")
def system():
    running = start_system()
    driver = chromium()
    driver.get(running.url)
    yield running.sim, running.table, driver
    driver.quit()


def _wait(predicate, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.1)
    return False


def test_gamepad_press_drives_the_vehicle_and_the_page_follows(system) -> None:
    sim, table, driver = system
    assert _wait(lambda: driver.execute_script("return !!(window.geoauv.config && "
                                               "window.geoauv.snapshot)"))
    driver.execute_script(FAKE_PAD)
    assert _wait(lambda: driver.execute_script("return window.geoauv.source") == "pad")
    east = table.buttons["east"]
    driver.execute_script(f"window.__pad.buttons[{east}] = {{pressed: true, touched: true, "
                          "value: 1}")
    roll_index = [m.name for m in table.maneuvers].index("roll to starboard")
    assert _wait(lambda: sim.maneuver == roll_index, 5)
    assert _wait(lambda: sim.euler_deg[0] > 8.0, 15)  # the vehicle rolls to starboard
    time.sleep(0.5)
    # the page's estimate against the vehicle's true roll of the same telemetry instant
    snap, shown = driver.execute_script("return [window.geoauv.shown, "
                                        "document.getElementById('roll').textContent]")
    assert snap["orientation"]["roll"] == pytest.approx(snap["truth"]["roll"], abs=3.0)
    assert snap["truth"]["roll"] > 8.0
    assert float(shown) == pytest.approx(snap["orientation"]["roll"], abs=0.06)  # as displayed
    assert "roll to starboard" in driver.find_element("id", "maneuver").text
    # release: neutral commands keep flowing, the watchdog stays quiet
    driver.execute_script(f"window.__pad.buttons[{east}] = {{pressed: false, value: 0}}")
    assert _wait(lambda: sim.maneuver == 255, 5)
    time.sleep(1.0)
    assert not sim.watchdog
    # a hidden tab stops the commands: the watchdog fires; visible again, it clears
    driver.execute_script("Object.defineProperty(document, 'visibilityState', "
                          "{configurable: true, get: () => 'hidden'})")
    assert _wait(lambda: sim.watchdog, 5)
    driver.execute_script("delete document.visibilityState")
    assert _wait(lambda: not sim.watchdog, 5)


def test_unplugged_pad_stops_commands_and_keyboard_takes_over(system) -> None:
    sim, table, driver = system
    driver.execute_script("window.__pad.connected = false; const ev = new "
                          "Event('gamepaddisconnected'); ev.gamepad = window.__pad; "
                          "window.dispatchEvent(ev);")
    assert _wait(lambda: sim.watchdog, 5)  # no commands for 0.5 s: motors off
    assert _wait(lambda: driver.execute_script(
        "return window.geoauv.snapshot.telemetry.watchdog"), 5)
    from selenium.webdriver.common.action_chains import ActionChains

    depth = sim.state[2]
    body = driver.find_element("tag name", "body")
    ActionChains(driver).key_down(table.keys["cross"], body).perform()  # X: dive
    assert _wait(lambda: not sim.watchdog, 5)
    assert _wait(lambda: sim.state[2] > depth + 0.05, 15)
    ActionChains(driver).key_up(table.keys["cross"], body).perform()
