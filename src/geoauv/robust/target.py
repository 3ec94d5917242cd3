"""Planning to a success target: the fastest plan whose Monte Carlo success reaches P.

A *candidate* is one time scaling of a route: every motion's time-optimal profile keeping a
share F of every thrust limit free (:func:`geoauv.topp.time_optimal`, the planner's
``--thrust-margin``), and, beyond the largest margin the attitudes on the way allow, that
plan stretched by a factor s (a profile in u = t/T stays inside the limits when slowed:
sigma = A w - P is feasible at w = 0 and at the shortest w, docs/planner.md). Candidates are
ordered by duration. A mission keeps its geometry (start and twists); ``geoauv plan`` lets
the planner choose the fastest route at each margin.

Each candidate is flown on the samples 0, 1, ... of the uncertainty file (the same truths for
every candidate: common random numbers) by :func:`geoauv.robust.montecarlo.run`, in looks of
25, 50, 100, ... flights up to ``samples``; after each look the 95 % Wilson score interval of
the success rate decides: *reached* once its lower end is >= P, *missed* once its upper end
is < P (or, at the last look, its lower end is still < P). The search evaluates the slowest
candidate, then bisects the ordered list for the first one reached (the success is taken as
growing with the duration; every evaluation is reported, so a non-monotone answer shows in
the figure).

Success (:class:`SuccessRule`): final error within the flight tolerance (default 5 cm,
2 deg), the tracking error on the way within 10 cm and 5 deg (so no capsizing), and no
surface breach.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geoauv.allocation import Allocator
from geoauv.errors import PlanError
from geoauv.feasibility import margin_left, shortest_duration
from geoauv.jsontext import write_json
from geoauv.mission import Mission, load_mission
from geoauv.motion import Plan
from geoauv.output import OutputFolder
from geoauv.planner import DURATION_PAD
from geoauv.robust.cluster import DaskOptions
from geoauv.robust.montecarlo import CHUNK, Job, Row, context, run, truth_of
from geoauv.topp import time_optimal
from geoauv.vehicle import Vehicle

Z95 = 1.959963984540054  # two-sided 95 %: the standard normal's 0.975 quantile
FIRST_LOOK = 25  # flights before the first decision (one chunk)
MARGIN_STEP = 0.05  # the margins tried: 0, 0.05, 0.10, ... while the attitudes can be held
STRETCHES = (1.25, 1.5, 2.0, 3.0, 4.0)  # beyond the largest margin: that plan slowed down


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a success rate (``successes`` of ``n``), two-sided with
    the normal quantile ``z`` (1.96: 95 %): centre (p + z^2/2n) / (1 + z^2/n), half width
    z / (1 + z^2/n) sqrt(p (1 - p) / n + z^2 / 4n^2)."""
    if n <= 0:
        return 0.0, 1.0
    p, z2 = successes / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact ends, no round-off
    return low, 1.0 if successes == n else min(1.0, centre + half)


def decide(successes: int, n: int, target: float, last: bool) -> str | None:
    """The sequential rule: "reached" when the Wilson lower end is >= ``target``, "missed"
    when the upper end is below it, or at the ``last`` look when the lower end is still
    below; None: look again."""
    low, high = wilson(successes, n)
    if low >= target:
        return "reached"
    if high < target or last:
        return "missed"
    return None


def looks(samples: int, first: int = FIRST_LOOK) -> list[int]:
    """Flights flown before each decision: 25, 50, 100, ... doubling, the last ``samples``."""
    out, n = [], min(first, samples)
    while n < samples:
        out.append(n)
        n *= 2
    return out + [samples]


@dataclass(frozen=True)
class SuccessRule:
    """A flight counts as a success when its final error is within ``final`` (m, deg), its
    largest tracking error within ``on_the_way`` (m, deg) and it did not reach the surface."""

    final: tuple[float, float] = (0.05, 2.0)
    on_the_way: tuple[float, float] = (0.10, 5.0)

    def __call__(self, outcome: dict[str, float]) -> bool:
        return bool(outcome["final_position_m"] <= self.final[0]
                    and outcome["final_attitude_deg"] <= self.final[1]
                    and outcome["max_position_m"] <= self.on_the_way[0]
                    and outcome["max_attitude_deg"] <= self.on_the_way[1]
                    and not outcome.get("surfaced", 0.0))

    def text(self) -> str:
        return (f"final error <= {self.final[0]:g} m and {self.final[1]:g} deg, tracking error "
                f"on the way <= {self.on_the_way[0]:g} m and {self.on_the_way[1]:g} deg (no "
                "capsizing), no surface breach")


