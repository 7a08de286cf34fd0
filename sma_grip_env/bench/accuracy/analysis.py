"""Accuracy benchmark, analysis: aggregation over the profiles, Pareto fronts (with the
paired repeated cost measurement) and the targets (see :mod:`sma_grip_env.bench.accuracy`)."""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np

from .running import DEFAULT_DT_S, DEFAULT_METHOD, TARGETS, Row

# ------------------------------------------------------------------ aggregation, Pareto, targets
SUMMARY_ERRORS = ("err_T_K", "err_theta_deg", "err_F_N", "err_close_latency_s", "err_open_latency_s",
                  "err_cycle_time_s", "err_cycle_rel")


def summarize(rows: Iterable[Row], costs: dict | None = None) -> list[dict]:
    """Aggregate over profiles per (preset, method, dt): max of each error, total wall time over
    total simulated time.

    ``costs[preset][method]``: per-round wall time per simulated second at the env's dt
    (:func:`cost_repeats`); where given, the entry at that dt takes its best-of-N as
    ``wall_per_sim_s`` and records the spread (median, max over the rounds) and the paired
    ratio to ``full`` (median, 10th and 90th percentile, share of rounds it was cheaper)."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r.preset, r.method, r.dt_ms), []).append(r)
    out = []
    for (preset, method, dt_ms), rs in groups.items():
        flats = [r.flat() for r in rs]
        d = {"preset": preset, "method": method, "kind": rs[0].kind, "integrator": rs[0].integrator,
             "substep_ms": rs[0].substep_ms, "dt_ms": dt_ms, "h_ms": rs[0].h_ms,
             "n_profiles": len(rs), "stable": int(all(r.stable for r in rs)),
             "wall_per_sim_s": sum(r.wall_s for r in rs) / sum(r.sim_s for r in rs),
             "steps_per_s": sum(r.n_steps for r in rs) / sum(r.wall_s for r in rs)}
        for k in SUMMARY_ERRORS:
            vals = [f[k] for f in flats if not math.isnan(f[k])]
            d[k] = max(vals) if vals else math.nan
        c = (costs or {}).get(preset, {})
        if method in c and abs(dt_ms - DEFAULT_DT_S * 1e3) < 1e-9:
            w = np.asarray(c[method])
            d["wall_per_sim_s"] = float(np.min(w))
            d["steps_per_s"] = 1.0 / (DEFAULT_DT_S * d["wall_per_sim_s"])
            d["cost_rounds"] = int(w.size)
            d["wall_median_per_sim_s"] = float(np.median(w))
            d["wall_max_per_sim_s"] = float(np.max(w))
            d["_cost_rounds"] = w
            if DEFAULT_METHOD in c:
                ratio = w / np.asarray(c[DEFAULT_METHOD])
                d["ratio_vs_full_median"] = float(np.median(ratio))
                d["ratio_vs_full_p10"] = float(np.percentile(ratio, 10))
                d["ratio_vs_full_p90"] = float(np.percentile(ratio, 90))
                d["share_cheaper_than_full"] = float(np.mean(ratio < 1.0))
        out.append(d)
    mark_pareto(out)
    return out


def _cost_order(a: dict, b: dict, tol: float) -> tuple[bool, bool]:
    """(a no dearer than b, a clearly cheaper than b).

    With repeated paired timings of both (``_cost_rounds``, :func:`cost_repeats`) the decision
    uses the per-round ratios r_k = a_k / b_k: a is no dearer when the median ratio is <= 1
    within the ratio's own noise (half its 10-90 % spread), and clearly cheaper when it was
    cheaper in at least 90 % of the rounds (r_k < 1). Otherwise the best-of-N costs with the
    relative tolerance ``tol``."""
    ra, rb = a.get("_cost_rounds"), b.get("_cost_rounds")
    if ra is not None and rb is not None and len(ra) == len(rb) and len(ra) >= 5:
        r = np.asarray(ra) / np.asarray(rb)
        half = 0.5 * (np.percentile(r, 90) - np.percentile(r, 10))
        return bool(np.median(r) <= 1 + half), bool(np.mean(r < 1.0) >= 0.9)
    ca, cb = a["wall_per_sim_s"], b["wall_per_sim_s"]
    return ca <= cb * (1 + tol), ca < cb * (1 - tol)


def _dominates(a: dict, b: dict, keys: Sequence[str], tol: float) -> bool:
    """a dominates b: no dearer (:func:`_cost_order`) and no worse in every error of ``keys``,
    and strictly better in at least one error or clearly cheaper."""
    no_dearer, cheaper = _cost_order(a, b, tol)
    if not no_dearer:
        return False
    ea = [a[k] for k in keys]
    eb = [b[k] for k in keys]
    if any(x > y for x, y in zip(ea, eb)):
        return False
    return any(x < y for x, y in zip(ea, eb)) or cheaper


def pareto_mask(points: Sequence[dict], keys: Sequence[str], tol: float = 0.0) -> list[bool]:
    """True for the points no other stable point dominates (cost vs the errors ``keys``)."""
    ok = [p for p in points if p["stable"]]
    return [bool(p["stable"]) and not any(_dominates(q, p, keys, tol) for q in ok if q is not p) for p in points]


def mark_pareto(summary: list[dict], tol: float = 0.0) -> None:
    """Add ``pareto_theta`` (cost vs joint-angle error) and ``pareto_all`` (cost vs the
    temperature, angle, force and cycle-time errors together) among the methods at the same
    preset and control dt (the control dt is the controller's choice, not the simulator's;
    errors are measured at the control steps, so only equal dts compare like with like)."""
    for key in {(s["preset"], s["dt_ms"]) for s in summary}:
        pts = [s for s in summary if (s["preset"], s["dt_ms"]) == key]
        for name, keys in (("pareto_theta", ("err_theta_deg",)),
                           ("pareto_all", ("err_T_K", "err_theta_deg", "err_F_N", "err_cycle_time_s"))):
            for p, m in zip(pts, pareto_mask(pts, keys, tol)):
                p[name] = int(m)


def check_targets(summary: Sequence[dict], method: str = DEFAULT_METHOD, dt_ms: float = DEFAULT_DT_S * 1e3
                  ) -> list[dict]:
    """The default method at the env's dt against the targets, per preset (measured values)."""
    out = []
    for s in summary:
        if s["method"] != method or abs(s["dt_ms"] - dt_ms) > 1e-9:
            continue
        if math.isnan(s["err_cycle_time_s"]):
            cyc_ok = None        # no profile completes a grip cycle on this preset: nothing to measure
        else:
            cyc_ok = s["err_cycle_rel"] <= TARGETS["cycle_rel"] or s["err_cycle_time_s"] <= TARGETS["cycle_abs_s"]
        out.append({"preset": s["preset"], "err_cycle_time_s": s["err_cycle_time_s"],
                    "err_cycle_rel": s["err_cycle_rel"], "cycle_ok": cyc_ok,
                    "err_theta_deg": s["err_theta_deg"], "theta_ok": s["err_theta_deg"] <= TARGETS["theta_deg"],
                    "err_T_K": s["err_T_K"], "T_ok": s["err_T_K"] <= TARGETS["T_K"],
                    "pareto_theta": bool(s.get("pareto_theta")), "pareto_all": bool(s.get("pareto_all"))})
    return out


def dominators(summary: Sequence[dict], preset: str, method: str = DEFAULT_METHOD,
               dt_ms: float = DEFAULT_DT_S * 1e3) -> dict[str, list[str]]:
    """The methods that dominate ``method`` at one dt, for the angle error alone and for all errors."""
    pts = [s for s in summary if s["preset"] == preset and abs(s["dt_ms"] - dt_ms) < 1e-9]
    me = next((s for s in pts if s["method"] == method), None)
    out = {"theta": [], "all": []}
    if me is None:
        return out
    for name, keys in (("theta", ("err_theta_deg",)),
                       ("all", ("err_T_K", "err_theta_deg", "err_F_N", "err_cycle_time_s"))):
        out[name] = [q["method"] for q in pts if q is not me and q["stable"] and _dominates(q, me, keys, 0.0)]
    return out
