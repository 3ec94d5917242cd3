"""Free-decay records cut out of a station recording (MCAP, geoauv.station.recording).

A yaw spin-down experiment flown through the station: the vehicle is held still, the
horizontal thrusters spin it up, the powers go to zero (the release) and the spin decays
under drag. Each ``--window T0,T1`` (s since the recording's first message, the ``time_s`` of
``geoauv station log export``) holds one such release. In the window, from the ``/telemetry``
samples (gyro in deg/s, commanded powers, vehicle clock in ms):

- the release instant is the first sample after the last one with any power non-zero;
- the still samples are those of the recording before its first non-zero power (the vehicle
  held, as the station's gyro calibration assumes): their mean is the gyro bias, their spread
  the gyro noise (the checks of decay.py use it). A later window cannot have its own: a
  spin-down decays as 1/(1 + c t) and is still turning when the next spin-up starts;
- t = 0 at the release, on the vehicle's clock (``vehicle_ms``, unwrapped), so station-side
  delays do not shift the samples.

The HiTechnic gyro of the LAUV measures the yaw rate only: a roll or pitch release cannot be
cut from such a recording (it would need a gyro on that axis) and is refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from geoauv.errors import DataFileError, InputError
from geoauv.identify.checks import noise_floor, time_step_check
from geoauv.identify.decay import MIN_SAMPLES, Record
from geoauv.station.recording import read_log

WRAP_MS = 2**32


def telemetry_series(path: str | Path) -> dict[str, np.ndarray]:
    """The recording's /telemetry as arrays: log time (s since the first message), vehicle
    time (s, unwrapped), gyro (deg/s), powers (n, motors) and accelerometer (n, 3) counts."""
    first, rows = None, []
    for topic, stamp, data in read_log(path):
        first = stamp if first is None else first
        if topic == "/telemetry":
            rows.append((stamp, data))
    if not rows:
        raise DataFileError(f"{path}: the recording holds no /telemetry messages")
    motors = len(rows[0][1]["powers"])  # read_log checked each message's fields and types
    for n, (_, d) in enumerate(rows, start=1):
        if len(d["powers"]) != motors:
            raise DataFileError(f"{path}: /telemetry message {n}: field 'powers' = "
                                f"{d['powers']}: expected {motors} powers, as in the first")
    log_time = np.array([(s - first) / 1e9 for s, _ in rows])
    ms = np.array([d["vehicle_ms"] for _, d in rows], dtype=np.int64)
    steps = np.diff(ms) % WRAP_MS
    vehicle = np.concatenate(([0], np.cumsum(steps))) / 1000.0
    return {"log_time": log_time, "time": vehicle,
            "gyro": np.array([float(d["gyro_deg_s"]) for _, d in rows]),
            "powers": np.array([d["powers"] for _, d in rows], dtype=float),
            "accel": np.array([d["accel"] for _, d in rows], dtype=float)}


def parse_window(text: str) -> tuple[float, float]:
    """``T0,T1`` in s, T0 < T1."""
    try:
        t0, t1 = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError("expected T0,T1 (two numbers, s)", field="window", value=text) from None
    if not (np.isfinite(t0) and np.isfinite(t1) and t0 < t1):
        raise InputError("expected T0 < T1 (s)", field="window", value=text)
    return t0, t1


def yaw_release(series: dict[str, np.ndarray], window: tuple[float, float], path: str
                ) -> Record:
    """The yaw spin-down record of one window (see the module's docstring)."""
    t0, t1 = window
    where = f"{path}: --window {t0:g},{t1:g}"
    end = float(series["log_time"][-1])
    if t0 < 0 or t1 > end + 1.0:  # a window beyond the recording is a typo, not a choice
        raise InputError(f"{where}: expected a window inside the recording, 0 to {end:.3g} s")
    inside = (series["log_time"] >= t0) & (series["log_time"] <= t1)
    if inside.sum() < 2 * MIN_SAMPLES:
        raise InputError(f"{where}: {int(inside.sum())} telemetry samples: expected at least "
                         f"{2 * MIN_SAMPLES} (the recording spans 0 to "
                         f"{series['log_time'][-1]:.3g} s)")
    time, gyro = series["time"][inside], series["gyro"][inside]
    active = np.flatnonzero(np.any(series["powers"][inside] != 0, axis=1))
    if active.size == 0:
        raise InputError(f"{where}: no commanded power in the window: a yaw spin-down needs "
                         "the thrusters to spin the vehicle up and stop (roll and pitch "
                         "releases need a gyro on that axis; the recording's measures yaw)")
    release = int(active[-1]) + 1
    if time.size - release < MIN_SAMPLES:
        raise InputError(f"{where}: the powers stop {time.size - release} sample(s) before the "
                         f"window ends: expected at least {MIN_SAMPLES} after the release")
    rate = np.radians(gyro)
    moving = np.flatnonzero(np.any(series["powers"] != 0, axis=1))
    held = np.radians(series["gyro"][:int(moving[0])])
    bias = float(np.mean(held)) if held.size else 0.0
    noise, source = float("nan"), "unknown"
    if held.size >= MIN_SAMPLES:
        noise = max(float(np.std(held, ddof=1)), noise_floor(rate))
        source = f"{held.size} still samples at the start of the recording"
    released = series["log_time"][inside][release]
    name = f"yaw ({Path(path).name} {t0:g}-{t1:g} s, release at {released:.3f} s)"
    return Record(name=name, axis=2, release_angle=0.0, time=time[release:] - time[release],
                  rate=rate[release:] - bias, bias=bias, noise=noise, noise_source=source,
                  time_check=time_step_check(time, name))


def records_from_log(path: str | Path, windows: list[tuple[float, float]]
                     ) -> tuple[Record, ...]:
    """One yaw release record per window of the recording."""
    series = telemetry_series(path)
    return tuple(yaw_release(series, w, str(path)) for w in windows)