@dataclass(frozen=True)
class Candidate:
    """One time scaling: time-optimal profiles at thrust margin ``margin``, durations times
    ``stretch``; ``mission`` is the plan as a mission."""

    margin: float
    stretch: float
    mission: Mission

    @property
    def duration(self) -> float:
        return self.mission.duration

    @property
    def label(self) -> str:
        return f"margin {self.margin:g}" + (f" x{self.stretch:g}" if self.stretch != 1 else "")


@dataclass
class Evaluation:
    """A candidate's flights so far: successes of ``samples``, and the decision."""

    candidate: Candidate
    successes: int = 0
    samples: int = 0
    decision: str | None = None
    rows: list[Row] = field(default_factory=list, repr=False)

    @property
    def rate(self) -> float:
        return self.successes / self.samples if self.samples else 0.0

    @property
    def interval(self) -> tuple[float, float]:
        return wilson(self.successes, self.samples)


def margin_candidates(build: Callable[[float], Mission | None],
                      stretches: tuple[float, ...] = STRETCHES) -> list[Candidate]:
    """Candidates of increasing duration: ``build(F)`` for F = 0, 0.05, ... until it returns
    None (no speed keeps that margin), then the last plan built stretched by ``stretches``."""
    out: list[Candidate] = []
    for k in range(int(round(1 / MARGIN_STEP))):
        mission = build(k * MARGIN_STEP)
        if mission is None:
            break
        out.append(Candidate(k * MARGIN_STEP, 1.0, mission))
    if not out:
        return out
    last = out[-1]
    out += [Candidate(last.margin, s, stretched(last.mission, s)) for s in stretches]
    return out


def time_optimal_mission(mission: Mission, vehicle: Vehicle, margin: float) -> Mission | None:
    """The mission's motions (same start and twists) on their time-optimal profiles keeping
    ``margin`` of every limit free; None when some motion cannot keep it at any speed."""
    allocator = Allocator(vehicle)
    segments = []
    for seg, motion in zip(mission.segments, mission.plan().motions, strict=True):
        best = time_optimal(vehicle, motion, margin, allocator=allocator)
        if best is None:
            return None
        segments.append(dataclasses.replace(seg, profile=best[0],
                                            duration=best[1] * DURATION_PAD))
    return dataclasses.replace(mission, segments=tuple(segments))


def stretched(mission: Mission, factor: float) -> Mission:
    """The mission with every duration times ``factor`` (profiles unchanged)."""
    return dataclasses.replace(mission, segments=tuple(
        dataclasses.replace(s, duration=s.duration * factor) for s in mission.segments))


def nominal_margin(vehicle: Vehicle, plan: Plan) -> float:
    """The share of the limits a plan leaves free at its tightest moment (best allocation)."""
    return float(min(margin_left(vehicle, plan)))


