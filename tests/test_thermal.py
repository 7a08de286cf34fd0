"""Lumped thermal model of the wire (thesis eq. 4.37-4.44, Table 4.2, docs/model.md §3.1).

Expected numbers are computed here from Table 4.2 and the coil 2 geometry (docs/model.md §3.1):
R = 3.8 ohm, h = 100 W/m^2K, c = 836.8 J/kg K, rho = 6450 kg/m^3, T_amb = 20 C,
d = 0.391 mm, D = 1.961 mm, n = 68, alpha_i = 0.06 deg:
L_w = n pi D / cos(alpha_i) = 418.9 mm, m c = 0.2715 J/K, h A = 0.05146 W/K, tau = 5.28 s.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sma_grip_env.params import DEFAULT, THESIS, UNCALIBRATED
from sma_grip_env.physics import kinetics, thermal

# ---- Table 4.2 / model.md §3.1, written out-------------------------------------------------
R_OHM, H_CONV, C_NITI, RHO_NITI, T_AMB = 3.8, 100.0, 836.8, 6450.0, 293.15
D_WIRE, D_COIL, N_LOOPS, ALPHA_I = 0.391e-3, 1.961e-3, 68, math.radians(0.06)
L_W = N_LOOPS * math.pi * D_COIL / math.cos(ALPHA_I)
MC = RHO_NITI * math.pi * D_WIRE**2 / 4 * L_W * C_NITI
HA = H_CONV * math.pi * D_WIRE * L_W
TAU = MC / HA
LATENT = 24.2e3  # J/kg, Dynalloy (docs/model.md §3.1)
M_WIRE = RHO_NITI * math.pi * D_WIRE**2 / 4 * L_W

COIL = THESIS.params.coil
TH = THESIS.params.thermal
KIN = THESIS.params.kinetics


def analytic_T(T0, i, t):
    """Solution of eq. 4.44 at constant current: T_ss + (T0 - T_ss) exp(-hA t / (m c))."""
    T_ss = T_AMB + i**2 * R_OHM / HA
    return T_ss + (T0 - T_ss) * np.exp(-t / TAU)


def test_table_4_2_derived_numbers():
    """docs/model.md §3.1: L_w = 418.9 mm, m c = 0.2715 J/K, h A = 0.05146 W/K, tau = 5.28 s."""
    assert L_W * 1e3 == pytest.approx(418.9, abs=0.05)
    assert MC == pytest.approx(0.2715, abs=5e-5)
    assert HA == pytest.approx(0.05146, abs=5e-6)
    assert TAU == pytest.approx(5.28, abs=5e-3)
    assert COIL.wire_length_m == pytest.approx(L_W, rel=1e-12)
    assert thermal.heat_capacity_J_K(COIL, TH) == pytest.approx(MC, rel=1e-12)
    assert float(thermal.conductance_W_K(300.0, COIL, TH)) == pytest.approx(HA, rel=1e-12)
    assert thermal.is_linear(TH) and not thermal.is_linear(DEFAULT.params.thermal)


@pytest.mark.parametrize("i, T0, dt", [(2.0, T_AMB, 0.01), (2.0, T_AMB, 8.0), (1.7, 400.0, 3.0), (0.0, 500.0, 1.0)])
def test_closed_form_step_equals_analytic(i, T0, dt):
    """step_closed_form is the exact solution of eq. 4.44 (heating, and cooling at i = 0)."""
    assert thermal.step_closed_form(T0, i, dt, COIL, TH) == pytest.approx(analytic_T(T0, i, dt), rel=1e-13)


def test_closed_form_steps_compose_and_2A_8s_value():
    """Exact steps compose: 800 steps of 10 ms = one step of 8 s. Thesis run (section 4.3.1):
    2 A for 8 s from 20 C reaches T_ss - 295.4 K exp(-8/5.28) = 523.7 K (250.5 C)."""
    T = np.array(T_AMB)
    for _ in range(800):
        T = thermal.step_closed_form(T, 2.0, 0.01, COIL, TH)
    assert float(T) == pytest.approx(analytic_T(T_AMB, 2.0, 8.0), rel=1e-12)
    assert float(T) - 273.15 == pytest.approx(250.5, abs=0.1)
    # batch axis
    Tb = thermal.step_closed_form(np.full(3, T_AMB), np.array([0.0, 1.0, 2.0]), 1.0, COIL, TH)
    np.testing.assert_allclose(Tb, [analytic_T(T_AMB, i, 1.0) for i in (0.0, 1.0, 2.0)], rtol=1e-13)


def _run_enthalpy(th, kin, T0, xi0, i, t_end, dt):
    T, xi = np.array(T0), np.array(xi0)
    for _ in range(int(round(t_end / dt))):
        T, xi, _ = thermal.step_enthalpy(T, xi, i, dt, COIL, th, kin)
    return float(T), float(xi)


def test_enthalpy_step_without_latent_heat_is_second_order():
    """step_enthalpy (trapezoidal rule) on the linear model converges to the closed form at
    order 2 as dt halves (2 A for 2 s from ambient)."""
    exact = analytic_T(T_AMB, 2.0, 2.0)
    dts = [0.2, 0.1, 0.05, 0.025]
    errs = [abs(_run_enthalpy(TH, KIN, T_AMB, 0.0, 2.0, 2.0, dt)[0] - exact) for dt in dts]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    np.testing.assert_allclose(orders, 2.0, atol=0.05)
    assert errs[-1] < 1e-3


def _apparent_heat_capacity_reference(i, t_end, T0=T_AMB):
    """Independent reference with latent heat, no hysteresis (As = 70 C, Af = 90 C):
    (m c + m L_h dxi/dT) dT/dt = i^2 R - h A (T - T_amb), xi(T) of eq. 4.45 written here."""
    As, Af = 343.15, 363.15

    def dxi_dT(T):
        return 0.5 * math.pi / (Af - As) * math.sin(math.pi * (T - As) / (Af - As)) if As < T < Af else 0.0

    sol = solve_ivp(lambda t, y: [(i**2 * R_OHM - HA * (y[0] - T_AMB)) / (MC + M_WIRE * LATENT * dxi_dT(y[0]))],
                    (0.0, t_end), [T0], method="DOP853", rtol=1e-12, atol=1e-10, max_step=0.01)
    return sol.y[0, -1]


def test_enthalpy_step_with_latent_heat_matches_independent_reference():
    """Latent heat 24.2 J/g (docs/model.md §3.1) with eq. 4.45 kinetics: heating at 2 A for 3 s crosses
    the whole 70-90 C band; step_enthalpy converges to the apparent-heat-capacity ODE at
    order ~2, and latent heat makes the wire measurably cooler than without it."""
    th = dataclasses.replace(TH, latent_heat_J_kg=LATENT)
    ref = _apparent_heat_capacity_reference(2.0, 3.0)
    errs = [abs(_run_enthalpy(th, KIN, T_AMB, 0.0, 2.0, 3.0, dt)[0] - ref) for dt in (0.04, 0.02, 0.01)]
    assert errs[-1] < 2e-3
    assert np.log2(errs[0] / errs[1]) > 1.7 and np.log2(errs[1] / errs[2]) > 1.7
    # the latent heat absorbed, m L_h = 10.5 J x Delta xi = 1, delays heating by a few K
    no_latent = analytic_T(T_AMB, 2.0, 3.0)
    assert 3.0 < no_latent - ref < 60.0


def _default_cycle():
    """Default preset (hysteretic kinetics, R(xi), Churchill-Chu h, radiation, latent heat):
    2 A for 5 s in 10 ms steps, then 80 s of cooling in 50 ms steps (the calibrated coil cools
    slowly: h ~ 17 W/m^2K). Yields each step."""
    th, kin = DEFAULT.params.thermal, DEFAULT.params.kinetics
    T, xi = np.array(T_AMB), np.array(0.0)
    for k in range(500 + 1600):
        i, dt = (2.0, 0.01) if k < 500 else (0.0, 0.05)
        T0, xi0 = T, xi
        T, xi, e = thermal.step_enthalpy(T, xi, i, dt, COIL, th, kin)
        yield T0, xi0, T, xi, e


def _imbalance(e):
    return float(e["joule"] - e["stored_sensible"] - e["convected"] - e["latent"])


def test_energy_balance_with_latent_heat_over_a_cycle():
    """Energy balance of eq. 4.44 with latent heat, per step joule = stored_sensible +
    convected + latent, through a full heating/cooling cycle of the default preset; the
    cycle goes through both transformations, so the latent terms sum to 2 m L_h (10.5 J each
    way). (Loose bound here; the solver-tolerance bound is the next test.)"""
    worst, latent_abs, latent_net, xi_max = 0.0, 0.0, 0.0, 0.0
    for T0, xi0, T, xi, e in _default_cycle():
        scale = max(abs(float(v)) for v in e.values())
        worst = max(worst, abs(_imbalance(e)) / scale)
        latent_abs += abs(float(e["latent"]))
        latent_net += float(e["latent"])
        xi_max = max(xi_max, float(xi))
        assert 0.0 <= xi <= 1.0 and np.isfinite(T)
    assert worst < 1e-4, worst
    assert xi_max == 1.0 and float(xi) == 0.0 and float(T) < 340.0
    assert latent_abs == pytest.approx(2 * M_WIRE * LATENT, rel=1e-9)
    assert abs(latent_net) < 1e-9


def test_energy_balance_closes_to_solver_tolerance_during_transformation():
    """Module docstring of physics/thermal.py: the discrete energy balance closes (to
    round-off, it says). Bound used: m c x 1e-10 K = 2.7e-11 J per step, the scale of the
    solver's stopping test. Measured: 1.4e-11 J (an earlier solver version left 3e-7 J: its
    safeguarded Newton rejected converged iterates and ran out of bisection steps)."""
    worst = max(abs(_imbalance(e)) for *_, e in _default_cycle())
    assert worst < MC * 1e-10, worst


def test_enthalpy_solver_single_step_reproduction():
    """One 50 ms step at 0 A from T = 340 K, xi = 0.5 (default preset; xi is above the cooling
    curve, so the wire drops onto it and the latent heat released warms it). Newton from the
    left overshoots on this convex branch, so the safeguard matters; the residual of the
    enthalpy equation must be at the solver tolerance (m c x 1e-10 K)."""
    th, kin = DEFAULT.params.thermal, DEFAULT.params.kinetics
    _, _, e = thermal.step_enthalpy(np.array(340.0), np.array(0.5), 0.0, 0.05, COIL, th, kin)
    assert abs(_imbalance(e)) < MC * 1e-10


def test_enthalpy_solver_xi_consistent_with_kinetics():
    """The implicit phase solve returns xi = clip(xi_prev, xi_h(T_new), xi_c(T_new)) (docs/model.md §3.2)
    and T_new solves the trapezoidal enthalpy equation of step_enthalpy, for a batch of
    admissible states (xi_h(T) <= xi <= xi_c(T)) entering the heating band, on the heating
    curve, inside the loop, entering the cooling band, on the cooling curve. (Uncalibrated
    preset: the states are chosen for its heat capacity c = 836.8 J/kgK.)"""
    th, kin = UNCALIBRATED.params.thermal, UNCALIBRATED.params.kinetics
    T0 = np.array([360.9, 366.0, 368.0, 345.2, 340.0, 350.0, 300.0])
    xi0 = np.array([0.0, float(kinetics.xi_heating(366.0, kin)), 0.9, 1.0,
                    float(kinetics.xi_cooling(340.0, kin)), 0.5, 0.0])
    assert np.all(xi0 >= kinetics.xi_heating(T0, kin)) and np.all(xi0 <= kinetics.xi_cooling(T0, kin))
    cur = np.array([2.5, 2.5, 1.5, 0.0, 0.0, 0.5, 2.0])
    dt = 0.05
    T1, xi1, e = thermal.step_enthalpy(T0, xi0, cur, dt, COIL, th, kin)
    np.testing.assert_array_equal(xi1, kinetics.update_xi(xi0, T1, kin))
    assert np.all(xi1 >= kinetics.xi_heating(T1, kin)) and np.all(xi1 <= kinetics.xi_cooling(T1, kin))
    # residual of the discrete enthalpy equation, from the definitions in step_enthalpy's docstring
    mc = thermal.heat_capacity_J_K(COIL, th)
    mL = M_WIRE * th.latent_heat_J_kg
    # the step takes P = i^2 R and G at its midpoint: the implied values must lie between
    # their start and end values (R monotone in xi, G monotone in T), and with them the
    # trapezoidal balance must close
    P = e["joule"] / dt
    G = e["convected"] / (0.5 * dt * ((T0 - T_AMB) + (T1 - T_AMB)))
    R0, R1 = thermal.resistance_ohm(xi0, COIL, th), thermal.resistance_ohm(xi1, COIL, th)
    G0, G1 = thermal.conductance_W_K(T0, COIL, th), thermal.conductance_W_K(T1, COIL, th)
    on = cur > 0
    R = np.where(on, P / np.where(on, cur**2, 1.0), R0)
    assert np.all(R >= np.minimum(R0, R1) - 1e-12) and np.all(R <= np.maximum(R0, R1) + 1e-12)
    assert np.all(G >= np.minimum(G0, G1) * (1 - 1e-6)) and np.all(G <= np.maximum(G0, G1) * (1 + 1e-6))
    res = mc * (T1 - T0) + mL * (xi1 - xi0) - dt * (P - 0.5 * G * ((T0 - T_AMB) + (T1 - T_AMB)))
    assert np.max(np.abs(res)) < 1e-9  # J
    # which branch each one took
    assert xi1[0] > 0 and xi1[1] > xi0[1]          # heating band entered / followed
    assert xi1[2] == 0.9 and xi1[5] == 0.5          # inside the loop: no change
    assert xi1[3] < 1.0 and xi1[4] < xi0[4]         # cooling band entered / followed
    assert xi1[6] == 0.0 and T1[6] > T0[6]


def test_resistance_phase_dependent():
    """R = L_w rho_e / (pi d^2/4), rho_e 80 (martensite) -> 100 (austenite) micro-ohm cm
    (Dynalloy, docs/model.md §3.1): 2.79 ohm and 3.49 ohm for coil 2; constant R = 3.8 ohm (Table 4.2)."""
    A = math.pi * D_WIRE**2 / 4
    R = thermal.resistance_ohm(np.array([0.0, 0.5, 1.0]), COIL, DEFAULT.params.thermal)
    np.testing.assert_allclose(R, np.array([80e-8, 90e-8, 100e-8]) * L_W / A, rtol=1e-12)
    np.testing.assert_allclose(thermal.resistance_ohm(np.array([0.0, 1.0]), COIL, TH), R_OHM)


@pytest.mark.parametrize("dT", [50.0, 75.0, 100.0, 125.0, 150.0])
def test_churchill_chu_range(dT):
    """docs/model.md §3.1: Churchill-Chu natural convection for d = 0.391 mm at 50-150 K above ambient is
    about 50-70 W/m^2K (well below the thesis's 100 W/m^2K), increasing with dT."""
    h = float(thermal.churchill_chu_h_W_m2K(T_AMB + dT, T_AMB, D_WIRE))
    assert 50.0 <= h <= 70.0
    assert float(thermal.churchill_chu_h_W_m2K(T_AMB + dT + 10, T_AMB, D_WIRE)) > h


def test_churchill_chu_against_tabulated_air():
    """Churchill & Chu (1975) evaluated here with Incropera Table A.4 air at the film
    temperature 350 K (nu = 20.92e-6 m^2/s, k = 0.0300 W/m K, alpha = 29.9e-6 m^2/s)."""
    Tf = 350.0
    T = 2 * Tf - T_AMB
    nu, k, alpha = 20.92e-6, 0.0300, 29.9e-6
    Ra = 9.81 / Tf * (T - T_AMB) * D_WIRE**3 / (nu * alpha)
    Pr = nu / alpha
    Nu = (0.60 + 0.387 * Ra ** (1 / 6) / (1 + (0.559 / Pr) ** (9 / 16)) ** (8 / 27)) ** 2
    assert float(thermal.churchill_chu_h_W_m2K(T, T_AMB, D_WIRE)) == pytest.approx(Nu * k / D_WIRE, rel=0.02)


def test_churchill_chu_is_finite_for_every_temperature():
    """The convection law is total: an adaptive solver's trial states (the reference mode's
    LSODA probed T = -5,394 K on the default preset's 1.7 A x 3 s profile, where the film
    temperature's fractional powers gave NaN and NaN passed its error test) get a finite
    coefficient — below ambient the ambient one, as dT is clamped there — and above ambient
    the law is unchanged."""
    from sma_grip_env.physics.thermal import churchill_chu_h_1

    T = np.concatenate([-np.geomspace(1.0, 1e6, 50), np.linspace(0.0, T_AMB, 50)])
    h = np.array([churchill_chu_h_1(t, T_AMB, D_WIRE) for t in T])
    assert np.all(np.isfinite(h)) and np.all(h == churchill_chu_h_1(T_AMB, T_AMB, D_WIRE))
    assert churchill_chu_h_1(T_AMB + 100.0, T_AMB, D_WIRE) > h[0]


def test_radiation_adds_linearised_conductance():
    """G = (h_conv + eps sigma (T^2 + Ta^2)(T + Ta)) A, so the loss is h_conv A (T - Ta) +
    eps sigma A (T^4 - Ta^4) exactly."""
    th = DEFAULT.params.thermal
    T = 400.0
    A = math.pi * D_WIRE * L_W
    loss = float(thermal.conductance_W_K(T, COIL, th)) * (T - T_AMB)
    h_cc = th.convection_scale * float(thermal.churchill_chu_h_W_m2K(T, T_AMB, D_WIRE))
    expected = h_cc * A * (T - T_AMB) + th.emissivity * 5.670374419e-8 * A * (T**4 - T_AMB**4)
    assert loss == pytest.approx(expected, rel=1e-12)
    assert th.emissivity > 0


def test_churchill_chu_log_form_is_the_power_law():
    """``churchill_chu_h_1`` takes the law's six powers through one logarithm of the film ratio r
    (docs/model.md §3.1): it equals the law written with the powers themselves (numpy's ``**``,
    an independent evaluation of the same formula) to a few ulp over the wire's whole range."""
    from sma_grip_env.physics.thermal import G_ACCEL, churchill_chu_h_1

    T = np.linspace(T_AMB + 1e-3, 2500.0, 4001)
    Tf = 0.5 * (T + T_AMB)
    r = Tf / 300.0
    nu, k, alpha = 1.589e-5 * r**1.75, 0.0263 * r**0.82, 2.25e-5 * r**1.80
    Ra = G_ACCEL / Tf * (T - T_AMB) * D_WIRE**3 / (nu * alpha)
    Nu = (0.60 + 0.387 * Ra ** (1 / 6) / (1 + (0.559 / (nu / alpha)) ** (9 / 16)) ** (8 / 27)) ** 2
    h = np.array([churchill_chu_h_1(t, T_AMB, D_WIRE) for t in T])
    assert np.max(np.abs(h / (Nu * k / D_WIRE) - 1.0)) < 8 * np.finfo(float).eps
