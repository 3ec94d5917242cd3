"""What `geoauv robust` writes: samples.csv, summary.json, figures, the worst sample's vehicle.

Percentiles are numpy's (linear interpolation). Parameter importance is Spearman's rank
correlation of each sampled column with the final position error (scipy.stats.spearmanr).
"""

from __future__ import annotations

import csv
from dataclasses import asdict
from pathlib import Path

import numpy as np

from geoauv.robust.flights import OUTCOMES, unread
from geoauv.robust.montecarlo import Job, Row
from geoauv.sensing.onboard import SensorErrors
from geoauv.tomlwrite import dumps
from geoauv.vehicle import Vehicle, vehicle_document

PERCENTILES = (50, 95, 99)


def write_samples(path: Path, job: Job, rows: list[Row], columns: list[str]) -> None:
    """samples.csv: index, seed, spawn key, sampled values, outcomes (full precision)."""
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["index", "seed", *columns, *OUTCOMES])
        for row in rows:
            writer.writerow([row.index, job.seed]
                            + [repr(float(row.values.get(c, float("nan")))) for c in columns]
                            + [repr(float(row.outcome[o])) for o in OUTCOMES])


def worst_index(rows: list[Row]) -> int:
    """The sample off the plan by the most (failures first, then the final position error)."""
    def badness(r: Row) -> tuple:
        return 1.0 - r.outcome["success"], r.outcome["final_position_m"], -r.index
    return max(rows, key=badness).index


def importance(rows: list[Row], columns: list[str]) -> dict[str, float]:
    """Spearman rank correlation of each sampled column with the final position error."""
    from scipy.stats import spearmanr

    target = np.array([r.outcome["final_position_m"] for r in rows])
    out = {}
    for c in columns:
        x = np.array([r.values[c] for r in rows])
        if np.ptp(x) == 0 or np.ptp(target) == 0 or len(rows) < 3:
            out[c] = 0.0
            continue
        out[c] = float(spearmanr(x, target).statistic)
    return dict(sorted(out.items(), key=lambda kv: -abs(kv[1])))


def summary(job: Job, rows: list[Row], columns: list[str], worst_file: str,
            mission: str) -> dict:
    """summary.json: success rate, percentiles, saturation, the worst sample, importance
    (of the sampled columns the flight reads; the others, kept in samples.csv, listed)."""
    data = {name: np.array([r.outcome[name] for r in rows]) for name in OUTCOMES}
    worst = worst_index(rows)
    by_index = {r.index: r for r in rows}
    return {
        "mission": mission,
        "samples": len(rows),
        "seed": job.seed,
        "uncertainty": job.uncertainty.source,
        "flight": asdict(job.options),
        "success_rate": float(data["success"].mean()),
        "success_definition": f"final position error <= {job.options.tolerance[0]} m and "
                              f"final attitude error <= {job.options.tolerance[1]} deg",
        **{name: {f"p{q}": float(np.percentile(data[name], q)) for q in PERCENTILES}
           for name in OUTCOMES[1:5]},
        "saturated_fraction": {"mean": float(np.mean(data["saturated_fraction"])),
                               "max": float(np.max(data["saturated_fraction"]))},
        "worst": {"index": worst, "seed": job.seed, "spawn_key": [worst],
                  "seed_sequence": f"numpy.random.SeedSequence({job.seed}, "
                                   f"spawn_key=({worst},))",
                  **by_index[worst].outcome, "vehicle_file": worst_file},
        "importance_spearman_final_position": importance(
            rows, [c for c in columns if not unread(job.options, c)]),
        "unread_by_the_flight": [c for c in columns if unread(job.options, c)],
    }


def vehicle_toml(vehicle: Vehicle, comment: str, sensors: SensorErrors | None = None) -> str:
    """A vehicle file of ``vehicle`` with every number at full precision, and the
    ``[sensors]`` table of its sensors' errors when given."""
    doc = vehicle_document(vehicle)
    if sensors is not None:
        doc["sensors"] = sensors.document()
    return dumps(doc, header=comment)


