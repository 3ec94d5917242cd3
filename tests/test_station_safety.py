"""Issue 23: the station under faults. Bad values from the vehicle never reach a page or the
recording; ARM only from the page holding command with neutral input, STOP from any page
(two WebSocket pages against the virtual vehicle); the estimate across a lost link and a
restarted vehicle (against the virtual vehicle's truth); the token's cookie bound to the
station's own path; page messages nested too deep refused; bounded per-page queues and the
cap on unauthenticated connections.

Expected figures are the scenario's own: the virtual vehicle's true attitude, the 2 degree
and 2 s of the issue, the documented limits (``pages.TELEMETRY_BACKLOG`` ...)."""

import argparse
import asyncio
import json
import math
import time

import pytest
from aiohttp import ClientSession, CookieJar
from yarl import URL

from geoauv.commands.station_cmd import TOKEN_ENV, http_access
from geoauv.errors import InputError
from geoauv.sensing.estimator import Estimator, wrap180
from geoauv.station import access, pages
from geoauv.station import protocol as p
from geoauv.station import server as server_module
from geoauv.station.links import open_link
from geoauv.station.maneuvers import load_map
from geoauv.station.pages import Page, page_json
from geoauv.station.recording import Recorder, read_log
from geoauv.station.server import Station, run_station
from geoauv.station.virtual import VirtualVehicle, serve
from tests.fake_link import FakeLink

pytestmark = pytest.mark.realtime  # make test runs these alone (pyproject.toml)


def _level(ms: int = 0, gyro: float = 0.0, accel=(0, 0, -200)) -> p.Telemetry:
    return p.Telemetry(gyro, accel, 12000, ms, 0, (0,) * 6, 255, False)


def _strict(text: str):
    """JSON as a browser's JSON.parse reads it: NaN and Infinity are errors."""
    def refuse(name):
        raise ValueError(name)
    return json.loads(text, parse_constant=refuse)


# --- bad values never travel --------------------------------------------------------------

def test_a_nan_truth_frame_is_a_bad_frame_and_every_page_message_stays_json(vehicle, tmp_path,
                                                                              capsys) -> None:
    station = Station(FakeLink(), vehicle, load_map(vehicle=vehicle),
                      recorder=Recorder(tmp_path / "s.mcap"))
    page = Page(None, 1)
    station.pages[object()] = page  # a page's queue, without a socket
    station.handle_vehicle(_level())
    frame = p.encode(p.Truth((0.0, math.nan, 1.0, 0.0, math.inf, 0.0), 10), 0)
    [(_, truth)] = p.FrameDecoder().feed(frame)  # the CRC is good: the bytes are "valid"
    station.handle_vehicle(truth)
    for k in range(1, 4):
        station.handle_vehicle(_level(10 * k))
    station.broadcast({"type": "status", **station.snapshot()})
    texts = list(page.other) + list(page.telemetry)
    assert texts and all(_strict(t) for t in texts)  # every message parses
    assert station.state["truth"] is None  # the bad pose was not taken
    assert station.quality()["bad"] == 1 and station.quality()["implausible"] == 1
    notices = [_strict(t)["text"] for t in page.other if _strict(t)["type"] == "notice"]
    assert notices == ["bad frame from the vehicle: Truth pose[1] = nan: expected within +-10000"]
    station.recorder.close()
    raw = (tmp_path / "s.mcap").read_bytes()
    assert b"NaN" not in raw and b"Infinity" not in raw
    events = [m for t, _, m in read_log(tmp_path / "s.mcap") if t == "/event"]  # reads back
    assert [e["code"] for e in events] == [server_module.BAD_FRAME_EVENT]
    assert "bad frame from the vehicle dropped: Truth pose[1] = nan" in capsys.readouterr().err