@dataclass
class Search:
    """Everything one search needs: the job every candidate is flown as (its ``mission`` is
    replaced by each candidate's file), the target, the rule and how to run the flights."""

    job: Job
    target: float
    rule: SuccessRule
    samples: int
    workers: int = 1
    dask: str | DaskOptions | None = None
    folder: Path = Path(".")  # candidate mission files go here (run_target: a temporary one)
    progress: Callable[[int, str], None] | None = None
    evaluations: list[Evaluation] = field(default_factory=list)

    def evaluate(self, candidate: Candidate) -> Evaluation:
        """Fly ``candidate`` look by look until the sequential rule decides."""
        path = self.folder / f"candidate-{len(self.evaluations) + 1}.toml"
        path.write_text(candidate.mission.to_toml())
        job = dataclasses.replace(self.job, mission=str(path))
        ctx = context(job)  # planned and checked here; the local workers fork with it
        truth_of(job, 0)
        ctx.tracker(job.options)
        ev = Evaluation(candidate)
        self.evaluations.append(ev)
        schedule = looks(self.samples)

        def tick(n: int) -> None:
            if self.progress:
                self.progress(n, candidate.label)

        for k, n in enumerate(schedule):
            count = n - ev.samples  # in chunks that keep every worker busy
            chunk = max(1, min(CHUNK, math.ceil(count / (2 * self.workers))))
            ev.rows += run(job, count, self.workers, self.dask, tick, chunk=chunk,
                           first=ev.samples)
            ev.samples = n
            ev.successes = sum(self.rule(r.outcome) for r in ev.rows)
            ev.decision = decide(ev.successes, n, self.target, k == len(schedule) - 1)
            if ev.decision:
                break
        return ev

    def fastest(self, candidates: list[Candidate]) -> Evaluation | None:
        """The first candidate (of increasing duration) that reaches the target: the
        slowest is flown first (if it misses, the fastest too, in case speed helps); then
        bisection between the last missed and the first reached."""
        if not candidates:
            return None
        slow = self.evaluate(candidates[-1])
        if slow.decision != "reached":
            if len(candidates) > 1:
                fast = self.evaluate(candidates[0])
                if fast.decision == "reached":
                    return fast
            return None
        lo, hi, best = -1, len(candidates) - 1, slow
        while hi - lo > 1:
            mid = (lo + hi) // 2
            ev = self.evaluate(candidates[mid])
            if ev.decision == "reached":
                hi, best = mid, ev
            else:
                lo = mid
        return best

    @property
    def flights(self) -> int:
        return sum(e.samples for e in self.evaluations)

    def highest(self) -> Evaluation:
        """The evaluation with the highest Wilson lower end (the best answer, if missed)."""
        return max(self.evaluations, key=lambda e: (e.interval[0], e.rate))


class TargetMissed(PlanError):
    """The success target is not reached by any candidate (exit code 2)."""


def diagnosis(search: Search, best: Evaluation) -> str:
    """Why the failures of ``best`` failed: how many cannot hold the plan's rest attitudes
    with their own thrust (efficiency times the lesser of their and the model's limit) at any
    speed, how many left the 5 deg band (or capsized), surfaced, or ended off the goal."""
    job = dataclasses.replace(search.job, mission=_path_of(search, best))
    planned = context(job).planned
    rests = [m.start[:3, :3] for m in planned.plan.motions] + [planned.plan.motions[-1].end[:3,
                                                                                          :3]]
    failed = [r for r in best.rows if not search.rule(r.outcome)]
    if not failed:
        return "no failures"
    weak = sum(not holds_all(truth_of(job, r.index).vehicle, planned.vehicle, rests)
               for r in failed)
    tilted = sum(r.outcome["max_attitude_deg"] > search.rule.on_the_way[1] for r in failed)
    surfaced = sum(bool(r.outcome.get("surfaced", 0.0)) for r in failed)
    pos, att = search.rule.final
    ended = sum(r.outcome["final_position_m"] > pos or r.outcome["final_attitude_deg"] > att
                for r in failed)
    return (f"of its {len(failed)} failures {weak} cannot hold the plan's attitudes at rest "
            f"with their own thrust (at any speed), {tilted} turned beyond "
            f"{search.rule.on_the_way[1]:g} deg on the way, {surfaced} reached the surface, "
            f"{ended} ended beyond {pos:g} m or {att:g} deg")


def _path_of(search: Search, ev: Evaluation) -> str:
    return str(search.folder / f"candidate-{search.evaluations.index(ev) + 1}.toml")


def delivered_box(truth: Vehicle, model: Vehicle) -> Vehicle:
    """The truth with the thrust it can deliver as its limits: efficiency times the lesser of
    its own and the model's limit (the controller never commands beyond the model's), and
    efficiency 1 (docs/robust.md, "The truth's actuators")."""
    thrusters = []
    for t, m in zip(truth.thrusters, model.thrusters, strict=True):
        motor = dataclasses.replace(
            t.motor, max_thrust=t.efficiency * min(t.motor.max_thrust, m.motor.max_thrust),
            min_thrust=t.efficiency * max(t.motor.min_thrust, m.motor.min_thrust))
        thrusters.append(dataclasses.replace(t, motor=motor, efficiency=1.0))
    return dataclasses.replace(truth, thrusters=tuple(thrusters))


def holds_all(truth: Vehicle, model: Vehicle, rotations: list[np.ndarray]) -> bool:
    """Can the truth's delivered thrust hold each attitude (rotation matrix) at rest?"""
    from geoauv.dynamics import restoring_force

    box = delivered_box(truth, model)
    allocator = Allocator(box)
    return all(float(allocator.load(-restoring_force(box, r))) <= 1.0 for r in rotations)


