"""``--robust FILE --success P`` of ``plan`` and ``mission run``: plan to a success target
(the search is :mod:`geoauv.robust.target`; docs/robust.md, "Planning to a success target")."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TYPE_CHECKING

from geoauv.commands.robust_cmd import add_sampling_arguments, dask_options, flight_options
from geoauv.errors import InputError
from geoauv.output import OutputFolder
from geoauv.ranges import Range

if TYPE_CHECKING:  # imported when a search runs: `--help` stays light
    from geoauv.mission import Mission

SUCCESS = Range("probability", 0.0, 0.9999, open_low=True)
DEFAULT_SAMPLES = 1000


def add_target_arguments(parser: argparse.ArgumentParser) -> None:
    """The option group: --robust, --success, --samples, --workers, --dask (--seed is the
    command's own, here the seed of the samples)."""
    from geoauv.commands.args import number

    g = parser.add_argument_group(
        "planning to a success target (docs/robust.md; --seed seeds the samples)")
    g.add_argument("--robust", metavar="FILE",
                   help="uncertainty file: find the fastest time scaling and thrust margin "
                   "whose Monte Carlo success over its samples reaches --success with 95 %% "
                   "confidence; writes the plan reached, summary.json and tradeoff.png")
    g.add_argument("--success", type=number(SUCCESS), metavar="P",
                   help="target success rate, e.g. 0.95 (with --robust)")
    add_sampling_arguments(g, samples=DEFAULT_SAMPLES, seed=False)


def wants_target(args: argparse.Namespace, refused: dict[str, bool]) -> bool:
    """Whether --robust is given (with --success); ``refused``: options (by how they were
    typed) that planning to a target does not take, True where given."""
    if (args.robust is None) != (args.success is None):
        raise InputError("--robust FILE and --success P: expected both or neither")
    if args.robust is None:
        return False
    refused = {**refused, "--rate 0": args.rate == 0,
               f"--identified {args.identified}": bool(args.identified),
               "--margin-gains": args.margin_gains, "--compare-open": args.compare_open}
    given = [name for name, on in refused.items() if on]
    if given:
        raise InputError(f"--robust with {' '.join(given)}: expected none of them (the "
                         "samples are flown as `geoauv robust` flies them)")
    if args.feedback == "onboard" and args.control == "open":
        raise InputError("--feedback onboard with --control open: expected --control lqr or "
                         "pd (open loop uses no feedback)")
    return True


def plan_to_target(args: argparse.Namespace, candidates: Callable[[float], Mission | None],
                   nominal: dict, vehicle: str | None, file_name: str) -> int:
    """Run the search over the margins ``candidates(F)`` builds and print the answer."""
    from geoauv.robust import Job
    from geoauv.robust.target import Search, SuccessRule, margin_candidates, run_target
    from geoauv.robust.uncertainty import load_uncertainty

    out = OutputFolder(args.out)
    options = flight_options(args)
    job = Job("", vehicle, args.truth, load_uncertainty(args.robust), options, args.seed)
    search = Search(job, args.success, SuccessRule(final=options.tolerance), args.samples,
                    args.workers, dask_options(args))
    data = run_target(search, margin_candidates(candidates), nominal, out, file_name)
    c = data["chosen"]
    low, high = c["wilson_95"]
    print(f"success {args.success:g} reached: {c['success_rate']:.1%} of {c['samples']} flights "
          f"(95 % Wilson {low:.3f}..{high:.3f}) at {c['label']}: {c['duration_s']:.2f} s "
          f"against the nominal {nominal['duration_s']:.2f} s (margin "
          f"{nominal['thrust_margin']:.3g}); {data['evaluation_count']} candidates, "
          f"{data['samples_used']} flights")
    print(f"  success: {data['success_definition']}")
    print(f"  wrote {out.target / file_name} (fly it: geoauv robust {out.target / file_name} "
          f"...), summary.json and tradeoff.png in {out.target}/")
    return 0


def mission_to_target(args: argparse.Namespace) -> int:
    """`mission run --robust`: the mission's geometry, its time scaling searched."""
    from geoauv.robust.target import load_plan_mission, nominal_margin, time_optimal_mission
    from geoauv.runner import plan_mission_ref

    planned = plan_mission_ref(args.mission, args.vehicle)  # the nominal: checked as usual
    mission = load_plan_mission(args.mission)
    nominal = {"duration_s": planned.plan.duration,
               "thrust_margin": nominal_margin(planned.vehicle, planned.plan)}
    return plan_to_target(args, lambda f: time_optimal_mission(mission, planned.vehicle, f),
                          nominal, args.vehicle, "mission.toml")


def route_to_target(args: argparse.Namespace, route_at: Callable, nominal) -> int:
    """`plan --robust`: the planner's fastest route at each margin (``route_at(F)``, a
    PlannedRoute) searched; ``nominal`` is the route at the command's own margin."""
    from geoauv.planner import Unreachable
    from geoauv.robust.target import nominal_margin

    def build(margin: float) -> Mission | None:
        try:
            return route_at(margin).mission
        except Unreachable:
            if margin == 0:
                raise
            return None  # no route keeps this margin

    reduced = nominal.mission.load_vehicle()
    info = {"duration_s": nominal.total, "thrust_margin": nominal_margin(
        reduced, nominal.mission.plan()), "planned_margin": nominal.margin}
    return plan_to_target(args, build, info, None, "plan.toml")
