"""Ground station: protocol, maneuver map, virtual vehicle, watchdog, estimator, links, NXT
backend (fake brick), station server, recording, mission fly.

Reference values: equal-temperament note frequencies, gravity's direction in body axes for a
known attitude, and the virtual vehicle's own true state.
"""

import asyncio
import contextlib
import json
import math
import re
import shutil
import socket
import sys
import time

import numpy as np
import pytest
from aiohttp import ClientSession
from hypothesis import given, settings
from hypothesis import strategies as st

from geoauv.cli import main
from geoauv.sensing.estimator import Estimator, tilt_atan2, tilt_thesis
from geoauv.station import protocol as p
from geoauv.station.headless import free_port, serve_vehicle, stop_serving
from geoauv.station.links import open_link
from geoauv.station.maneuvers import load_map
from geoauv.station.recording import Recorder, export_csv, read_log
from geoauv.station.server import Station, run_station
from geoauv.station.virtual import SensorModel, VirtualVehicle, serve
from tests.fake_brick import FakeBrick

pytestmark = pytest.mark.realtime  # make test runs these alone (pyproject.toml)


def _index(table6, name: str) -> int:
    return [m.name for m in table6.maneuvers].index(name)


# --- protocol -----------------------------------------------------------------------------

u32 = st.integers(0, 2**32 - 1)
power = st.integers(-100, 100)
messages = st.one_of(
    st.builds(p.Heartbeat, u32),
    st.builds(p.Maneuver, st.integers(0, 255), u32),
    st.builds(p.Powers, st.tuples(*[power] * 6), u32),
    st.builds(p.Tone, st.integers(0, 65535), st.integers(0, 65535), u32),
    st.builds(p.Stop, u32),
    st.builds(p.Telemetry, st.integers(-3000, 3000).map(lambda v: v / 10),
              st.tuples(*[st.integers(-200, 200)] * 3), st.integers(0, 65535), u32, u32,
              st.tuples(*[power] * 6), st.integers(0, 255), st.booleans()),
    st.builds(p.Event, st.integers(0, 255), u32, st.integers(0, 65535)),
)


@given(st.lists(messages, min_size=1, max_size=20), st.integers(1, 50))
@settings(max_examples=60, deadline=None)
def test_round_trip_in_any_chunks(batch, chunk) -> None:
    seq = p.Sequencer()
    data = b"".join(seq.frame(m) for m in batch)
    decoder = p.FrameDecoder()
    out = []
    for k in range(0, len(data), chunk):
        out += decoder.feed(data[k:k + chunk])
    assert [m for _, m in out] == batch
    assert [s for s, _ in out] == list(range(len(batch)))
    assert decoder.bad == decoder.skipped == decoder.lost == 0


@given(st.binary(max_size=2000))
@settings(max_examples=200, deadline=None)
def test_random_bytes_never_crash(noise) -> None:
    decoder = p.FrameDecoder()
    frames = decoder.feed(noise)
    # whatever survives must be a whole, valid frame (the CRC makes accidents rare)
    for _, msg in frames:
        assert isinstance(msg, p.Message)


@given(st.lists(messages, min_size=3, max_size=10), st.data())
@settings(max_examples=60, deadline=None)
def test_corrupted_frames_are_counted_and_dropped(batch, data) -> None:
    seq = p.Sequencer()
    frames = [bytearray(seq.frame(m)) for m in batch]
    bad = data.draw(st.integers(0, len(frames) - 1))
    byte = data.draw(st.integers(2, len(frames[bad]) - 1))  # anything after the sync
    frames[bad][byte] ^= data.draw(st.integers(1, 255))
    decoder = p.FrameDecoder()
    out = decoder.feed(b"\x00\xa5garbage" + b"".join(frames))
    expected = [m for k, m in enumerate(batch) if k != bad]
    got = [m for _, m in out]
    assert got == expected or (len(got) == len(expected) + 1 and decoder.bad == 0)
    assert decoder.bad + decoder.skipped >= 1
    if got == expected and 0 < bad < len(batch) - 1:
        assert decoder.lost == 1  # the dropped frame's sequence number is missing


def test_frame_layout_is_documented() -> None:
    frame = p.encode(p.Maneuver(10, 0x01020304), 7)
    assert frame[:5] == bytes((0xA5, 0x5A, 0x02, 7, 5))
    assert frame[5:10] == bytes((10, 4, 3, 2, 1))
    import binascii
    assert int.from_bytes(frame[10:], "little") == binascii.crc_hqx(frame[2:10], 0xFFFF)


