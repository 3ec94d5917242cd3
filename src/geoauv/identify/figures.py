"""Figures of the identification experiments (matplotlib, PNG files)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from geoauv.identify.checks import failures  # noqa: E402
from geoauv.identify.decay import AXES, DecayFit  # noqa: E402
from geoauv.identify.tow import AxisResult  # noqa: E402


def _verdict_title(checks, accepted: bool) -> tuple[str, str]:
    """The checks' verdict for a figure title, and its colour."""
    failed = failures(checks)
    if not failed:
        return "self-checks passed", "black"
    names = "; ".join(f"{c.subject} {c.name}" for c in failed[:4])
    more = f" (+{len(failed) - 4} more)" if len(failed) > 4 else ""
    head = "ACCEPTED DESPITE FAILED CHECKS" if accepted else "FAILED CHECKS"
    return f"{head}: {names}{more}", "tab:red"


def plot_decay(fit: DecayFit, path: str | Path, accepted: bool = False) -> Path:
    """Measured (bias removed) and fitted body rate per record, with the residuals below; the
    title gives the self-checks' verdict (red when one failed)."""
    n = len(fit.records)
    fig, axes = plt.subplots(2, n, figsize=(4.5 * n, 6), sharex="col", squeeze=False,
                             gridspec_kw={"height_ratios": (3, 1)})
    for k, (record, model) in enumerate(zip(fit.records, fit.fitted, strict=True)):
        top, bottom = axes[0, k], axes[1, k]
        top.plot(record.time, np.degrees(record.rate), ".", ms=2, color="0.5", label="measured")
        top.plot(record.time, np.degrees(model), color="tab:red", lw=1.2, label="fitted model")
        top.set_title(record.name, fontsize=8)
        top.set_ylabel(f"{AXES[record.axis]} rate (deg/s)")
        top.grid(True, alpha=0.3)
        top.legend(loc="upper right", fontsize=8)
        bottom.plot(record.time, np.degrees(record.rate - model), ".", ms=2, color="tab:blue")
        bottom.set_ylabel("residual (deg/s)")
        bottom.set_xlabel("time after release t (s)")
        bottom.grid(True, alpha=0.3)
    fitted = ", ".join(f"{name} = {value:.4g} ± {1.96 * sigma:.2g} "
                       + ("m" if name == "z_B" else "kg m²")
                       for name, value, sigma in zip(fit.names, fit.values, fit.sigma,
                                                     strict=True) if name.startswith("D")
                       or name == "z_B")
    text, colour = _verdict_title(fit.checks, accepted)
    fig.suptitle(f"Free decay: {fitted} (95 %); residual rms "
                 f"{np.degrees(fit.residual_rms):.2f} deg/s\n{text}", color=colour)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_tow(results: tuple[AxisResult, ...], path: str | Path, accepted: bool = False) -> Path:
    """Drag force against speed per trial, with D v² at the mean D and its 95 % band."""
    fig, axes = plt.subplots(1, len(results), figsize=(4.5 * len(results), 4), squeeze=False)
    for ax, r in zip(axes[0], results, strict=True):
        v = np.linspace(0.0, 1.1 * (r.speed.max() if r.speed.size else 1.0), 100)
        ax.fill_between(v, r.interval[0] * v**2, r.interval[1] * v**2, color="tab:red",
                        alpha=0.2, label="95 % interval")
        ax.plot(v, r.drag * v**2, color="tab:red", label=f"D = {r.drag:.3g} kg/m")
        ax.plot(r.speed, r.force, "o", color="tab:blue", label="trials")
        ax.set_title(f"{r.axis}: C_D = {r.drag_coefficient:.3g}")
        ax.set_xlabel("speed ν (m/s)")
        ax.set_ylabel("drag force (N)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    text, colour = _verdict_title([c for r in results for c in r.checks], accepted)
    fig.suptitle(f"Falling-weight tow: drag force D_i ν² per axis\n{text}", color=colour)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
