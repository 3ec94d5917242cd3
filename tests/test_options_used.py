"""Every option given reaches what it claims (the refusals of the options a flight does not use
are in test_error_lines' table): --rtol at a command rate, --tolerance on the continuous
proof's summary.json, --json and --no-figures of --robust, robust's reproduce line on an open
loop whose file spreads the latency and the feedback noise."""

import io
import json
from contextlib import redirect_stdout

import pytest

from geoauv.cli import main
from tests.test_truth_actuators import SHORT


@pytest.fixture
def short(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def _summary(folder):
    return json.loads((folder / "summary.json").read_text())


def test_rtol_reaches_a_command_rate_flight(short, tmp_path):
    """--rtol set the continuous proof's integration alone: a 20 Hz flight was integrated at
    1e-9 whatever it said (summary.json's rtol 1e-9, the same trajectory)."""
    assert main(["mission", "run", str(short), "--no-figures", "--out", str(tmp_path / "a")]) == 0
    assert main(["mission", "run", str(short), "--no-figures", "--rtol", "1e-5",
                 "--out", str(tmp_path / "b")]) == 0
    default, loose = _summary(tmp_path / "a"), _summary(tmp_path / "b")
    assert default["rtol"] == 1e-9 and loose["rtol"] == 1e-5
    assert loose["final_simulated"] != default["final_simulated"]  # integrated otherwise
    assert ((tmp_path / "a" / "trajectory.csv").read_bytes()
            != (tmp_path / "b" / "trajectory.csv").read_bytes())


def test_tolerance_judges_the_continuous_proof_in_summary_json(short, tmp_path):
    """summary.json of --rate 0 held the default tolerance (0.05 m, 2 deg) and its verdict
    while the printed line and --json used --tolerance."""
    tight = (1e-15, 1e-15)  # below any integration's error: off the plan
    argv = ["mission", "run", str(short), "--rate", "0", "--control", "open", "--no-figures",
            "--tolerance", f"{tight[0]},{tight[1]}", "--out", str(tmp_path / "p")]
    printed = io.StringIO()
    with redirect_stdout(printed):
        assert main([*argv, "--json"]) == 0
    written = _summary(tmp_path / "p")
    assert written["tolerance"] == {"position_m": tight[0], "attitude_deg": tight[1]}
    within = (written["final_error"]["position_m"] <= tight[0]
              and written["final_error"]["attitude_deg"] <= tight[1])
    assert not within and written["flight"] == "off the plan"
    assert json.loads(printed.getvalue())["flight"] == written["flight"]


def test_robust_target_prints_json_and_skips_the_figure(tmp_path):
    """mission run --robust printed its text and drew tradeoff.png whatever --json and
    --no-figures said."""
    from tests.test_target import HEAVE, LIMITS

    (tmp_path / "heave.toml").write_text(HEAVE)
    (tmp_path / "limits.toml").write_text(LIMITS)
    out = tmp_path / "t"
    printed = io.StringIO()
    with redirect_stdout(printed):
        assert main(["mission", "run", str(tmp_path / "heave.toml"), "--robust",
                     str(tmp_path / "limits.toml"), "--success", "0.3", "--control", "open",
                     "--samples", "100", "--json", "--no-figures", "--out", str(out)]) == 0
    assert json.loads(printed.getvalue()) == _summary(out)
    assert sorted(p.name for p in out.iterdir()) == ["mission.toml", "summary.json"]


def test_an_open_loop_reproduce_line_leaves_out_what_it_does_not_use(short, tmp_path):
    """An open-loop robust run whose file spreads the latency and the feedback noise (which
    the open loop does not read) prints a reproduce line mission run flies, bit for bit."""
    spread = tmp_path / "spread.toml"
    spread.write_text('[parameter."command.latency_s"]\ndistribution = "uniform"\n'
                      'range = [0.01, 0.05]\nscale = "absolute"\n\n'
                      '[parameter."feedback.position_noise_m"]\ndistribution = "uniform"\n'
                      'range = [0.001, 0.01]\nscale = "absolute"\n\n'
                      '[parameter."drag.D1"]\ndistribution = "normal"\nsigma = 0.2\n'
                      'scale = "relative"\n')
    out = tmp_path / "r"
    assert main(["robust", str(short), "--samples", "3", "--uncertainty", str(spread),
                 "--control", "open", "--paths", "0", "--out", str(out)]) == 0
    worst = _summary(out)["worst"]
    line = next(x for x in (out / "worst_vehicle.toml").read_text().splitlines()
                if x.startswith("# Reproduce: geoauv "))
    words = line.removeprefix("# Reproduce: geoauv ").split()
    assert "--latency" not in words and "--noise" not in words and "--jitter" in words
    words[words.index("worst_vehicle.toml")] = str(out / "worst_vehicle.toml")
    words[words.index("DIR")] = str(tmp_path / "again")
    assert main([*words, "--no-figures"]) == 0
    assert _summary(tmp_path / "again")["final_error"]["position_m"] == \
        worst["final_position_m"]


def test_mission_fly_flies_the_mission_files_lqr_scales(tmp_path):
    """A mission file's [control] table sets the LQR's weights (docs/control.md) in mission
    run and robust; mission fly's closed loop took the defaults."""
    from geoauv.control.lqr import Weights
    from geoauv.runner import plan_mission_ref
    from geoauv.station.mission_flight import Serving, Timing, _controller

    mission = tmp_path / "scaled.toml"
    mission.write_text(SHORT + "\n[control]\nposition_m = 0.02\nattitude_deg = 3.0\n")
    tracker, _ = _controller(plan_mission_ref(str(mission)), "lqr",
                             Serving("127.0.0.1", 0, "tcp://127.0.0.1:1"), Timing())
    scales = tracker.settings.weights.scales()
    assert scales["position_m"] == 0.02 and scales["attitude_deg"] == 3.0
    assert scales["rate_deg_s"] == Weights().scales()["rate_deg_s"]  # left out: the default


def test_mission_fly_flies_the_given_lqr_scales_and_learns_the_inertia(tmp_path):
    """mission fly's --lqr-scales (over the mission file's [control] table) and
    --learn-inertia reach the closed loop's tracker, as mission run's do: its Kalman filter
    learns roll and pitch, and what it learnt is in the summary's ``learnt.filter``."""
    from geoauv.control.lqr import Weights
    from geoauv.runner import plan_mission_ref
    from geoauv.station.fly import warm_up
    from geoauv.station.mission_flight import Law, Serving, Timing, _controller

    mission = tmp_path / "scaled.toml"
    mission.write_text(SHORT + "\n[control]\nposition_m = 0.02\nattitude_deg = 3.0\n")
    given = Weights(0.005, 2, 0.05, 20, 0.3, 10)
    tracker, _ = _controller(plan_mission_ref(str(mission)), "lqr",
                             Serving("127.0.0.1", 0, "tcp://127.0.0.1:1"), Timing(),
                             Law(learn_inertia=True, weights=given))
    assert tracker.settings.weights == given and tracker.settings.learn_inertia
    assert list(tracker.observer.models.learn) == [1.0, 1.0, 0.0]  # roll, pitch; not yaw
    warm_up(tracker)  # leaves the tracker as it was (a twin flies two commands)
    assert tracker.learnt()["filter"]["axes"] == [3, 4]
    plain, _ = _controller(plan_mission_ref(str(mission)), "lqr",
                           Serving("127.0.0.1", 0, "tcp://127.0.0.1:1"), Timing())
    assert not plain.settings.learn_inertia and "filter" not in plain.learnt()


def test_dvf_options_before_check_are_kept():
    """`dvf --actuated 1,2 check ...` checked the LAUV's {1,3,4,5,6}: check's own defaults
    replaced what was given before it."""
    printed = io.StringIO()
    with redirect_stdout(printed):
        assert main(["dvf", "--actuated", "1,2", "--json", "check", "--xi", "1,0,0,0,0,0"]) == 0
    assert json.loads(printed.getvalue())["inputs"] == "{1,2}"


def test_dask_timeouts_reach_a_scheduler_address():
    """--dask-timeout and --dask-wait-workers reach the options of a scheduler address (their
    defaults without them); without --dask or with --dask local they are refused
    (test_error_lines), where they were accepted and did nothing."""
    from geoauv.cli import build_parser
    from geoauv.commands.robust_cmd import dask_options

    base = ["robust", "mission1", "--samples", "2", "--uncertainty", "u.toml", "--dask",
            "tcp://127.0.0.1:8786"]
    given = dask_options(build_parser().parse_args(
        [*base, "--dask-timeout", "5", "--dask-wait-workers", "7"]))
    assert (given.connect_s, given.workers_s) == (5.0, 7.0)
    default = dask_options(build_parser().parse_args(base))
    assert (default.connect_s, default.workers_s) == (10.0, 60.0)  # the help's defaults


def test_plan_json_has_the_comparison_plan_of_segment_duration(tmp_path):
    """--segment-duration S: the printed comparison (the same route at S per motion) was
    missing from --json, so the option did nothing there."""
    argv = ["plan", "--from", "0,0,1,0,0,0", "--to", "1,0,1,0,0,0", "--rate", "0", "--control",
            "open", "--no-figures", "--json", "--segment-duration", "12", "--out",
            str(tmp_path / "p")]
    printed = io.StringIO()
    with redirect_stdout(printed):
        assert main(argv) == 0
    plan = json.loads(printed.getvalue())["plan"]
    assert plan["segment_duration_s"] == 12.0
    assert plan["fixed_duration_total_s"] == 12.0 * len(plan["segments"])
