"""Figures of simulated and planned motions (matplotlib, written to PNG files).

Positions are in metres in inertial axes (s3 down: depth is +z), angles in degrees (zyx).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from geoauv import se3  # noqa: E402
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
        _readable_limits(ax, series[:, k])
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


def _series_panel(t: np.ndarray, series: list[tuple[np.ndarray, str, dict]],
                  labels: tuple[str, ...], title: str, path: Path, rows: int = 3,
                  depth_panel: int | None = None, marks: np.ndarray | None = None) -> Path:
    """Panels of several time series each (e.g. planned and simulated), one per column."""
    fig, axes = plt.subplots(rows, len(labels) // rows, figsize=(12, 2.6 * rows + 1),
                             sharex=True, squeeze=False)
    for k, ax in enumerate(axes.T.flat):
        for data, label, style in series:
            ax.plot(t, data[:, k], label=label, **style)
        _readable_limits(ax, np.concatenate([data[:, k] for data, _, _ in series]))
        ax.set_ylabel(labels[k])
        ax.grid(True, alpha=0.3)
        for m in marks if marks is not None else ():
            ax.axvline(m, color="0.6", lw=0.8, ls=":")
        if k == depth_panel:
            ax.invert_yaxis()
    for ax in axes[-1]:
        ax.set_xlabel("time t (s)")
    axes.flat[0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _readable_limits(ax, values: np.ndarray) -> None:
    """Keep a nearly constant series flat instead of magnifying its round-off."""
    ax.ticklabel_format(axis="y", useOffset=False)
    center = float(np.mean(values))
    if np.ptp(values) < 1e-6 * max(1.0, abs(center)):
        pad = max(0.05 * abs(center), 0.01)
        ax.set_ylim(center - pad, center + pad)


PLAN_STYLE = {"color": "tab:orange", "lw": 2.5, "alpha": 0.6}
SIM_STYLE = {"color": "tab:blue", "lw": 1.0, "ls": "--"}


def thruster_grid(vehicle) -> tuple:
    """A figure with one panel per thruster (two columns), each titled, with its thrust
    limits (N) dashed red: (fig, the panels in thruster order)."""
    n = len(vehicle.thrusters)
    rows = (n + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(12, 2.4 * rows + 1), sharex=True, squeeze=False)
    low, high = vehicle.thrust_limits
    for k, ax in enumerate(axes.flat[:n]):
        thruster = vehicle.thrusters[k]
        for limit in (low[k], high[k]):
            ax.axhline(limit, color="tab:red", ls="--", lw=1, label="thrust limit"
                       if limit == high[k] else None)
        ax.set_title(f"u{k + 1}: {thruster.name} ({thruster.motor.name})", fontsize=9)
        ax.set_ylabel("thrust (N)")
        ax.grid(True, alpha=0.3)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time t (s)")
    return fig, list(axes.flat[:n])


def finish_thruster_grid(fig, panels: list, title: str, path: Path) -> Path:
    """Legend on the first panel, the title, and the figure written to ``path``."""
    panels[0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_thrust(flight, path: Path) -> Path:
    """Thrust per motor against time with the thrust limits (as thesis figs. 4.2, 4.4, 4.6)."""
    vehicle = flight.planned.vehicle
    fig, panels = thruster_grid(vehicle)
    marks = flight.planned.plan.start_times[1:]
    for k, ax in enumerate(panels):
        ax.plot(flight.t, flight.thrust[:, k], color="tab:blue", label="allocated thrust")
        for m in marks:
            ax.axvline(m, color="0.6", lw=0.8, ls=":")
    return finish_thruster_grid(fig, panels, f"Thruster commands — {flight.planned.mission.name}"
                                f" on {vehicle.name} (segment boundaries dotted)", path)


def plot_mission_pose(flight, path: Path) -> Path:
    """All six pose coordinates, planned and simulated."""
    def six(poses_pos, rots):
        return np.hstack((poses_pos, np.degrees([se3.matrix_to_euler(r) for r in rots])))

    plan = six(flight.plan_pose[:, :3, 3], flight.plan_pose[:, :3, :3])
    sim = six(flight.sim.position, flight.sim.rotation)
    return _series_panel(flight.t, [(plan, "planned", PLAN_STYLE), (sim, "simulated", SIM_STYLE)],
                         POSE_LABELS, f"Pose — {flight.planned.mission.name}", path,
                         depth_panel=2, marks=flight.planned.plan.start_times[1:])


def plot_velocity_position(flight, path: Path) -> Path:
    """Inertial velocity and position, planned and simulated (as thesis figs. 4.3, 4.5)."""
    plan_vel = np.einsum("nij,nj->ni", flight.plan_pose[:, :3, :3], flight.plan_velocity[:, :3])
    sim_vel = flight.sim.inertial_velocity[:, :3]
    labels = ("velocity ṙ1 (m/s)", "position r1 = x (m)", "velocity ṙ2 (m/s)",
              "position r2 = y (m)", "velocity ṙ3 (m/s, down)", "depth r3 = z (m)")
    plan = np.column_stack((plan_vel[:, 0], flight.plan_pose[:, 0, 3], plan_vel[:, 1],
                            flight.plan_pose[:, 1, 3], plan_vel[:, 2], flight.plan_pose[:, 2, 3]))
    sim = np.column_stack((sim_vel[:, 0], flight.sim.position[:, 0], sim_vel[:, 1],
                           flight.sim.position[:, 1], sim_vel[:, 2], flight.sim.position[:, 2]))
    order = [0, 2, 4, 1, 3, 5]  # velocities in the left column, positions in the right
    return _series_panel(flight.t, [(plan[:, order], "planned", PLAN_STYLE),
                                    (sim[:, order], "simulated", SIM_STYLE)],
                         tuple(labels[k] for k in order),
                         f"Inertial velocity and position — {flight.planned.mission.name}", path,
                         depth_panel=5, marks=flight.planned.plan.start_times[1:])


def plot_tracking(flight, path: Path) -> Path:
    """Planned-minus-flown position (m) and attitude (deg) error, one panel each.

    The continuous proof (no command rate) on a log scale against its 1e-6 agreement; a
    command-rate flight on a linear scale against its own tolerance (--tolerance), titled
    with what was flown (controller, feedback, rate, truth vehicle).
    """
    fig, (ax_p, ax_a) = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    position, attitude = flight.position_error, np.degrees(flight.attitude_error)
    name = flight.planned.mission.name
    if flight.result is None:
        tiny = 1e-17
        ax_p.semilogy(flight.t, position + tiny, color="tab:blue")
        ax_a.semilogy(flight.t, attitude + tiny, color="tab:purple")
        ax_p.axhline(1e-6, color="tab:red", ls="--", lw=1, label="1e-6 m")
        ax_a.axhline(np.degrees(1e-6), color="tab:red", ls="--", lw=1, label="1e-6 rad")
        title = (f"Continuous proof: full-dynamics simulation against the plan, open loop — "
                 f"{name} (rtol {flight.rtol:g})")
    else:
        s = flight.result.settings
        ax_p.plot(flight.t, position, color="tab:blue")
        ax_a.plot(flight.t, attitude, color="tab:purple")
        ax_p.axhline(s.tolerance[0], color="tab:red", ls="--", lw=1,
                     label=f"tolerance {s.tolerance[0]:g} m")
        ax_a.axhline(s.tolerance[1], color="tab:red", ls="--", lw=1,
                     label=f"tolerance {s.tolerance[1]:g} deg")
        ax_p.set_ylim(bottom=0)
        ax_a.set_ylim(bottom=0)
        truth = flight.truth.name if flight.truth is not None else flight.planned.vehicle.name
        how = ("open loop (the feedforward alone)" if s.control == "open" else
               f"under {s.control.upper()} control ({s.feedback} feedback)")
        title = f"Tracking error — {name} flown {how} at {s.rate_hz:g} Hz on {truth}"
    ax_p.set_ylabel("position error (m)")
    ax_a.set_ylabel("attitude error (deg)")
    ax_a.set_xlabel("time t (s)")
    for ax in (ax_p, ax_a):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _box_faces(center: np.ndarray, rot: np.ndarray, dims: tuple[float, float, float]) -> list:
    half = np.array(dims) / 2.0
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    world = center + (rot @ (corners * half).T).T
    faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    return [world[f] for f in faces]


def plot_path_3d(flight, path: Path, bodies: int = 9) -> Path:
    """3-D path with the vehicle's body and heading drawn along it (as thesis fig. 4.1)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    vehicle = flight.planned.vehicle
    fig = plt.figure(figsize=(9, 8))
    ax = fig.add_subplot(projection="3d")
    plan, sim = flight.plan_pose[:, :3, 3], flight.sim.position
    ax.plot(*plan.T, color="tab:orange", lw=3, alpha=0.5, label="planned path")
    ax.plot(*sim.T, color="tab:blue", lw=1, ls="--", label="simulated path")
    span = max(np.ptp(sim, axis=0).max(), 0.5)
    scale = 0.12 * span / max(vehicle.dimensions)
    dims = tuple(d * max(scale, 1.0) for d in vehicle.dimensions)
    for k in np.linspace(0, len(flight.t) - 1, bodies).astype(int):
        rot = flight.sim.rotation[k]
        ax.add_collection3d(Poly3DCollection(_box_faces(sim[k], rot, dims), alpha=0.35,
                                             facecolor="0.7", edgecolor="0.3", lw=0.5))
        ax.quiver(*sim[k], *(rot[:, 0] * 1.6 * dims[0]), color="tab:red", lw=1.5)
    mid = (sim.max(axis=0) + sim.min(axis=0)) / 2
    _draw_obstacles(ax, flight.planned.mission.obstacles, mid, span / 1.6)
    ax.scatter(*sim[0], color="green", s=40, label="start")
    ax.scatter(*sim[-1], color="black", s=40, label="end")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("depth z (m)")
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, strict=True):
        setter(c - span / 1.6, c + span / 1.6)
    ax.invert_zaxis()  # depth grows downwards
    ax.plot(sim[:, 0], sim[:, 1], np.full(len(sim), mid[2] + span / 1.6), color="0.6", lw=1,
            label="path seen from above")
    ax.view_init(elev=22, azim=-35)
    ax.set_title(f"{flight.planned.mission.name}: path, body and heading (red: bow b1)")
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=5, fontsize=8,
               frameon=False)  # below the axes: it hides no label or marker
    fig.subplots_adjust(left=0.02, right=0.98, top=0.95, bottom=0.07)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _draw_obstacles(ax, obstacles, mid: np.ndarray, half: float) -> None:
    """Boxes (red, translucent) and half-space boundaries (a patch over the plotted x, y)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    for o in obstacles.items:
        if o.kind == "box":
            low = np.maximum(o.low, mid - half)  # clipped to the plotted cube
            high = np.minimum(o.high, mid + half)
            faces = _box_faces((low + high) / 2, np.eye(3), tuple(high - low))
            ax.add_collection3d(Poly3DCollection(faces, alpha=0.2, facecolor="tab:red",
                                                 edgecolor="tab:red", lw=0.5))
            ax.text(*low, o.name, fontsize=7)
        elif abs(o.normal[2]) > 1e-6:  # boundary plane n . r = d, solved for z
            x, y = np.meshgrid(*(np.linspace(c - half, c + half, 2) for c in mid[:2]))
            z = (o.offset - o.normal[0] * x - o.normal[1] * y) / o.normal[2]
            ax.plot_surface(x, y, z, alpha=0.15, color="tab:cyan")
            ax.text(x[0, 0], y[0, 0], z[0, 0], o.name, fontsize=7)


def mission_figures(flight, folder: Path) -> list[Path]:
    """Every figure of a mission run, written into ``folder``."""
    return [plot_thrust(flight, folder / "thrust.png"),
            plot_velocity_position(flight, folder / "velocity_position.png"),
            plot_mission_pose(flight, folder / "pose.png"),
            plot_tracking(flight, folder / "tracking.png"),
            plot_path_3d(flight, folder / "path3d.png")]
