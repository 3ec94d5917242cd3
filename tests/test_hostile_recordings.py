"""Hostile recordings (issue 24): a crafted MCAP file cannot write elsewhere, hang, exhaust
memory or end in a traceback, through ``log export``, ``replay`` and ``identify decay
--from-log``.

Every file is made here, record by record, with the ``mcap`` library's own record classes
(a chunk can then declare any size and hold any compressed bytes). Each refusal is checked
for exit code 2, one line on stderr naming the file and what was wrong, and the output folder
unchanged.
"""

from __future__ import annotations

import json
import time
import tracemalloc
import zlib
from pathlib import Path

import lz4.frame
import pytest
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import (
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Schema,
)

from geoauv.cli import main
from geoauv.station.recording import Recorder, read_log

MAGIC = b"\x89MCAP0\r\n"
TELEMETRY = {"gyro_deg_s": 1.5, "accel": [0, 0, -200], "battery_mv": 12600, "vehicle_ms": 10,
             "echo_ms": 0, "powers": [0, 0, 0, 0, 0, 0], "maneuver": 255, "watchdog": False}


def _records(records) -> bytes:
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    return builder.end()


def mcap_file(path: Path, messages: list[tuple[str, bytes]], compression: str = "",
              declared: int | None = None, payload: bytes | None = None,
              index: bool = False) -> Path:
    """An MCAP file of one chunk holding ``messages`` (topic, JSON bytes), 10 ms apart;
    ``compression`` "zstd"/"lz4"; ``declared`` overrides the chunk's uncompressed size and
    ``payload`` its compressed bytes (a bomb); ``index`` adds a message index per channel
    (as the mcap writer does)."""
    topics = list(dict.fromkeys(t for t, _ in messages))
    inner = [Schema(id=1, name="s", encoding="jsonschema", data=b"{}")]
    inner += [Channel(id=k + 1, topic=t, message_encoding="json", schema_id=1, metadata={})
              for k, t in enumerate(topics)]
    offsets: dict[int, list[tuple[int, int]]] = {}
    body = _records(inner)
    for n, (topic, data) in enumerate(messages):
        channel = topics.index(topic) + 1
        stamp = 10**18 + n * 10**7
        offsets.setdefault(channel, []).append((stamp, len(body)))
        body += _records([Message(channel_id=channel, sequence=n, log_time=stamp,
                                  publish_time=stamp, data=data)])
    packed = {"": lambda b: b, "zstd": zstandard.compress,
              "lz4": lz4.frame.compress}[compression](body)
    chunk = Chunk(compression=compression, data=packed if payload is None else payload,
                  message_start_time=10**18, message_end_time=10**18 + 10**9,
                  uncompressed_crc=zlib.crc32(body) if payload is None else 0,
                  uncompressed_size=len(body) if declared is None else declared)
    tail = [MessageIndex(channel_id=c, records=r) for c, r in offsets.items()] if index else []
    path.write_bytes(MAGIC + _records([Header(profile="", library="test"), chunk, *tail,
                                       DataEnd(data_section_crc=0),
                                       Footer(summary_start=0, summary_offset_start=0,
                                              summary_crc=0)]) + MAGIC)
    return path


def telemetry(count: int = 40, **changes) -> list[tuple[str, bytes]]:
    return [("/telemetry", json.dumps({**TELEMETRY, "vehicle_ms": 10 * (k + 1), **changes}
                                      ).encode()) for k in range(count)]


def one_line(capsys, *pieces: str) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for piece in pieces:
        assert piece in err, (piece, err)
    return err


READERS = {  # the three commands that read a recording, each given LOG and an --out
    "log export": lambda log, out: ["log", "export", str(log), "--out", str(out)],
    "replay": lambda log, out: ["replay", str(log), "--http", "127.0.0.1:0"],
    "identify decay": lambda log, out: ["identify", "decay", "--from-log", str(log),
                                        "--window", "0,0.3", "--plot", str(out)],
}


