"""Calibrate the ``uncalibrated`` preset (result: preset ``default``) against the thesis's integration test (CleanRL-style, one file).

    .venv/bin/python agents/calibrate.py                      # fit from the documented start, then report
    .venv/bin/python agents/calibrate.py --method de          # global search (slower) before the local fit
    .venv/bin/python agents/calibrate.py --no-fit             # only report the current default preset

What is fitted, and to what (all in ``sma_grip_env/calibration.py``):

* targets (:data:`~sma_grip_env.calibration.FIT_TARGETS`): the measured quantities of
  thesis Table 5.3 / section 5.3 for 1.7 A for 3 s from delta0 = 90 mm — point A
  (delta_M = 78.9 mm), actuation stroke 33.39 mm, bias distance 15.17 mm, activation time
  3.25 s, cooling time 8.10 s, maximum bias speed 0.74 mm/s; each measured from the
  simulated coil stretch delta(t) = delta0 - tendon excursion - F / k_t by
  :func:`~sma_grip_env.calibration.measure` (definitions there); the tip at B (Table 5.3),
  the orientation at B and at A (section 5.3: 57 deg).
* parameters (:data:`~sma_grip_env.calibration.FIT_PARAMETERS`), each inside a plausible
  physical range: NiTi specific heat, convection multiplier, the TPU's relaxed modulus,
  the flexures' Maxwell-branch stiffness ratio and Eyring flow angle, the martensite
  detwinning stresses and strain, the tendon path's series stiffness and the
  Clausius-Clapeyron stress shift of the transformation temperatures. Everything else
  stays at its thesis / data-sheet value.

Method: scipy ``least_squares`` (trust-region reflective, bounds) on the parameters mapped
to [0, 1] (log-scaled where the range spans decades), with a finite-difference Jacobian
evaluated on ``--workers`` processes; optionally a seeded ``differential_evolution`` first.
The fit simulates with scene ``fast`` at dt = 0.02 s (within 0.1 % of ``full`` at 0.01 s for
these quantities); the report re-runs the best parameters with the full scene.

Writes ``<out-dir>/``: ``calibration.json`` (values, ranges, measured, residuals, timing),
``comparison.md`` (thesis / ours / error), ``trajectory.png`` and ``hysteresis.png``
(thesis Fig. 5.1b: coil austenite and martensite curves against the finger's pull and
return curves, with A, B and C). The default fit takes 2.5 min on 2 idle cores (3320 simulations).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sma_grip_env import calibration as cal  # noqa: E402
from sma_grip_env.params import ParameterError, load_preset  # noqa: E402


@dataclass
class Args:
    """Command-line arguments (``--flag-name`` for each field)."""

    fit: bool = True
    """run the fit (``--no-fit``: only report the preset given by --preset)"""
    preset: str = "default"
    """preset (or YAML file) to report, and whose values start the fit when --start is preset (the fit
    replaces every fitted value, so fitting on ``default`` or ``uncalibrated`` gives the same result)"""
    start: str = "documented"
    """fit start: "documented" (the physical reference values below), "preset" (the preset's own),
    or a calibration.json written by an earlier run"""
    method: str = "de"
    """"de" (differential_evolution seeded with the start, then least_squares) or "lsq" (least_squares only)"""
    scene: str = "fast"
    """scene inside the fit"""
    dt_s: float = 0.02
    """control step inside the fit"""
    report_scene: str = "full"
    """scene of the final report"""
    report_dt_s: float = 0.01
    """control step of the final report"""
    max_nfev: int = 60
    """least_squares: maximum function evaluations (each one a Jacobian costs len(params) more)"""
    diff_step: float = 0.01
    """least_squares: finite-difference step in the [0, 1] parameter coordinates"""
    de_popsize: int = 10
    """differential_evolution: population size multiplier"""
    de_maxiter: int = 40
    """differential_evolution: generations"""
    seed: int = 0
    """seed of differential_evolution"""
    workers: int = 2
    """processes for the Jacobian columns / the population"""
    out_dir: str = str(ROOT / "runs" / "validation")
    """where the outputs go"""
    speed_scale: float = 0.12
    """residual scale of the maximum bias speed (relative); smaller = weigh it more"""
    tip_scale_mm: float = 1.5
    """residual scale of the tip-position error in mm (0 = the tip is not fitted)"""
    bounds: str = ""
    """override fit ranges, e.g. "thermal.convection_scale=0.2:1.5,finger.E_Pa=20e6:80e6" (trade-off studies)"""
    linear_sls: bool = False
    """trade-off study: flexures as a plain (linear) standard linear solid, its relaxation time fitted
    in 0.5-1e4 s instead of the Eyring flow angle"""
    plots: bool = True
    """write the trajectory and hysteresis plots"""


#: Start of the local fit: physical reference values (not the answer): Dulong-Petit heat
#: capacity, unmodified Churchill-Chu, TPU relaxed at 60 % of the data-sheet modulus with an
#: equally stiff Maxwell branch, a 0.02 rad flow angle, and the Table 3.1 detwinning
#: stresses with a longer detwinning strain (the thesis's coils detwinned until ~80 mm).
DOCUMENTED_START: dict[str, float] = {
    "thermal.c_J_kgK": 468.0, "thermal.convection_scale": 1.0,
    "finger.E_Pa": 47e6, "finger.relax_stiffness_ratio": 1.0, "finger.relax_flow_angle_rad": 0.02,
    "force.tau_Ms_cr_Pa": 72.4e6, "force.tau_Mf_cr_Pa": 114e6, "force.gamma_L": 0.08,
    "force.k_t_N_m": 2500.0, "kinetics.stress_shift_M_K_per_MPa": 0.0,
    "kinetics.stress_shift_A_K_per_MPa": 0.0,
}


PARAMS = list(cal.FIT_PARAMETERS)   # set by configure() before any worker process starts
TARGETS = dict(cal.FIT_TARGETS)
FIXED = dict(cal.FIXED_WITH_FIT)


def configure(a: Args) -> None:
    """Apply --bounds, --speed-scale and --tip-scale-mm to the module's PARAMS / TARGETS."""
    global PARAMS, TARGETS, FIXED
    over = {}
    for item in filter(None, (x.strip() for x in a.bounds.split(","))):
        key, rng = item.split("=")
        lo, hi = (float(v) for v in rng.split(":"))
        over[key] = (lo, hi)
    unknown = set(over) - {p.key for p in cal.FIT_PARAMETERS}
    if unknown:
        raise SystemExit(f"--bounds: unknown parameter(s) {sorted(unknown)}")
    PARAMS = [dataclasses.replace(p, low=over[p.key][0], high=over[p.key][1]) if p.key in over else p
              for p in cal.FIT_PARAMETERS]
    FIXED = dict(cal.FIXED_WITH_FIT)
    if a.linear_sls:
        PARAMS = [p for p in PARAMS if p.key != "finger.relax_flow_angle_rad"] + [cal.FitParameter(
            "finger.relax_time_s", 0.5, 1e4, True, "relaxation time of the linear Maxwell branch")]
        FIXED = {"finger.relax_flow_angle_rad": 0.0}
    TARGETS = dict(cal.FIT_TARGETS)
    TARGETS["bias_speed_max_mm_s"] = (0.74, a.speed_scale, True)
    if a.tip_scale_mm > 0:
        TARGETS["tip_error_mm"] = (0.0, a.tip_scale_mm, False)
    else:
        TARGETS.pop("tip_error_mm", None)


def to_unit(values: dict[str, float]) -> np.ndarray:
    out = []
    for p in PARAMS:
        v = min(max(values[p.key], p.low), p.high)
        out.append((np.log(v / p.low) / np.log(p.high / p.low)) if p.log else (v - p.low) / (p.high - p.low))
    return np.array(out)


def from_unit(u: np.ndarray) -> dict[str, float]:
    out = {}
    for p, x in zip(PARAMS, np.clip(u, 0.0, 1.0)):
        out[p.key] = float(p.low * (p.high / p.low) ** x) if p.log else float(p.low + x * (p.high - p.low))
    return out


def evaluate(u: np.ndarray, scene: str, dt_s: float) -> tuple[np.ndarray, dict]:
    """Residuals and measured quantities at unit-cube point u (a large residual if invalid)."""
    values = {**from_unit(u), **FIXED}
    try:
        m = cal.measure(cal.simulate_experiment(cal.preset_with(values), scene, dt_s))
    except (ParameterError, FloatingPointError, RuntimeError, ValueError):
        return np.full(len(TARGETS), 1e3), {}
    return cal.residuals(m, TARGETS), m


def _res(args):
    u, scene, dt = args
    return evaluate(np.asarray(u), scene, dt)[0]


def fit(a: Args, start: dict[str, float]) -> tuple[np.ndarray, dict]:
    from scipy.optimize import differential_evolution, least_squares

    n = len(PARAMS)
    info: dict = {"nfev": 0}
    pool = ProcessPoolExecutor(a.workers) if a.workers > 1 else None
    pmap = pool.map if pool else map
    u0 = to_unit(start)
    try:
        if a.method == "de":
            def cost_many(U):  # vectorized: U has shape (n, S)
                R = list(pmap(_res, [(U[:, j], a.scene, a.dt_s) for j in range(U.shape[1])]))
                info["nfev"] += U.shape[1]
                return np.array([float(r @ r) for r in R])
            de = differential_evolution(cost_many, [(0.0, 1.0)] * n, popsize=a.de_popsize, maxiter=a.de_maxiter,
                                        seed=a.seed, x0=u0, polish=False, tol=1e-10, vectorized=True,
                                        updating="deferred")
            u0 = de.x
            info["de_cost"] = float(de.fun)

        def fun(u):
            info["nfev"] += 1
            return _res((u, a.scene, a.dt_s))

        def jac(u):
            f0 = fun(u)
            us = []
            for i in range(n):
                step = a.diff_step if u[i] + a.diff_step <= 1.0 else -a.diff_step
                ui = u.copy()
                ui[i] += step
                us.append((ui, step))
            cols = list(pmap(_res, [(ui, a.scene, a.dt_s) for ui, _ in us]))
            info["nfev"] += n
            return np.stack([(c - f0) / s for c, (_, s) in zip(cols, us)], axis=1)

        ls = least_squares(fun, u0, jac=jac, bounds=(0.0, 1.0), method="trf", x_scale=1.0, max_nfev=a.max_nfev)
        info["lsq_cost"] = float(ls.fun @ ls.fun)
        info["lsq_status"] = int(ls.status)
        return ls.x, info
    finally:
        if pool:
            pool.shutdown()


def plots(preset, traj: dict, measured: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sma_grip_env import system as S

    t = traj["t_s"]
    fig, ax = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    ax[0].plot(t, traj["delta_mm"], label="model")
    for v, lab in ((78.9, "A: 78.9"), (45.51, "B: 45.51"), (60.68, "C: 60.68")):
        ax[0].axhline(v, color="gray", lw=0.6, ls=":")
        ax[0].text(t[-1], v, lab, fontsize=7, va="bottom", ha="right")
    ax[0].plot([11.10, 26.10], [45.51, 45.51 + 0.74 * 15], "k--", lw=0.8, label="thesis: onset 11.10 s, 0.74 mm/s")
    ax[0].axvline(3.25, color="gray", lw=0.6, ls=":")
    ax[0].set_ylabel("coil stretch δ (mm)")
    ax[0].legend(fontsize=7)
    ax[1].plot(t, traj["T_C"], label="T (°C)")
    ax[1].plot(t, 100 * traj["xi"], label="austenite fraction ξ (%)")
    ax[1].legend(fontsize=7)
    ax[2].plot(t, traj["force_N"])
    ax[2].set_ylabel("tendon force (N)")
    ax[2].set_xlabel("time (s)")
    fig.suptitle(f"{preset.name}: 1.7 A for 3 s (thesis section 5.3)")
    fig.tight_layout()
    fig.savefig(out / "trajectory.png", dpi=110)
    plt.close(fig)

    model = S.build_model(preset.params, "full")
    d = np.linspace(0.0, 0.09, 451)
    fd = cal.finger_force_displacement(preset)
    fig, ax = plt.subplots(figsize=(8, 5.5))
    ax.plot(d * 1e3, S.tendon_force(d, np.ones_like(d), model)[0], "r-", label="coil, austenite (ξ = 1): k δ")
    ax.plot(d * 1e3, S.tendon_force(d, np.zeros_like(d), model)[0], "b-", label="coil, martensite (ξ = 0): F_M(δ)")
    delta0 = model.delta0_m * 1e3
    c_t_mm_N = model.force.c_t * 1e3  # the tendon's stretch moves the finger's curve in coil stretch
    for ph, ls, lab in ((0, "-", "finger, pull"), (1, ":", "finger, hold"), (2, "--", "finger, return")):
        m = fd["phase"] == ph
        ax.plot(delta0 - fd["excursion_mm"][m] - c_t_mm_N * fd["force_N"][m], fd["force_N"][m], "k" + ls, lw=1.2,
                label=lab + " (stage test)")
    ax.plot(traj["delta_mm"], traj["force_N"], color="0.6", lw=0.8, label="integration test path (simulated)")
    kB = int(np.argmin(traj["delta_mm"]))
    pts = {"A": (traj["delta_mm"][0], traj["force_N"][0]), "B": (traj["delta_mm"][kB], traj["force_N"][kB]),
           "C": (traj["delta_mm"][-1], traj["force_N"][-1])}
    for name, (x, y) in pts.items():
        ax.plot(x, y, "ko", ms=6)
        ax.annotate(name, (x, y), textcoords="offset points", xytext=(5, 6), fontsize=11, weight="bold")
    for v in (78.9, 45.51, 60.68):
        ax.axvline(v, color="g", lw=0.6, ls=":")
    ax.text(45.51, 0.3, " thesis A, B, C (δ)", color="g", fontsize=7)
    ax.set_xlim(30, 92)
    ax.set_ylim(0, 25)
    ax.set_xlabel("coil stretch δ = δ0 − tendon excursion − F / k_t (mm)")
    ax.set_ylabel("tendon force (N)")
    ax.set_title("Hysteresis matching (thesis Fig. 5.1b) with the calibrated default preset")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(out / "hysteresis.png", dpi=110)
    plt.close(fig)


def _portable(value):
    """A path inside the repository as a repo-relative string (shipped JSON holds no machine paths)."""
    if isinstance(value, str) and value.startswith(("/", "~")):
        p = Path(value).expanduser().resolve()
        try:
            return str(p.relative_to(ROOT))
        except ValueError:
            return p.name
    return value


def parse_args(argv=None) -> Args:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default)
        else:
            p.add_argument(flag, type=type(f.default), default=f.default)
    return Args(**vars(p.parse_args(argv)))


def main(argv=None) -> dict:
    a = parse_args(argv)
    configure(a)
    out = Path(a.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = load_preset(a.preset)
    flat = base.flat()
    t0 = time.time()
    result: dict = {"args": {k: _portable(v) for k, v in dataclasses.asdict(a).items()}}
    if a.fit:
        if a.start == "documented":
            start = DOCUMENTED_START
        elif a.start == "preset":
            start = {p.key: flat[p.key] for p in PARAMS}
        else:
            start = json.loads(Path(a.start).read_text())["values"]
        start = {**{"finger.relax_time_s": 10.0}, **start} if a.linear_sls else start
        u, info = fit(a, start)
        values = {**from_unit(u), **FIXED}
        note = "fitted to thesis Table 5.3 by agents/calibrate.py"
        preset = cal.preset_with(values, base=a.preset, name="default+fit", status="fitted", note=note)
        result.update(start=start, fit_info=info, fit_seconds=time.time() - t0)
        print(f"fit: {info} in {time.time() - t0:.0f} s")
    else:
        preset = base
        values = {p.key: flat[p.key] for p in PARAMS} | {k: flat[k] for k in FIXED}
    fit_m = cal.measure(cal.simulate_experiment(preset, a.scene, a.dt_s))
    traj = cal.simulate_experiment(preset, a.report_scene, a.report_dt_s)
    m = cal.measure(traj)
    result.update(values=values, ranges={p.key: [p.low, p.high, p.why] for p in PARAMS},
                  measured=m, measured_fit_scene=fit_m, residuals=dict(zip(TARGETS, cal.residuals(m, TARGETS).tolist())),
                  total_seconds=time.time() - t0)
    (out / "calibration.json").write_text(json.dumps(result, indent=1, default=float))
    table = cal.comparison_markdown(m)
    (out / "comparison.md").write_text(table + "\n")
    if a.plots:
        plots(preset, traj, m, out)
    print("values:", json.dumps(values, indent=1))
    print(table)
    print(f"total {time.time() - t0:.0f} s; wrote {out}")
    return result


if __name__ == "__main__":
    main()
