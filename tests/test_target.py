"""Planning to a success target (geoauv.robust.target): the Wilson interval, the sequential
rule, the bisection, and a pure heave whose success follows from the thrust limits' spread."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import binomtest

from geoauv.cli import main
from geoauv.robust import FlightOptions, Job
from geoauv.robust.montecarlo import run
from geoauv.robust.target import (
    Candidate,
    Evaluation,
    Search,
    SuccessRule,
    decide,
    looks,
    wilson,
)
from geoauv.robust.uncertainty import load_uncertainty

Z2 = 1.959963984540054**2

HEAVE = """
[mission]
name = "heave"
vehicle = "lauv"
reparameterization = "quintic"

[start]
position_m = [0.0, 0.0, 1.0]
euler_deg = [0.0, 0.0, 0.0]

[[segment]]
motion = "heave"
amount = 0.3
duration_s = 30.0
"""
# Only the motors' largest thrust is uncertain: each limit 1.2 N times U(0.4, 1.6).
LIMITS = """
[parameter."thruster.limit_N"]
distribution = "uniform"
range = [-0.6, 0.6]
scale = "relative"
"""


@pytest.mark.parametrize("k,n", [(0, 10), (3, 10), (8, 10), (10, 10), (97, 100), (950, 1000)])
def test_wilson_interval_matches_scipy(k, n):
    low, high = wilson(k, n)
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert low == pytest.approx(ci.low, abs=1e-12) and high == pytest.approx(ci.high, abs=1e-12)


def test_wilson_ends_by_hand():
    # p = 1: centre (1 + z^2/2n)/(1 + z^2/n), half (z^2/2n)/(1 + z^2/n): low = n / (n + z^2);
    # p = 0 mirrors it: high = z^2 / (n + z^2)
    assert wilson(40, 40)[0] == pytest.approx(40 / (40 + Z2), rel=1e-12)
    assert wilson(0, 40)[1] == pytest.approx(Z2 / (40 + Z2), rel=1e-12)


def test_no_success_and_all_successes_end_exactly_at_0_and_1(tmp_path):
    from geoauv.robust.target_report import tradeoff_figure

    assert wilson(0, 25)[0] == 0.0 and wilson(25, 25)[1] == 1.0
    search = _Scripted([])
    search.evaluations = [Evaluation(Candidate(0.0, 1.0, _Mission(d)), k, 25, "missed")
                          for d, k in ((20.0, 0), (40.0, 25))]
    tradeoff_figure(tmp_path / "t.png", search, None, {"duration_s": 30.0})
    assert (tmp_path / "t.png").stat().st_size > 0


class _Mission:
    """Stands in for a Mission: one segment of the given duration."""

    def __init__(self, duration: float) -> None:
        self.segments = (SimpleNamespace(duration=duration),)
        self.duration = duration  # Mission.duration: the segments' durations added


def test_looks_double_from_25_to_the_samples():
    assert looks(1000) == [25, 50, 100, 200, 400, 800, 1000]
    assert looks(100) == [25, 50, 100]
    assert looks(10) == [10]


def test_sequential_rule_stops_where_the_interval_decides():
    # all successes, P = 0.9: n / (n + z^2) >= 0.9 needs n >= 9 z^2 = 34.6: not at the look
    # of 25 (0.867), reached at 50 (0.929)
    assert decide(25, 25, 0.9, last=False) is None
    assert decide(50, 50, 0.9, last=False) == "reached"
    # no success, P = 0.1: z^2 / (n + z^2) < 0.1 needs n > 9 z^2 = 34.6: missed at 50
    assert decide(0, 25, 0.1, last=False) is None
    assert decide(0, 50, 0.1, last=False) == "missed"
    # undecided at the last look is a miss (the lower end is below the target)
    assert decide(95, 100, 0.9, last=False) is None
    assert decide(95, 100, 0.9, last=True) == "missed"


class _Scripted(Search):
    """A search whose candidate i succeeds on a rate known in advance (no flights)."""

    def __init__(self, decisions: list[str]) -> None:
        super().__init__(job=None, target=0.9, rule=SuccessRule(), samples=100)
        self.decisions = decisions

    def evaluate(self, candidate: Candidate) -> Evaluation:
        ev = Evaluation(candidate, decision=self.decisions[int(candidate.margin)], samples=1)
        self.evaluations.append(ev)
        return ev


@pytest.mark.parametrize("first", [0, 1, 3, 6, 9, None])
def test_bisection_finds_the_first_reached_candidate(first):
    n = 10
    decisions = ["missed" if first is None or i < first else "reached" for i in range(n)]
    search = _Scripted(decisions)
    candidates = [Candidate(float(i), 1.0, None) for i in range(n)]
    best = search.fastest(candidates)
    if first is None:
        assert best is None and len(search.evaluations) == 2  # the slowest and the fastest
    else:
        assert best.candidate.margin == first
        assert len(search.evaluations) <= 2 + math.ceil(math.log2(n))


def test_success_rule_needs_the_way_and_no_surface():
    rule = SuccessRule()
    good = {"final_position_m": 0.04, "final_attitude_deg": 1.5, "max_position_m": 0.09,
            "max_attitude_deg": 4.9, "surfaced": 0.0}
    assert rule(good)
    for key, value in (("final_position_m", 0.051), ("final_attitude_deg", 2.1),
                       ("max_position_m", 0.11), ("max_attitude_deg", 170.0),
                       ("surfaced", 1.0)):
        assert not rule({**good, key: value})


@pytest.fixture(scope="module")
def heave(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("heave")
    (folder / "heave.toml").write_text(HEAVE)
    (folder / "limits.toml").write_text(LIMITS)
    return folder / "heave.toml", folder / "limits.toml"


def test_a_slow_heave_succeeds_exactly_when_every_vertical_limit_holds_it(heave):
    """Open loop, only the limits uncertain: a truth flies the plan exactly unless one of the
    four vertical motors cannot make the thrust the pseudo-inverse asks of it; on a 30 s heave
    that is the hold, (B - W)/4 = 2.746/4 = 0.6865 N, plus at most 0.005 N for the quintic's
    acceleration (m3 a = 7.50 * 5.77 * 0.3 / 30^2 / 4) and drag (D3 v^2 / 4 = 11.76 * (1.875 *
    0.3 / 30)^2 / 4). So P(success) = P(all four limits >= h) = ((1.6 - h/1.2) / 1.2)^4 with
    h in [0.6865, 0.6915] N: 0.530 to 0.538."""
    mission, limits = heave
    job = Job(str(mission), None, None, load_uncertainty(limits), FlightOptions("open"), 3)
    rows = run(job, 300)
    rule = SuccessRule()
    weakest = np.array([min(r.values[f"thruster.limit_N[{k}]"] for k in range(1, 5))
                        for r in rows])
    ok = np.array([rule(r.outcome) for r in rows])
    clear = (weakest < 0.6865 - 0.002) | (weakest > 0.6915 + 0.002)
    assert np.array_equal(ok[clear], weakest[clear] > 0.69)
    low, high = wilson(int(ok.sum()), len(ok))
    assert low <= ((1.6 - 0.6915 / 1.2) / 1.2) ** 4 and ((1.6 - 0.6865 / 1.2) / 1.2) ** 4 <= high


def test_a_target_beyond_what_the_limits_allow_is_one_line_and_exit_2(heave, tmp_path,
                                                                       capsys):
    mission, limits = heave
    code = main(["mission", "run", str(mission), "--robust", str(limits), "--success", "0.8",
                 "--control", "open", "--samples", "100", "--out", str(tmp_path / "t")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "--success 0.8: not reached: the highest success is" in err
    assert "cannot hold the plan's attitudes at rest" in err
    data = json.loads((tmp_path / "t" / "summary.json").read_text())
    assert data["reached"] is False and not (tmp_path / "t" / "mission.toml").exists()
    # the slowest candidate holds little more than the hold itself: its rate is the
    # analytic 0.53 within its interval
    slowest = max(data["evaluations"], key=lambda e: e["duration_s"])
    assert slowest["wilson_95"][0] <= 0.538 and 0.530 <= slowest["wilson_95"][1]


def test_a_reachable_target_writes_a_flyable_mission(heave, tmp_path, capsys):
    mission, limits = heave
    out = tmp_path / "t"
    assert main(["mission", "run", str(mission), "--robust", str(limits), "--success", "0.3",
                 "--control", "open", "--samples", "100", "--workers", "2",
                 "--out", str(out)]) == 0
    data = json.loads((out / "summary.json").read_text())
    chosen = data["chosen"]
    assert data["reached"] and chosen["wilson_95"][0] >= 0.3
    assert data["samples_used"] == sum(e["samples"] for e in data["evaluations"])
    assert (out / "tradeoff.png").stat().st_size > 0
    # no faster candidate evaluated reached it
    assert all(e["decision"] == "missed" for e in data["evaluations"]
               if e["duration_s"] < chosen["duration_s"])
    capsys.readouterr()
    assert main(["robust", str(out / "mission.toml"), "--samples", "25", "--uncertainty",
                 str(limits), "--paths", "0", "--out", str(tmp_path / "r")]) == 0
    assert main(["mission", "run", str(out / "mission.toml"), "--control", "open",
                 "--no-figures", "--out", str(tmp_path / "m")]) == 0


def test_robust_needs_success_and_refuses_what_it_cannot_fly(heave, tmp_path, capsys):
    mission, limits = heave
    assert main(["mission", "run", str(mission), "--robust", str(limits),
                 "--out", str(tmp_path / "a")]) == 2
    assert "--robust FILE and --success P" in capsys.readouterr().err
    assert main(["mission", "run", str(mission), "--robust", str(limits), "--success", "0.9",
                 "--identified", "lauv-as-built", "--margin-gains",
                 "--out", str(tmp_path / "b")]) == 2
    assert "--robust with --identified lauv-as-built --margin-gains: expected none" in \
        capsys.readouterr().err
    assert main(["mission", "run", str(mission), "--robust", str(limits), "--success", "0.9",
                 "--feedback", "onboard", "--imu", "imu3", "--learn-inertia",
                 "--out", str(tmp_path / "b")]) == 2  # checked as a flight, before sampling
    err = capsys.readouterr().err
    assert "--learn-inertia: " in err and "imu3" in err and len(err.strip().splitlines()) == 1
    assert main(["plan", "--from", "0,0,1,0,0,0", "--to", "0,0,1.3,0,0,0", "--robust",
                 str(limits), "--success", "0.9", "--objective", "energy",
                 "--out", str(tmp_path / "c")]) == 2
    assert "--objective energy" in capsys.readouterr().err


def test_the_thrust_bound_is_infinite_exactly_when_the_hold_cannot_be_shared(heave):
    """Level at rest the four vertical thrusters must make (B - W) = 2.746 N with no roll or
    pitch moment: u1 = u3 = a, u2 = u4 = b (the diagonals), a + b = 1.373 N, so the best
    allocation holds the vehicle iff min(l1, l3) + min(l2, l4) >= 1.373 N; on the slow heave
    a few mN more."""
    from geoauv.robust.montecarlo import context, truth_of
    from geoauv.robust.target import needed_stretch

    mission, limits = heave
    job = Job(str(mission), None, None, load_uncertainty(limits), FlightOptions("open"), 5)
    planned = context(job).planned
    for i in range(60):
        truth = truth_of(job, i)
        lim = [truth.values[f"thruster.limit_N[{k}]"] for k in range(1, 5)]
        pair = min(lim[0], lim[2]) + min(lim[1], lim[3])
        need = needed_stretch(truth.vehicle, planned.vehicle, planned.plan)
        if pair < 1.373 - 1e-6:
            assert need == math.inf
        elif pair > 1.373 + 0.02:
            assert math.isfinite(need) and need <= 1.0


def test_plan_to_a_target_writes_the_route_reached(heave, tmp_path, capsys):
    _, limits = heave
    out = tmp_path / "p"
    assert main(["plan", "--from", "0,0,1,0,0,0", "--to", "0,0,1.3,0,0,0", "--control", "open",
                 "--robust", str(limits), "--success", "0.3", "--samples", "100",
                 "--out", str(out)]) == 0
    data = json.loads((out / "summary.json").read_text())
    assert data["reached"] and data["chosen"]["wilson_95"][0] >= 0.3
    assert data["nominal"]["planned_margin"] == 0.0  # open loop: the planner's default 0
    assert "planned to success 0.3" in (out / "plan.toml").read_text()
    assert "success 0.3 reached" in capsys.readouterr().out


def test_a_lost_thruster_that_cannot_hold_the_vehicle_is_refused_before_any_flight(
        heave, tmp_path, capsys):
    # without thruster 1, zero roll and pitch moment force u3 = 0 and u2 = u4 = (B - W)/2 =
    # 1.373 N (heave u2 + u3 + u4 = B - W, roll u2 = u3 + u4, pitch u4 = u2 + u3): beyond 1.2 N
    _, limits = heave
    assert main(["plan", "--from", "0,0,1,0,0,0", "--to", "0,0,1.3,0,0,0",
                 "--failed-thrusters", "1", "--robust", str(limits), "--success", "0.9",
                 "--out", str(tmp_path / "lost")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "-1.373 N" in err and "beyond its limit" in err
    assert not (tmp_path / "lost").exists()
