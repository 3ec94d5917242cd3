"""A planned mission flown over a live link with the station serving its page (``geoauv
mission fly``): plan -> controller -> link -> calibrate -> fly -> compare, in the library so
that the command only parses, calls and prints (docs/architecture.md).

The command loop itself is :class:`geoauv.station.fly.CommandLoop` (its own monotonic clock,
apart from the event loop); the closed-loop laws are those of :mod:`geoauv.control.flight`.
"""

from __future__ import annotations

import asyncio
import gc
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from geoauv.errors import InputError
from geoauv.runner import Planned
from geoauv.station.server import Station

if TYPE_CHECKING:
    from geoauv.control.lqr import Weights
    from geoauv.vehicle import Vehicle

SWITCH_INTERVAL_S = 0.001
# What a flight reports to ``stage`` (geoauv.progress.stages), in order, after planning.
STAGES = ("planning", "preparing the controller", "connecting", "calibrating the gyro",
          "flying", "writing")
RATE_HZ = 20.0  # the link's command rate


def settle_memory() -> None:
    """Collect once and freeze what is alive (the plan, the controller, the libraries): the
    garbage collector's full passes then leave those ~200 000 objects alone. A full pass over
    them took 0.3 s on the shared 2-core machine, and longer beside busy processes: it stopped
    the event loop (telemetry, commands) for up to 2.3 s during a flight (issue 23). Threads
    hand the interpreter over every SWITCH_INTERVAL_S (Python's default: 5 ms), so that
    mission fly's command thread waits less for it."""
    gc.collect()
    gc.freeze()
    sys.setswitchinterval(SWITCH_INTERVAL_S)


@dataclass(frozen=True)
class Timing:
    """The link's timing as the closed loop knows it, with the meaning of ``mission run``'s
    options (control/flight.FlightSettings): ``latency_s``, the age of a telemetry frame
    when it arrives (the station adds the newest frame's age since its arrival, measured);
    ``jitter_s``, how much later than sent a command may take effect (the delay margin
    counts it); ``predict``, LQR acts on the error predicted over the delay
    (core/laws.predicted_error)."""

    latency_s: float = 0.0
    jitter_s: float = 0.0
    predict: bool = False


@dataclass(frozen=True)
class Law:
    """How LQR's closed loop is controlled over the link, with the meaning of ``mission
    run``'s options (control/flight.FlightSettings): ``identified``, the vehicle an
    identification found (the Kalman filter predicts with it; the disturbance observer
    keeps its responsiveness off the gyro's axis); ``margin_gains``, the attitude and rate
    scales the stiffest whose delay margin covers the latency and the jitter
    (control/flight.margin_tracker); ``learn_inertia``, the Kalman filter learns the roll
    and pitch responsiveness and drag shares from the tilt; ``weights``, the LQR's Bryson
    scales (None: the mission file's [control] table, else the defaults)."""

    identified: Vehicle | None = None
    margin_gains: bool = False
    learn_inertia: bool = False
    weights: Weights | None = None

    def given(self) -> bool:
        """Whether any of them is asked for (each is the closed loop's)."""
        return (self.identified is not None or self.margin_gains or self.learn_inertia
                or self.weights is not None)


@dataclass(frozen=True)
class Serving:
    """Where the station's page is served and how the flight talks to its user."""

    host: str
    port: int
    link: str  # the link's URL, for the messages
    stage: Callable[..., None] = lambda name, detail="": None  # progress (STAGES)
    say: Callable[[str], None] = print  # one line for the user (above a progress bar)


def described(control: str) -> str:
    """What is flown under ``control``, for the page, the figure and the summary."""
    if control == "open":
        return f"open loop (the planned NXT powers at {RATE_HZ:g} Hz)"
    return (f"closed loop ({control.upper()} on the onboard estimate, NXT powers at "
            f"{RATE_HZ:g} Hz)")


