"""Accuracy benchmark, report: the CSV files and the markdown tables of docs/benchmarks.md
(see :mod:`sma_grip_env.bench.accuracy`)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Sequence

from ...params import load_preset
from .analysis import check_targets, dominators
from .running import DEFAULT_DT_S, DEFAULT_METHOD, BenchProfile, Method, Row, methods

# ------------------------------------------------------------------ output
def _fmt(v) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf"
        return f"{v:.6g}"
    return str(v)


def write_csv(dicts: Sequence[dict], path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    keys: list[str] = []
    for d in dicts:
        keys += [k for k in d if k not in keys and not k.startswith("_")]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for d in dicts:
            w.writerow({k: _fmt(d.get(k, "")) for k in keys})  # (private "_" keys are not written)


def _sci(v: float, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if math.isinf(v):
        return "diverged"
    if v == 0:
        return "0"
    return f"{v:.{digits}e}" if (abs(v) < 1e-2 or abs(v) >= 1e4) else f"{v:.{digits + 1}g}"


def markdown_summary(summary: Sequence[dict], preset: str, dt_ms: float | None = None) -> str:
    """Table of the aggregated errors and cost of one preset (all methods; one dt or all)."""
    hdr = ("| method | dt ms | h ms | max dT K | max dθ deg | max dF N | close lat. err s | open lat. err s | "
           "cycle err s | cycle err % | wall ms / sim s | steps/s | Pareto |")
    lines = [hdr, "|" + "---|" * 2 + "---:|" * 11]
    lines[1] = "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|"
    for s in summary:
        if s["preset"] != preset or (dt_ms is not None and abs(s["dt_ms"] - dt_ms) > 1e-9):
            continue
        par = ("θ+all" if s.get("pareto_all") else "θ") if s.get("pareto_theta") else ("all" if s.get("pareto_all")
                                                                                      else "")
        lines.append(f"| {s['method']} | {s['dt_ms']:g} | {s['h_ms']:.3g} | {_sci(s['err_T_K'])} | "
                     f"{_sci(s['err_theta_deg'])} | {_sci(s['err_F_N'])} | {_sci(s['err_close_latency_s'])} | "
                     f"{_sci(s['err_open_latency_s'])} | {_sci(s['err_cycle_time_s'])} | "
                     f"{_sci(100 * s['err_cycle_rel'])} | {1e3 * s['wall_per_sim_s']:.3g} | "
                     f"{s['steps_per_s']:,.0f} | {par} |")
    return "\n".join(lines)


def markdown_default(rows: Sequence[Row], method: str = DEFAULT_METHOD, dt_ms: float = DEFAULT_DT_S * 1e3) -> str:
    """Per-profile errors of the default method at the env's dt (both presets)."""
    lines = ["| preset | profile | max dT K | max dθ deg | max dF N | ref close s | close err s | ref open s | "
             "open err s | ref cycle s | cycle err s | cycle err % |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r.method != method or abs(r.dt_ms - dt_ms) > 1e-9:
            continue
        f = r.flat()
        lines.append(f"| {r.preset} | {r.profile} | {_sci(f['err_T_K'])} | {_sci(f['err_theta_deg'])} | "
                     f"{_sci(f['err_F_N'])} | {f['ref_close_latency_s']:.3f} | {_sci(f['err_close_latency_s'])} | "
                     f"{f['ref_open_latency_s']:.3f} | {_sci(f['err_open_latency_s'])} | "
                     f"{f['ref_cycle_time_s']:.3f} | {_sci(f['err_cycle_time_s'])} | "
                     f"{_sci(100 * f['err_cycle_rel'])} |")
    return "\n".join(lines)


def markdown_targets(checks: Sequence[dict]) -> str:
    ok = lambda b: "n/a: no profile completes a grip cycle" if b is None else ("met" if b else "**MISSED**")  # noqa: E731
    lines = ["| preset | cycle-time error (target ≤ 1 % or ≤ 10 ms) | joint-angle error (≤ 0.5°) | "
             "temperature error (≤ 0.05 K) | on Pareto front (θ / all) |", "|---|---|---|---|---|"]
    for c in checks:
        cyc = ("" if c["cycle_ok"] is None else
               f"{1e3 * c['err_cycle_time_s']:.3g} ms = {100 * c['err_cycle_rel']:.3g} % ")
        lines.append(f"| {c['preset']} | {cyc}({ok(c['cycle_ok'])}) | {c['err_theta_deg']:.3g}° ({ok(c['theta_ok'])}) | "
                     f"{_sci(c['err_T_K'])} K ({ok(c['T_ok'])}) | "
                     f"{'yes' if c['pareto_theta'] else 'no'} / {'yes' if c['pareto_all'] else 'no'} |")
    return "\n".join(lines)


def markdown_ablation(summary: Sequence[dict], presets: Sequence[str], dt_ms: float = DEFAULT_DT_S * 1e3,
                      ms: Sequence[Method] | None = None) -> str:
    """What each scene/ablation drops, what it costs in error and saves in time (vs ``full``)."""
    ms = ms or methods()
    lab = {m.label: m for m in ms}
    lines = ["| preset | scene | drops | max dθ deg | max dT K | cycle err s | wall ms / sim s | time saved vs full |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    for preset in presets:
        by = {s["method"]: s for s in summary if s["preset"] == preset and abs(s["dt_ms"] - dt_ms) < 1e-9}
        base = by.get(DEFAULT_METHOD)
        for m in ms:
            if m.kind == "integrator":
                continue
            s = by.get(m.label)
            if s is None:
                if m.label in lab and not m.applies_to(load_preset(preset)):
                    lines.append(f"| {preset} | {m.label} | {m.drops} | — | — | — | — | no-op: the preset has none |")
                continue
            saved = (1 - s["wall_per_sim_s"] / base["wall_per_sim_s"]) * 100 if base else math.nan
            lines.append(f"| {preset} | {m.label} | {m.drops} | {_sci(s['err_theta_deg'])} | {_sci(s['err_T_K'])} | "
                         f"{_sci(s['err_cycle_time_s'])} | {1e3 * s['wall_per_sim_s']:.3g} | "
                         f"{'—' if m.label == DEFAULT_METHOD else f'{saved:.0f} %'} |")
    return "\n".join(lines)


def markdown_pareto(summary: Sequence[dict], preset: str, dt_ms: float = DEFAULT_DT_S * 1e3,
                    key: str = "pareto_theta") -> str:
    """The Pareto front (cost vs joint-angle error by default) at one control dt, cheapest first."""
    pts = sorted((s for s in summary if s["preset"] == preset and abs(s["dt_ms"] - dt_ms) < 1e-9 and s.get(key)),
                 key=lambda s: s["wall_per_sim_s"])
    lines = ["| method | wall ms / sim s | max dθ deg | max dT K | cycle err s |", "|---|---:|---:|---:|---:|"]
    for s in pts:
        name = f"**{s['method']}**" if s["method"] == DEFAULT_METHOD else s["method"]
        lines.append(f"| {name} | {1e3 * s['wall_per_sim_s']:.3g} | {_sci(s['err_theta_deg'])} | {_sci(s['err_T_K'])} | "
                     f"{_sci(s['err_cycle_time_s'])} |")
    return "\n".join(lines)


def markdown_costs(summary: Sequence[dict], preset: str, dt_ms: float = DEFAULT_DT_S * 1e3) -> str:
    """Repeated paired cost measurement at one dt: best-of-N, median and max over the rounds,
    the paired ratio to ``full`` and the errors (cheapest first)."""
    pts = sorted((s for s in summary if s["preset"] == preset and abs(s["dt_ms"] - dt_ms) < 1e-9
                  and s.get("cost_rounds")), key=lambda s: s["wall_per_sim_s"])
    if not pts:
        return "(no repeated cost measurement)"
    n = int(pts[0]["cost_rounds"])
    lines = [f"| method | best of {n} ms / sim s | median | max | ratio to full: median [10 %, 90 %] | "
             "rounds cheaper than full | max dθ deg | max dT K | cycle err s | Pareto |",
             "|---|---:|---:|---:|---|---:|---:|---:|---:|:---:|"]
    for s in pts:
        name = f"**{s['method']}**" if s["method"] == DEFAULT_METHOD else s["method"]
        par = ("θ+all" if s.get("pareto_all") else "θ") if s.get("pareto_theta") else ("all" if s.get("pareto_all")
                                                                                      else "")
        rat = ("—" if s["method"] == DEFAULT_METHOD or "ratio_vs_full_median" not in s else
               f"{s['ratio_vs_full_median']:.3f} [{s['ratio_vs_full_p10']:.3f}, {s['ratio_vs_full_p90']:.3f}]")
        share = ("—" if s["method"] == DEFAULT_METHOD or "share_cheaper_than_full" not in s else
                 f"{100 * s['share_cheaper_than_full']:.0f} %")
        lines.append(f"| {name} | {1e3 * s['wall_per_sim_s']:.4g} | {1e3 * s['wall_median_per_sim_s']:.4g} | "
                     f"{1e3 * s['wall_max_per_sim_s']:.4g} | {rat} | {share} | {_sci(s['err_theta_deg'])} | "
                     f"{_sci(s['err_T_K'])} | {_sci(s['err_cycle_time_s'])} | {par} |")
    return "\n".join(lines)


def markdown_duels(duels: Sequence[dict]) -> str:
    lines = ["| preset | a / b | rounds | a best / median ms per sim s | b best / median | ratio a/b: best-of-N | "
             "paired median [10 %, 90 %] | 95 % CI of the median | rounds a cheaper |",
             "|---|---|---:|---|---|---:|---|---|---:|"]
    for d in duels:
        lines.append(f"| {d['preset']} | {d['a']} / {d['b']} | {d['rounds']} | {d['a_best_ms_per_sim_s']:.4g} / "
                     f"{d['a_median_ms_per_sim_s']:.4g} | {d['b_best_ms_per_sim_s']:.4g} / {d['b_median_ms_per_sim_s']:.4g} | "
                     f"{d['ratio_best']:.3f} | {d['ratio_median']:.3f} [{d['ratio_p10']:.3f}, {d['ratio_p90']:.3f}] | "
                     f"[{d['ratio_median_ci95_lo']:.3f}, {d['ratio_median_ci95_hi']:.3f}] | "
                     f"{100 * d['share_a_cheaper']:.0f} % |")
    return "\n".join(lines)


def report(rows: Sequence[Row], summary: Sequence[dict], floors: dict | None = None,
           profs: dict[str, BenchProfile] | None = None) -> str:
    """The markdown report (the tables of docs/benchmarks.md)."""
    presets = list(dict.fromkeys(r.preset for r in rows))
    out = ["# Accuracy benchmark", ""]
    if profs:
        out += ["Profiles:", ""] + [f"* `{p.name}` ({p.duration_s:g} s): {p.description}" for p in profs.values()]
        out.append("")
    out += ["## Targets (default scene `full`, ROS2 h ≤ 5 ms, env dt 20 ms)", "", markdown_targets(check_targets(summary)),
            "", "## Default method per profile (dt 20 ms)", "", markdown_default(rows), "",
            "## Scenes and ablations (dt 20 ms)", "", markdown_ablation(summary, presets), ""]
    if floors:
        out += ["## Reference error floor (rtol 1e-11 vs 1e-12)", "",
                "| preset / profile | dT K | dθ deg | dF N | cycle s |", "|---|---:|---:|---:|---:|"]
        for k, e in floors.items():
            out.append(f"| {k} | {_sci(e['err_T_K'])} | {_sci(e['err_theta_deg'])} | {_sci(e['err_F_N'])} | "
                       f"{_sci(e['err_cycle_time_s'])} |")
        out.append("")
    for p in presets:
        dom = dominators(summary, p)
        out += [f"## Cost at dt 20 ms: paired repeats, preset `{p}`", "", markdown_costs(summary, p), "",
                f"`full` dominated on θ by: {', '.join(dom['theta']) or 'none'}; on all errors by: "
                f"{', '.join(dom['all']) or 'none'}", ""]
    for p in presets:
        out += [f"## Pareto front at dt 20 ms (cost vs max dθ), preset `{p}`", "", markdown_pareto(summary, p), ""]
    for p in presets:
        out += [f"## All methods, preset `{p}`", "", markdown_summary(summary, p), ""]
    return "\n".join(out)


def load_summary(path: str | Path) -> list[dict]:
    """Read ``accuracy_summary.csv`` back (numbers as floats)."""
    out = []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            d: dict = {}
            for k, v in row.items():
                try:
                    d[k] = float(v)
                except ValueError:
                    d[k] = v
            out.append(d)
    return out