# --- maneuver map (thesis Table 6) ----------------------------------------------------------

def test_table6_rows_and_combinations(table6) -> None:
    rows = [m.thesis for m in table6.maneuvers if m.thesis]
    assert len(rows) == 16
    assert table6.maneuvers[table6.resolve({"L1", "R1"})].name == "surge forward"
    assert table6.maneuvers[table6.resolve({"north", "L1", "R1"})].name == \
        "dive with pitch and surge"
    assert table6.maneuvers[table6.resolve({"L1"})].name == "left motor forward"
    assert table6.resolve(set()) is None


def test_tones_are_equal_temperament(table6) -> None:
    tones = {m.name[5:]: m.tone_hz for m in table6.maneuvers if m.tone_hz}
    names = ["C4", "C#4", "D4", "D#4", "E4", "F4", "F#4", "G4", "G#4", "A4", "A#4", "B4"]
    assert list(tones) == names
    for k, name in enumerate(names):  # MIDI 60 + k, A4 = 69 = 440 Hz
        assert tones[name] == pytest.approx(440 * 2 ** ((60 + k - 69) / 12), abs=0.01)


def test_bad_map_names_the_field(tmp_path, vehicle, capsys) -> None:
    text = open(load_map().path).read().replace("horizontal_port = -100 }",
                                                "horizontal_prot = -100 }", 1)
    (tmp_path / "m.toml").write_text(text)
    assert main(["vehicle-sim", "--maneuvers", str(tmp_path / "m.toml"), "--listen",
                 "127.0.0.1:0"]) == 2
    err = capsys.readouterr().err
    assert "powers.horizontal_prot" in err and err.count("\n") == 1


# --- virtual vehicle -------------------------------------------------------------------------

def _quiet(vehicle, table6, **kw) -> VirtualVehicle:
    return VirtualVehicle(vehicle, table6, sensors=SensorModel(gyro_noise=0.0, accel_noise=0.0),
                          **kw)


def test_watchdog_stops_motors_and_tells(vehicle, table6) -> None:
    sim = _quiet(vehicle, table6)
    sim.handle(p.Maneuver(_index(table6, "dive"), 1))
    assert sim.powers[:4] == (-100,) * 4
    for _ in range(45):
        sim.advance(0.01)
    assert not sim.watchdog and sim.powers[0] == -100
    for _ in range(10):
        sim.advance(0.01)
    assert sim.watchdog and sim.powers == (0,) * 6
    assert [e.code for e in sim.events] == [1]
    assert sim.telemetry().watchdog
    sim.handle(p.Heartbeat(2))
    assert not sim.watchdog and sim.events[-1].code == 3


def test_maneuvers_move_the_vehicle_the_named_way(vehicle, table6) -> None:
    for name, check in [("dive", lambda s: s.state[2] > 1.05),
                        ("roll to starboard", lambda s: s.euler_deg[0] > 3),
                        ("pitch bow up", lambda s: s.euler_deg[1] > 3),
                        ("surge forward", lambda s: s.state[0] > 0.05)]:
        sim = _quiet(vehicle, table6)
        for _ in range(200):
            sim.handle(p.Maneuver(_index(table6, name), 0))
            sim.advance(0.01)
        assert check(sim), name


def test_accelerometer_reads_gravity_in_body_axes(vehicle, table6) -> None:
    roll, pitch = 20.0, -35.0
    sim = _quiet(vehicle, table6, start=(0, 0, 1, roll, pitch, 0))
    counts = sim.telemetry().accel  # held still: f = -g in body axes
    r, t = math.radians(roll), math.radians(pitch)
    expected = 200 * np.array([math.sin(t), -math.cos(t) * math.sin(r),
                               -math.cos(t) * math.cos(r)])
    assert np.abs(np.array(counts) - expected).max() <= 0.5
    est_roll, est_pitch = tilt_atan2(counts)
    assert est_roll == pytest.approx(roll, abs=0.5) and est_pitch == pytest.approx(pitch, abs=0.5)
    thesis_roll, thesis_pitch = tilt_thesis(counts)  # 0.45 x 200 sin(angle)
    assert thesis_pitch == pytest.approx(90 * math.sin(t), abs=0.3)


def test_tone_is_answered(vehicle, table6) -> None:
    sim = _quiet(vehicle, table6)
    sim.handle(p.Maneuver(_index(table6, "tone A4"), 0))
    assert sim.events[-1] == p.Event(2, 0, 440)


