"""Figures of a command-rate flight: flown path against the plan (and the open-loop flight),
tracking error over time, thrust split into feedforward and feedback with the limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from geoauv import se3
from geoauv.control.flight import errors
from geoauv.plots import (
    PLAN_STYLE,
    POSE_LABELS,
    _series_panel,
    finish_thruster_grid,
    plt,
    thruster_grid,
)

CLOSED_STYLE = {"color": "tab:blue", "lw": 1.2}
OPEN_STYLE = {"color": "tab:red", "lw": 1.0, "ls": "--"}


def _pose_series(flight) -> np.ndarray:
    return np.hstack((flight.sim.position, np.degrees(flight.sim.euler)))


def _padded(series: np.ndarray, rows: int) -> np.ndarray:
    """``series`` on the first ``rows`` command steps, NaN (not drawn) after a flight that
    ended early at the surface."""
    out = np.full((rows, series.shape[1]), np.nan)
    out[:min(rows, len(series))] = series[:rows]
    return out


def _label(flight) -> str:
    s = flight.result.settings
    return f"flown: {s.control}, {s.feedback} feedback, {s.rate_hz:g} Hz"


def plot_flown(flight, path: Path, compare=None) -> Path:
    """Pose against time: the plan, the flight, and the open-loop flight beside it."""
    plan = np.hstack((flight.plan_pose[:, :3, 3],
                      np.degrees([se3.matrix_to_euler(r) for r in flight.plan_pose[:, :3, :3]])))
    series = [(plan, "planned", PLAN_STYLE), (_pose_series(flight), _label(flight), CLOSED_STYLE)]
    if compare is not None:
        series.append((_padded(_pose_series(compare), len(flight.t)),
                       "open loop (feedforward alone)", OPEN_STYLE))
    truth = flight.result.truth_vehicle
    return _series_panel(flight.t, series, POSE_LABELS,
                         f"Flown against planned — {flight.planned.mission.name} on {truth}",
                         path, depth_panel=2, marks=flight.planned.plan.start_times[1:])


def plot_tracking_error(flight, path: Path, compare=None) -> Path:
    """Position (m), attitude (deg) and depth (m) error over time against the tolerance."""
    pos_tol, att_tol = flight.result.settings.tolerance
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    runs = [(flight, _label(flight), CLOSED_STYLE)]
    if compare is not None:
        runs.append((compare, "open loop", OPEN_STYLE))
    for run, label, style in runs:
        states = np.column_stack((run.sim.position, run.sim.quaternion))
        for ax, series in zip(axes, errors(run.plan_pose, states), strict=True):
            ax.semilogy(run.t, series + 1e-12, label=label, **style)
    for ax, name, tol in zip(axes, ("position error (m)", "attitude error (deg)",
                                    "depth error (m)"), (pos_tol, att_tol, None), strict=True):
        if tol is not None:
            ax.axhline(tol, color="k", ls=":", lw=1, label="tolerance at the end")
        ax.set_ylabel(name)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time t (s)")
    fig.suptitle(f"Tracking error — {flight.planned.mission.name} on {flight.result.truth_vehicle}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_thrust_split(flight, path: Path) -> Path:
    """Per thruster: the plan's feedforward, the controller's feedback, the total, the limits."""
    result = flight.result
    fig, panels = thruster_grid(flight.planned.vehicle)
    t = result.t[:-1]
    for k, ax in enumerate(panels):
        ax.step(t, result.feedforward[:, k], where="post", color="tab:orange",
                label="feedforward (plan)")
        ax.step(t, result.commands[:, k] - result.feedforward[:, k], where="post",
                color="tab:green", lw=0.8, label="feedback")
        ax.step(t, result.commands[:, k], where="post", color="tab:blue", lw=1.0,
                label="commanded")
    return finish_thruster_grid(fig, panels, f"Thrust split — {_label(flight)}; limits dashed; "
                                f"{100 * result.saturated_fraction:.1f} % of steps at a limit",
                                path)


def control_figures(flight, folder: Path, compare=None) -> list[Path]:
    """flown.png, tracking_error.png and thrust_split.png of a command-rate flight."""
    return [plot_flown(flight, folder / "flown.png", compare),
            plot_tracking_error(flight, folder / "tracking_error.png", compare),
            plot_thrust_split(flight, folder / "thrust_split.png")]
