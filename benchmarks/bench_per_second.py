"""CPU time per simulated second on the LAUV and on the BlueROV2 Heavy (issue 27, point 7).

For mission 3 (LAUV, flown on lauv-as-built, sampled around lauv with
vehicles/lauv-uncertainty.toml) and bluerov2-transect (BlueROV2, flown on
bluerov2-heavy-wu2018, sampled around bluerov2-heavy with
vehicles/bluerov2-heavy-uncertainty.toml):

* plan: plan_mission (decoupling, time scaling, checks);
* proof: the continuous proof (runner.fly, DOP853 rtol 1e-12);
* LQR flight: one 20 Hz LQR flight on the truth (control.flight.fly: the gains' design and
  the compiled loop);
* robust: one sample of ``geoauv robust MISSION --uncertainty FILE`` (run_chunk of
  ``--samples`` samples in one process: the truth drawn and flown under LQR with the run's
  shared tracker, whose design is made once per run and is not counted), per sample.

Two more rows plan and fly one mission on both vehicles, docs/examples/dive-turn-surge.toml (three
segments, 100 s; mission 3's ridge is too close for the larger BlueROV2): the same segments and
durations, so that what differs is the vehicle alone. (Planning costs per segment, about the
same on both vehicles: a mission of shorter segments, such as the transect's 15 s against
mission 3's 18 s, costs more per simulated second whatever flies it.)

Each figure is the least CPU time (process_time) of ``--repeats`` after one warm-up, the
stages and missions taken in turn within a repeat so that a change in the machine's load
falls on all of them, divided by the plan's duration (ms of CPU per simulated second). CPU
time, so that other processes on a shared machine count less; they still do (caches,
frequency): say the load (``uptime``) with the figures.

Run: ``.venv/bin/python benchmarks/bench_per_second.py [--repeats 5] [--samples 10]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from geoauv.control.flight import FlightSettings, fly
from geoauv.mission import load_mission
from geoauv.robust import FlightOptions, Job
from geoauv.robust.montecarlo import context, run_chunk
from geoauv.robust.uncertainty import load_uncertainty
from geoauv.runner import fly as prove
from geoauv.runner import plan_mission
from geoauv.vehicle import Vehicle

VEHICLES = Path(__file__).resolve().parent.parent / "vehicles"
SAME = Path(__file__).resolve().parent.parent / "docs" / "examples" / "dive-turn-surge.toml"
# (mission, planning vehicle (None: the mission's), truth, uncertainty file)
CASES = (("mission3", None, "lauv-as-built", "lauv-uncertainty.toml"),
         ("bluerov2-transect", None, "bluerov2-heavy-wu2018", "bluerov2-heavy-uncertainty.toml"),
         (str(SAME), "lauv", "lauv-as-built", "lauv-uncertainty.toml"),
         (str(SAME), "bluerov2-heavy", "bluerov2-heavy-wu2018", "bluerov2-heavy-uncertainty.toml"))
STAGES = ("plan", "proof", "LQR flight", "robust")


def stages(name: str, vehicle_name: str | None, truth_name: str, uncertainty: str,
           samples: int) -> tuple[float, dict]:
    """The plan's duration (s) and the work of each stage (functions of no argument)."""
    mission, truth = load_mission(name), Vehicle.load(truth_name)
    vehicle = Vehicle.load(vehicle_name) if vehicle_name else None
    planned = plan_mission(mission, vehicle)
    job = Job(name, vehicle_name, None, load_uncertainty(VEHICLES / uncertainty),
              FlightOptions("lqr"), 0)
    context(job).tracker(job.options)  # the run's shared design, made once per run
    indices = list(range(samples))
    return planned.plan.duration, {
        "plan": lambda: plan_mission(mission, vehicle),
        "proof": lambda: prove(planned),
        "LQR flight": lambda: fly(planned, truth, FlightSettings()),
        "robust": lambda: run_chunk(job, indices),
    }


def cpu(work) -> float:
    start = time.process_time()
    work()
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--samples", type=int, default=10, help="robust samples per repeat")
    args = parser.parse_args()
    cases = [(f"{Path(name).stem} on {vehicle}" if vehicle else name, truth,
              *stages(name, vehicle, truth, unc, args.samples))
             for name, vehicle, truth, unc in CASES]
    for *_, work in cases:  # warm-up: compiled kernels loaded, caches filled
        for stage in STAGES:
            work[stage]()
    least = {(name, stage): float("inf") for name, *_ in cases for stage in STAGES}
    for _ in range(args.repeats):
        for name, _, _, work in cases:
            for stage in STAGES:
                least[name, stage] = min(least[name, stage], cpu(work[stage]))
    print("| mission (truth) | duration s | plan ms/s | proof ms/s | LQR flight ms/s | "
          "robust ms/s per sample |")
    print("|---|---|---|---|---|---|")
    for name, truth, duration, _ in cases:
        per = {s: 1e3 * least[name, s] / duration for s in STAGES}
        per["robust"] /= args.samples
        print(f"| {name} ({truth}) | {duration:.0f} | "
              + " | ".join(f"{per[s]:.2f}" for s in STAGES) + " |", flush=True)


if __name__ == "__main__":
    main()