# -- 1. names are the program's ---------------------------------------------------------
def test_topic_names_never_become_file_names(tmp_path, capsys) -> None:
    log = mcap_file(tmp_path / "a.mcap", [*telemetry(3), ("/../../x", b'{"a": 1}'),
                                          ("/event/../../../y", b'{"code": 1}')])
    out = tmp_path / "deep" / "er" / "out"
    assert main(["log", "export", str(log), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["telemetry.csv"]
    assert not list(tmp_path.rglob("x.csv")) and not list(tmp_path.rglob("y.csv"))
    assert not list(tmp_path.rglob("*.csv"))[1:]  # telemetry.csv is the only CSV anywhere
    err = capsys.readouterr().err
    assert "skipped 2 messages on 2 topic(s)" in err


def test_a_failed_export_leaves_the_users_files(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "telemetry.csv").write_text("the user's own table\n")
    (out / "notes.txt").write_text("mine\n")
    bad = telemetry(5) + [("/telemetry", b'{"gyro_deg_s": 1}')]  # the last one is short
    log = mcap_file(tmp_path / "a.mcap", bad)
    assert main(["log", "export", str(log), "--out", str(out)]) == 2
    one_line(capsys, "a.mcap", "message 6", "missing field 'accel'")
    assert (out / "telemetry.csv").read_text() == "the user's own table\n"
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "telemetry.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap", "out"]  # no stage left


# -- 2. bounded decompression -----------------------------------------------------------
def _bombs(tmp_path: Path) -> dict[str, Path]:
    zeros = bytes(200 * 2**20)  # 200 MiB of zeros: about 6 kB in zstd, 800 kB in lz4
    body = telemetry(1)
    return {
        "zstd declares 200 MiB": mcap_file(tmp_path / "zd.mcap", body, "zstd",
                                           declared=len(zeros),
                                           payload=zstandard.compress(zeros)),
        "zstd lies": mcap_file(tmp_path / "zl.mcap", body, "zstd", declared=1000,
                               payload=zstandard.ZstdCompressor(write_content_size=False)
                               .compress(zeros)),
        "lz4 lies": mcap_file(tmp_path / "ll.mcap", body, "lz4", declared=1000,
                              payload=lz4.frame.compress(zeros)),
    }


@pytest.mark.parametrize("command", sorted(READERS))
def test_compression_bombs_are_refused_at_once(tmp_path, capsys, command) -> None:
    main(READERS[command](mcap_file(tmp_path / "warm.mcap", telemetry(2)), tmp_path / "w"))
    for kind, log in _bombs(tmp_path).items():  # the imports done, the bombs timed
        capsys.readouterr()
        out = tmp_path / f"out-{log.stem}"
        tracemalloc.start()
        start = time.process_time()  # CPU time: the machine's load does not inflate it
        assert main(READERS[command](log, out)) == 2, kind
        elapsed = time.process_time() - start
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        err = one_line(capsys, log.name, "expected chunks of at most 32 MiB decompressed",
                       "GEOAUV_MAX_CHUNK_MB")
        assert ("declares" in err) == (kind == "zstd declares 200 MiB"), err
        # memory is the bound asserted (CPU-independent); the time is measured in
        # benchmarks/bench_hostile.py (0.001-0.2 s), here only "no hang" (the bombs took 75 s)
        assert peak < 100 * 2**20 and elapsed < 10.0, (kind, elapsed, peak)
        assert not out.exists()


def test_the_ceiling_is_configurable(tmp_path, capsys, monkeypatch) -> None:
    log = mcap_file(tmp_path / "z.mcap", telemetry(200), "zstd")  # about 40 kB decompressed
    assert len(list(read_log(log))) == 200
    monkeypatch.setenv("GEOAUV_MAX_CHUNK_MB", "0.01")  # below 1 MiB: a bad setting
    assert main(["log", "export", str(log), "--out", str(tmp_path / "o")]) == 2
    one_line(capsys, "GEOAUV_MAX_CHUNK_MB='0.01'", "expected a number of MiB in [1, 4096]")
    monkeypatch.setenv("GEOAUV_MAX_CHUNK_MB", "1")
    assert main(["log", "export", str(log), "--out", str(tmp_path / "o")]) == 0
    big = mcap_file(tmp_path / "big.mcap", telemetry(8000), "lz4")  # about 1.6 MB
    assert main(["log", "export", str(big), "--out", str(tmp_path / "o2")]) == 2
    one_line(capsys, "big.mcap", "at most 1 MiB decompressed")


# -- 3. odd content: one line naming the message, the field, the value ---------------------
ODD = [  # (what, messages, pieces of the line)
    ("missing field", telemetry(30) + [("/telemetry", json.dumps(
        {k: v for k, v in TELEMETRY.items() if k != "vehicle_ms"}).encode())],
     ["message 31", "/telemetry", "missing field 'vehicle_ms'", "expected an integer"]),
    ("NaN", telemetry(30, gyro_deg_s="NaN"), ["message 1", "gyro_deg_s", "'NaN'"]),
    ("JSON NaN", [("/telemetry", json.dumps(TELEMETRY).replace("1.5", "NaN").encode())],
     ["message 1", "NaN is not a finite number"]),
    ("JSON inf by size", [("/telemetry", json.dumps(TELEMETRY).replace("1.5", "1e999")
                           .encode())], ["message 1", "gyro_deg_s", "inf",
                                         "expected a finite number"]),
    ("short list", telemetry(30, accel=[0, 0]),
     ["field 'accel' = [0, 0]", "expected a list of 3 items, each an integer in [-32768, 32767]"]),
    ("huge vehicle clock", telemetry(30, vehicle_ms=10**30),
     ["field 'vehicle_ms' = 1000000000000000000000000000000",
      "expected an integer in [0, 4294967295]"]),
    ("wrong type", telemetry(30, watchdog="yes"), ["field 'watchdog' = 'yes'",
                                                   "expected true or false"]),
    ("not an object", [("/telemetry", b"[1, 2, 3]")], ["message 1", "[1, 2, 3]",
                                                       "expected a JSON object"]),
    ("a number", [("/event", b"7")], ["message 1", "7", "expected a JSON object"]),
    ("deep nesting", [("/telemetry", b"[" * 100000 + b"]" * 100000)],
     ["message 1", "nested deeper than 16 levels"]),
    ("not UTF-8", [("/telemetry", b'{"gyro_deg_s": "\xff"}')], ["message 1",
                                                                 "not valid JSON"]),
]


@pytest.mark.parametrize("what,messages,pieces", ODD, ids=[c[0] for c in ODD])
@pytest.mark.parametrize("command", sorted(READERS))
def test_odd_messages_are_one_line(tmp_path, capsys, command, what, messages, pieces) -> None:
    log = mcap_file(tmp_path / "odd.mcap", messages)
    out = tmp_path / "out"
    start = time.perf_counter()
    assert main(READERS[command](log, out)) == 2
    assert time.perf_counter() - start < 10.0  # no hang (replay used to wait forever)
    one_line(capsys, "odd.mcap", *pieces)
    assert not out.exists()


def test_ragged_powers_are_one_line_in_identify(tmp_path, capsys) -> None:
    messages = telemetry(30) + telemetry(1, powers=[0, 0, 0])
    log = mcap_file(tmp_path / "r.mcap", messages)
    assert main(READERS["identify decay"](log, tmp_path / "o")) == 2
    one_line(capsys, "r.mcap", "message 31", "'powers' = [0, 0, 0]", "expected 6 powers")


# -- 6. a damaged message index is reported ----------------------------------------------
def test_a_damaged_message_index_is_reported(tmp_path, capsys) -> None:
    good = mcap_file(tmp_path / "good.mcap", telemetry(50), index=True)
    assert len(list(read_log(good))) == 50  # a true index passes
    data = bytearray(good.read_bytes())
    stamp = (10**18 + 7 * 10**7).to_bytes(8, "little")  # the 8th message's entry
    at = data.rindex(stamp)  # in the index, after the chunk
    data[at + 8] ^= 0x01  # its offset now points into the middle of a record
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    assert main(["log", "export", str(bad), "--out", str(tmp_path / "o")]) == 2
    one_line(capsys, "bad.mcap", "(message index)", "recovered 50 messages", "--salvage")
    assert main(["log", "export", str(bad), "--out", str(tmp_path / "o"), "--salvage"]) == 0
    assert len((tmp_path / "o" / "telemetry.csv").read_text().splitlines()) == 51


def test_a_geoauv_recording_reads_back_unchanged(tmp_path) -> None:
    """The schema checks accept what the station writes (every topic, the written types)."""
    rec = Recorder(tmp_path / "s.mcap")
    rec.write("/telemetry", {**TELEMETRY, "pressure_pa": 101325})
    rec.write("/orientation", {"roll": 0.1, "pitch": -0.2, "yaw": 3.0, "roll_thesis": 0.0,
                               "pitch_thesis": 0.0, "calibrated": True, "gyro_bias": 0.01,
                               "depth": None})
    rec.write("/truth", {"x": 0, "y": 0, "z": 1.0, "roll": 0, "pitch": 0, "yaw": 0})
    rec.write("/command", {"kind": "tone", "tone_hz": 440.0, "sent_ms": 5})
    rec.write("/event", {"code": 2, "name": "tone played", "value": 0})
    rec.write("/link", {"state": "up", "rate_hz": 100, "frames": 5, "bad": 0, "lost": 0,
                        "round_trip_ms": None, "round_trip_p95_ms": None})
    rec.close()
    assert [t for t, _, _ in read_log(tmp_path / "s.mcap")] == [
        "/telemetry", "/orientation", "/truth", "/command", "/event", "/link"]


def test_escape_codes_in_a_topic_are_not_printed_raw(tmp_path, capsys) -> None:
    log = mcap_file(tmp_path / "e.mcap", [*telemetry(2), ("/\x1b[2J\x1b]0;owned\x07", b"{}")])
    assert main(["log", "export", str(log), "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "\x1b" not in err and "\x07" not in err and "\\x1b[2J" in err