def needed_stretch(truth: Vehicle, model: Vehicle, plan: Plan) -> float:
    """The least factor the plan's durations must be stretched by for the truth to fly it
    inside the thrust it delivers, with the best allocation (the exact time scaling of
    :func:`geoauv.feasibility.shortest_duration` on the truth's own dynamics and delivered
    limits, motion by motion); inf when some attitude on the way cannot be held at all."""
    box = delivered_box(truth, model)
    allocator = Allocator(box)
    worst = 0.0
    for motion in plan.motions:
        shortest = shortest_duration(box, motion, allocator=allocator)
        if shortest is None:
            return math.inf
        worst = max(worst, shortest / motion.duration)
    return worst


def scaling_bound(job: Job, samples: int, share: float = 0.05) -> dict:
    """The slowest time scaling the weakest ``share`` of the sampled vehicles need:
    :func:`needed_stretch` of the job's plan for samples 0 .. samples - 1, its
    (1 - share) quantile (numpy's linear percentile; inf when more than ``share`` cannot
    hold an attitude at any speed) and the duration it gives."""
    planned = context(job).planned
    need = np.array([needed_stretch(truth_of(job, i).vehicle, planned.vehicle, planned.plan)
                     for i in range(samples)])
    finite = np.isfinite(need)
    q = float(np.quantile(np.where(finite, need, np.inf), 1.0 - share, method="higher"))
    return {"samples": samples, "share": share, "stretch": q,
            "duration_s": q * planned.plan.duration if math.isfinite(q) else math.inf,
            "cannot_hold_share": float(1.0 - finite.mean()),
            "plan_duration_s": planned.plan.duration}


def load_plan_mission(ref: str) -> Mission:
    """A mission (built-in or file) with its vehicle reference made absolute, so that the
    candidate files written elsewhere still find it."""
    mission = load_mission(ref)
    if mission.path and mission.vehicle.endswith(".toml"):
        path = (Path(mission.path).parent / mission.vehicle).resolve()
        mission = dataclasses.replace(mission, vehicle=str(path))
    return mission


def run_target(search: Search, candidates: list[Candidate], nominal: dict,
               out: OutputFolder, file_name: str, show_progress: bool = True,
               figures: bool = True) -> dict:
    """Search ``candidates`` (increasing duration) for the fastest that reaches the target
    and write into ``out``: ``file_name`` (the plan reached, a mission file), summary.json
    and with ``figures`` tradeoff.png (success against duration). When the target is missed,
    summary.json and the figure are written and :class:`TargetMissed` says why, with the
    highest success."""
    import tempfile

    from geoauv.progress import bar
    from geoauv.robust.target_report import summary, tradeoff_figure

    if not candidates:
        raise TargetMissed("not reached: no time scaling of the route keeps its attitudes "
                           "within the thrust limits", field="success", value=search.target)
    with tempfile.TemporaryDirectory(prefix="geoauv-target-") as folder, \
            bar(None, "target", unit="flight", show=show_progress) as progress:
        search.folder = Path(folder)

        def tick(n: int, label: str) -> None:
            progress.set_postfix_str(label, refresh=False)
            progress.update(n)

        search.progress = tick
        chosen = search.fastest(candidates)
        why = "" if chosen else diagnosis(search, search.highest())
    data = summary(search, chosen, nominal, file_name if chosen else None, why)
    with out as staging:
        if chosen is not None:
            mission = chosen.candidate.mission
            low = chosen.interval[0]
            note = (f"{mission.description} -- planned to success {search.target:g} over "
                    f"{search.job.uncertainty.source}: {chosen.candidate.label}, "
                    f"{chosen.rate:.1%} of {chosen.samples} flights (Wilson low {low:.3f})")
            (staging / file_name).write_text(
                dataclasses.replace(mission, description=note).to_toml())
        write_json(staging / "summary.json", data)
        if figures:
            tradeoff_figure(staging / "tradeoff.png", search, chosen, nominal)
    if chosen is None:
        best = search.highest()
        low, high = best.interval
        raise TargetMissed(
            f"not reached: the highest success is {best.rate:.1%} "
            f"(95 % Wilson interval {low:.3f}..{high:.3f}, {best.samples} flights) at "
            f"{best.candidate.label} ({best.candidate.duration:.1f} s); {why}; "
            f"{search.flights} flights in all, written to {out.target}/summary.json",
            field="success", value=search.target)
    return data
