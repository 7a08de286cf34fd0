"""Accuracy benchmark, plots: work–precision and the Pareto front at the env's dt
(matplotlib, imported when a plot is drawn; see :mod:`sma_grip_env.bench.accuracy`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from .running import DEFAULT_DT_S, DEFAULT_METHOD, TARGETS

def plot_work_precision(summary: Sequence[dict], path: str | Path, presets: Sequence[str] | None = None) -> None:
    """Error against cost (log-log), one line per method through its control dts; the env's
    default (full, dt 20 ms) starred; target levels dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = list(presets or dict.fromkeys(s["preset"] for s in summary))
    panels = (("err_theta_deg", "max |Δθ| (deg)", TARGETS["theta_deg"]),
              ("err_T_K", "max |ΔT| (K)", TARGETS["T_K"]),
              ("err_cycle_time_s", "cycle-time error (s)", TARGETS["cycle_abs_s"]))
    fig, axes = plt.subplots(len(presets), len(panels), figsize=(5.2 * len(panels), 4.3 * len(presets)),
                             squeeze=False)
    labels = list(dict.fromkeys(s["method"] for s in summary))
    cmap = plt.get_cmap("tab20")
    floor = 1e-12
    for i, preset in enumerate(presets):
        for j, (key, ylabel, target) in enumerate(panels):
            ax = axes[i][j]
            for c, lab in enumerate(labels):
                pts = sorted((s for s in summary if s["preset"] == preset and s["method"] == lab and s["stable"]),
                             key=lambda s: s["dt_ms"])
                if not pts:
                    continue
                x = [p["wall_per_sim_s"] for p in pts]
                y = [max(p[key], floor) if math.isfinite(p[key]) else math.nan for p in pts]
                style = "-" if pts[0]["kind"] != "ablation" else "--"
                ax.plot(x, y, style, marker="o", ms=3, color=cmap(c % 20), lw=2.2 if lab == DEFAULT_METHOD else 1,
                        label=lab)
                for p, xx, yy in zip(pts, x, y):
                    if lab == DEFAULT_METHOD and abs(p["dt_ms"] - DEFAULT_DT_S * 1e3) < 1e-9:
                        ax.plot([xx], [yy], "*", ms=16, color="k", zorder=5, label="env default (dt 20 ms)")
            ax.axhline(target, color="r", ls=":", lw=1)
            if not any(np.isfinite(ln.get_ydata()).any() for ln in ax.get_lines()[:-1]):
                ax.text(0.5, 0.5, "no data (no grip cycle completes)", ha="center", transform=ax.transAxes)
            else:
                ax.set_xscale("log")
                ax.set_yscale("log")
            ax.set_xlabel("wall time per simulated second (s/s)")
            ax.set_ylabel(ylabel)
            ax.set_title(f"{preset}: {ylabel}")
            ax.grid(True, which="both", alpha=0.3)
    h, lab = axes[0][0].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=min(6, len(lab)), fontsize=8)
    fig.suptitle("work–precision: error against the reference (max over the standard profiles) vs cost; "
                 "points along a line: dt = 1, 5, 10, 20, 50 ms (right to left)")
    fig.tight_layout(rect=(0, 0.12, 1, 0.96))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_pareto(summary: Sequence[dict], path: str | Path, dt_ms: float = DEFAULT_DT_S * 1e3,
                presets: Sequence[str] | None = None) -> None:
    """Cost vs max joint-angle error of every method at one control dt (the env's 20 ms), the
    Pareto front drawn as a staircase, the env default starred."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = list(presets or dict.fromkeys(s["preset"] for s in summary))
    fig, axes = plt.subplots(1, len(presets), figsize=(6.5 * len(presets), 5.0), squeeze=False)
    for ax, preset in zip(axes[0], presets):
        pts = [s for s in summary if s["preset"] == preset and abs(s["dt_ms"] - dt_ms) < 1e-9 and s["stable"]]
        for s in pts:
            star = s["method"] == DEFAULT_METHOD
            ax.plot(s["wall_per_sim_s"], s["err_theta_deg"], "*" if star else "o", ms=15 if star else 5,
                    color="k" if star else ("tab:red" if s.get("pareto_theta") else "tab:gray"), zorder=4)
            ax.annotate(s["method"], (s["wall_per_sim_s"], s["err_theta_deg"]), fontsize=7, xytext=(4, 3),
                        textcoords="offset points")
        front = sorted((s for s in pts if s.get("pareto_theta")), key=lambda s: s["wall_per_sim_s"])
        if front:
            ax.step([s["wall_per_sim_s"] for s in front], [s["err_theta_deg"] for s in front], where="post",
                    color="tab:red", lw=1, alpha=0.6)
        ax.axhline(TARGETS["theta_deg"], color="r", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time per simulated second (s/s)")
        ax.set_ylabel("max |Δθ| (deg), max over the standard profiles")
        ax.set_title(f"{preset}: methods at dt = {dt_ms:g} ms (red: Pareto front)")
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
