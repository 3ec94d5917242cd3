"""Issue 11's station points: who may use the page (Host, Origin, token), who may command the
virtual vehicle (one decoder per connection, one commander, commands that expire), files a
failed run must not touch, damaged recordings, malformed page messages."""

import asyncio
import json

import pytest
from aiohttp import ClientSession, CookieJar, WSServerHandshakeError

from geoauv.cli import main
from geoauv.station import protocol as p
from geoauv.station.headless import free_port
from geoauv.station.links import open_link
from geoauv.station.recording import Recorder
from geoauv.station.server import Station, run_station
from geoauv.station.virtual import Connections, SensorModel, VirtualVehicle, serve

pytestmark = pytest.mark.realtime  # make test runs these alone (pyproject.toml)


def _sim(vehicle, table6) -> VirtualVehicle:
    return VirtualVehicle(vehicle, table6, sensors=SensorModel(gyro_bias=0.0, gyro_noise=0.0,
                                                               accel_noise=0.0))


def _dive(table6) -> int:
    return [m.name for m in table6.maneuvers].index("dive")


async def _serving(sim, **kw):
    ports: list[int] = []
    task = asyncio.ensure_future(serve(sim, "127.0.0.1", 0, ports.append, **kw))
    while not ports:
        await asyncio.sleep(0.01)
    return task, ports[0]


# --- the page: Host, Origin, token ------------------------------------------------------------

def test_page_refuses_foreign_host_origin_and_missing_token(vehicle, table6, capsys) -> None:
    sim = _sim(vehicle, table6)

    async def body():
        server, port = await _serving(sim)
        station = Station(open_link(f"tcp://127.0.0.1:{port}"), vehicle, table6, token="s3cret-t")
        urls: list[str] = []
        task = asyncio.ensure_future(run_station(station, "127.0.0.1", 0, urls.append))
        while not urls:
            await asyncio.sleep(0.02)
        base = urls[0].split("?")[0]
        own = base.removeprefix("http://").partition("/")[0]  # host:port
        status = {}
        async with ClientSession(cookie_jar=CookieJar(unsafe=True)) as http:  # IP cookies
            async def get(name, path, **headers):
                async with http.get(base + path, headers=headers) as r:
                    status[name] = r.status
            await get("no token", "api/state")
            await get("wrong token", "api/state?token=guess")
            await get("token", "api/state?token=s3cret-t")
            await get("rebinding", "api/state?token=s3cret-t", Host=f"evil.example:{port}")
            await get("foreign origin", "api/state?token=s3cret-t",
                      Origin="http://evil.example")
            await get("own origin", "api/state?token=s3cret-t", Origin=f"http://{own}")
            await get("script without token", "static/station.js")
            await get("script, foreign host", "static/station.js", Host="evil.example")
            for name, url, headers in [
                    ("ws foreign origin", "ws?token=s3cret-t", {"Origin": "http://evil.example"}),
                    ("ws no token", "ws", {"Origin": f"http://{own}"})]:
                try:
                    async with http.ws_connect(base + url, headers=headers):
                        status[name] = 101
                except WSServerHandshakeError as exc:
                    status[name] = exc.status
            async with http.get(base + "?token=s3cret-t") as r:  # the printed URL: a cookie
                status["page"] = r.status
            await get("reload with the cookie", "api/state")
            async with http.ws_connect(base + "ws", headers={"Origin": f"http://{own}"}) as ws:
                hello = json.loads((await ws.receive()).data)
                await asyncio.sleep(0.3)
                await ws.send_json({"type": "command", "maneuver": None})  # neutral input,
                await ws.send_json({"type": "arm"})  # then ARM (issue 23)
                for bad in ("[1]", '"str"', '{"type":"tone","hz":Infinity}', "{", '{"type":1}',
                            '{"type":"command","maneuver":true}'):
                    await ws.send_str(bad)
                await ws.send_json({"type": "command", "maneuver": _dive(table6)})
                await asyncio.sleep(0.3)
                alive = not ws.closed
        task.cancel()
        server.cancel()
        await asyncio.gather(task, server, return_exceptions=True)
        return status, hello, alive, urls[0]

    status, hello, alive, url = asyncio.run(body())
    assert url.endswith("/?token=s3cret-t")
    assert status == {"no token": 403, "wrong token": 403, "token": 200, "rebinding": 403,
                      "foreign origin": 403, "own origin": 200, "script without token": 200,
                      "script, foreign host": 403, "ws foreign origin": 403, "ws no token": 403,
                      "page": 200, "reload with the cookie": 200}
    assert hello["type"] == "hello" and alive
    assert sim.maneuver == _dive(table6)  # the good message after six bad ones still works
    err = capsys.readouterr().err
    assert err.count("page message refused") == 6 and "Traceback" not in err
    assert "expected a JSON object, got list" in err and "Infinity is not a number" in err