def test_estimator_follows_the_true_attitude(vehicle, table6) -> None:
    sim = VirtualVehicle(vehicle, table6)  # with bias and noise
    est = Estimator()
    for _ in range(100):  # held still: calibration
        sim.advance(0.01)
        est.update(sim.telemetry())
    assert est.calibrated and est.bias == pytest.approx(sim.sensors.gyro_bias, abs=0.1)
    # The single-axis gyro measures the body rate r, not the yaw rate psi' = (q sin(phi) +
    # r cos(phi)) / cos(theta): the thesis's integration equals the true yaw only while level.
    # So the estimate must equal the integral of the true r (wrapped), within the drift of the
    # residual bias.
    integral, yaw_errors, tilt_errors = 0.0, [], []
    plan = [("right motor forward", 300), (None, 300), ("pitch bow up", 150), (None, 300),
            ("roll to port", 150), (None, 400)]
    for name, steps in plan:
        for _ in range(steps):
            sim.handle(p.Maneuver(_index(table6, name) if name else p.NO_MANEUVER, 0))
            sim.advance(0.01)
            integral += math.degrees(sim.state[12]) * 0.01
            o = est.update(sim.telemetry())
            truth = sim.euler_deg
            yaw_errors.append((o.yaw - integral + 180) % 360 - 180)
            if name is None:
                tilt_errors.append(max(abs(o.roll - truth[0]), abs(o.pitch - truth[1])))
    assert abs(integral) > 20  # it did turn
    drift = abs(est.bias - sim.sensors.gyro_bias) * len(yaw_errors) * 0.01  # bias error x time
    assert np.abs(yaw_errors).max() < drift + 0.2
    assert np.median(tilt_errors) < 2.0  # tilt from gravity: exact at rest, off while swinging


def test_yaw_wraps_to_plus_minus_180() -> None:
    for rate, seconds, expected in [(5.0, 100, 140.0), (5.0, 38, -170.0), (-5.0, 40, 160.0),
                                    (-1.0, 3, -3.0)]:  # 500 -> 140, 190 -> -170, -200 -> 160
        est = Estimator(calibration_samples=1)
        est.update(p.Telemetry(0.0, (0, 0, -200), 0, 0, 0, (0,) * 6, 255, False))
        for k in range(1, seconds + 1):
            est.update(p.Telemetry(rate, (0, 0, -200), 0, k * 1000, 0, (0,) * 6, 255, False))
        assert est.yaw == pytest.approx(expected)
        assert -180.0 <= est.yaw < 180.0


# --- links, station, recording ---------------------------------------------------------------

async def _with_sim(sim, body):
    port = free_port()
    server = asyncio.ensure_future(serve(sim, "127.0.0.1", port))
    await asyncio.sleep(0.2)
    try:
        return await body(port)
    finally:
        server.cancel()


@pytest.mark.parametrize("scheme", ["tcp", "serial"])
def test_links_carry_commands_and_telemetry(vehicle, table6, scheme) -> None:
    sim = _quiet(vehicle, table6)

    async def body(port):
        url = (f"tcp://127.0.0.1:{port}" if scheme == "tcp"
               else f"serial://socket://127.0.0.1:{port}")
        link = open_link(url)
        await link.open()
        await link.send(p.Maneuver(_index(table6, "surge forward"), 5))
        kinds = set()
        for _ in range(50):
            kinds.add(type(await asyncio.wait_for(link.receive(), 2)))
        await link.close()
        return kinds

    kinds = asyncio.run(_with_sim(sim, body))
    assert p.Telemetry in kinds and p.Truth in kinds
    assert sim.powers[4:] == (-100, -100)


class _StallsOnce(VirtualVehicle):
    """A virtual vehicle whose first step holds the process up for 1 s, as a first compile
    of the dynamics does on a fresh machine."""

    def advance(self, dt: float) -> None:
        if self.clock == 0.0:
            time.sleep(1.0)
        super().advance(dt)


def test_a_stalled_vehicle_does_not_race_its_watchdog(vehicle, table6) -> None:
    """After a 1 s stall the simulation skips the missed ticks instead of running them back to
    back: the command sent as the link opens keeps the motors on over the next 25 ticks
    (0.25 s of vehicle time, half the 0.5 s watchdog). Racing through the 100 missed ticks,
    the watchdog fired (motors 0, 0) before the link had read them."""
    sim = _StallsOnce(vehicle, table6, sensors=SensorModel(gyro_noise=0.0, accel_noise=0.0))

    async def body(port):
        link = open_link(f"tcp://127.0.0.1:{port}")
        await link.open()
        await link.send(p.Maneuver(_index(table6, "surge forward"), 5))
        for _ in range(50):
            await asyncio.wait_for(link.receive(), 2)
        powers = sim.powers
        await link.close()
        return powers

    start = time.monotonic()
    powers = asyncio.run(_with_sim(sim, body))
    assert powers[4:] == (-100, -100)
    assert sim.clock < time.monotonic() - start - 0.5  # the 1 s stall was not run


