"""Issue 15 below the browser: arming and the latched STOP, the health timer, proportional
control through the allocation, the pad profile file, the mission view, plot angles."""

import asyncio
import time

import numpy as np
import pytest

from geoauv.errors import InputError
from geoauv.sensing.estimator import break_at_wraps
from geoauv.station import protocol as p
from geoauv.station.maneuvers import load_map
from geoauv.station.proportional import (
    DEFAULT_PROFILE,
    WrenchMap,
    dead_zone,
    load_profile,
    profile_from_dict,
)
from geoauv.station.server import LINK_LOST_S, Station
from tests.fake_link import FakeLink

pytestmark = pytest.mark.realtime  # make test runs these alone (pyproject.toml)


def _telemetry(station: Station) -> None:
    station.handle_vehicle(p.Telemetry(0.0, (0, 0, -200), 12000, 0, 0, (0,) * 6, 255, False))


def test_plotted_angles_break_at_wraps() -> None:
    out = break_at_wraps([170.0, 179.0, 181.0, 190.0, -170.0, 10.0])
    # 181 -> -179 and 190 -> -170: the jump 179 -> -179 breaks the line, the rest is smooth
    assert np.isnan(out[2]) and out[3] == -170.0 and out[4] == -170.0 and out[5] == 10.0
    assert list(out[:2]) == [170.0, 179.0]


def test_motors_only_when_armed_and_stop_latches(vehicle, capsys) -> None:
    table = load_map(vehicle=vehicle)
    dive = [m.name for m in table.maneuvers].index("dive")
    link = FakeLink()
    station = Station(link, vehicle, table)

    async def body():
        command = {"type": "command", "maneuver": dive}
        await station.handle_page(command)
        reply = await station.handle_page({"type": "arm"})  # no telemetry yet: refused
        _telemetry(station)
        await station.handle_page({"type": "command", "maneuver": None})  # neutral
        await station.handle_page({"type": "arm"})  # ARM needs neutral input (issue 23)
        await station.handle_page(command)
        await station.handle_page({"type": "stop", "by": "key"})
        await station.handle_page(command)  # the held button after STOP
        await station.handle_page(command)
        return reply

    reply = asyncio.run(body())
    kinds = [type(m).__name__ for m in link.sent]
    assert kinds == ["Heartbeat", "Heartbeat", "Maneuver", "Stop", "Heartbeat", "Heartbeat"]
    assert "cannot arm: the link is connecting" in reply["text"]
    assert not station.armed and station.disarm_reason == "STOP (key)" and station.stopped
    err = capsys.readouterr().err
    assert "armed (page)" in err and "disarmed: STOP (key)" in err


def test_health_timer_loses_the_link_once_and_disarms(vehicle, capsys) -> None:
    station = Station(FakeLink(), vehicle, load_map(vehicle=vehicle))
    _telemetry(station)
    assert station.arm("test") is None
    station.last_page_command = time.monotonic()
    station.check_health()
    assert station.armed and station.state["link"] == "up"
    time.sleep(LINK_LOST_S + 0.05)  # telemetry and page both quiet
    for _ in range(20):  # the timer keeps running: still one line
        station.check_health()
    assert station.state["link"] == "lost" and not station.armed
    assert station.disarm_reason == "link lost"
    err = capsys.readouterr().err
    assert err.count(": lost (no telemetry for 0.5 s)") == 1 and err.count("disarmed") == 1
    _telemetry(station)
    assert station.state["link"] == "up"


def test_quiet_page_disarms(vehicle) -> None:
    station = Station(FakeLink(), vehicle, load_map(vehicle=vehicle))
    station.last_telemetry = time.monotonic() + 10  # the link stays up meanwhile
    station.state["link"] = "up"
    station.arm("test")
    station.last_page_command = time.monotonic() - 0.6
    station.check_health()
    assert not station.armed and station.disarm_reason == "no commands from the page"