def test_telemetry_out_of_range_disarms(vehicle) -> None:
    station = Station(FakeLink(), vehicle, load_map(vehicle=vehicle))
    station.handle_vehicle(_level())
    assert station.arm("test") is None
    station.handle_vehicle(_level(10, accel=(0, 0, -900)))  # beyond the 10-bit sensor
    assert not station.armed
    assert station.disarm_reason.startswith("vehicle state unknown (Telemetry accel[2] = -900")
    assert station.state["telemetry"]["accel"] == [0, 0, -200]  # the last good one kept


def test_non_finite_numbers_become_null_in_page_json() -> None:
    text = page_json({"a": [1.0, math.nan], "b": {"c": -math.inf}, "d": "NaN"})
    assert _strict(text) == {"a": [1.0, None], "b": {"c": None}, "d": "NaN"}


@pytest.mark.parametrize("text, why", [
    ("[" * 2000 + "]" * 2000, "nested 2000 deep: expected at most 4"),
    ('{"type": "command", "maneuver": [[[[[1]]]]]}', "nested 6 deep"),
    ('{"type": "tone", "hz": NaN}', "NaN is not a number"),
    ("x" * 20000, "20000 characters: expected at most 16384"),
])
def test_page_messages_nested_too_deep_or_too_long_are_refused(text, why) -> None:
    assert why in server_module.parse_page(text, 10)


def test_strings_do_not_count_as_nesting() -> None:
    text = json.dumps({"type": "stop", "by": "[[[[[[{{{{\\\"]]]"})
    assert server_module.parse_page(text, 10)["type"] == "stop"


# --- arming like a pilot expects: two pages --------------------------------------------------

async def _station_with_sim(vehicle, table, body, **station_kw):
    sim = VirtualVehicle(vehicle, table)
    ports: list[int] = []
    vehicle_task = asyncio.ensure_future(serve(sim, "127.0.0.1", 0, ports.append))
    while not ports:
        await asyncio.sleep(0.01)
    station = Station(open_link(f"tcp://127.0.0.1:{ports[0]}"), vehicle, table,
                      token="two-pages", **station_kw)
    urls: list[str] = []
    task = asyncio.ensure_future(run_station(station, "127.0.0.1", 0, urls.append))
    while not urls:
        await asyncio.sleep(0.02)
    try:
        return await body(sim, station, urls[0].split("?")[0], ports[0])
    finally:
        task.cancel()
        vehicle_task.cancel()
        await asyncio.gather(task, vehicle_task, return_exceptions=True)


async def _replies(ws, seconds: float) -> list[dict]:
    out, end = [], time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        try:
            msg = await ws.receive(timeout=left)
        except TimeoutError:
            break
        if msg.data and isinstance(msg.data, str):
            data = _strict(msg.data)
            if data["type"] == "notice":
                out.append(data)
    return out