def write_if_readable(path: Path, text: str) -> str | None:
    """Write the vehicle file ``text`` to ``path`` if the vehicle reader accepts it, else
    write nothing (never a file that geoauv itself refuses to read) and return the reader's
    one line: a sample can draw m1, m2 or m3 below its mass W/g (with the shipped uncertainty
    file, m2 in about 8 % of samples), a negative added mass that no vehicle file may hold."""
    from geoauv.errors import GeoauvError

    path.write_text(text, encoding="utf-8")
    try:
        Vehicle.load(path)
    except GeoauvError as exc:
        path.unlink()
        return str(exc).replace(str(path), path.name)
    return None


def below_mass(vehicle: Vehicle) -> str:
    """The translational metric entries m_i of a sampled vehicle drawn below its mass (by
    the vehicle reader's WEIGHT_TOLERANCE): a negative added mass, which no vehicle file
    may hold, though the flight takes G as drawn; '' when there is none."""
    from geoauv.vehicle import WEIGHT_TOLERANCE

    low = [f"m{i + 1} = {m:.4g} kg" for i, m in enumerate(np.diag(vehicle.metric)[:3])
           if m < vehicle.mass * (1 - WEIGHT_TOLERANCE)]
    return "" if not low else (f"its sampled {', '.join(low)} below its mass "
                               f"{vehicle.mass:.4g} kg (a negative added mass, which the "
                               "uncertainty's spread allows and the flight took as drawn)")


def figures(folder: Path, rows: list[Row], paths: list, plan_pose: np.ndarray,
            ranking: dict[str, float], tolerance: tuple[float, float] = (0.05, 2.0),
            shown: int = 15) -> list[Path]:
    """tube.png (flown paths around the plan), errors.png (histograms of the final and
    largest errors against the success ``tolerance``, m and deg), importance.png (the
    ``shown`` parameters of largest |Spearman| correlation, out of the sampled ones the
    flight reads)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for (ax, (i, j, labels)) in zip(axes, ((0, 2, ("x (m)", "z (m, down)")),
                                           (0, 1, ("x (m)", "y (m)"))), strict=True):
        for p in paths:
            ax.plot(p[:, i], p[:, j], color="tab:blue", alpha=0.25, lw=0.8)
        ax.plot(plan_pose[:, i, 3], plan_pose[:, j, 3], color="k", lw=2, label="plan")
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].invert_yaxis()
    axes[0].legend()
    fig.suptitle(f"{len(paths)} flown paths (sampled truths) around the plan")
    fig.tight_layout()
    out.append(_save(fig, folder / "tube.png"))
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for ax, name in zip(axes.ravel(), OUTCOMES[1:5], strict=True):
        values = np.array([r.outcome[name] for r in rows])
        ax.hist(values, bins=30, color="tab:orange")
        limit = tolerance[0] if name.endswith("_m") else tolerance[1]
        ax.axvline(limit, color="tab:red", ls="--", lw=1,
                   label=f"tolerance {limit:g} {'m' if name.endswith('_m') else 'deg'}")
        ax.set_xlabel(name.replace("_", " ").replace(" m", " (m)").replace(" deg", " (deg)"))
        ax.set_ylabel("samples")
        ax.legend(fontsize=8)
    success = np.mean([r.outcome["success"] for r in rows])
    fig.suptitle(f"Errors of {len(rows)} flights on sampled truths: {success:.1%} within "
                 f"tolerance at the end ({tolerance[0]:g} m, {tolerance[1]:g} deg)")
    fig.tight_layout()
    out.append(_save(fig, folder / "errors.png"))
    names = list(ranking)[:shown]
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(names) + 1.5))
    ax.barh(names[::-1], [ranking[n] for n in names[::-1]], color="tab:green")
    ax.set_xlabel("Spearman rank correlation with the final position error")
    ax.set_title(f"The {len(names)} of {len(ranking)} sampled parameters read most correlated "
                 "with the final position error" if len(names) < len(ranking) else
                 f"All {len(ranking)} sampled parameters read: correlation with the final "
                 "position error", fontsize=9)
    fig.tight_layout()
    out.append(_save(fig, folder / "importance.png"))
    return out


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