def test_station_prints_a_token_url_even_locally(vehicle, table6) -> None:
    a = Station(None, vehicle, table6)
    b = Station(None, vehicle, table6)
    assert len(a.token) >= 20 and a.token != b.token


# --- the virtual vehicle: decoders, commander, expiry ------------------------------------------

def test_five_clients_with_split_frames_each_decoded(vehicle, table6) -> None:
    sim = _sim(vehicle, table6)
    received: list[p.Message] = []

    async def client(port: int, k: int, frames: int) -> None:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        seq = p.Sequencer()
        for n in range(frames):
            data = seq.frame(p.Heartbeat(1000 * k + n))
            writer.write(data[:4])  # every frame in two writes, cut inside the header
            await writer.drain()
            await asyncio.sleep(0.001)
            writer.write(data[4:])
            await writer.drain()
        await asyncio.sleep(0.2)
        writer.close()

    async def body():
        server, port = await _serving(sim, on_frame=lambda seq, msg: received.append(msg))
        await asyncio.gather(*(client(port, k, 400) for k in range(5)))
        server.cancel()
        await asyncio.gather(server, return_exceptions=True)

    asyncio.run(body())
    assert sorted(m.sent_ms for m in received) == sorted(1000 * k + n for k in range(5)
                                                         for n in range(400))


def test_a_second_clients_heartbeats_do_not_keep_a_maneuver_alive(vehicle, table6) -> None:
    sim = _sim(vehicle, table6)
    conns = Connections()

    async def body():
        server, port = await _serving(sim, connections=conns)
        _, pilot = await asyncio.open_connection("127.0.0.1", port)
        _, other = await asyncio.open_connection("127.0.0.1", port)
        ps, os_ = p.Sequencer(), p.Sequencer()
        pilot.write(ps.frame(p.Maneuver(_dive(table6), 1)))
        await asyncio.sleep(0.1)
        diving = sim.powers
        other.write(os_.frame(p.Maneuver(p.NO_MANEUVER, 2)))  # a watcher: ignored
        await asyncio.sleep(0.1)
        still = sim.powers
        pilot.close()  # the commanding client dies while diving
        stopped_after = None
        for k in range(20):  # the other keeps sending heartbeats, 10 a second
            other.write(os_.frame(p.Heartbeat(10 + k)))
            await asyncio.sleep(0.1)
            if stopped_after is None and not any(sim.powers):
                stopped_after = 0.1 * (k + 1)
        other.write(os_.frame(p.Claim(50)))  # an explicit take-over
        other.write(os_.frame(p.Maneuver(_dive(table6), 51)))
        await asyncio.sleep(0.1)
        taken = sim.powers
        other.close()
        server.cancel()
        await asyncio.gather(server, return_exceptions=True)
        return diving, still, stopped_after, taken

    diving, still, stopped_after, taken = asyncio.run(body())
    assert diving[:4] == (-100,) * 4 and still == diving
    assert conns.ignored >= 1
    assert stopped_after is not None and stopped_after <= 0.8  # expired 0.5 s after renewal
    assert taken[:4] == (-100,) * 4


