"""The thesis's integration test (chapter 5) as a simulation, and its measured quantities.

The experiment (thesis section 5.2-5.3, Table 5.3): the coil is stretched to delta0 = 90 mm
with the finger held straight, the finger is released and the martensite coil pulls it to
point A; then 1.7 A flows for 3 s from t = 0 and the finger is filmed at 240 fps while the
coil closes it (to point B) and, once the wire has cooled, the flexures pull it back open
(towards point C). :func:`simulate_experiment` runs that protocol on a preset: the finger
starts straight, is released ``RELEASE_S`` = 10 s before the pulse (an assumption: the
thesis does not say how long the finger sat at A) and pulled to A by the cold coil, then
the pulse follows; :func:`measure_experiment` turns the trajectory into the numbers the
thesis reports, each defined below in terms of the coil stretch

    delta(t) = delta0 - Delta(theta(t)) - F(t) / k_t     (docs/model.md §2.4: the stage's travel
                                                          minus the tendon excursion and its stretch)

which is what the thesis tracked on the SMA-to-tendon mount (Fig. 5.4b).

Definitions (``measure_experiment`` keys; thesis values in :data:`THESIS_EXPERIMENT`):

* ``delta_M_mm`` — delta at t = 0 (point A; thesis delta_M = 78.9 mm, "a tendon pull of
  11.1 mm"); ``pull_A_mm`` = delta0 - delta_M.
* ``delta_A_mm`` — the smallest delta of the run (the most closed pose, point B; thesis
  delta_A = 45.51 mm); ``stroke_mm`` = delta_M - delta_A (Table 5.3 actuation stroke 33.39 mm).
* ``activation_time_s`` — "the SMA coil continues to actuate the finger until t = 3.25 s
  (0.25 s after the current has been shut off), where the stiffness of the joints balance
  with the SMA actuator": the end of the closing motion, i.e. the first time after the peak
  closing speed at which the closing speed (-d(delta)/dt, smoothed as below) falls below
  ``ACTIVATION_SPEED_FRACTION`` (5 %) of that peak (Table 5.3: 3.25 s). A slow creep
  afterwards (the finger held closed) does not count; ``settle_time_s`` reports the time
  delta comes within ``ACTIVATION_BAND`` (2 %) of the stroke of delta_A, creep included.
* ``bias_speed_max_mm_s`` — the largest opening speed d(delta)/dt after the activation
  time, with delta smoothed over ``SPEED_WINDOW_S`` (0.5 s, about what motion tracking of a
  240 fps video resolves; thesis: 0.74 mm/s).
* ``bias_start_s`` — the onset of the bias motion ("the joint forces become dominant at
  t = 11.10 s and the rate of bias motion increases"): where the tangent to delta(t) at the
  time of the maximum bias speed crosses delta_A. ``cooling_time_s`` = bias_start - the end
  of the current pulse (Table 5.3: 8.10 s = 11.10 s - 3.0 s); ``cycle_time_s`` =
  activation + cooling (section 5.3: "a total heating-cooling period of 11.35 seconds").
* ``delta_C_mm`` — delta at the end of the record, ``duration_s`` = 35 s (the bias motion
  is "linear for about 15 seconds [from 11.1 s] before levelling off asymptotically"; the
  record length of Fig. 5.4b is not printed, 35 s is our assumption);
  ``bias_distance_mm`` = delta_C - delta_A (Table 5.3: 15.17 mm, to delta = 60.68 mm).
* ``tip_x_mm``, ``tip_y_mm``, ``Theta_deg`` — the tip pose at the most closed instant
  (Table 5.3: (8.27 mm, 13.02 mm), 248.52 deg); ``tip_error_mm`` the distance to the
  thesis's tip.

Also reported: the hold temperature/phase (``T_peak_C``, ``xi_at_pulse_end``) and the
tendon force at B (``force_B_N``; the thesis's hysteresis matching predicted about 13 N).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import system as S
from .params import KELVIN_OFFSET, Preset, load_preset
from .physics import finger as fg

#: Protocol of the integration test (thesis section 5.3).
CURRENT_A = 1.7
ON_TIME_S = 3.0
DURATION_S = 35.0
ACTIVATION_BAND = 0.02
ACTIVATION_SPEED_FRACTION = 0.05
RELEASE_S = 10.0
SPEED_WINDOW_S = 0.5


@dataclass(frozen=True)
class Target:
    """One measured quantity of the thesis experiment."""

    value: float
    unit: str
    source: str
    tolerance: float | None = None   # acceptance band (issue: validation targets)
    relative: bool = True            # tolerance as a fraction of value (else absolute, in unit)


#: Thesis values (Table 5.3 and section 5.3 text) with the acceptance bands of the issue.
THESIS_EXPERIMENT: dict[str, Target] = {
    "delta_M_mm": Target(78.9, "mm", "section 5.3: delta_M = 90 - 11.1 mm (point A)"),
    "Theta_A_deg": Target(57.0, "deg", "section 5.3: orientation at A", 10.0, relative=False),
    "stroke_mm": Target(33.39, "mm", "Table 5.3 actuation stroke", 0.05),
    "delta_A_mm": Target(45.51, "mm", "section 5.3: delta_A (point B)"),
    "bias_distance_mm": Target(15.17, "mm", "Table 5.3 bias distance", 0.15),
    "delta_C_mm": Target(60.68, "mm", "section 5.3: delta after biasing (point C)"),
    "activation_time_s": Target(3.25, "s", "Table 5.3 activation time", 0.05),
    "cooling_time_s": Target(8.10, "s", "Table 5.3 cooling time (bias motion from t = 11.10 s)", 0.05),
    "cycle_time_s": Target(11.35, "s", "section 5.3: total heating-cooling period"),
    "bias_speed_max_mm_s": Target(0.74, "mm/s", "section 5.3: maximum bias speed", 0.25),
    "tip_x_mm": Target(8.27, "mm", "Table 5.3 (Q_x)"),
    "tip_y_mm": Target(13.02, "mm", "Table 5.3 (Q_y)"),
    "tip_error_mm": Target(0.0, "mm", "Table 5.3 (Q_x, Q_y): distance to it", 3.0, relative=False),
    "Theta_deg": Target(248.52, "deg", "Table 5.3 orientation", 0.05),
    "contact_margin_deg": Target(0.0, "deg", "section 5.3: 'room for greater bending … rather than from physical "
                                 "contact': smallest theta_c,i - theta_i of the run, must be >= 0", relative=False),
}


def simulate_experiment(preset: str | Preset = "default", scene: str | S.Scene = "full", dt_s: float = 0.01,
                        duration_s: float = DURATION_S, current_A: float = CURRENT_A,
                        on_time_s: float = ON_TIME_S, release_s: float | None = None) -> dict[str, np.ndarray]:
    """Trajectory of the integration test: arrays over t = 0, dt, ..., duration.

    The run starts from :func:`released_state` (``release_s`` defaults to
    :data:`RELEASE_S`; 0 starts from the preset's initial state, the relaxed equilibrium).

    Keys: ``t_s``, ``current_A``, ``T_C``, ``xi``, ``theta_rad`` (n, 3), ``excursion_mm``,
    ``delta_mm``, ``force_N``, ``tip_x_mm``, ``tip_y_mm``, ``Theta_deg``. The current over
    [t_k, t_k + dt) is the pulse's value at t_k (choose dt dividing the on-time).
    """
    pre = load_preset(preset)
    model = S.build_model(pre.params, scene)
    n = int(math.floor(duration_s / dt_s + 1e-9))
    t = np.arange(n + 1) * dt_s
    cur = np.where(t < on_time_s - 1e-9, current_A, 0.0)
    T = np.empty(n + 1)
    xi = np.empty(n + 1)
    q = np.empty((n + 1, 3))
    state = released_state(model, dt_s, release_s)
    for k in range(n + 1):
        T[k], xi[k], q[k] = float(state.T_K), float(state.xi), state.q
        if k < n:
            state = S.step(state, cur[k], dt_s, model)
    S.check_finite(state)
    theta = fg.theta_from_q(q)
    exc = fg.tendon_excursion(theta, model.finger)
    F, delta = S.tendon(exc, xi, model)
    tip = fg.forward_kinematics(theta, model.finger)
    return {"t_s": t, "current_A": cur, "T_C": T - KELVIN_OFFSET, "xi": xi, "theta_rad": theta,
            "excursion_mm": exc * 1e3, "delta_mm": delta * 1e3, "force_N": F, "tip_x_mm": tip[:, 0] * 1e3,
            "tip_y_mm": tip[:, 1] * 1e3, "Theta_deg": np.degrees(tip[:, 2]),
            "contact_margin_deg": np.degrees(np.asarray(model.finger.contact_angle_rad) - theta)}


def released_state(model: S.Model, dt_s: float = 0.01, release_s: float | None = None) -> S.State:
    """The finger at t = 0 of the experiment: held straight while the cold coil was stretched
    to delta0, then released ``release_s`` (default :data:`RELEASE_S`) before the pulse and
    pulled by the martensite coil towards A (section 5.2). With hysteretic flexures this
    puts A on the pull branch of the loop (above the relaxed equilibrium of
    :func:`system.initial_state`); with elastic flexures both coincide.
    """
    release_s = RELEASE_S if release_s is None else release_s
    rest = S.initial_state(model)
    if release_s <= 0:
        return rest
    z = np.zeros(3)
    state = rest._replace(q=z.copy(), qd=z.copy(), theta_v=z.copy())
    for _ in range(int(round(release_s / dt_s))):
        state = S.step(state, 0.0, dt_s, model)
    return state


def smoothed_rate(t: np.ndarray, y: np.ndarray, window_s: float = SPEED_WINDOW_S) -> np.ndarray:
    """dy/dt as the slope of y over a centred window (y(t + w/2) - y(t - w/2)) / w."""
    dt = float(t[1] - t[0])
    h = max(1, int(round(window_s / dt / 2)))
    r = np.full_like(y, np.nan)
    r[h:-h] = (y[2 * h:] - y[:-2 * h]) / (2 * h * dt)
    return r


def measure(traj: dict[str, np.ndarray], on_time_s: float = ON_TIME_S) -> dict[str, float]:
    """The experiment's measured quantities from a trajectory (definitions: module docstring)."""
    t, d = traj["t_s"], traj["delta_mm"]
    delta_M = float(d[0])
    kB = int(np.argmin(d))
    delta_A = float(d[kB])
    stroke = delta_M - delta_A
    t_settle = float(t[int(np.argmax(d <= delta_A + ACTIVATION_BAND * stroke))])
    v = smoothed_rate(t, d)
    closing = np.where(np.isfinite(v), -v, 0.0)
    k_peak = int(np.argmax(closing))
    slow = np.flatnonzero(closing[k_peak:] < ACTIVATION_SPEED_FRACTION * closing[k_peak])
    t_act = float(t[k_peak + slow[0]]) if slow.size else float(t[-1])
    after = (t > t_act) & np.isfinite(v)
    if np.any(after) and np.nanmax(v[after]) > 0:
        k_v = int(np.flatnonzero(after)[np.argmax(v[after])])
        v_max = float(v[k_v])
        t_on = float(t[k_v] - (d[k_v] - delta_A) / v_max)
    else:
        v_max, t_on = 0.0, float("nan")
    delta_C = float(d[-1])
    tip = (float(traj["tip_x_mm"][kB]), float(traj["tip_y_mm"][kB]))
    return {
        "delta_M_mm": delta_M, "pull_A_mm": float(traj["excursion_mm"][0]), "delta_A_mm": delta_A,
        "stroke_mm": stroke, "activation_time_s": t_act, "settle_time_s": t_settle, "bias_start_s": t_on,
        "cooling_time_s": t_on - on_time_s, "cycle_time_s": t_act + t_on - on_time_s,
        "bias_speed_max_mm_s": v_max, "delta_C_mm": delta_C, "bias_distance_mm": delta_C - delta_A,
        "tip_x_mm": tip[0], "tip_y_mm": tip[1], "Theta_deg": float(traj["Theta_deg"][kB]),
        "Theta_A_deg": float(traj["Theta_deg"][0]),
        "contact_margin_deg": float(np.min(traj["contact_margin_deg"])),
        "theta_B_deg": [float(v) for v in np.degrees(traj["theta_rad"][kB])],
        "tip_error_mm": float(math.hypot(tip[0] - THESIS_EXPERIMENT["tip_x_mm"].value,
                                         tip[1] - THESIS_EXPERIMENT["tip_y_mm"].value)),
        "T_peak_C": float(np.max(traj["T_C"])),
        "xi_at_pulse_end": float(traj["xi"][int(np.argmin(np.abs(t - on_time_s)))]),
        "force_B_N": float(traj["force_N"][kB]),
    }


def measure_experiment(preset: str | Preset = "default", scene: str | S.Scene = "full", dt_s: float = 0.01,
                       duration_s: float = DURATION_S) -> dict[str, float]:
    """Simulate the integration test (1.7 A for 3 s from delta0 = 90 mm) and measure it."""
    return measure(simulate_experiment(preset, scene, dt_s, duration_s))


def compare(measured: dict[str, float]) -> list[tuple[str, float, float, float | None, bool | None]]:
    """Rows (key, thesis value, ours, error, within the acceptance band or None)."""
    rows = []
    for key, tgt in THESIS_EXPERIMENT.items():
        ours = measured[key]
        if key == "tip_error_mm":
            err = ours
        elif key == "contact_margin_deg":
            rows.append((key, tgt.value, ours, ours, bool(ours >= 0.0)))
            continue
        else:
            err = (ours - tgt.value) / tgt.value if tgt.relative else ours - tgt.value
        ok = None if tgt.tolerance is None else bool(abs(err) <= tgt.tolerance)
        rows.append((key, tgt.value, ours, err, ok))
    return rows


# ------------------------------------------------------------------ fitting support
@dataclass(frozen=True)
class FitParameter:
    """A preset value the calibration may change, with its plausible physical range."""

    key: str                 # "<subsystem>.<field>"
    low: float
    high: float
    log: bool                # search on a log scale
    why: str                 # physical justification of the range


#: The parameters the chapter 5 calibration fits (``agents/calibrate.py``), with ranges.
FIT_PARAMETERS: tuple[FitParameter, ...] = (
    FitParameter("thermal.c_J_kgK", 450.0, 840.0, False,
                 "NiTi specific heat: Dulong-Petit 6R/M = 468 J/kgK, calorimetry about 450-550; "
                 "the Dynalloy/thesis 836.8 (0.2 cal/g K) is the upper end"),
    FitParameter("thermal.convection_scale", 0.3, 1.5, False,
                 "multiplier on Churchill-Chu natural convection of a straight wire: coil shielding "
                 "(< 1) or drafts (> 1); 0.3 is Churchill-Chu with the coil's outer diameter D + d as the "
                 "length scale applied to the wire's area, the most pessimistic estimate (one cylinder on its "
                 "own outer area: 0.55-0.9)"),
    FitParameter("finger.E_Pa", 25e6, 80e6, False,
                 "relaxed (long-time) modulus of the printed TPU 95A; the data-sheet flexural modulus "
                 "78.7 MPa (a ~1 min test) is the upper end"),
    FitParameter("finger.relax_stiffness_ratio", 0.5, 100.0, True,
                 "stiffness of the Maxwell branch / relaxed stiffness: instantaneous modulus E (1 + ratio)"),
    FitParameter("finger.relax_flow_angle_rad", 1e-5, 0.3, True,
                 "Eyring flow angle: over-strain above which the dashpot flows exponentially faster"),
    FitParameter("force.tau_Ms_cr_Pa", 40e6, 120e6, False,
                 "martensite detwinning start stress (Table 3.1: 72.4 MPa; Brinson's 100 MPa tensile "
                 "is 58 MPa in shear)"),
    FitParameter("force.tau_Mf_cr_Pa", 60e6, 200e6, False,
                 "martensite detwinning finish stress (Table 3.1: 114 MPa; Brinson's 170 MPa tensile "
                 "is 98 MPa in shear)"),
    FitParameter("force.k_t_N_m", 500.0, 5e4, True,
                 "series stiffness of the tendon path (tendon, knots, anchors; the chapter 5 tendon is not named): "
                 "~200 mm of 0.5 mm nylon monofilament (E 2-3 GPa) is 2-3 N/mm, a braided line with knots "
                 "1-10 N/mm, the chapter 2 coated copper wire ~40 N/mm"),
    FitParameter("kinetics.stress_shift_M_K_per_MPa", 0.0, 0.35, False,
                 "Clausius-Clapeyron of Ms, Mf (1 / C_M): NiTi's 5-10 MPa/K in tension is 0.17-0.35 K per MPa "
                 "of shear (sigma_eq = sqrt(3) tau); 0 = no shift"),
    FitParameter("kinetics.stress_shift_A_K_per_MPa", 0.0, 0.35, False,
                 "Clausius-Clapeyron of As, Af (1 / C_A; Brinson's C_A = 13.8 vs C_M = 8 MPa/K: the heating "
                 "curve shifts less); 0 = no shift"),
    FitParameter("force.gamma_L", 0.02, 0.12, False,
                 "maximum detwinning shear strain (Table 3.1: 0.05; NiTi recovers 4-8 % tensile strain, "
                 "gamma = sqrt(3) eps up to ~0.12); the thesis's coils were still detwinning at 80 mm"),
)


#: Values set together with the fit (not fitted): the Eyring law's linear relaxation time is
#: taken as "none on the time scale of the test" (the fits put it at 1e6-1e7 s), and the
#: martensite shear modulus stays at Table 3.1 (it only moves the ends of the detwinning
#: plateau, which gamma_L already sets).
FIXED_WITH_FIT: dict[str, float] = {"finger.relax_time_s": 1e6}

#: Residual scales of the fit: (thesis value, scale, relative?). A residual is
#: (ours - thesis) / thesis / scale (relative) or (ours - thesis) / scale.
FIT_TARGETS: dict[str, tuple[float, float, bool]] = {
    "delta_M_mm": (78.9, 0.5, False),
    "stroke_mm": (33.39, 0.025, True),
    "bias_distance_mm": (15.17, 0.075, True),
    "activation_time_s": (3.25, 0.025, True),
    "cooling_time_s": (8.10, 0.025, True),
    "bias_speed_max_mm_s": (0.74, 0.12, True),
    "tip_error_mm": (0.0, 1.5, False),
    "Theta_deg": (248.52, 0.025, True),
    "Theta_A_deg": (57.0, 5.0, False),
}


def residuals(measured: dict[str, float], targets: dict[str, tuple[float, float, bool]] = FIT_TARGETS) -> np.ndarray:
    """Scaled residuals of the measured quantities against :data:`FIT_TARGETS`."""
    out = []
    for key, (value, scale, rel) in targets.items():
        e = (measured[key] - value) / value if rel else measured[key] - value
        out.append(e / scale if np.isfinite(e) else 1e3)
    return np.array(out)


def preset_with(values: dict[str, float], base: str | Preset = "uncalibrated", name: str | None = None,
                status: str = "assumed", note: str = "") -> Preset:
    """``base`` with ``{"sub.field": value}`` applied (validated); sources get ``status``."""
    from .params import Source, override

    pre = load_preset(base)
    ov: dict = {}
    for key, v in values.items():
        sub, f = key.split(".")
        ov.setdefault(sub, {})[f] = float(v)
    ov["sources"] = {k: Source("chapter 5 calibration (sma_grip_env.calibration)", status, note) for k in values}
    return override(pre, ov, name=name or f"{pre.name}+calibrated")


# ------------------------------------------------------------------ chapters 2 and 4
def finger_under_tendon_force(preset: str | Preset = "thesis", force_N: float = 15.0, ramp_s: float = 1.0,
                              duration_s: float = 5.0) -> dict[str, float]:
    """Section 4.1.3 "3R dynamic": the finger alone (no coil) under the tip moment of a tendon
    force ramped from 0 to ``force_N`` over ``ramp_s`` and then held, integrated with
    ``solve_ivp`` (the preset's Lagrangian dynamics, gravity and Rayleigh damping); returns
    the settled tip and the quasi-static equilibrium under the same force."""
    from scipy.integrate import solve_ivp

    pre = load_preset(preset)
    fm = fg.build_finger_model(dataclasses_replace_relax_off(pre.params.finger))
    A = fg.A_THETA_FROM_Q

    def rhs(t, y):
        q, qd = y[:3], y[3:]
        F = force_N * min(t / ramp_s, 1.0)
        Q = fg.tendon_generalized_force(F, fm)
        acc = np.linalg.solve(fg.mass_matrix(q, fm), Q - fm.K_abs_Nm_per_rad @ q - fm.B_Nms_per_rad @ qd
                              - fg.gravity_torque(q, fm) - fg.coriolis(q, qd, fm))
        return np.concatenate([qd, acc])

    sol = solve_ivp(rhs, (0.0, duration_s), np.zeros(6), method="LSODA", rtol=1e-9, atol=1e-12)
    theta = A @ sol.y[:3, -1]
    tip = fg.forward_kinematics(theta, fm)
    th_s = fg.static_equilibrium_under_force(force_N, fm)
    tip_s = fg.forward_kinematics(th_s, fm)
    return {"tip_x_mm": float(tip[0] * 1e3), "tip_y_mm": float(tip[1] * 1e3), "Theta_deg": float(np.degrees(tip[2])),
            "static_tip_x_mm": float(tip_s[0] * 1e3), "static_tip_y_mm": float(tip_s[1] * 1e3),
            "speed_at_end_rad_s": float(np.max(np.abs(sol.y[3:, -1])))}


def dataclasses_replace_relax_off(fp):
    """The finger parameters with the flexure relaxation off (purely elastic)."""
    import dataclasses

    return dataclasses.replace(fp, relax_stiffness_ratio=0.0)


def chapter4_integrated(preset: str | Preset = "thesis", current_A: float = 2.0, on_time_s: float = 8.0,
                        dt_s: float = 0.01, scene: str = "full") -> dict[str, float]:
    """Section 4.3.1 / Table 4.3 "SMA integrated dynamic": 2 A for 8 s from the cold, straight-
    pulled state; the tendon force and tip at the end of the current (settled)."""
    traj = simulate_experiment(preset, scene, dt_s, duration_s=on_time_s, current_A=current_A,
                               on_time_s=on_time_s, release_s=0.0)
    return {"force_N": float(traj["force_N"][-1]), "tip_x_mm": float(traj["tip_x_mm"][-1]),
            "tip_y_mm": float(traj["tip_y_mm"][-1]), "Theta_deg": float(traj["Theta_deg"][-1]),
            "T_C": float(traj["T_C"][-1]), "force_peak_N": float(np.max(traj["force_N"]))}


# ------------------------------------------------------------------ the finger's own F-D loop
from .integrators import Integrator  # noqa: E402
from .physics._jit import njit  # noqa: E402

_STAGE_SPAN_M = 0.1  # stage travel represented by "xi" = 1 in the linear force law


@njit
def _stage_kernel(y, u, h, n_sub, fm, fo, coriolis, relax, out_y):
    """Drive the finger with the stage-spring force law over the stage path u (one row per
    control step); ``out_y[k]`` is the finger state after step k."""
    for k in range(u.shape[0] - 1):
        xa = u[k] / _STAGE_SPAN_M
        xb = u[k + 1] / _STAGE_SPAN_M
        hs = h / n_sub
        for j in range(n_sub):
            x0 = xa + (xb - xa) * j / n_sub
            x1 = xa + (xb - xa) * (j + 1) / n_sub
            y = S.finger_step(Integrator.ros2, j * hs, y, hs, (x0, x1, j * hs, hs, fm, fo, coriolis, relax))
        out_y[k + 1] = y
    return out_y


def finger_force_displacement(preset: str | Preset = "default", pull_mm: float = 44.5, pull_s: float = 3.0,
                              hold_s: float = 8.0, return_s: float = 20.0, rest_s: float = 10.0,
                              stage_N_m: float = 2e4, dt_s: float = 0.01) -> dict[str, np.ndarray]:
    """The finger's own force-displacement loop (like thesis Fig. 2.7 / 5.1a): a stiff
    linear stage (``stage_N_m``) pulls the tendon from 0 to ``pull_mm`` in ``pull_s``, holds
    for ``hold_s``, returns to 0 in ``return_s`` and rests ``rest_s``; the default timing
    follows the integration test (close in ~3 s, held ~8 s, bias over ~20 s).

    The stage pulls through the preset's tendon, whose stretch F / k_t takes part of the
    stage travel. Returns arrays ``t_s``, ``stage_mm``, ``excursion_mm`` (the tendon's
    geometric excursion Delta(theta)),
    ``force_N`` (tendon force, >= 0: a slack tendon carries none) and ``phase`` (0 pull,
    1 hold, 2 return, 3 rest).
    """
    pre = load_preset(preset)
    model = S.build_model(pre.params, "full")
    # the stage pulls through the preset's tendon (series compliance, docs/model.md §2.4)
    c_t = model.force.tendon_compliance_m_N
    fo = S.ForceK(model=S.td.ForceLaw.thesis, delta0_m=_STAGE_SPAN_M, k_N_m=stage_N_m, delta_max_m=_STAGE_SPAN_M,
                  table_start_m=0.0, table_step_m=1.0, table_N=np.zeros(2), tendon_compliance_m_N=c_t)
    seg = [(pull_s, 0.0, pull_mm), (hold_s, pull_mm, pull_mm), (return_s, pull_mm, 0.0), (rest_s, 0.0, 0.0)]
    t, u, ph = [0.0], [0.0], [0]
    for i, (dur, a, b) in enumerate(seg):
        n = max(1, int(round(dur / dt_s)))
        for k in range(1, n + 1):
            t.append(t[-1] + dt_s)
            u.append((a + (b - a) * k / n) * 1e-3)
            ph.append(i)
    t, u = np.array(t), np.array(u)
    rest = S.initial_state(S.build_model(pre.params, "full"), xi=0.0)
    z = np.zeros(3)
    y0 = S._pack(rest._replace(q=z.copy(), qd=z.copy(), theta_v=z.copy()), model, 1)[0]
    Y = np.empty((len(t), y0.shape[0]))
    Y[0] = y0
    _stage_kernel(y0.copy(), u, dt_s, S.n_substeps(dt_s, model), fg.scalar_model(model.finger), fo, True, model.relax,
                  Y)  # (the finger in its tuple form, as the env passes it: one compiled finger step for both)
    theta = fg.theta_from_q(Y[:, 0:3])
    exc = fg.tendon_excursion(theta, model.finger)
    F = np.maximum(0.0, (u - exc) / (1.0 / stage_N_m + c_t))
    return {"t_s": t, "stage_mm": u * 1e3, "excursion_mm": exc * 1e3, "force_N": F, "phase": np.array(ph)}


# ------------------------------------------------------------------ chapter 2 displacement test
#: Thesis Table 2.2 (as printed) and Table 2.3 (measured close force and tip), section 2.4.
TABLE_2_2_PRINTS: dict[str, dict] = {
    "10 N": {"t_mm": (1.85, 1.84, 1.84), "L_mm": (33.76, 18.69, 14.71, 14.53), "Lf_mm": (12.30, 15.04, 10.84)},
    "15 N": {"t_mm": (2.21, 2.20, 2.20), "L_mm": (33.87, 19.07, 15.01, 14.67), "Lf_mm": (11.97, 14.66, 10.56)},
}
TABLE_2_3: dict[str, dict[str, float]] = {
    "10 N": {"F_N": 8.927, "Qx_mm": 13.01, "Qy_mm": 10.43},
    "15 N": {"F_N": 14.177, "Qx_mm": 11.19, "Qy_mm": 13.62},
}


def chapter2_prints() -> dict[str, dict[str, float]]:
    """Table 2.3 against the elastic PRBM of the as-printed fingers (Table 2.2; H = 10 mm,
    w = 15 mm, H_r = 9 mm, E = 78.7 MPa, gravity on): the static tip under the measured
    close force, and the tendon force that brings the finger to the design orientation
    Theta = 270 deg (the "close" pose)."""
    import dataclasses

    from scipy.optimize import brentq

    out = {}
    base = load_preset("thesis").params.finger
    for name, g in TABLE_2_2_PRINTS.items():
        mm = 1e-3
        fp = dataclasses.replace(base, t_m=tuple(v * mm for v in g["t_mm"]), Lf_m=tuple(v * mm for v in g["Lf_mm"]),
                                 L0_m=g["L_mm"][0] * mm, L1_m=g["L_mm"][1] * mm, L2_m=g["L_mm"][2] * mm,
                                 L3_m=g["L_mm"][3] * mm, relax_stiffness_ratio=0.0)
        fm = fg.build_finger_model(fp)
        meas = TABLE_2_3[name]
        tip = fg.forward_kinematics(fg.static_equilibrium_under_force(meas["F_N"], fm), fm)
        theta_of = lambda F: float(fg.forward_kinematics(fg.static_equilibrium_under_force(F, fm), fm)[2])  # noqa: E731
        F_close = brentq(lambda F: theta_of(F) - math.radians(270.0), 1.0, 30.0)
        out[name] = {"F_meas_N": meas["F_N"], "F_to_270deg_N": F_close,
                     "Qx_meas_mm": meas["Qx_mm"], "Qy_meas_mm": meas["Qy_mm"],
                     "Qx_mm": float(tip[0] * 1e3), "Qy_mm": float(tip[1] * 1e3), "Theta_deg": float(np.degrees(tip[2]))}
    return out


# ------------------------------------------------------------------ the experiment as a report
#: The thesis's poses of the integration test (section 5.3, Table 5.3) and the coil stretch at
#: its points A, B, C, for the comparison plot.
THESIS_TIP_A_MM = (101.97, 38.76)      # section 5.3: "(101.97 mm, 38.76 mm) and orientation 57 deg"
THESIS_TIP_B_MM = (8.27, 13.02)        # Table 5.3
THESIS_DELTA_MM = {"A": (0.0, 78.9), "B": (3.25, 45.51), "C": (None, 60.68)}  # (t, delta); C at the record end


def comparison_rows(measured: dict[str, float]) -> list[dict[str, Any]]:
    """The Table 5.3 / section 5.3 comparison as rows (quantity, unit, thesis, ours, error, band,
    within) — the numbers ``sma-grip validate`` prints."""
    rows = []
    for key, thesis, ours, err, ok in compare(measured):
        tgt = THESIS_EXPERIMENT[key]
        if key == "contact_margin_deg":
            e, band = f"{ours:+.2f} deg", "≥ 0 deg"
        elif key == "tip_error_mm":
            e, band = f"{ours:.2f} mm", f"≤ {tgt.tolerance:g} mm"
        elif tgt.relative:
            e = f"{100 * err:+.1f} %"
            band = "" if tgt.tolerance is None else f"± {100 * tgt.tolerance:g} %"
        else:
            e = f"{err:+.2f} {tgt.unit}"
            band = "" if tgt.tolerance is None else f"± {tgt.tolerance:g} {tgt.unit}"
        rows.append({"quantity": key, "unit": tgt.unit, "source": tgt.source, "thesis": thesis, "ours": ours,
                     "error": e, "band": band, "within": ok})
    return rows


def comparison_markdown(measured: dict[str, float]) -> str:
    """:func:`comparison_rows` as a markdown table."""
    lines = ["| quantity | thesis | ours | error | band | within |", "|---|---|---|---|---|---|"]
    for r in comparison_rows(measured):
        mark = "" if r["within"] is None else ("yes" if r["within"] else "**no**")
        lines.append(f"| {r['quantity']} ({r['unit']}) — {r['source']} | {r['thesis']:g} | {r['ours']:.2f} | "
                     f"{r['error']} | {r['band']} | {mark} |")
    return "\n".join(lines)


def plot_experiment(traj: dict[str, np.ndarray], measured: dict[str, float], preset: Preset, path,
                    fmt: str = "png") -> None:
    """The integration test against the thesis: (left) the finger in the x-y plane at A and at B
    with the simulated tip path and the thesis's tips at A and B (section 5.3, Table 5.3);
    (right) the coil stretch over time with the thesis's points A, B, C and its bias line
    (onset 11.10 s, 0.74 mm/s)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    model = S.build_model(preset.params, "full")
    fig = Figure(figsize=(12, 5.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax, bx = fig.subplots(1, 2)
    kB = int(np.argmin(traj["delta_mm"]))
    for k, label, color in ((0, "A (t = 0)", "tab:blue"), (kB, f"B (most closed, t = {traj['t_s'][kB]:.2f} s)", "tab:red")):
        pts = fg.joint_positions(traj["theta_rad"][k], model.finger) * 1e3
        base = np.array([[0.0, 0.0]])
        chain = np.concatenate([base, pts])
        ax.plot(chain[:, 0], chain[:, 1], "-o", color=color, ms=3, lw=2, label=f"model at {label}")
    ax.plot(traj["tip_x_mm"], traj["tip_y_mm"], color="0.5", lw=0.8, label="model tip path")
    ax.plot(*THESIS_TIP_A_MM, "b*", ms=14, mfc="none", label="thesis tip at A (Θ = 57°)")
    ax.plot(*THESIS_TIP_B_MM, "r*", ms=14, mfc="none", label="thesis tip at B (Table 5.3, Θ = 248.5°)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm), palm side up")
    ax.set_title(f"tip at B {measured['tip_error_mm']:.1f} mm from the thesis; Θ_B {measured['Theta_deg']:.1f}°, "
                 f"Θ_A {measured['Theta_A_deg']:.1f}°", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    t, d = traj["t_s"], traj["delta_mm"]
    bx.plot(t, d, color="k", lw=1.2, label="model: coil stretch δ")
    for name, (tp, dv) in THESIS_DELTA_MM.items():
        tp = float(t[-1]) if tp is None else tp
        bx.plot(tp, dv, "o", color="tab:green", ms=7)
        bx.annotate(f"{name} (thesis)", (tp, dv), textcoords="offset points", xytext=(4, 6), fontsize=9)
    bx.plot([11.10, 26.10], [45.51, 45.51 + 0.74 * 15], "g--", lw=0.9, label="thesis bias: onset 11.10 s, 0.74 mm/s")
    bx.axvspan(0.0, ON_TIME_S, color="orange", alpha=0.15, label=f"{CURRENT_A} A pulse")
    bx.set_xlabel("time (s)")
    bx.set_ylabel("coil stretch δ (mm)")
    bx.set_title(f"stroke {measured['stroke_mm']:.2f} mm, activation {measured['activation_time_s']:.2f} s, "
                 f"cooling {measured['cooling_time_s']:.2f} s, bias speed {measured['bias_speed_max_mm_s']:.2f} mm/s",
                 fontsize=9)
    bx.grid(True, alpha=0.3)
    bx.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"chapter 5 integration test (1.7 A × 3 s, δ0 = 90 mm): preset {preset.name}")
    fig.savefig(path, dpi=100, format=fmt)
