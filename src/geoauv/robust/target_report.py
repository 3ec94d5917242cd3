"""What planning to a success target writes: summary.json and tradeoff.png (success against
duration, each candidate with its 95 % Wilson interval, the chosen one marked)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from geoauv.robust.target import Evaluation, Search


def _evaluation(ev: Evaluation) -> dict:
    low, high = ev.interval
    c = ev.candidate
    return {"label": c.label, "duration_s": c.duration, "thrust_margin": c.margin,
            "stretch": c.stretch, "samples": ev.samples, "successes": ev.successes,
            "success_rate": ev.rate, "wilson_95": [low, high], "decision": ev.decision}


def summary(search: Search, chosen: Evaluation | None, nominal: dict, file_name: str | None,
            why: str) -> dict:
    """summary.json: the target, the rule, the plan reached (or the highest success and why
    not), against the nominal plan (its duration and the margin it leaves), every
    evaluation and the flights used."""
    job = search.job
    data = {
        "target_success": search.target,
        "confidence": "95 % two-sided Wilson score interval; reached when its lower end >= "
                      "the target",
        "success_definition": search.rule.text(),
        "reached": chosen is not None,
        "uncertainty": job.uncertainty.source,
        "seed": job.seed,
        "flight": asdict(job.options),
        "max_samples_per_candidate": search.samples,
        "nominal": nominal,
        "evaluations": [_evaluation(e) for e in search.evaluations],
        "evaluation_count": len(search.evaluations),
        "samples_used": search.flights,
    }
    if chosen is not None:
        data["chosen"] = {**_evaluation(chosen), "file": file_name}
        data["added_duration_s"] = chosen.candidate.duration - nominal["duration_s"]
        data["margin_against_nominal"] = chosen.candidate.margin - nominal["thrust_margin"]
    else:
        data["highest"] = _evaluation(search.highest())
        data["why"] = why
    return data


def tradeoff_figure(path: Path, search: Search, chosen: Evaluation | None,
                    nominal: dict) -> Path:
    """Success rate against total duration: each evaluation with its Wilson interval, the
    target, the nominal plan's duration and the chosen candidate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.8))
    for ev in sorted(search.evaluations, key=lambda e: e.candidate.duration):
        low, high = ev.interval
        colour = "tab:green" if ev.decision == "reached" else "tab:red"
        bar = [[max(0.0, ev.rate - low)], [max(0.0, high - ev.rate)]]
        ax.errorbar(ev.candidate.duration, ev.rate, yerr=bar, fmt="o", color=colour, capsize=4)
        ax.annotate(f"{ev.candidate.label}\n{ev.samples} flights",
                    (ev.candidate.duration, ev.rate), textcoords="offset points",
                    xytext=(6, -24 if ev.rate > 0.5 else 8), fontsize=7,
                    bbox={"fc": "white", "ec": "none", "alpha": 0.8})
    if chosen is not None:
        ax.plot(chosen.candidate.duration, chosen.rate, marker="*", markersize=18,
                color="gold", markeredgecolor="k", linestyle="none", label="chosen")
    ax.axhline(search.target, color="k", linestyle="--", lw=1,
               label=f"target {search.target:g}")
    ax.axvline(nominal["duration_s"], color="tab:blue", linestyle=":", lw=1,
               label=f"nominal plan {nominal['duration_s']:.1f} s")
    ax.set_xlabel("plan duration (s)")
    ax.set_ylabel("success rate (95 % Wilson interval)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title("Success against duration (green: reached, red: missed)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