def test_stop_from_one_page_is_not_undone_by_another(vehicle, table6) -> None:
    dive = [m.name for m in table6.maneuvers].index("dive")

    async def body(sim, station, base, _port):
        ws_url = base + "ws?token=two-pages"
        async with ClientSession() as http, http.ws_connect(ws_url) as a, \
                http.ws_connect(ws_url) as b:
            await asyncio.sleep(0.3)  # telemetry: the link is up
            holding = {"maneuver": None}

            async def page_a():  # A's command timer, 20 Hz, as station.js
                while True:
                    await a.send_json({"type": "command", **holding})
                    await asyncio.sleep(0.05)

            timer = asyncio.ensure_future(page_a())
            await asyncio.sleep(0.15)
            await a.send_json({"type": "arm", "by": "A"})  # neutral: armed
            await asyncio.sleep(0.1)
            armed_a = station.armed
            holding["maneuver"] = dive
            await asyncio.sleep(0.5)
            dived = sim.maneuver == dive
            await a.send_json({"type": "stop", "by": "A"})  # STOP, the button still held
            await asyncio.sleep(0.1)
            await b.send_json({"type": "command", "maneuver": None})
            await b.send_json({"type": "arm", "by": "B"})  # B does not hold command
            b_said = await _replies(b, 0.3)
            await a.send_json({"type": "arm", "by": "A"})  # A still holds dive
            a_said = await _replies(a, 0.3)
            samples = []
            for _ in range(20):
                samples.append((station.armed, sim.maneuver, any(sim.powers)))
                await asyncio.sleep(0.05)
            holding["maneuver"] = None  # released: ARM takes
            await asyncio.sleep(0.15)
            await a.send_json({"type": "arm", "by": "A"})
            await asyncio.sleep(0.15)
            rearmed = station.armed
            await b.send_json({"type": "stop", "by": "B"})  # STOP from any page
            await asyncio.sleep(0.15)
            timer.cancel()
            return armed_a, dived, b_said, a_said, samples, rearmed, station.armed, \
                station.disarm_reason

    armed_a, dived, b_said, a_said, samples, rearmed, armed_end, reason = asyncio.run(
        _station_with_sim(vehicle, table6, body))
    assert armed_a and dived
    assert [n["text"] for n in b_said] == ["cannot arm: page 1 holds command"]
    assert [n["text"] for n in a_said] == ["cannot arm: the inputs are not neutral: release "
                                           "every button and stick first"]
    assert all(s == (False, 255, False) for s in samples), samples  # 0 of 20 armed, diving
    assert rearmed and not armed_end and reason == "STOP (B)"


def test_commands_from_a_page_not_holding_command_are_not_forwarded(vehicle, table6) -> None:
    station = Station(FakeLink(), vehicle, table6)
    a, b = Page(None, 1), Page(None, 2)
    dive = [m.name for m in table6.maneuvers].index("dive")

    async def body():
        station.handle_vehicle(_level())
        await station.handle_page({"type": "command", "maneuver": None}, a)
        await station.handle_page({"type": "arm"}, a)
        await station.handle_page({"type": "command", "maneuver": dive}, b)  # dropped
        await station.handle_page({"type": "command", "maneuver": dive}, a)

    asyncio.run(body())
    kinds = [type(m).__name__ for m in station.link.sent]
    assert kinds == ["Heartbeat", "Maneuver"] and station.holder is a


# --- the estimate across a lost link ----------------------------------------------------------

def test_a_gap_is_not_integrated_and_a_clock_going_back_restarts_the_heading() -> None:
    est = Estimator(calibration_samples=1)
    est.start_heading(30.0)
    est.update(_level(0, 0.0), 0.0)
    est.update(_level(500, 10.0), 0.5)  # 0.5 s at 10 deg/s: bridged
    assert est.yaw == pytest.approx(35.0)
    est.update(_level(3500, 10.0), 3.5)  # a 3 s gap: not integrated (the rate is unknown)
    assert est.yaw == pytest.approx(35.0) and est.gaps == 1
    est.update(_level(40, 10.0), 4.0)  # the vehicle's clock went back: restarted
    assert est.yaw == pytest.approx(30.0) and est.restarts == 1
    est.update(_level(50, 10.0), 4.01)
    assert est.yaw == pytest.approx(30.1)


def test_a_vehicle_clock_ahead_of_the_gap_is_a_restart() -> None:
    est = Estimator(calibration_samples=1)
    est.update(_level(0), 0.0)
    est.update(_level(1000, 20.0), 1.0)
    assert est.yaw == pytest.approx(20.0)
    est.update(_level(9000, 20.0), 3.0)  # 8 s of vehicle clock in 2 s: another run
    assert est.yaw == 0.0 and est.restarts == 1 and est.gaps == 0


