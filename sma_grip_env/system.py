"""The coupled SMA–finger system: state, scenes, and one control step (SPEC §1).

    current i -> thermal (T) -> kinetics (xi) -> coil force F(delta, xi) -> tendon -> finger (theta)
                       ^-- stress shift (F) --'  ^-- delta = delta0 - Delta(theta) - F / k_t --'

The equations live in :mod:`sma_grip_env.physics` as compiled scalar functions; this
module couples them. :func:`step` advances a whole batch in one compiled call
(:func:`_step_kernel`), so the single env (batch of one), the vector env and the CLI run
one implementation.

A *scene* selects fidelity (what is integrated, with which method and sub-step); a
:class:`Model` is the bundle compiled once from :class:`ModelParams` and a scene.

Time stepping over one control step ``dt`` at constant current (operator splitting in
lock-step sub-steps of length h <= scene.substep_s):

1. thermal: exact closed form when R, h are constant and there is no latent heat
   (``thesis``), else the trapezoidal enthalpy step; the hysteretic kinetics update xi
   at every sub-step (T is monotone at constant current, so this is exact for the play
   operator);
2. finger: one step of the scene's integrator (ROS2 by default) on
   y = (q, q', [theta_v]) with xi varying linearly over the sub-step, or, in the
   quasi-static scene, the static equilibrium at the new xi.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .integrators import METHODS, step_by_method
from .params.base import ParameterError
from .params.presets import ModelParams
from .physics import coil as coil_force
from .physics import finger as fg
from .physics import kinetics as kn
from .physics import thermal
from .physics._jit import njit, njit_inline


@dataclass(frozen=True)
class Scene:
    """What a simulation integrates, and how.

    Attributes:
        name: scene id.
        finger_dynamics: integrate M q'' + ... (True) or put the finger at static
            equilibrium after every control step (quasi-static; drops inertia and damping).
        coriolis: keep the velocity-product terms c(q, q').
        gravity: keep gravity g(q).
        latent_heat: keep the preset's latent heat (False forces it to zero).
        flexure_relaxation: keep the preset's standard-linear-solid flexure relaxation.
        integrator: finger integrator, one of ``ros2``, ``implicit_euler``, ``rk4``, ``euler``.
        substep_s: maximum sub-step length h.
    """

    name: str
    finger_dynamics: bool = True
    coriolis: bool = True
    gravity: bool = True
    latent_heat: bool = True
    flexure_relaxation: bool = True
    integrator: str = "ros2"
    substep_s: float = 5e-3

    def __post_init__(self) -> None:
        if self.integrator not in METHODS:
            raise ParameterError(f"Scene.integrator: must be one of {tuple(METHODS)}, got {self.integrator!r}")
        if not (self.substep_s > 0 and math.isfinite(self.substep_s)):
            raise ParameterError(f"Scene.substep_s: must be finite and > 0, got {self.substep_s!r}")


SCENES: dict[str, Scene] = {
    "full": Scene("full"),
    "fast": Scene("fast", coriolis=False, substep_s=10e-3),
    "quasistatic": Scene("quasistatic", finger_dynamics=False, substep_s=10e-3),
}
"""Built-in scenes. ``full``: everything the preset turns on, ROS2 at h <= 5 ms.
``fast``: drops the Coriolis/centripetal terms (tiny at finger speeds), h <= 10 ms.
``quasistatic``: no finger dynamics (inertia, damping) — errs by tens of degrees while
the finger closes (its slow mode has a time constant of ~0.1 s)."""


def get_scene(scene: str | Scene) -> Scene:
    if isinstance(scene, Scene):
        return scene
    if scene not in SCENES:
        raise ParameterError(f"unknown scene {scene!r} (known: {', '.join(SCENES)})")
    return SCENES[scene]


class State(NamedTuple):
    """Simulator state; every field has the batch shape (...) plus its own trailing axes."""

    T_K: np.ndarray       # wire temperature (...)
    xi: np.ndarray        # austenite fraction (...)
    q: np.ndarray         # absolute link angles (..., 3), rad
    qd: np.ndarray        # link angular velocities (..., 3), rad/s
    theta_v: np.ndarray   # SLS internal (Maxwell dashpot) joint angles (..., 3), rad


class ForceK(NamedTuple):
    """Coil force law for the kernels."""

    model: int             # 0 thesis (eq. 4.47), 1 two-state
    delta0: float          # m, mounting stretch (coil + tendon) with the finger straight
    k: float               # N/m, austenite stiffness
    delta_max: float       # m
    grid0: float           # m, first point of the martensite table
    dgrid: float           # m, table spacing
    table: np.ndarray      # N, tendon force of the martensite coil on the grid
    c_t: float             # m/N, series compliance of the tendon path, 1 / k_t (0 = rigid)


class Model(NamedTuple):
    """Bundle compiled from ModelParams and a Scene (see :func:`build_model`)."""

    params: ModelParams
    scene: Scene
    finger: fg.FingerModel
    thermal: thermal.ThermalK   # arrays over parameter sets (length 1, or one per env)
    kinetics: thermal.KineticsK
    force: ForceK
    linear_thermal: bool
    relax: bool

    @property
    def delta0_m(self) -> float:
        return self.force.delta0


MARTENSITE_TABLE_MAX_M = 0.2  # tabulate F_M(delta) on [0, 200 mm]
FORCE_MODELS = {"thesis": 0, "two_state": 1}


def build_model(params: ModelParams, scene: str | Scene = "full") -> Model:
    """Compile params for the hot path. Pure; call once per preset and scene."""
    sc = get_scene(scene)
    th = params.thermal if sc.latent_heat else dataclasses.replace(params.thermal, latent_heat_J_kg=0.0)
    fp = params.finger if sc.flexure_relaxation else dataclasses.replace(params.finger, relax_stiffness_ratio=0.0)
    fm = fg.build_finger_model(fp, gravity=sc.gravity)
    fo, c = params.force, params.coil
    grid = np.linspace(0.0, MARTENSITE_TABLE_MAX_M, 2001)
    if fo.model == "two_state":
        half = coil_force.cho_martensite_force_N(
            grid, d_m=c.d_m, D_m=c.D_m, n=c.n_half, alpha_i_rad=c.alpha_i_rad, G_M_Pa=fo.G_M_Pa,
            nu=fo.nu, gamma_L=fo.gamma_L, tau_Ms_cr_Pa=fo.tau_Ms_cr_Pa, tau_Mf_cr_Pa=fo.tau_Mf_cr_Pa)
        table = np.asarray(coil_force.doubled_back_force_N(half), dtype=float)
    else:
        table = np.zeros_like(grid)
    force = ForceK(model=FORCE_MODELS[fo.model], delta0=fo.delta0_m, k=fo.k_N_m, delta_max=fo.delta_max_m,
                   grid0=0.0, dgrid=float(grid[1] - grid[0]), table=table, c_t=fo.tendon_compliance_m_N)
    for xi in (0.0, 1.0):
        theta, ok = _equilibrium_status(xi, np.zeros(3), fm, force)
        if not ok or not np.all(np.abs(theta) < 2 * math.pi):
            raise ParameterError(f"the finger has no static equilibrium with the wire at xi = {xi:g} (tendon force "
                                 "and gravity against the flexures: the preset cannot hold a pose)")
    return Model(params=params, scene=sc, finger=fm, thermal=thermal.thermal_k(c, th),
                 kinetics=thermal.kinetics_k(params.kinetics, coil=c), force=force,
                 linear_thermal=thermal.is_linear(th), relax=bool(np.any(fm.K_relax > 0)))


@njit
def _equilibrium_status(xi, theta0, fm, fo):
    return fg.static_equilibrium_status_1(tendon_force_of_excursion_1, (xi, fo), theta0, fm)


def with_parameter_sets(model: Model, presets_params: list[ModelParams]) -> Model:
    """The model with one thermal/kinetics parameter set per env (domain randomization).

    Only thermal and kinetics parameters may differ between envs (the finger and the force
    law are shared); each set was validated when its ModelParams was built.
    """
    th = [dataclasses.replace(p.thermal, latent_heat_J_kg=0.0) if not model.scene.latent_heat else p.thermal
          for p in presets_params]
    return model._replace(
        thermal=thermal.stack_k([thermal.thermal_k(p.coil, t) for p, t in zip(presets_params, th)]),
        kinetics=thermal.stack_k([thermal.kinetics_k(p.kinetics, coil=p.coil) for p in presets_params]))


# ------------------------------------------------------------------ coil force
@njit_inline
def tendon_force_1(delta, xi, fo):
    """Tendon force F(delta, xi) >= 0 with dF/d(delta) and dF/d(xi).

    thesis: F = xi F_Au - k (delta_max - delta)  (eq. 4.47), clamped at 0;
    two_state: F = xi k delta + (1 - xi) F_M(delta)  (SPEC §3.3), clamped at 0, with the
    doubled-back Cho martensite curve F_M tabulated (linear interpolation).
    """
    k = fo.k
    if fo.model == 0:
        raw = xi * k * fo.delta_max - k * (fo.delta_max - delta)
        d_delta = k
        d_xi = k * fo.delta_max
    else:
        u = (delta - fo.grid0) / fo.dgrid
        n = fo.table.shape[0]
        j = int(math.floor(u))
        j = min(max(j, 0), n - 2)
        slope = (fo.table[j + 1] - fo.table[j]) / fo.dgrid
        Fm = fo.table[j] + (delta - fo.grid0 - j * fo.dgrid) * slope
        raw = xi * k * delta + (1.0 - xi) * Fm
        d_delta = xi * k + (1.0 - xi) * slope
        d_xi = k * delta - Fm
    if raw > 0.0:
        return raw, d_delta, d_xi
    return 0.0, 0.0, 0.0


TENDON_SOLVE_MAX_ITER = 100


@njit_inline
def tendon_1(excursion, xi, fo):
    """Tendon force, coil stretch and their sensitivities for a tendon excursion (docs/model.md §2.4).

    The coil and the tendon path are springs in series between the stage and the tip: the
    coil stretch is delta = delta0 - Delta - F / k_t, with F = F_coil(delta, xi) of
    :func:`tendon_force_1`. For a rigid tendon (c_t = 1 / k_t = 0) delta = delta0 - Delta
    directly; otherwise delta solves delta + c_t F_coil(delta, xi) = delta0 - Delta, whose
    left side increases strictly (F_coil rises with delta). F_coil is piecewise linear in
    delta (the linear austenite line, the tabulated martensite curve, the clamp), so Newton
    safeguarded by the bracket [u - c_t F_coil(u), u] (u = delta0 - Delta) ends exactly on
    the root's segment within a few iterations (a step that would leave the bracket, or land
    on its end, bisects instead: the bracket halves at least every other iteration).

    Returns (F, dF/d(excursion), dF/d(xi), delta). With the series stiffness
    k_s = dF_coil/d delta: dF/d(excursion) = -k_s / (1 + c_t k_s), dF/dxi = (dF_coil/dxi)
    / (1 + c_t k_s).
    """
    u = fo.delta0 - excursion
    if fo.c_t == 0.0:
        F, d_delta, d_xi = tendon_force_1(u, xi, fo)
        return F, -d_delta, d_xi, u
    c = fo.c_t
    F, kd, kx = tendon_force_1(u, xi, fo)
    if F <= 0.0:
        return 0.0, 0.0, 0.0, u
    hi = u
    lo = u - c * F
    d = u - c * F / (1.0 + c * kd)       # Newton from the slack end
    tol = 1e-15 * (1.0 + abs(u))
    for _ in range(TENDON_SOLVE_MAX_ITER):
        if not (lo < d < hi):              # strictly inside, else bisect (a Newton step onto an
            d = 0.5 * (lo + hi)            # end of the bracket can cycle between the ends)
        F, kd, kx = tendon_force_1(d, xi, fo)
        phi = d + c * F - u
        if phi == 0.0:
            break
        if phi > 0.0:
            hi = d
        else:
            lo = d
        step = phi / (1.0 + c * kd)
        d -= step
        if abs(step) <= tol or hi - lo <= tol:
            break
    F, kd, kx = tendon_force_1(d, xi, fo)
    den = 1.0 + c * kd
    return F, -kd / den, kx / den, d


@njit
def tendon_force_of_excursion_1(excursion, xi, fo):
    """(F, dF/d(excursion)) of :func:`tendon_1` (for the equilibrium solver)."""
    F, dF_dexc, _, _ = tendon_1(excursion, xi, fo)
    return F, dF_dexc


# ------------------------------------------------------------------ finger ODE
@njit_inline
def _solve3(M, b0, b1, b2):
    """x = M^-1 b for a 3x3 M given as a row-order 9-tuple (Cramer's rule; M is the SPD
    mass matrix of :func:`physics.finger.mass_matrix_entries`)."""
    a, b, c, d, e, f, g, h, i = M
    A = e * i - f * h
    B = f * g - d * i
    C = d * h - e * g
    det = a * A + b * B + c * C
    x0 = (b0 * A + b * (f * b2 - b1 * i) + c * (b1 * h - e * b2)) / det
    x1 = (a * (b1 * i - f * b2) + b0 * B + c * (d * b2 - b1 * g)) / det
    x2 = (a * (e * b2 - b1 * h) + b * (b1 * g - d * b2) + b0 * C) / det
    return x0, x1, x2


@njit_inline
def _contact_1(theta, theta_dot, i, fm):
    """Contact torque of joint i with its stiffness-proportional damping (Rayleigh beta on
    the stop's tangent stiffness: dissipative only; docs/model.md §2.10)."""
    tc, kc = fg.contact_torque_1(theta, fm.theta_c[i], fm.k_c, fm.w_c)
    return tc + fm.beta_c * kc * theta_dot


@njit
def finger_rhs(t, y, xi_a, xi_b, t_a, h, fm, fo, coriolis, relax):
    """dy/dt of y = (q, q', [theta_v]) (eq. 4.36 + SLS flexures), xi linear over [t_a, t_a + h].

    M(q) q'' = A^T tau - K_abs q - B q' - g(q) - c(q, q'), tau = r F - K_relax (theta - theta_v)
    - tau_c(theta, theta') (the contact stops, :func:`_contact_1`);
    theta_v' = (theta - theta_v) / tau_relax, or the Eyring flow law of
    :func:`physics.finger.maxwell_rate_1` when the preset sets a flow angle.
    """
    xi = xi_a + (t - t_a) / h * (xi_b - xi_a)
    q0, q1, q2 = y[0], y[1], y[2]
    v0, v1, v2 = y[3], y[4], y[5]
    th0, th1, th2 = q0, q1 - q0, q2 - q1
    exc = fm.r[0] * th0 + fm.r[1] * th1 + fm.r[2] * th2
    F = tendon_1(exc, xi, fo)[0]
    t0, t1, t2 = fm.r[0] * F, fm.r[1] * F, fm.r[2] * F
    if relax:
        t0 -= fm.K_relax[0] * (th0 - y[6])
        t1 -= fm.K_relax[1] * (th1 - y[7])
        t2 -= fm.K_relax[2] * (th2 - y[8])
    if fm.k_c > 0.0:
        t0 -= _contact_1(th0, v0, 0, fm)
        t1 -= _contact_1(th1, v1 - v0, 1, fm)
        t2 -= _contact_1(th2, v2 - v1, 2, fm)
    Ka, Bd, mu = fm.K_abs, fm.B, fm.mu
    r0 = t0 - t1 - (Ka[0][0] * q0 + Ka[0][1] * q1 + Ka[0][2] * q2) - (Bd[0][0] * v0 + Bd[0][1] * v1 + Bd[0][2] * v2) \
        - fm.grav[0] * math.cos(q0)
    r1 = t1 - t2 - (Ka[1][0] * q0 + Ka[1][1] * q1 + Ka[1][2] * q2) - (Bd[1][0] * v0 + Bd[1][1] * v1 + Bd[1][2] * v2) \
        - fm.grav[1] * math.cos(q1)
    r2 = t2 - (Ka[2][0] * q0 + Ka[2][1] * q1 + Ka[2][2] * q2) - (Bd[2][0] * v0 + Bd[2][1] * v1 + Bd[2][2] * v2) \
        - fm.grav[2] * math.cos(q2)
    s01, s02, s12 = math.sin(q0 - q1), math.sin(q0 - q2), math.sin(q1 - q2)
    if coriolis:
        r0 -= mu[0][1] * s01 * v1 * v1 + mu[0][2] * s02 * v2 * v2
        r1 -= -mu[1][0] * s01 * v0 * v0 + mu[1][2] * s12 * v2 * v2
        r2 -= -mu[2][0] * s02 * v0 * v0 - mu[2][1] * s12 * v1 * v1
    a0, a1, a2 = _solve3(fg.mass_matrix_entries(q0, q1, q2, fm), r0, r1, r2)
    out = np.empty(y.shape[0])
    out[0], out[1], out[2] = v0, v1, v2
    out[3], out[4], out[5] = a0, a1, a2
    if relax:
        if fm.flow_angle > 0.0:
            out[6] = fg.maxwell_rate_1(th0 - y[6], fm.tau_relax, fm.flow_angle)[0]
            out[7] = fg.maxwell_rate_1(th1 - y[7], fm.tau_relax, fm.flow_angle)[0]
            out[8] = fg.maxwell_rate_1(th2 - y[8], fm.tau_relax, fm.flow_angle)[0]
        else:
            out[6] = (th0 - y[6]) / fm.tau_relax
            out[7] = (th1 - y[7]) / fm.tau_relax
            out[8] = (th2 - y[8]) / fm.tau_relax
    return out


@njit_inline
def _add_tridiag(M9, k, s):
    """M + s A^T diag(k) A for a row-order 9-tuple M (A = d theta / d q)."""
    return (M9[0] + s * (k[0] + k[1]), M9[1] - s * k[1], M9[2],
            M9[3] - s * k[1], M9[4] + s * (k[1] + k[2]), M9[5] - s * k[2],
            M9[6], M9[7] - s * k[2], M9[8] + s * k[2])


@njit
def finger_jac(t, y, xi_a, xi_b, t_a, h, fm, fo, coriolis, relax):
    """Approximate Jacobian of :func:`finger_rhs`: the stiff linear part (flexure, tendon and
    damping terms at the current M(q)); gravity and Coriolis derivatives are omitted.
    ROS2 is a W-method, so its order does not depend on this approximation.

    With A = d theta/d q and s = A^T r: d q''/d q = -M^-1 (K_abs + A^T diag(K_relax) A
    + dF/d delta s s^T), d q''/d q' = -M^-1 B.
    """
    xi = xi_a + (t - t_a) / h * (xi_b - xi_a)
    n = y.shape[0]
    q = y[0:3]
    exc = fm.r[0] * q[0] + fm.r[1] * (q[1] - q[0]) + fm.r[2] * (q[2] - q[1])
    dF = -tendon_1(exc, xi, fo)[1]
    sv = (fm.r[0] - fm.r[1], fm.r[1] - fm.r[2], fm.r[2])
    Kr = fm.K_relax
    if fm.k_c > 0.0:
        # the stops' tangent stiffness adds to the Maxwell branch's place in Kq (same A^T diag A
        # shape); their damping beta_c k_c to B below
        kc0 = fg.contact_torque_1(q[0], fm.theta_c[0], fm.k_c, fm.w_c)[1]
        kc1 = fg.contact_torque_1(q[1] - q[0], fm.theta_c[1], fm.k_c, fm.w_c)[1]
        kc2 = fg.contact_torque_1(q[2] - q[1], fm.theta_c[2], fm.k_c, fm.w_c)[1]
    else:
        kc0 = kc1 = kc2 = 0.0
    Kc = (kc0, kc1, kc2)
    Ka = fm.K_abs
    # Kq = K_abs + dF s s^T + A^T diag(Kr) A, the last tridiagonal:
    # (Kr0 + Kr1, -Kr1, 0; -Kr1, Kr1 + Kr2, -Kr2; 0, -Kr2, Kr2)
    Kq = ((Ka[0][0] + dF * sv[0] * sv[0]) + (Kr[0] + Kr[1]), (Ka[0][1] + dF * sv[0] * sv[1]) - Kr[1],
          Ka[0][2] + dF * sv[0] * sv[2],
          (Ka[1][0] + dF * sv[1] * sv[0]) - Kr[1], (Ka[1][1] + dF * sv[1] * sv[1]) + (Kr[1] + Kr[2]),
          (Ka[1][2] + dF * sv[1] * sv[2]) - Kr[2],
          Ka[2][0] + dF * sv[2] * sv[0], (Ka[2][1] + dF * sv[2] * sv[1]) - Kr[2],
          (Ka[2][2] + dF * sv[2] * sv[2]) + Kr[2])
    B0 = fm.B
    Bd = (B0[0][0], B0[0][1], B0[0][2], B0[1][0], B0[1][1], B0[1][2], B0[2][0], B0[2][1], B0[2][2])
    if fm.k_c > 0.0:
        Kq = _add_tridiag(Kq, Kc, 1.0)
        Bd = _add_tridiag(Bd, Kc, fm.beta_c)
    Minv = fg.inv3_entries(fg.mass_matrix_entries(q[0], q[1], q[2], fm))
    J = np.zeros((n, n))
    for i in range(3):
        J[i, 3 + i] = 1.0
        for k in range(3):
            a = 0.0
            b = 0.0
            for j in range(3):
                a += Minv[3 * i + j] * Kq[3 * j + k]
                b += Minv[3 * i + j] * Bd[3 * j + k]
            J[3 + i, k] = -a
            J[3 + i, 3 + k] = -b
    if relax:
        # d q''/d theta_v = M^-1 A^T diag(Kr); A^T diag(Kr) = (Kr0, -Kr1, 0; 0, Kr1, -Kr2; 0, 0, Kr2)
        for i in range(3):
            J[3 + i, 6] = Minv[3 * i] * Kr[0]
            J[3 + i, 7] = -Minv[3 * i] * Kr[1] + Minv[3 * i + 1] * Kr[1]
            J[3 + i, 8] = -Minv[3 * i + 1] * Kr[2] + Minv[3 * i + 2] * Kr[2]
        # theta_v' = g(A q - theta_v), g' = 1 / tau (linear dashpot) or cosh(...) / tau (Eyring)
        if fm.flow_angle > 0.0:
            th0, th1, th2 = q[0], q[1] - q[0], q[2] - q[1]
            g0 = fg.maxwell_rate_1(th0 - y[6], fm.tau_relax, fm.flow_angle)[1]
            g1 = fg.maxwell_rate_1(th1 - y[7], fm.tau_relax, fm.flow_angle)[1]
            g2 = fg.maxwell_rate_1(th2 - y[8], fm.tau_relax, fm.flow_angle)[1]
        else:
            g0 = g1 = g2 = 1.0 / fm.tau_relax
        J[6, 0] = g0
        J[7, 0] = -g1
        J[7, 1] = g1
        J[8, 1] = -g2
        J[8, 2] = g2
        J[6, 6] = -g0
        J[7, 7] = -g1
        J[8, 8] = -g2
    return J


@njit
def finger_dfdt(t, y, xi_a, xi_b, t_a, h, fm, fo, coriolis, relax):
    """Explicit time derivative of :func:`finger_rhs`: (dq''/dxi) (xi_b - xi_a) / h."""
    xi = xi_a + (t - t_a) / h * (xi_b - xi_a)
    q = y[0:3]
    exc = fm.r[0] * q[0] + fm.r[1] * (q[1] - q[0]) + fm.r[2] * (q[2] - q[1])
    dF_dxi = tendon_1(exc, xi, fo)[2]
    dF = dF_dxi * (xi_b - xi_a) / h
    out = np.zeros(y.shape[0])
    out[3], out[4], out[5] = _solve3(fg.mass_matrix_entries(q[0], q[1], q[2], fm), (fm.r[0] - fm.r[1]) * dF, (fm.r[1] - fm.r[2]) * dF,
                                     fm.r[2] * dF)
    return out


# ------------------------------------------------------------------ the step kernel
XI_SPLIT = 0.1
"""Largest change of the austenite fraction over one finger step: a sub-step whose xi changes
more (a wire heated by several amperes through its transformation band within milliseconds)
is integrated as ceil(|dxi| / XI_SPLIT) finger steps. ROS2 at 5 ms diverged on a 0.47 jump
with the finger moving fast; nominal runs change xi by < 0.035 per 5 ms and never split."""


@njit
def step_env_1(Te, xe, y, i, dt, n_sub, p, th, kin, fm, fo, dynamic, method, coriolis, relax, linear):
    """One env over one control step at current i: returns (T, xi, y, joule, convected) with
    the finger state y = (q, q', [theta_v]) (a new array), joule = sum_k i^2 R(xi_k) h and
    the heat convected and radiated by the enthalpy sub-steps (0 on the closed-form path)."""
    h = dt / n_sub
    J = 0.0
    Cv = 0.0
    cM = kin.dTM_dF[p]
    cA = kin.dTA_dF[p]
    for k in range(n_sub):
        # stress shift of the transformation temperatures from the tendon force at the
        # sub-step's start (docs/model.md §3.2; frozen over the sub-step, like the splitting)
        F = tendon_1(fm.r[0] * y[0] + fm.r[1] * (y[1] - y[0]) + fm.r[2] * (y[2] - y[1]), xe, fo)[0] \
            if (cM > 0.0 or cA > 0.0) else 0.0
        if linear:
            J += i * i * th.R_const[p] * h
            T1 = thermal.closed_form_1(th, p, Te, i, h)
            As, Af, Ms, Mf = thermal.shifted_1(kin, p, cA * F, cM * F)
            x1 = kn.update_xi_1(xe, T1, As, Af, Ms, Mf)
        else:
            T1, x1, dJ, dC, _ = thermal.enthalpy_step_1(th, kin, p, Te, xe, i, h, cA * F, cM * F)
            J += dJ
            Cv += dC
        if dynamic:
            m = 1 if abs(x1 - xe) <= XI_SPLIT else int(math.ceil(abs(x1 - xe) / XI_SPLIT))
            if m == 1:
                y = step_by_method(method, finger_rhs, finger_jac, finger_dfdt, k * h, y, h,
                                   (xe, x1, k * h, h, fm, fo, coriolis, relax))
            else:  # the wire transformed fast: m finger steps, xi linear across them (docs/model.md §5.1)
                hs = h / m
                for j in range(m):
                    ta = k * h + j * hs
                    y = step_by_method(method, finger_rhs, finger_jac, finger_dfdt, ta, y, hs,
                                       (xe + (x1 - xe) * j / m, xe + (x1 - xe) * (j + 1) / m, ta, hs, fm, fo,
                                        coriolis, relax))
        Te = T1
        xe = x1
    if not dynamic:
        th0 = np.array([y[0], y[1] - y[0], y[2] - y[1]])
        theta, ok = fg.static_equilibrium_status_1(tendon_force_of_excursion_1, (xe, fo), th0, fm)
        if not ok:
            theta[:] = np.nan  # reported as a non-finite state
        y = y.copy()
        y[0] = theta[0]
        y[1] = theta[0] + theta[1]
        y[2] = y[1] + theta[2]
        y[3:6] = 0.0
    return Te, xe, y, J, Cv


@njit
def _step_kernel(T, xi, Y, current, dt, n_sub, th, kin, fm, fo, dynamic, method, coriolis, relax, linear, joule,
                 convected):
    """Advance every env of the batch by one control step (in place); joule[e] gets the
    electrical energy sum_k i^2 R(xi_k) h of the step, convected[e] the heat the enthalpy
    sub-steps lost to the air (see :func:`step_env_1`)."""
    per_env = th.T_amb.shape[0] > 1
    fs = fg.scalar_model(fm)
    for e in range(T.shape[0]):
        T[e], xi[e], Y[e], joule[e], convected[e] = step_env_1(
            T[e], xi[e], Y[e].copy(), current[e], dt, n_sub, e if per_env else 0, th, kin, fs, fo, dynamic, method,
            coriolis, relax, linear)


def n_substeps(dt_s: float, model: Model) -> int:
    return max(1, math.ceil(dt_s / model.scene.substep_s - 1e-9))


def _pack(state: State, model: Model, B: int) -> np.ndarray:
    parts = [state.q.reshape(B, 3), state.qd.reshape(B, 3)]
    if model.relax:
        parts.append(state.theta_v.reshape(B, 3))
    return np.ascontiguousarray(np.concatenate(parts, axis=-1), dtype=float)


def step_with_energy_terms(state: State, current_A, dt_s: float, model: Model) -> tuple[State, np.ndarray, np.ndarray]:
    """Advance by one control step at constant current; returns (state, joule_J,
    convected_J): the electrical energy of the step and the heat its enthalpy sub-steps
    convected and radiated (0 where the closed form steps the temperature)."""
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ParameterError(f"dt must be finite and > 0, got {dt_s!r}")
    if not np.all(np.isfinite(current_A)):
        raise ParameterError("current must be finite")
    shape = np.shape(state.T_K)
    B = int(np.prod(shape)) if shape else 1
    T = np.array(state.T_K, dtype=float).reshape(B)
    xi = np.array(state.xi, dtype=float).reshape(B)
    Y = _pack(state, model, B)
    cur = np.ascontiguousarray(np.broadcast_to(np.asarray(current_A, dtype=float), shape).reshape(B))
    joule = np.empty(B)
    conv = np.empty(B)
    sc = model.scene
    _step_kernel(T, xi, Y, cur, float(dt_s), n_substeps(dt_s, model), model.thermal, model.kinetics, model.finger,
                 model.force, sc.finger_dynamics, METHODS[sc.integrator], sc.coriolis, model.relax,
                 model.linear_thermal, joule, conv)
    q = Y[:, 0:3]
    thv = Y[:, 6:9] if model.relax else fg.theta_from_q(q)
    new = State(T_K=T.reshape(shape), xi=xi.reshape(shape), q=q.reshape(shape + (3,)),
                qd=Y[:, 3:6].reshape(shape + (3,)), theta_v=thv.reshape(shape + (3,)))
    return new, joule.reshape(shape), conv.reshape(shape)


def step_with_energy(state: State, current_A, dt_s: float, model: Model) -> tuple[State, np.ndarray]:
    """Advance by one control step at constant current; returns (state, joule_J)."""
    new, joule, _ = step_with_energy_terms(state, current_A, dt_s, model)
    return new, joule


def step(state: State, current_A, dt_s: float, model: Model) -> State:
    """Advance the coupled system by one control step at constant current (pure)."""
    return step_with_energy(state, current_A, dt_s, model)[0]


# ------------------------------------------------------------------ array helpers
@njit
def _force_many(delta, xi, fo):
    n = delta.shape[0]
    F = np.empty(n)
    dF = np.empty(n)
    for e in range(n):
        F[e], dF[e], _ = tendon_force_1(delta[e], xi[e], fo)
    return F, dF


@njit
def _tendon_many(exc, xi, fo):
    n = exc.shape[0]
    F = np.empty(n)
    d = np.empty(n)
    for e in range(n):
        F[e], _, _, d[e] = tendon_1(exc[e], xi[e], fo)
    return F, d


def tendon(excursion_m, xi, model: Model):
    """Array form of :func:`tendon_1`: (F, coil stretch delta) for tendon excursions."""
    x, z = np.broadcast_arrays(np.asarray(excursion_m, float), np.asarray(xi, float))
    F, d = _tendon_many(np.ascontiguousarray(x.ravel()), np.ascontiguousarray(z.ravel()), model.force)
    return F.reshape(x.shape), d.reshape(x.shape)


def tendon_force(delta_m, xi, model: Model):
    """Array form of :func:`tendon_force_1` (the coil's law at a given coil stretch):
    (F, dF/d(delta))."""
    d, x = np.broadcast_arrays(np.asarray(delta_m, float), np.asarray(xi, float))
    F, dF = _force_many(np.ascontiguousarray(d.ravel()), np.ascontiguousarray(x.ravel()), model.force)
    return F.reshape(d.shape), dF.reshape(d.shape)


@njit
def _equilibrium_many(xi, theta0, fm, fo):
    out = np.empty_like(theta0)
    for e in range(xi.shape[0]):
        out[e] = fg.static_equilibrium_1(tendon_force_of_excursion_1, (xi[e], fo), theta0[e], fm)
    return out


def equilibrium_theta(xi, model: Model, theta0=None):
    """Static equilibrium joint angles at austenite fraction xi (any batch shape)."""
    xi = np.asarray(xi, dtype=float)
    guess = np.zeros(xi.shape + (3,)) if theta0 is None else np.broadcast_to(theta0, xi.shape + (3,))
    out = _equilibrium_many(np.ascontiguousarray(xi.reshape(-1)), np.ascontiguousarray(guess.reshape(-1, 3)),
                            model.finger, model.force)
    return out.reshape(xi.shape + (3,))


@njit
def _hold_xi_kernel(y, xi, n, h, method, fm, fo, coriolis, relax):
    fs = fg.scalar_model(fm)
    for k in range(n):
        y = step_by_method(method, finger_rhs, finger_jac, finger_dfdt, k * h, y, h,
                           (xi, xi, k * h, h, fs, fo, coriolis, relax))
    return y


def theta_after_holding(xi: float, duration_s: float, model: Model, state: State | None = None) -> np.ndarray:
    """Joint angles (3,) after holding the austenite fraction at ``xi`` for ``duration_s``
    from ``state`` (default: at rest in the cold equilibrium), with the scene's finger
    integrator. With elastic flexures this tends to :func:`equilibrium_theta`; with the
    hysteretic (Eyring SLS) flexures the finger creeps toward it only logarithmically.
    A quasi-static scene returns the static equilibrium."""
    if not (math.isfinite(duration_s) and duration_s >= 0):
        raise ParameterError(f"duration must be finite and >= 0, got {duration_s!r}")
    sc = model.scene
    if not sc.finger_dynamics:
        return equilibrium_theta(float(xi), model)
    st = initial_state(model, (1,), xi=0.0) if state is None else state
    y = _pack(st, model, 1)[0]
    n = max(1, math.ceil(duration_s / sc.substep_s - 1e-9))
    y = _hold_xi_kernel(y, float(xi), n, duration_s / n, METHODS[sc.integrator], model.finger, model.force,
                        sc.coriolis, model.relax)
    if not np.all(np.isfinite(y)):
        raise FloatingPointError("non-finite finger state while holding xi")
    return fg.theta_from_q(y[0:3])


def initial_state(model: Model, batch_shape=(), T_K=None, xi=None) -> State:
    """At rest in static equilibrium (gravity, tendon) at temperature T (default ambient).

    Without ``xi``, the wire is taken as heated up to T from cold: xi on the heating curve.
    """
    T_amb = model.thermal.T_amb if model.thermal.T_amb.shape[0] > 1 else model.thermal.T_amb[0]
    T = np.array(np.broadcast_to(T_amb if T_K is None else T_K, batch_shape), dtype=float)
    if xi is None:
        kin = model.kinetics
        As, Af = (kin.As, kin.Af) if kin.As.shape[0] > 1 else (kin.As[0], kin.Af[0])
        xi = kn.cosine_curve(T, As, Af)
    xi = np.array(np.broadcast_to(np.asarray(xi, dtype=float), batch_shape), dtype=float)
    theta = equilibrium_theta(xi, model)
    q = fg.q_from_theta(theta)
    return State(T_K=T, xi=xi, q=q, qd=np.zeros_like(q), theta_v=theta.copy())


def observe(state: State, model: Model, tip: bool = False) -> dict[str, np.ndarray]:
    """Derived outputs: theta, tendon excursion, coil stretch, tendon force (+ tip pose)."""
    theta = fg.theta_from_q(state.q)
    excursion = fg.tendon_excursion(theta, model.finger)
    F, delta = tendon(excursion, state.xi, model)
    out = {"T_K": state.T_K, "xi": state.xi, "theta_rad": theta, "excursion_m": excursion,
           "delta_m": delta, "force_N": F}
    if tip:
        out["tip"] = fg.forward_kinematics(theta, model.finger)
    return out


def check_finite(state: State) -> None:
    """Raise FloatingPointError if any state entry is NaN or inf (never return them silently)."""
    for name, v in zip(State._fields, state):
        if not np.all(np.isfinite(v)):
            raise FloatingPointError(f"simulation produced a non-finite {name}")
