"""Figures of simulated and planned motions (matplotlib, written to PNG files).

Positions are in metres in inertial axes (s3 down: depth is +z), angles in degrees (zyx).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from geoauv.simulate import SimulationResult  # noqa: E402

POSE_LABELS = ("x (m)", "y (m)", "depth z (m, axis down)",
               "roll φ (deg)", "pitch θ (deg)", "yaw ψ (deg)")
VELOCITY_LABELS = ("ν1 surge (m/s)", "ν2 sway (m/s)", "ν3 heave (m/s)",
                   "Ω1 roll rate (deg/s)", "Ω2 pitch rate (deg/s)", "Ω3 yaw rate (deg/s)")


def _six_panel(t: np.ndarray, series: np.ndarray, labels: tuple[str, ...], title: str,
               path: Path, depth_panel: int | None = None) -> Path:
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for k, ax in enumerate(axes.T.flat):
        ax.plot(t, series[:, k], color="tab:blue")
        ax.set_ylabel(labels[k])
        ax.grid(True, alpha=0.3)
        if k == depth_panel:
            ax.invert_yaxis()  # depth grows downwards, as in the water
    for ax in axes[-1]:
        ax.set_xlabel("time t (s)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_pose(result: SimulationResult, path: str | Path, title: str = "Pose") -> Path:
    """All six pose coordinates against time: position (m) and zyx Euler angles (deg)."""
    series = np.hstack((result.position, np.degrees(result.euler)))
    return _six_panel(result.t, series, POSE_LABELS, title, Path(path), depth_panel=2)


def plot_velocity(
    result: SimulationResult, path: str | Path, title: str = "Body velocity"
) -> Path:
    """Body-frame velocity xi = (nu, Omega) against time (m/s and deg/s)."""
    series = np.hstack((result.body_velocity[:, :3], np.degrees(result.body_velocity[:, 3:])))
    return _six_panel(result.t, series, VELOCITY_LABELS, title, Path(path))