def test_nxt_backend_against_a_fake_brick(vehicle, table6) -> None:
    import nxt.brick

    from geoauv.station.nxt_link import NxtLink

    sim = _quiet(vehicle, table6)
    fake = FakeBrick(sim)

    async def body():
        link = NxtLink("nxt://usb", vehicle, table6, brick=nxt.brick.Brick(fake))
        await link.open()
        await link.send(p.Maneuver(_index(table6, "dive with pitch and surge"), 9))
        applied = sim.powers
        await link.send(p.Maneuver(_index(table6, "tone G4"), 10))
        tele = None
        while not isinstance(tele, p.Telemetry):
            tele = await asyncio.wait_for(link.receive(), 2)
        await asyncio.sleep(0.7)  # no command: the station-side watchdog
        events = []
        while not link.incoming.empty():
            msg = link.incoming.get_nowait()
            if isinstance(msg, p.Event):
                events.append(msg.code)
        stopped = sim.powers
        await link.close()
        return applied, tele, events, stopped

    applied, tele, events, stopped = asyncio.run(body())
    # front verticals down through the multiplexer (255 steps), both XL forward on B and C
    assert applied == (-100, 0, 0, -100, -100, -100)
    assert fake.tones == [(392, 300)]
    assert tele.accel[2] == pytest.approx(-200, abs=1) and tele.battery_mv == 8123
    assert tele.gyro_deg_s == pytest.approx(round(sim.sensors.gyro_bias), abs=1)
    assert 1 in events and stopped == (0,) * 6