def test_maneuver_expires_under_heartbeats_alone(vehicle, table6) -> None:
    sim = _sim(vehicle, table6)
    sim.handle(p.Maneuver(_dive(table6), 0))
    for k in range(100):  # heartbeats every 10 ms for 1 s: the link is alive
        sim.handle(p.Heartbeat(k))
        sim.advance(0.01)
        if k == 45:
            assert sim.powers[0] == -100  # 0.46 s: still running
    assert sim.powers == (0,) * 6 and not sim.watchdog
    assert [e.code for e in sim.events] == [4]


def test_vehicle_sim_beyond_loopback_needs_allow_remote(capsys) -> None:
    assert main(["vehicle-sim", "--listen", "0.0.0.0:0"]) == 2
    err = capsys.readouterr().err
    assert "--allow-remote" in err and err.count("\n") == 1


# --- files ---------------------------------------------------------------------------------------

def test_an_existing_recording_survives_a_failed_run(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    precious = tmp_path / "precious.mcap"
    precious.write_bytes(b"the only copy of yesterday's dive" * 100)
    before = precious.read_bytes()
    link = f"tcp://127.0.0.1:{free_port()}"  # nothing listens there
    args = ["station", "--link", link, "--http", "127.0.0.1:0", "--record", str(precious)]
    assert main(args) == 2
    assert "exists" in capsys.readouterr().err and precious.read_bytes() == before
    assert main([*args, "--force"]) == 2  # allowed to replace it, but the run fails
    assert "cannot connect" in capsys.readouterr().err
    assert precious.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["precious.mcap"]
    assert main(["station", "--link", link, "--http", "127.0.0.1:0"]) == 2
    assert not (tmp_path / "runs").exists()  # no empty runs/sessions/ left behind


def test_a_replacing_recording_takes_the_place_once_it_holds_data(tmp_path) -> None:
    target = tmp_path / "s.mcap"
    target.write_bytes(b"old")
    rec = Recorder(target, force=True)
    rec.write("/event", {"code": 2, "name": "tone played", "value": 1})
    assert target.read_bytes() == b"old"  # still the old file while recording
    rec.close()
    assert target.read_bytes()[:8] == b"\x89MCAP0\r\n"


def test_bad_link_port_is_one_line(capsys) -> None:
    assert main(["station", "--link", "tcp://127.0.0.1:99999", "--http", "127.0.0.1:0"]) == 2
    err = capsys.readouterr().err
    assert "port 1..65535" in err and err.count("\n") == 1


def test_damaged_recording_is_reported(tmp_path, capsys) -> None:
    log = tmp_path / "d.mcap"
    rec = Recorder(log)
    for k in range(6000):
        rec.write("/event", {"code": 2, "name": "tone played", "value": k}, 10**18 + k * 10**7)
        if k % 500 == 499:
            rec.flush()  # one chunk per 500 messages
    rec.close()
    data = bytearray(log.read_bytes())
    data[len(data) // 3] ^= 0xFF  # one flipped byte a third into the file
    log.write_bytes(bytes(data))
    out = tmp_path / "csv"
    assert main(["log", "export", str(log), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "recovered 5500 messages" in err and "damaged at bytes" in err  # one chunk lost
    assert "--salvage" in err and err.count("\n") == 1 and not out.exists()
    assert main(["log", "export", str(log), "--out", str(out), "--salvage"]) == 0
    rows = (out / "event.csv").read_text().splitlines()
    assert len(rows) == 1 + 5500 and rows[0].startswith("time_s,wall_time,code")
    assert rows[1].split(",")[1] == "2001-09-09T01:46:40.000000+00:00"  # 1e18 ns after 1970
    assert "recovered 5500 messages" in capsys.readouterr().err
    assert main(["replay", str(log), "--http", "127.0.0.1:0"]) == 2  # replay refuses it too
    err = capsys.readouterr().err
    assert "recovered 5500 messages" in err and err.count("\n") == 1