def test_dead_zone_by_hand() -> None:
    assert dead_zone(0.1, 0.15) == 0.0
    assert dead_zone(0.6, 0.15) == pytest.approx(0.45 / 0.85)
    assert dead_zone(-1.0, 0.15) == -1.0 and dead_zone(0.15, 0.15) == 0.0


def test_wrench_is_allocated_to_nxt_powers(vehicle) -> None:
    w = WrenchMap(vehicle)

    def sigma_of(powers):
        u = [np.interp(pw, t.motor.curve_power, t.motor.curve_thrust)
             for pw, t in zip(powers, vehicle.thrusters, strict=True)]
        return vehicle.thruster_matrix @ np.array(u)

    heave = sigma_of(w.powers({"heave": 0.5}))  # half of four 1.2 N verticals: 2.4 N down
    assert heave[2] == pytest.approx(2.4, rel=0.03)
    assert np.abs(heave[[0, 1, 3, 4, 5]]).max() < 0.05
    yaw = sigma_of(w.powers({"yaw": -1.0}))  # full yaw: the two horizontals, opposed
    assert yaw[5] == pytest.approx(w.scale[4, 0], rel=0.03) and yaw[5] < 0
    assert w.powers({}) == (0,) * 6
    full = w.wrench({"surge": 1, "heave": 1, "pitch": 1})  # more than the thrusters give
    u, factor = w.thrusts(full)
    low, high = vehicle.thrust_limits
    assert 0 < factor < 1 and np.all(u >= low - 1e-9) and np.all(u <= high + 1e-9)
    np.testing.assert_allclose(vehicle.thruster_matrix @ u, factor * full, atol=1e-6)


def test_pad_profile_saved_by_the_page_reads_back(vehicle, tmp_path) -> None:
    target = tmp_path / "prof" / "pad.toml"
    station = Station(FakeLink(), vehicle, load_map(vehicle=vehicle), profile_path=target)
    assert station.profile == DEFAULT_PROFILE  # no file yet: the default
    page = {"surge": {"source": "axis", "index": 3, "sign": -1, "dead_zone": 0.2}}
    reply = station.save_profile(page)
    assert "saved" in reply["text"]
    back = load_profile(target)
    assert back["surge"].index == 3 and back["surge"].sign == -1
    assert back["surge"].dead_zone == 0.2 and back["yaw"] == DEFAULT_PROFILE["yaw"]
    bad = station.save_profile({"yaw": {"sign": 2}})
    assert "yaw.sign = 2: expected 1 or -1" in bad["text"]
    assert load_profile(target) == back  # a bad profile changes nothing
    with pytest.raises(InputError, match="unknown axis 'sway'"):
        profile_from_dict({"sway": {}}, "x")


def test_mission_view_and_abort(vehicle) -> None:
    from geoauv.station.fly import Schedule, stream

    station = Station(FakeLink(), vehicle, load_map(vehicle=vehicle))
    station.show_mission("m", [("down", 2.0), ("turn", 3.0)], [[0, 0, 1], [0, 0, 1.1]],
                         "open loop")
    station.mission_started(time.monotonic() - 2.5)
    view = station.snapshot()["mission"]
    assert view["segment"] == "turn" and view["time_left_s"] == pytest.approx(2.5, abs=0.05)
    assert view["state"] == "flying" and view["controller"] == "open loop"
    _telemetry(station)
    station.arm("mission fly")
    n = 200  # 10 s at 20 Hz
    plan = Schedule(np.arange(n) / 20.0, np.full((n, 6), 30), np.zeros((n, 3)), np.zeros((n, 3)))

    async def body():
        async def press_stop():
            await asyncio.sleep(1.6)
            await station.handle_page({"type": "stop"})
        began = time.monotonic()
        await asyncio.gather(stream(station, plan), press_stop())
        return time.monotonic() - began

    took = asyncio.run(body())
    station.mission_finished()
    assert took < 3.0  # aborted, not the 11 s of the plan
    assert station.snapshot()["mission"]["state"] == "aborted (STOP)"
    after = station.link.sent[[type(m) for m in station.link.sent].index(p.Stop):]
    assert not any(isinstance(m, p.Powers) for m in after)