async def _until(predicate, timeout=5.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "timed out"
        await asyncio.sleep(0.02)


def _reconnection_lines(err: str, lost: str) -> int:
    """The station's log of one loss and recovery: each state change once, no flood; the
    number of attempts it took."""
    assert err.count(f": lost ({lost}") == 1, err
    assert err.count("reconnecting (every 0.25..2 s)") == 1, err
    assert err.count(": up (telemetry arriving)") == 2, err
    attempts = re.findall(r"reconnected after (\d+) attempt", err)
    assert len(attempts) == 1 and len(err.splitlines()) == 5, err
    return int(attempts[0])


def test_an_unplugged_brick_is_found_again(vehicle, table6, capsys) -> None:
    import nxt.brick

    from geoauv.station.nxt_link import NxtLink

    sim = _quiet(vehicle, table6)
    fake = FakeBrick(sim)
    link = NxtLink("nxt://usb", vehicle, table6, brick=nxt.brick.Brick(fake))
    station = Station(link, vehicle, table6)

    async def body():
        await link.open()
        pump = asyncio.ensure_future(station.pump())
        await _until(lambda: station.state["link"] == "up")
        await link.send(p.Maneuver(_index(table6, "dive"), 1))
        dived = sim.powers
        fake.unplugged = True  # the USB cable pulled
        await _until(lambda: station.state["link"] == "lost")
        await link.send(p.Maneuver(_index(table6, "dive"), 2))  # dropped, no error
        await asyncio.sleep(1.0)  # attempts at 0.25, 0.75 s fail
        kept = sim.powers
        fake.unplugged = False
        await _until(lambda: station.state["link"] == "up")
        await link.close()
        pump.cancel()
        return dived, kept

    dived, kept = asyncio.run(body())
    assert dived[:4] == (-100,) * 4
    assert kept == dived  # the brick has no watchdog of its own: unplugged, it keeps going
    assert sim.powers == (0,) * 6  # found again: its motors set to zero
    assert link.dropped == 1
    assert _reconnection_lines(capsys.readouterr().err, "the brick stopped answering") >= 2


def test_a_serial_port_that_vanishes_is_reopened(vehicle, table6, tmp_path, capsys) -> None:
    import os
    import tty

    name = tmp_path / "ttyXBee"  # a stable name, as /dev/ttyUSB0 is for a re-plugged adapter

    def plug() -> int:
        master, slave = os.openpty()
        tty.setraw(slave)
        name.unlink(missing_ok=True)
        name.symlink_to(os.ttyname(slave))
        os.close(slave)
        os.set_blocking(master, False)
        return master

    link = open_link(f"serial://{name}?baud=57600")
    station = Station(link, vehicle, table6)
    radio = {"fd": plug(), "seq": p.Sequencer()}
    received = p.FrameDecoder()

    async def vehicle_side():  # 100 Hz telemetry into the pty; the station's frames out
        k = 0
        while True:
            k += 1
            tele = p.Telemetry(0.0, (0, 0, -200), 12000, 10 * k, 0, (0,) * 6, 255, False)
            with contextlib.suppress(OSError):
                os.write(radio["fd"], radio["seq"].frame(tele))
                received.feed(os.read(radio["fd"], 4096))
            await asyncio.sleep(0.01)

    async def body():
        await link.open()
        feeder = asyncio.ensure_future(vehicle_side())
        pump = asyncio.ensure_future(station.pump())
        await _until(lambda: station.state["link"] == "up")
        os.close(radio["fd"])  # the adapter unplugged: the port fails, its name vanishes
        name.unlink()
        await _until(lambda: station.state["link"] == "lost")
        await link.send(p.Heartbeat(1))  # dropped, no error
        await asyncio.sleep(1.0)
        radio.update(fd=plug(), seq=p.Sequencer())  # plugged in again
        await _until(lambda: station.state["link"] == "up")
        frames = received.frames
        await link.send(p.Heartbeat(2))
        await _until(lambda: received.frames > frames)  # commands reach the vehicle again
        await link.close()
        feeder.cancel()
        pump.cancel()
        os.close(radio["fd"])

    asyncio.run(body())
    assert link.dropped == 1
    assert _reconnection_lines(capsys.readouterr().err, "the port failed") >= 2


def test_station_forwards_page_commands_and_guards_remote(vehicle, table6, tmp_path) -> None:
    sim = _quiet(vehicle, table6)

    async def body(port):
        recorder = Recorder(tmp_path / "s.mcap")
        station = Station(open_link(f"tcp://127.0.0.1:{port}"), vehicle, table6, recorder,
                          token="secret")
        urls = []
        task = asyncio.ensure_future(run_station(station, "127.0.0.1", 0, urls.append))
        while not urls:
            await asyncio.sleep(0.05)
        base = urls[0].split("?")[0]
        async with ClientSession() as http:
            async with http.get(base + "api/state") as r:
                denied = r.status
            async with http.ws_connect(base + "ws?token=secret") as ws:
                hello = json.loads((await ws.receive()).data)
                await asyncio.sleep(0.3)  # telemetry arriving: the link is up
                await ws.send_json({"type": "command", "maneuver": None})  # neutral, then
                await ws.send_json({"type": "arm"})  # ARM: motors run only when armed
                for _ in range(10):
                    await ws.send_json({"type": "command", "maneuver": _index(table6, "dive")})
                    await asyncio.sleep(0.05)
                await asyncio.sleep(0.7)  # the page goes quiet: the vehicle's watchdog
            async with http.get(base + "api/state?token=secret") as r:
                state = await r.json()
        task.cancel()
        await asyncio.sleep(0.1)
        return denied, hello, state

    denied, hello, state = asyncio.run(_with_sim(sim, body))
    assert denied == 403
    assert hello["map"]["maneuvers"][0]["buttons"] == ["L1"]
    assert state["link"]["state"] == "up" and state["link"]["bad"] == 0
    assert state["telemetry"]["watchdog"] and sim.state[2] > 1.0  # dived, then stopped
    topics = {t for t, _, _ in read_log(tmp_path / "s.mcap")}
    assert {"/command", "/telemetry", "/orientation", "/event", "/truth"} <= topics


def test_recording_survives_a_crash(tmp_path) -> None:
    rec = Recorder(tmp_path / "a.mcap")
    for k in range(30):
        rec.write("/event", {"code": 2, "name": "tone played", "value": k})
        time.sleep(0.05)  # 1.5 s: at least one flush after a second
    shutil.copy(tmp_path / "a.mcap", tmp_path / "crash.mcap")  # the file as a crash leaves it
    values = [d["value"] for _, _, d in read_log(tmp_path / "crash.mcap")]
    assert values == list(range(len(values))) and len(values) >= 20 - 1
    rec.close()
    assert len(list(read_log(tmp_path / "a.mcap"))) == 30
    (csv_file,) = export_csv(tmp_path / "a.mcap", tmp_path / "csv")
    lines = csv_file.read_text().splitlines()
    assert lines[0] == "time_s,wall_time,code,name,value" and len(lines) == 31
    (tmp_path / "file").write_text("")
    assert main(["log", "export", str(tmp_path / "a.mcap"), "--out", str(tmp_path / "file")]) == 2


def test_mission_fly_streams_a_plan(tmp_path, vehicle, table6, monkeypatch, capsys) -> None:
    """... and shows on a terminal what it does and how far (issue 22: progress)."""
    from tests.test_progress import Terminal

    screen = Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    monkeypatch.delenv("GEOAUV_QUIET", raising=False)
    mission = tmp_path / "short.toml"
    mission.write_text('[mission]\nname = "short heave"\nvehicle = "lauv"\n'
                       'reparameterization = "quintic"\n[start]\nposition_m = [0.0, 0.0, 1.0]\n'
                       'euler_deg = [0.0, 0.0, 0.0]\n[[segment]]\nname = "down"\n'
                       'motion = "heave"\namount = 0.1\nduration_s = 4.0\n')
    port, loop, _ = serve_vehicle(VirtualVehicle(vehicle, table6))
    out = tmp_path / "fly"
    try:
        assert main(["mission", "fly", str(mission), "--control", "open", "--link",
                     f"tcp://127.0.0.1:{port}", "--http", "127.0.0.1:0", "--out", str(out)]) == 0
    finally:
        stop_serving(loop)
    shown = screen.getvalue()
    for stage in ("planning", "connecting", "calibrating the gyro", "flying", "writing"):
        assert f"mission fly: {stage}" in shown, shown  # each stage, by name
    assert re.search(r"mission fly: flying[^\r]* [1-3] of 4 s", shown), shown  # how far
    assert "preparing the controller" not in shown  # open loop: none to prepare
    assert "flying short heave (4 s)" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples"] > 300 and not summary["stopped"]
    assert summary["max_position_error_m"] < 0.05  # 0.1 m heave, open loop, whole powers
    assert (out / "flight.png").stat().st_size > 20000
    assert any(t == "/command" for t, _, _ in read_log(out / "session.mcap"))


def test_a_flight_without_depth_sensor_or_truth_is_summarised(tmp_path, capsys) -> None:
    """The thesis's LAUV over its radio: no depth sensor (pressure 0) and no Truth frames.
    mission fly's summary has no depth and no position error (None), and its lines say n/a
    (they raised a TypeError after the flight, inside the output folder's staging: the
    flight's recording and summary were thrown away). The attitude error is the estimate's:
    roll, pitch, yaw 0.5, 0.2, 0.1 deg off a level plan, about sqrt(0.5^2 + 0.2^2 + 0.1^2)
    = 0.548 deg (small angles)."""
    import argparse
    import warnings

    from geoauv.commands.station_cmd import _print_flight
    from geoauv.station.fly import Schedule, compare

    t = np.arange(0.0, 2.0, 0.05)
    plan = Schedule(t, np.zeros((t.size, 6)), np.zeros((t.size, 3)),
                    np.tile([0.0, 0.0, 1.0], (t.size, 1)))
    samples = [{"t": x, "roll": 0.5, "pitch": 0.2, "yaw": 0.1, "depth": None, "truth": None}
               for x in t]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "All-NaN slice" on the terminal
        result = compare(plan, samples, tmp_path, "closed loop (LQR)")
    assert result["final_error"]["depth_m"] is None
    assert result["max_tracking_error"]["depth_m"] is None
    assert result["final_error"]["attitude_deg"] == pytest.approx(0.548, abs=1e-3)
    result.update(duration_s=1.95, stopped=False, stopped_why="", command_timing={})
    _print_flight(argparse.Namespace(out="o", control="lqr"), result)
    out = capsys.readouterr().out
    assert ("lqr control: final error position n/a, attitude 0.55 deg, depth n/a; max "
            "attitude 0.55 deg, depth n/a") in out


@pytest.mark.realtime
def test_a_station_that_stalls_beyond_the_watchdog_ends_the_flight() -> None:
    """The command loop stalled 0.7 s in its fourth step (a frozen process: SIGSTOP, a
    swap-out), beyond the vehicle's 0.5 s watchdog, which stopped the motors meanwhile: the
    flight ends there and says why, instead of resuming the plan where its clock is now on a
    vehicle that drifted (the telemetry buffered meanwhile can arrive first, and then looks
    fresh). Four commands written, none after the stall."""
    from types import SimpleNamespace

    from geoauv.station.fly import CommandLoop

    sent: list[tuple[int, ...]] = []
    station = SimpleNamespace(stopped=False,
                              send_powers_now=lambda powers, loop: sent.append(powers) or True)

    def step(k: int, now: float) -> tuple[int, ...]:
        if k == 3:
            time.sleep(0.7)
        return (k,) * 6

    timer = CommandLoop(station, steps=40)
    asyncio.run(timer.run(step))
    assert [s[0] for s in sent] == [0, 1, 2, 3]
    assert timer.stopped_why.startswith("no command for 0.7")
    assert "beyond the vehicle's 0.5 s watchdog" in timer.stopped_why


@pytest.mark.parametrize(("argv", "message"), [
    (["station", "--link", "ftp://x"], "expected tcp://HOST:PORT"),
    (["station", "--link", "tcp://127.0.0.1:1", "--http", "0.0.0.0:8000"], "--allow-remote"),
    (["log", "export", "nothing.mcap", "--out", "x"], "no such recording"),
    (["station", "--link", f"tcp://127.0.0.1:{free_port()}", "--http", "127.0.0.1:0"],
     "cannot connect"),
])
def test_station_errors_are_one_line(argv, message, capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    sessions = tmp_path / "runs" / "sessions"
    assert not sessions.exists() or not any(sessions.iterdir())  # no empty recording left


def test_replay_plays_a_recording_back(tmp_path, vehicle, table6) -> None:
    from geoauv.station.replay import ReplayLink

    rec = Recorder(tmp_path / "r.mcap")
    start = 1_000_000_000_000
    for k in range(20):  # 20 frames 10 ms apart: 5 still (calibration), then 10 deg/s
        rec.write("/telemetry", {"gyro_deg_s": 0.0 if k < 5 else 10.0, "accel": [0, 0, -200],
                                 "battery_mv": 1,
                                 "vehicle_ms": 10 * k, "echo_ms": 0, "powers": [0] * 6,
                                 "maneuver": 255, "watchdog": False}, start + k * 10_000_000)
    rec.close()

    async def body():
        # a first frame handled by another station loads the compiled kernels (about 0.35 s
        # when no earlier test did), which the pace below must not include
        warm = ReplayLink(tmp_path / "r.mcap", speed=1e6)
        await warm.open()
        Station(warm, vehicle, table6).handle_vehicle(await asyncio.wait_for(warm.receive(), 2))
        await warm.close()
        link = ReplayLink(tmp_path / "r.mcap", speed=4.0)
        station = Station(link, vehicle, table6)
        station.estimator.calibration_samples = 5
        clock = asyncio.get_running_loop().time()
        await link.open()
        for _ in range(20):
            station.handle_vehicle(await asyncio.wait_for(link.receive(), 2))
        return asyncio.get_running_loop().time() - clock, station

    elapsed, station = asyncio.run(body())
    assert elapsed == pytest.approx(0.19 / 4, abs=0.03)  # recorded pace, 4 x faster
    assert station.state["orientation"]["yaw"] == pytest.approx(10.0 * 15 * 0.01)


def test_commands_take_effect_at_their_arrival_instant(vehicle, table6) -> None:
    dive = p.Maneuver(_index(table6, "dive"), 0)
    speeds = []
    for at in (0.0, 0.005):
        sim = _quiet(vehicle, table6)
        sim.held = False
        sim.schedule(dive, at)
        sim.advance(0.01)
        speeds.append(sim.state[9])  # heave velocity: about (thrust - buoyancy) t / m3
    start = _quiet(vehicle, table6)
    start.held = False
    start.advance(0.01)  # no command: buoyancy alone
    pushed = [v - start.state[9] for v in speeds]
    assert pushed[1] == pytest.approx(0.5 * pushed[0], rel=0.05)


def test_page_port_in_use_is_one_line(vehicle, table6, tmp_path, capsys) -> None:
    sim = _quiet(vehicle, table6)

    async def body(port):
        with socket.socket() as busy:
            busy.bind(("127.0.0.1", 0))
            busy.listen()
            http = busy.getsockname()[1]
            return await asyncio.to_thread(main, [
                "station", "--link", f"tcp://127.0.0.1:{port}", "--http", f"127.0.0.1:{http}",
                "--record", str(tmp_path / "s.mcap")])

    assert asyncio.run(_with_sim(sim, body)) == 2
    err = capsys.readouterr().err
    assert "cannot serve the page" in err and err.count("\n") == 1
    assert not (tmp_path / "s.mcap").exists()


# --- a vehicle with eight thrusters (issue 27) ------------------------------------------------

def test_wide_frames_carry_eight_motors_and_the_lauv_frames_are_unchanged() -> None:
    """Six powers keep the 0x03 / 0x10 frames the brick reads (byte for byte the same as
    before: 6 x s8); any other count goes in 0x07 / 0x13 with the count before 16 slots."""
    six = p.encode(p.Powers((1, 2, 3, 4, 5, 6), 0x01020304), 0)
    assert six[2] == 0x03 and six[4] == 10 and six[5:11] == bytes((1, 2, 3, 4, 5, 6))
    eight = p.encode(p.Powers((1, -2, 3, -4, 5, -6, 7, -8), 0x01020304), 1)
    assert eight[2] == 0x07 and eight[4] == 1 + 16 + 4 and eight[5] == 8
    assert eight[6:14] == bytes(v & 0xFF for v in (1, -2, 3, -4, 5, -6, 7, -8))
    assert eight[14:22] == bytes(8)  # unused slots
    telemetry = p.Telemetry(1.5, (0, 0, -200), 12000, 5, 6, tuple(range(-4, 4)), 255, True, 7)
    frames = p.encode(p.Powers((0,) * 8, 0), 2) + p.encode(telemetry, 3)
    assert [m for _, m in p.FrameDecoder().feed(frames)] == [p.Powers((0,) * 8, 0), telemetry]
    with pytest.raises(ValueError, match="at most 16"):
        p.encode(p.Powers((0,) * 17, 0), 0)


def test_a_wide_frame_claiming_six_or_seventeen_motors_is_dropped() -> None:
    import binascii
    import struct

    for count in (6, 17):
        payload = struct.pack("<B16bI", count, *([0] * 16), 0)
        body = bytes((0x07, 0, len(payload))) + payload
        frame = p.SYNC + body + struct.pack("<H", binascii.crc_hqx(body, 0xFFFF))
        decoder = p.FrameDecoder()
        assert decoder.feed(frame) == [] and decoder.bad == 1


def test_the_virtual_bluerov2_takes_eight_powers_and_reports_them() -> None:
    from geoauv.vehicle import Vehicle

    rov = Vehicle.load("bluerov2-heavy")
    table = load_map(None, rov)
    assert table.path.endswith("maneuvers-bluerov2-heavy.toml")
    sim = _quiet(rov, table)
    powers = (-40, -40, 40, 40, 10, 10, 10, 10)  # surge forward, a little down

    async def body(port):
        link = open_link(f"tcp://127.0.0.1:{port}")
        await link.open()
        await link.send(p.Powers(powers, 5))
        seen = []
        for _ in range(60):
            msg = await asyncio.wait_for(link.receive(), 2)
            if isinstance(msg, p.Telemetry):
                seen.append(msg.powers)
        await link.close()
        return seen

    seen = asyncio.run(_with_sim(sim, body))
    assert seen[-1] == powers and all(len(s) == 8 for s in seen)
    assert sim.state[7] > 0  # it surges forward
    sim.handle(p.Maneuver([m.name for m in table.maneuvers].index("dive"), 6))
    assert sim.powers == (0, 0, 0, 0, 50, 50, 50, 50)


def test_the_virtual_link_delays_frames_and_jitters_commands(vehicle, table6) -> None:
    """vehicle-sim --latency 0.05: a frame made at vehicle time v (its vehicle_ms) reaches
    the station no earlier than v + 50 ms on the vehicle's clock (five 10 ms ticks late).
    --jitter: commands scheduled out of order still take effect in the order of their times."""
    from geoauv.station.headless import serve_vehicle, stop_serving
    from geoauv.station.virtual import LinkDelay, VirtualVehicle

    sim = VirtualVehicle(vehicle, table6)
    began = time.monotonic()  # the vehicle's clock starts as it serves, at most this late
    port, loop, _ = serve_vehicle(sim, delay=LinkDelay(0.05, 0.0, 0))
    late_ms: list[float] = []

    async def listen() -> None:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        decoder = p.FrameDecoder()
        while len(late_ms) < 20:
            data = await reader.read(4096)
            now_ms = 1000.0 * (time.monotonic() - began)
            late_ms.extend(now_ms - m.vehicle_ms for _, m in decoder.feed(data)
                           if isinstance(m, p.Telemetry))
        writer.close()

    try:
        asyncio.run(asyncio.wait_for(listen(), 10.0))
    finally:
        stop_serving(loop)
    assert min(late_ms) >= 50.0 - 1.0, late_ms  # 1 ms: the ms rounding of vehicle_ms

    order = VirtualVehicle(vehicle, table6)
    order.schedule(p.Powers((0, 0, 0, 0, 40, 0), 0), 0.004)
    order.schedule(p.Powers((0, 0, 0, 0, 20, 0), 0), 0.002)  # arrived later, acts earlier
    order.advance(0.003)
    assert tuple(order.powers)[4] == 20
    order.advance(0.003)
    assert tuple(order.powers)[4] == 40