def fly_mission(planned: Planned, station: Station, control: str, folder: Path,
                serving: Serving, timing: Timing = Timing(), law: Law = Law()) -> dict:
    """Fly ``planned`` through ``station``'s link under ``control`` (open, lqr or pd) and
    write flight.csv and flight.png into ``folder`` (the station records session.mcap);
    returns the summary (errors against the plan, command timing, why it stopped, what the
    disturbance observer learnt).

    Refuses in one line, before any command, a vehicle that is not at the mission's start
    (depth, attitude), and an LQR latency beyond the plan's delay margin
    (control/flight.checked_tracker, as ``mission run``). ``law``: LQR's identified
    vehicle, gains from the margin (written to the summary, ``lqr_scales``), learnt inertia
    (written to the summary, ``learnt.filter``) and weights (:class:`Law`). The controller
    is prepared before
    the link is up (the gains and the schedule take seconds on a loaded machine) and warmed
    up (no compile during the flight).
    """
    from geoauv.station.fly import schedule

    mission = planned.mission
    plan = schedule(planned)
    flown = described(control)
    step = max(1, len(plan.t) // 400)
    station.show_mission(mission.name, [(s.name, s.duration) for s in mission.segments],
                         plan.plan_position[::step].round(4).tolist(), flown)
    if control == "open" and (timing.latency_s or timing.jitter_s or timing.predict
                              or law.given()):
        raise InputError("the latency, its predictor, an identified vehicle, the gains from "
                         "the margin, the learnt inertia and the LQR scales are the closed "
                         "loop's: expected control lqr (or pd, without predict, identified, "
                         "margin_gains, learn_inertia or lqr_scales)",
                         field="control", value=control,
                         mentions=("control", "predict", "identified", "margin_gains",
                                   "learn_inertia", "lqr_scales"))
    if law.margin_gains and not (timing.latency_s or timing.jitter_s):
        raise InputError("without latency or jitter: expected a delay to cover (without one "
                         "the stiffest scales, those given, are chosen: it changes nothing)",
                         field="margin_gains", value=True, mentions=("latency", "jitter"))
    if control == "pd" and law.weights is not None:
        raise InputError("the LQR scales weigh LQR's errors: expected control lqr",
                         field="lqr_scales", mentions=("control",),
                         value=",".join(f"{v:g}" for v in law.weights.scales().values()))
    closed = (None if control == "open"
              else _controller(planned, control, serving, timing, law))
    result: dict = {}
    try:
        settle_memory()
        asyncio.run(_serve(station, plan, closed, folder, serving, result, flown))
    except KeyboardInterrupt:
        serving.say("stopped: the vehicle's watchdog stops its motors within 0.5 s")
    finally:
        station.recorder.discard_if_empty()
    result.update(mission=mission.name, link=serving.link, stopped=station.stopped,
                  control=control, feedback="none" if control == "open" else "onboard",
                  rate_hz=RATE_HZ, latency_s=timing.latency_s, jitter_s=timing.jitter_s,
                  predict=timing.predict)
    if closed is not None and (learnt := closed[0].learnt()) is not None:
        result["learnt"] = learnt
    if law.margin_gains and closed is not None:
        result["lqr_scales"] = closed[0].settings.weights.scales()
    return result


def _controller(planned: Planned, control: str, serving: Serving, timing: Timing,
                law: Law = Law()) -> tuple:
    """(tracker, its command schedule) of the closed loop, on ``law``'s LQR scales (else the
    mission file's [control] table, else the defaults), its gains chosen from the delay
    margin with ``law.margin_gains``, the latency checked against that margin on the vehicle
    flown (control/flight.checked_tracker, as ``mission run``), warmed up."""
    from geoauv.control.flight import FlightSettings, checked_tracker, margin_scales_line
    from geoauv.control.lqr import Weights
    from geoauv.station.fly import closed_loop_schedule, warm_up

    serving.stage("preparing the controller")
    settings = FlightSettings(control=control, feedback="onboard", rate_hz=RATE_HZ,
                              weights=(law.weights or planned.mission.control_weights
                                       or Weights()),
                              quantize=True, latency_s=timing.latency_s,
                              jitter_s=timing.jitter_s, predict=timing.predict,
                              identified=law.identified, margin_gains=law.margin_gains,
                              learn_inertia=law.learn_inertia)
    tracker = checked_tracker(planned, settings, planned.vehicle)
    if law.margin_gains:
        serving.say(margin_scales_line(tracker.settings.weights.scales()))
    closed = closed_loop_schedule(tracker, planned)
    warm_up(tracker)
    return tracker, closed


async def _serve(station: Station, plan, closed, folder: Path, serving: Serving,
                 result: dict, flown: str) -> None:
    """Serve the page until the flight has ended (or STOP / Ctrl-C)."""
    from geoauv.station.server import run_station

    ready = asyncio.Event()

    async def flight() -> None:
        await ready.wait()
        serving.stage("connecting")
        following = asyncio.ensure_future(_follow(station, serving.stage))
        try:
            result.update(await _fly(station, plan, closed, folder, serving, flown))
        finally:
            following.cancel()

    def on_ready(url: str) -> None:
        name = station.mission_view()["name"]
        serving.say(f"flying {name} ({plan.t[-1]:.0f} s) over {serving.link}; page {url} "
                    "(STOP button); Ctrl-C stops too")
        ready.set()

    await run_station(station, serving.host, serving.port, on_ready,
                      until=asyncio.ensure_future(flight()), signals=True)


async def _follow(station: Station, stage: Callable[..., None]) -> None:
    """The terminal's progress follows the page's mission line."""
    while True:
        view = station.mission_view()
        if view["flying"]:
            stage("flying", f"{view['elapsed_s']:.0f} of {view['duration_s']:.0f} s")
        elif view["state"].startswith("calibrating"):
            stage("calibrating the gyro")
        await asyncio.sleep(0.5)


async def _fly(station: Station, plan, closed, folder: Path, serving: Serving,
               flown: str) -> dict:
    """Arm, check the start pose, stream or track the plan, compare: the summary's part."""
    from geoauv.station.fly import compare, start_mismatch, stream, track

    for _ in range(100):  # up to 5 s for the first telemetry, then armed
        if station.arm("mission fly") is None:
            break
        await asyncio.sleep(0.05)
    await asyncio.sleep(0.1)  # a few frames: the virtual vehicle's truth too
    off = start_mismatch(station, plan)
    if off:
        raise InputError(off, source=f"mission fly {station.mission_view()['name']}")
    if closed is None:
        flown_plan, (samples, timer) = plan, await stream(station, plan)
    else:
        flown_plan, samples, timer = await track(station, *closed)
    station.mission_finished()
    serving.stage("writing")
    out = compare(flown_plan, samples, folder, flown) if samples else {"samples": 0}
    return {**out, "command_timing": timer.timing(), "stopped_why": timer.stopped_why}
