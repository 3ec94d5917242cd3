"""Fly a plan on N sampled truths, in chunks, on local processes or a Dask cluster.

Each chunk is one task: a worker plans the mission and builds the tracker once (cached per
process, so no mission or vehicle file is parsed and no gain computed per sample; local
processes fork from the parent, which has built both already), draws each sample's truth
from its own seed (:func:`geoauv.robust.uncertainty.sample_seed`) and flies it. Rows are put
back in sample order, so the result does not depend on the number of workers or the
scheduler.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np

from geoauv.errors import InputError
from geoauv.robust.cluster import DaskOptions, connected
from geoauv.robust.flights import FlightOptions, PlanContext, fly_sample, measured, nominal_flight
from geoauv.robust.uncertainty import Truth, Uncertainty, sample_truth
from geoauv.runner import plan_mission_ref
from geoauv.sensing.onboard import sensor_errors
from geoauv.vehicle import Vehicle

CHUNK = 25  # samples per task


@dataclass(frozen=True)
class Job:
    """Everything a worker needs (small and picklable: the mission is named, not sent)."""

    mission: str
    vehicle: str | None  # the planning vehicle (default: the mission's)
    truth: str | None  # the nominal truth sampled around (default: the planning vehicle)
    uncertainty: Uncertainty
    options: FlightOptions
    seed: int


@dataclass(frozen=True)
class Row:
    """One sample: its index, sampled values and outcomes; for the first ``paths`` samples
    of a run also the flown positions (m, NED, one row a command step) the tube figure
    draws."""

    index: int
    values: dict[str, float]
    outcome: dict[str, float]
    path: np.ndarray | None = None


_CONTEXTS: dict[tuple[str, str | None, str | None], PlanContext] = {}


def context(job: Job) -> PlanContext:
    """The plan of the job and its nominal truth, built once per process."""
    key = (job.mission, job.vehicle, job.truth)
    if key not in _CONTEXTS:
        planned = plan_mission_ref(job.mission, job.vehicle)
        truth = planned.vehicle
        if job.truth:
            truth = Vehicle.load(job.truth)
            if planned.mission.failed_thrusters:
                truth = truth.without_thrusters(planned.mission.failed_thrusters)
            if len(truth.thrusters) != len(planned.vehicle.thrusters):
                raise InputError(f"{len(truth.thrusters)} thrusters, the "
                                 f"plan's {planned.vehicle.name} has "
                                 f"{len(planned.vehicle.thrusters)}",
                                 field="truth", value=job.truth)
        _CONTEXTS[key] = PlanContext(planned, truth, sensor_errors(job.truth))
    return _CONTEXTS[key]


def truth_of(job: Job, index: int) -> Truth:
    """Sample ``index``'s truth."""
    ctx = context(job)
    flight = nominal_flight(job.options, ctx.sensors)
    truth = sample_truth(job.uncertainty, ctx.truth, job.seed, index, flight)
    truth.flight["seed"] = float(int(np.random.SeedSequence(job.seed, spawn_key=(index,))
                                     .generate_state(1)[0]))
    return truth


def run_chunk(job: Job, indices: list[int], paths: int = 0) -> list[Row]:
    """Fly the samples ``indices`` (one task), keeping the flown positions of those below
    ``paths``."""
    ctx = context(job)
    rows = []
    for i in indices:
        truth = truth_of(job, i)
        result = fly_sample(ctx, truth.vehicle, truth.flight, job.options)
        rows.append(Row(i, truth.values, measured(result),
                        result.states[:, :3].copy() if i < paths else None))
    return rows


def chunks(samples: int, size: int = CHUNK, first: int = 0) -> list[list[int]]:
    """Sample indices first .. first + samples - 1 in chunks of ``size``."""
    end = first + samples
    return [list(range(k, min(k + size, end))) for k in range(first, end, size)]


def run(job: Job, samples: int, workers: int = 1, dask: str | DaskOptions | None = None,
        progress: Callable[[int], None] | None = None, chunk: int = CHUNK,
        paths: int = 0, first: int = 0) -> list[Row]:
    """The rows of samples ``first`` .. ``first + samples - 1`` in index order
    (``progress(n)`` after each chunk of n samples), those below ``paths`` with their flown
    positions."""
    parts = chunks(samples, chunk, first)
    if dask:
        done = _run_dask(job, parts, dask, workers, progress, paths)
    elif workers <= 1:
        done = []
        for part in parts:
            done += run_chunk(job, part, paths)
            if progress:
                progress(len(part))
    else:
        done = _run_processes(job, parts, workers, progress, paths)
    return sorted(done, key=lambda r: r.index)


def _run_processes(job: Job, parts: list[list[int]], workers: int,
                   progress: Callable[[int], None] | None, paths: int) -> list[Row]:
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_chunk, job, part, paths) for part in parts]
        return _collect(as_completed(futures), progress)


def _collect(finished, progress: Callable[[int], None] | None) -> list[Row]:
    """The rows of each finished chunk (futures of local processes or Dask), in the order
    they finish, telling ``progress`` how many came."""
    out: list[Row] = []
    for fut in finished:
        rows = fut.result()
        out += rows
        if progress:
            progress(len(rows))
    return out


def _run_dask(job: Job, parts: list[list[int]], dask: str | DaskOptions, workers: int,
              progress: Callable[[int], None] | None, paths: int) -> list[Row]:
    """Client.map over the chunks on the cluster of ``dask`` (:mod:`geoauv.robust.cluster`:
    a LocalCluster of ``workers`` processes for "local", bounded waits, TLS)."""
    from distributed import as_completed as dask_completed

    options = DaskOptions(dask) if isinstance(dask, str) else dask
    with connected(options, workers) as client:
        futures = client.map(run_chunk, [job] * len(parts), parts, [paths] * len(parts),
                             pure=False)
        return _collect(dask_completed(futures), progress)
