"""Monte Carlo robustness of a plan: fly it on N sampled truth vehicles (docs/robust.md).

:func:`run_robust` samples the truths of an uncertainty file (or of the 1-sigma values an
identified vehicle file carries), flies the plan on each (:mod:`geoauv.robust.flights`), on
local processes or a Dask cluster (:mod:`geoauv.robust.montecarlo`), and writes the report
(:mod:`geoauv.robust.report`).
"""

from __future__ import annotations

from geoauv.errors import InputError
from geoauv.jsontext import write_json
from geoauv.output import OutputFolder
from geoauv.robust.cluster import DaskOptions
from geoauv.robust.flights import FlightOptions, fly_sample, sensors_of
from geoauv.robust.montecarlo import Job, context, run, truth_of
from geoauv.robust.report import (
    below_mass,
    figures,
    summary,
    vehicle_toml,
    worst_index,
    write_if_readable,
    write_samples,
)

WORST_FILE = "worst_vehicle.toml"


def run_robust(job: Job, samples: int, out: OutputFolder, workers: int = 1,
               dask: str | DaskOptions | None = None, paths: int = 40,
               show_progress: bool = True) -> dict:
    """Run the job on ``samples`` truths and write the report into ``out`` (staged, then
    renamed: a failure leaves nothing there); the summary."""
    if samples < 1:
        raise InputError("expected a positive number of samples", field="samples",
                         value=samples)
    if workers < 1:
        raise InputError("expected a positive number of processes", field="workers",
                         value=workers)
    ctx = context(job)  # plans here first: a plan error is one line before any worker starts
    truth_of(job, 0)  # so is a spread the nominal values refuse
    margin = _checked_latency(job, ctx)  # gains once, here: the local workers fork with them
    rows = _with_progress(job, samples, workers, dask, show_progress, paths)
    n = len(ctx.planned.vehicle.thrusters)
    columns = job.uncertainty.columns(n)
    with out as staging:
        worst = worst_index(rows)
        truth = truth_of(job, worst)
        data = summary(job, rows, columns, WORST_FILE, ctx.planned.mission.name)
        if margin is not None:
            data["delay_margin_s"] = margin
        write_samples(staging / "samples.csv", job, rows, columns)
        refused = write_if_readable(staging / WORST_FILE, vehicle_toml(truth.vehicle, (
            f"Worst sample ({worst}) of `geoauv robust {job.mission} --seed {job.seed}` "
            f"(final position error {data['worst']['final_position_m']:.4g} m).\n"
            f"Reproduce: {reproduce(job, truth)}\n"
            f"Sampled from {job.uncertainty.source}; [sensors]: its onboard sensors' "
            f"errors."), sensors_of(truth.flight)))
        if refused:
            data["worst"].update(vehicle_file=None, vehicle_file_refused=refused,
                                 vehicle_file_why=below_mass(truth.vehicle))
        write_json(staging / "summary.json", data)
        if paths > 0:
            flown = [rows[i].path for i in range(min(paths, samples))]
            if worst >= paths:  # the only path not kept by the workers: flown again here
                flown.append(fly_sample(ctx, truth.vehicle, truth.flight,
                                        job.options).states[:, :3])
            figures(staging, rows, flown, ctx.plan_pose,
                    data["importance_spearman_final_position"], job.options.tolerance)
    return data


def _checked_latency(job: Job, ctx) -> float | None:
    """The delay margin (s) of the nominal flight's LQR on the nominal truth
    (:func:`geoauv.control.margin.check_latency`: a nominal latency beyond it is refused in
    one line before any sample is flown); None without LQR or nominal latency."""
    from geoauv.control.margin import check_latency, feedback_samples

    o = job.options
    return check_latency(ctx.tracker(o), ctx.truth, o.latency_s, feedback_samples(o.rate_hz))


def reproduce(job: Job, truth) -> str:
    """The `mission run` command that flies a sample's truth again (the sensors' errors are
    the [sensors] table of the vehicle file)."""
    o, f = job.options, truth.flight
    vehicle = f" --vehicle {job.vehicle}" if job.vehicle else ""
    return (f"geoauv mission run {job.mission}{vehicle} --truth {WORST_FILE} --control "
            f"{o.control} --feedback {o.feedback} --rate {o.rate_hz!r} --latency "
            f"{f['command.latency_s']!r} --jitter {f['command.jitter_s']!r} --noise "
            f"{f['feedback.position_noise_m']!r},{f['feedback.attitude_noise_deg']!r} --seed "
            f"{int(f['seed'])} --tolerance {o.tolerance[0]!r},{o.tolerance[1]!r}"
            f"{_law_options(o)} --beyond-margin --out DIR")


def _law_options(o: FlightOptions) -> str:
    """The options of ``o`` beyond the defaults, as `mission run` takes them."""
    given = [f"--imu {o.imu}" if o.imu != FlightOptions.imu else "",
             "--quantize" if o.quantize else "",
             "--predict" if o.predict else "",
             "--lqr-scales " + ",".join(repr(v) for v in o.weights.scales().values())
             if o.weights is not None else "",
             f"--disturbance-gain {o.disturbance_gain!r}"
             if o.disturbance_gain != FlightOptions.disturbance_gain else "",
             "--learn-inertia" if o.learn_inertia else ""]
    return "".join(" " + g for g in given if g)


def _with_progress(job: Job, samples: int, workers: int, dask: str | DaskOptions | None,
                   show: bool, paths: int) -> list:
    from geoauv.progress import bar

    with bar(samples, "robust", unit="flight", show=show) as progress:
        return run(job, samples, workers, dask, progress.update, paths=paths)


__all__ = ["FlightOptions", "Job", "run_robust"]