def test_after_a_restarted_vehicle_the_estimate_agrees_within_2_deg_in_2_s(vehicle,
                                                                          table6) -> None:
    async def body(sim, station, _base, port):
        station.estimator.calibration_samples = 20
        while not station.estimator.calibrated:
            await asyncio.sleep(0.05)
        turn = [m.name for m in table6.maneuvers].index("left motor forward")
        for _ in range(40):  # 2 s of one XL motor: it turns (the gyro sees it)
            await station.link.send(p.Maneuver(turn, station.now_ms()))
            await asyncio.sleep(0.05)
        await station.link.send(p.Stop(station.now_ms()))
        await asyncio.sleep(0.3)
        before = (station.state["orientation"]["yaw"], sim.euler_deg[2])
        serving = [t for t in asyncio.all_tasks() if "serve" in repr(t.get_coro())]
        for t in serving:
            t.cancel()  # the vehicle stops (its port closes)
        await asyncio.gather(*serving, return_exceptions=True)
        await asyncio.sleep(1.0)
        fresh = VirtualVehicle(vehicle, table6)  # restarted: clock 0, at rest, heading 0
        asyncio.ensure_future(serve(fresh, "127.0.0.1", port))
        while station.state["link"] != "up" or station.estimator.restarts == 0:
            await asyncio.sleep(0.01)
        up = time.monotonic()
        worst = 0.0
        while time.monotonic() - up < 2.0:
            o = station.state["orientation"]
            truth = fresh.euler_deg
            worst = max(worst, abs(wrap180(o["yaw"] - truth[2])), abs(o["roll"] - truth[0]),
                        abs(o["pitch"] - truth[1]))
            await asyncio.sleep(0.02)
        for t in asyncio.all_tasks():
            if "serve" in repr(t.get_coro()):
                t.cancel()
        return before, worst

    before, worst = asyncio.run(_station_with_sim(vehicle, table6, body))
    assert abs(before[1]) > 10.0  # it had turned before the restart
    assert abs(wrap180(before[0] - before[1])) < 2.0  # and the estimate followed it
    assert worst < 2.0, worst  # after the restart: within 2 deg from the first sample on


# --- the token -----------------------------------------------------------------------------

def test_the_cookie_reaches_only_this_stations_path(vehicle, table6) -> None:
    async def body(sim, station, base, _port):
        jar = CookieJar(unsafe=True)
        async with ClientSession(cookie_jar=jar) as http:
            async with http.get(base + "?token=two-pages") as r:
                assert r.status == 200
            async with http.get(base + "api/state") as r:  # a reload: the cookie
                reloaded = r.status
        here = jar.filter_cookies(URL(base + "ws"))
        other = jar.filter_cookies(URL(base.replace(base.split("/")[2], "127.0.0.1:9") ))
        root = jar.filter_cookies(URL("http://127.0.0.1:8888/"))
        return reloaded, station.path, dict(here), dict(other), dict(root)

    reloaded, path, here, other, root = asyncio.run(_station_with_sim(vehicle, table6, body))
    assert reloaded == 200 and path == access.session_path("two-pages")
    assert here.get(access.COOKIE).value == "two-pages"
    assert not root  # another server on 127.0.0.1, at its own paths, does not get it
    assert path not in ("/", "") and "two-pages" not in path
    assert other  # (the same path on another port would: the path is the secret's hash)


def test_token_from_a_file_or_the_environment(tmp_path, monkeypatch) -> None:
    def args(**kw):
        base = {"http": "127.0.0.1:0", "allow_remote": False, "token": None, "token_file": None}
        return argparse.Namespace(**{**base, **kw})

    secret = tmp_path / "token"
    secret.write_text("from-the-file\n")
    assert http_access(args(token_file=str(secret)))[2] == "from-the-file"
    monkeypatch.setenv(TOKEN_ENV, "from-the-environment")
    assert http_access(args())[2] == "from-the-environment"
    assert http_access(args(token="on-the-command-line"))[2] == "on-the-command-line"
    with pytest.raises(InputError, match=r"--token-file .*missing: cannot read"):
        http_access(args(token_file=str(tmp_path / "missing")))
    secret.write_text("short\n")
    with pytest.raises(InputError, match=r"--token-file .*: 5 characters: expected at least 8"):
        http_access(args(token_file=str(secret)))


