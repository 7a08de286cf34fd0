"""Reference solution of the coupled model with scipy's ``solve_ivp`` (tight tolerances).

Within a segment of constant current the thermal subsystem is a scalar autonomous ODE,
so T(t) is monotone and the hysteretic kinetics reduce to the algebraic relation
xi(t) = clip(xi_seg, xi_h(T(t)), xi_c(T(t))) with xi_seg the value at the segment start.
The reference integrates z = (T, q, q', [theta_v]) with

    dT/dt = (i^2 R(xi) - G(T) (T - T_amb)) / (m c + m L_h dxi/dT)

(dxi/dT the slope of the active branch: the apparent-heat-capacity form of eq. 4.44 with
latent heat), restarting the solver at every current switch. It calls the same compiled
equations as the fixed-step simulator, but no splitting, sub-stepping or integrator of
ours.

With stress-shifted transformation temperatures (docs/model.md §3.2: As, Af shifted by
kappa_A F, Ms, Mf by kappa_M F, F the tendon force) the kinetics are driven by
u = T - kappa F, which need not be monotone in a segment, so xi joins the integrated
state, relaxing toward the play operator on the shifted curves with a time constant of
10 us:

    xi' = (clip(xi, xi_h(T; shifted), xi_c(T; shifted)) - xi) / tau,   tau = 1e-5 s

with the heat balance m c T' + m L_h xi' = P - G (T - T_amb). The right-hand side is
continuous (a first version switched xi' on and off at the branches, and LSODA's steps
collapsed under PWM); the lag tau xi' is below 1e-5 in xi at these transformation rates.
The force is evaluated at the current state, not frozen over a sub-step as in the
fixed-step simulator.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from . import system as S
from .physics import kinetics as kn
from .physics import thermal
from .physics.finger import scalar_model
from .physics._jit import entry_point, njit


@njit
def _rhs(t, z, i, xi_seg, th, kin, fm, fo, coriolis, relax):
    T = z[0]
    As, Af, Ms, Mf = kin.As_K[0], kin.Af_K[0], kin.Ms_K[0], kin.Mf_K[0]
    xi = kn.update_xi_1(xi_seg, T, As, Af, Ms, Mf)
    slope = kn.branch_slope_1(T, xi_seg, As, Af, Ms, Mf)
    P = i * i * thermal.resistance_1(th, 0, xi)
    G = thermal.conductance_1(th, 0, T)
    out = np.empty(z.shape[0])
    out[0] = (P - G * (T - th.T_amb_K[0])) / (th.heat_capacity_J_K[0] + th.latent_heat_J[0] * slope)
    out[1:] = S.finger_rhs(0.0, z[1:], xi, xi, 0.0, 1.0, fm, fo, coriolis, relax)
    return out


def _direct(dispatcher, *args):
    """``dispatcher``'s compiled function for these arguments' types, called without numba's
    per-call type resolution: solve_ivp calls the right-hand side ~10^5 times, and typing its
    NamedTuples of arrays cost ~80 % of the reference run. The same machine code, so the same
    numbers; ``z`` made contiguous, as the compiled signature assumes."""
    entry = entry_point(dispatcher, (0.0, np.zeros(args[0]), *args[1:]))
    return lambda t, z, *a: entry(t, np.ascontiguousarray(z, dtype=float), *a)


KINETICS_TAU_S = 1e-5  # relaxation time of the reference's kinetics toward the play operator, s


@njit
def _rhs_shift(t, z, i, th, kin, fm, fo, coriolis, relax):
    """z = (T, xi, q, q', [theta_v]) with the stress-shifted kinetics (module docstring)."""
    T, xi = z[0], z[1]
    y = z[2:]
    F = S.tendon_1(S.fg.excursion_1(y[0], y[1] - y[0], y[2] - y[1], fm.r_m), xi, fo)[0]
    kA, kM = kin.stress_shift_A_K_per_N[0], kin.stress_shift_M_K_per_N[0]
    As, Af, Ms, Mf = thermal.shifted_1(kin, 0, kA * F, kM * F)
    mc, mL = th.heat_capacity_J_K[0], th.latent_heat_J[0]
    a = i * i * thermal.resistance_1(th, 0, xi) - thermal.conductance_1(th, 0, T) * (T - th.T_amb_K[0])
    # the play operator as a fast relaxation toward it (continuous in the state, so LSODA's
    # steps do not collapse at the branch switches): xi' = (clip(xi, xi_h, xi_c) - xi) / tau
    target = min(max(xi, kn.cosine_curve_1(T, As, Af)), kn.cosine_curve_1(T, Mf, Ms))
    xi_dot = (target - xi) / KINETICS_TAU_S
    out = np.empty(z.shape[0])
    out[0] = (a - mL * xi_dot) / mc
    out[1] = xi_dot
    out[2:] = S.finger_rhs(0.0, y, xi, xi, 0.0, 1.0, fm, fo, coriolis, relax)
    return out


def _simulate_shifted(state, segments, t_eval, model, rtol, atol, method):
    out: list[S.State | None] = [None] * len(t_eval)
    z = np.concatenate([[float(state.T_K), float(state.xi)], S._pack(state, model, 1)[0]])
    args = (model.thermal, model.kinetics, scalar_model(model.finger), model.force, model.scene.coriolis, model.relax)
    fun = _direct(_rhs_shift, z.size, 0.0, *args)
    for (ta, tb, i) in segments:
        if tb <= ta:
            continue
        idx = np.nonzero((t_eval >= ta) & (t_eval <= tb))[0]
        times = np.unique(np.append(t_eval[idx], tb))
        sol = solve_ivp(fun, (ta, tb), z, method=method, t_eval=times, rtol=rtol, atol=atol,
                        args=(float(i),) + args)
        if not sol.success:
            raise RuntimeError(f"reference solver failed: {sol.message}")
        for k in idx:
            zk = sol.y[:, np.searchsorted(times, t_eval[k])]
            q, qd = zk[2:5], zk[5:8]
            thv = zk[8:11] if model.relax else S.fg.theta_from_q(q)
            out[k] = S.State(T_K=np.asarray(zk[0]), xi=np.asarray(min(max(zk[1], 0.0), 1.0)), q=q, qd=qd,
                             theta_v=thv)
        z = sol.y[:, -1]
    if any(o is None for o in out):
        raise ValueError("t_eval outside the segments")
    return out


def simulate_reference(state: S.State, segments, t_eval, model: S.Model, rtol=1e-9, atol=1e-11,
                       method="LSODA"):
    """Integrate from ``state`` through ``segments`` = [(t_start, t_end, current_A), ...].

    Returns the list of States at the times ``t_eval`` (within the segments). The finger
    must be dynamic in ``model.scene``.
    """
    if not model.scene.finger_dynamics:
        raise ValueError("the reference mode integrates the finger dynamics: use a dynamic scene")
    t_eval = np.asarray(t_eval, dtype=float)
    if np.any(model.kinetics.stress_shift_M_K_per_N > 0) or np.any(model.kinetics.stress_shift_A_K_per_N > 0):
        return _simulate_shifted(state, segments, t_eval, model, rtol, atol, method)
    out: list[S.State | None] = [None] * len(t_eval)
    z = np.concatenate([[float(state.T_K)], S._pack(state, model, 1)[0]])
    xi_seg = float(state.xi)
    kin = model.kinetics
    args = (model.thermal, kin, scalar_model(model.finger), model.force, model.scene.coriolis, model.relax)
    fun = _direct(_rhs, z.size, 0.0, xi_seg, *args)
    for (ta, tb, i) in segments:
        if tb <= ta:
            continue
        idx = np.nonzero((t_eval >= ta) & (t_eval <= tb))[0]
        times = np.unique(np.append(t_eval[idx], tb))  # the end point continues the run
        sol = solve_ivp(fun, (ta, tb), z, method=method, t_eval=times, rtol=rtol, atol=atol,
                        args=(float(i), xi_seg) + args)
        if not sol.success:
            raise RuntimeError(f"reference solver failed: {sol.message}")
        for k in idx:
            zk = sol.y[:, np.searchsorted(times, t_eval[k])]
            xi_k = kn.update_xi_1(xi_seg, zk[0], kin.As_K[0], kin.Af_K[0], kin.Ms_K[0], kin.Mf_K[0])
            q, qd = zk[1:4], zk[4:7]
            thv = zk[7:10] if model.relax else S.fg.theta_from_q(q)
            out[k] = S.State(T_K=np.asarray(zk[0]), xi=np.asarray(float(xi_k)), q=q, qd=qd, theta_v=thv)
        z = sol.y[:, -1]
        xi_seg = float(kn.update_xi_1(xi_seg, z[0], kin.As_K[0], kin.Af_K[0], kin.Ms_K[0], kin.Mf_K[0]))
    if any(o is None for o in out):
        raise ValueError("t_eval outside the segments")
    return out