# --- bounded resources ----------------------------------------------------------------------

def test_a_page_that_does_not_read_keeps_the_newest_telemetry_only() -> None:
    page = Page(None, 1)
    for k in range(1000):
        page.put(f"t{k}", telemetry=True)
    for k in range(100):
        page.put(f"s{k}")
    assert list(page.telemetry) == [f"t{k}" for k in range(1000 - pages.TELEMETRY_BACKLOG,
                                                          1000)]
    assert len(page.other) == pages.OTHER_BACKLOG and page.other[-1] == "s99"
    assert page.dropped == 1000 - pages.TELEMETRY_BACKLOG + 100 - pages.OTHER_BACKLOG


def test_silent_connections_are_capped_and_time_out(vehicle, table6, monkeypatch) -> None:
    monkeypatch.setattr(server_module, "KEEPALIVE_S", 1.0)

    async def body(sim, station, base, _port):
        host, port = base.split("/")[2].split(":")
        silent = [await asyncio.open_connection(host, int(port))
                  for _ in range(pages.PENDING_PER_CLIENT + 8)]
        half_reader, half = await asyncio.open_connection(host, int(port))
        half.write(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n")  # headers never finished
        await half.drain()
        await asyncio.sleep(0.2)
        closed_early = sum([r.at_eof() or await _eof_soon(r) for r, _ in silent])
        began = time.monotonic()
        async with ClientSession() as http, \
                http.get(base + "api/state?token=two-pages") as r:  # the holder gets in
            status, waited = r.status, time.monotonic() - began
        ended = await asyncio.wait_for(half_reader.read(), 3.0)  # closed by the server
        half_closed = time.monotonic() - began
        for _, w in silent:
            w.close()
        half.close()
        return closed_early, status, waited, ended, half_closed

    closed_early, status, waited, ended, half_closed = asyncio.run(
        _station_with_sim(vehicle, table6, body))
    assert closed_early >= 8  # the oldest beyond the cap were closed
    assert status == 200 and waited < 2.0  # the holder is let in at once (a loaded machine)
    assert ended == b"" and half_closed < 2.5  # 1 s keep-alive (patched from 10 s)


async def _eof_soon(reader) -> bool:
    try:
        return await asyncio.wait_for(reader.read(1), 0.05) == b""
    except TimeoutError:
        return False


# --- start where the mission starts ----------------------------------------------------------

def test_a_vehicle_off_the_start_is_named_in_one_line(vehicle) -> None:
    import numpy as np

    from geoauv.station.fly import Schedule, start_mismatch

    plan = Schedule(np.arange(3) / 20.0, np.zeros((3, 6)), np.array([[0.0, 45.0, 0.0]] * 3),
                    np.array([[0.0, 0.0, 1.2]] * 3))  # mission 3's start: 1.2 m, pitch 45
    station = Station(FakeLink(), vehicle, load_map(vehicle=vehicle))
    assert start_mismatch(station, plan) == "no telemetry from the vehicle"
    tilted = (141, 0, -141)  # 200 sin 45 = 141.4: pitch 45.0 deg by atan2
    pressure = int(101325 + 1000 * 9.80665 * 1.2)
    station.handle_vehicle(p.Telemetry(0.0, tilted, 12000, 0, 0, (0,) * 6, 255, False, pressure))
    assert start_mismatch(station, plan) is None
    station.handle_vehicle(p.Truth((1.0, 0.0, 1.2, 0.0, 45.0, 5.6), 10))  # left 1 m, 5.6 deg
    why = start_mismatch(station, plan)
    assert why == ("the vehicle is off the mission's start: position 1.00, 0.00 m (start 0.00, "
                   "0.00); yaw 5.6 deg (start 0.0) (tolerance 0.1 m, 3 deg): bring it there "
                   "(virtual: vehicle-sim --start 0,0,1.2,0,45,0)")
