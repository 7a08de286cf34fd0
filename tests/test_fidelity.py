"""The second-pass physics (docs/model.md §2.4, §2.10, §3.2): series tendon compliance, joint
contact and stress-shifted transformation temperatures — each checked against an
independent computation, with the rigid / contact-free / stress-free limits reproducing the
equations they extend exactly."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from sma_grip_env import system as S
from sma_grip_env.params import DEFAULT, THESIS
from sma_grip_env.physics import finger as fg


def _with_force(preset, **kw):
    p = preset.params
    return dataclasses.replace(p, force=dataclasses.replace(p.force, **kw))


# ---------------------------------------------------------------- tendon compliance (§2.4)
def test_rigid_tendon_is_the_coil_law_exactly():
    """k_t = inf: tendon_1 is F_coil(delta0 - Delta) bit for bit (the thesis preset's law)."""
    for params in (THESIS.params, _with_force(DEFAULT, k_t_N_m=math.inf)):
        m = S.build_model(params, "full")
        assert m.force.tendon_compliance_m_N == 0.0
        for exc in np.linspace(-0.005, 0.06, 27):
            for xi in (0.0, 0.3, 1.0):
                F, dFdx, dFdxi, d = S.tendon_1(exc, xi, m.force)
                F0, dd, dx = S.tendon_force_1(m.force.delta0_m - exc, xi, m.force)
                assert (F, dFdx, dFdxi, d) == (F0, -dd, dx, m.force.delta0_m - exc)


@pytest.mark.parametrize("k_t", [50.0, 70.0, 500.0, 2000.0, 5e4])
def test_compliant_tendon_solves_the_series_springs(k_t):
    """delta + F_coil(delta, xi) / k_t = delta0 - Delta, against an independent brentq solve of
    the same equation on the coil law; F = F_coil(delta) >= 0. Down to the softest accepted
    tendon (50 N/m), over excursions into the slack and the clamp (a Newton step landing on
    the clamped end of the bracket once cycled there, found in review)."""
    m = S.build_model(_with_force(DEFAULT, k_t_N_m=k_t), "full")
    fo = m.force
    for exc in np.linspace(-0.01, 0.09, 101):
        for xi in (0.0, 0.2, 0.7, 1.0):
            F, _, _, d = S.tendon_1(exc, xi, fo)
            u = fo.delta0_m - exc
            g = lambda dl: dl + S.tendon_force_1(dl, xi, fo)[0] / k_t - u  # noqa: E731
            F_u = S.tendon_force_1(u, xi, fo)[0]
            if F_u <= 0.0:  # slack: no force, no stretch
                assert (F, d) == (0.0, u)
                continue
            d_ref = brentq(g, u - F_u / k_t - 1e-12, u, xtol=1e-15, rtol=1e-15)
            assert d == pytest.approx(d_ref, abs=1e-12)
            assert F == pytest.approx(S.tendon_force_1(d_ref, xi, fo)[0], abs=1e-9)
            assert F >= 0.0


def test_compliant_tendon_derivatives_match_finite_differences():
    """dF/d(excursion) and dF/dxi of the series springs (the Jacobian's and f_t's terms)."""
    m = S.build_model(_with_force(DEFAULT, k_t_N_m=2000.0), "full")
    fo = m.force
    h = 1e-7
    for exc in (0.005, 0.02, 0.035, 0.045):
        for xi in (0.1, 0.5, 0.9):
            F, dFdx, dFdxi, _ = S.tendon_1(exc, xi, fo)
            fd_x = (S.tendon_1(exc + h, xi, fo)[0] - S.tendon_1(exc - h, xi, fo)[0]) / (2 * h)
            fd_xi = (S.tendon_1(exc, xi + h, fo)[0] - S.tendon_1(exc, xi - h, fo)[0]) / (2 * h)
            assert dFdx == pytest.approx(fd_x, rel=1e-4, abs=1e-6)
            assert dFdxi == pytest.approx(fd_xi, rel=1e-4, abs=1e-6)
            # softer than the coil alone: k_s k_t / (k_s + k_t)
            k_s = S.tendon_force_1(fo.delta0_m - exc - F / 2000.0, xi, fo)[1]
            assert -dFdx == pytest.approx(k_s * 2000.0 / (k_s + 2000.0), rel=1e-12)


def test_compliance_is_in_the_static_equilibrium():
    """The equilibrium solver uses the compliant law: at its answer the joint torques balance
    r F with F from the series-spring solve (and a rigid tendon would pull further)."""
    m = S.build_model(DEFAULT.params, "full")
    assert m.force.tendon_compliance_m_N > 0
    th = S.equilibrium_theta(0.0, m)
    exc = float(fg.tendon_excursion(th, m.finger))
    F = S.tendon_1(exc, 0.0, m.force)[0]
    q = fg.q_from_theta(th)
    grav = np.array([sum(m.finger.grav_Nm[j] * math.cos(q[j]) for j in range(i, 3)) for i in range(3)])
    res = m.finger.K_Nm_per_rad * th + grav + fg.contact_torque(th, m.finger) - m.finger.r_m * F
    assert np.max(np.abs(res)) < 1e-10
    rigid = S.build_model(_with_force(DEFAULT, k_t_N_m=math.inf), "full")
    assert float(fg.tendon_excursion(S.equilibrium_theta(0.0, rigid), m.finger)) > exc + 1e-4


# ---------------------------------------------------------------- joint contact (§2.10)
def test_contact_angles_are_section_2_3_step_4():
    """theta_c,i = L_f,i / (H - t_i) (section 2.3 step 4): Table 5.2's printed finger."""
    fp = DEFAULT.params.finger
    np.testing.assert_allclose(np.degrees(fp.contact_angle_rad), [90.434, 109.821, 81.143], atol=1e-3)


def test_contact_torque_is_c1_and_the_gradient_of_its_energy():
    fm = S.build_model(DEFAULT.params, "full").finger
    tc, w, k = fm.contact_angle_rad[1], fm.contact_smoothing_rad, fm.contact_stiffness_Nm_per_rad
    assert fg.contact_torque_1(tc - 1e-3, tc, k, w) == (0.0, 0.0)
    for p in (1e-9, w - 1e-12, w, w + 1e-12):  # force and slope continuous at the onset and at w
        a, b = fg.contact_torque_1(tc + p, tc, k, w)
        assert a == pytest.approx(k * p**2 / (2 * w) if p < w else k * (p - w / 2), rel=1e-9, abs=1e-15)
    assert fg.contact_torque_1(tc + w * (1 - 1e-9), tc, k, w)[1] == pytest.approx(k, rel=1e-8)
    h = 1e-8
    for p in (0.3 * w, 0.9 * w, 2 * w, 10 * w):
        th = np.array([0.0, tc + p, 0.0])
        dU = (fg.contact_energy(th + [0, h, 0], fm) - fg.contact_energy(th - [0, h, 0], fm)) / (2 * h)
        assert dU == pytest.approx(fg.contact_torque(th, fm)[1], rel=1e-6)


def _undamped_contact_model():
    fp = dataclasses.replace(DEFAULT.params.finger, alpha_rayleigh_per_s=0.0, beta_rayleigh_s=0.0, g_m_s2=0.0,
                             relax_stiffness_ratio=0.0)
    return fg.build_finger_model(fp)


@pytest.mark.slow
def test_energy_conserved_through_contact():
    """The running finger_rhs, undamped (alpha = beta = 0, so no contact damping either) and
    without tendon force, thrown into the stops: kinetic + elastic + contact energy is
    conserved (the stop is a potential, so it cannot add energy), and the joints bounce off
    their contact angles instead of passing through."""
    fm = _undamped_contact_model()
    fo = S.build_model(THESIS.params, "full").force._replace(delta0_m=0.0)  # thesis law, xi = 0: F = 0
    th0 = fm.contact_angle_rad - np.radians(3.0)
    y0 = np.concatenate([fg.q_from_theta(th0), [4.0, 8.0, 12.0]])  # rad/s, toward the stops
    fms = fg.scalar_model(fm)  # (the tuple form the env compiles finger_rhs for)

    def rhs(t, y):
        return S.finger_rhs(t, y, 0.0, 0.0, 0.0, 1.0, fms, fo, True, False)

    sol = solve_ivp(rhs, (0.0, 0.3), y0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=np.linspace(0, 0.3, 601))
    assert sol.success
    q, qd = sol.y[:3].T, sol.y[3:].T
    E = fg.kinetic_energy(q, qd, fm) + fg.potential_energy(q, fm)
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-6
    theta = fg.theta_from_q(q)
    assert np.max(theta - fm.contact_angle_rad) > fm.contact_smoothing_rad  # the stops were hit ...
    assert np.max(theta - fm.contact_angle_rad) < np.radians(15.0)  # ... and held (no pass-through)


@pytest.mark.slow
def test_static_equilibrium_stops_at_contact():
    """Under a tendon force far above the design's (40 N vs 13 N), the flexures alone would bend
    past the contact angles; with contact each joint stays within the stop's penetration
    (torque / k_c + w_c / 2)."""
    fm = S.build_model(DEFAULT.params, "full").finger
    free = fg.build_finger_model(dataclasses.replace(DEFAULT.params.finger, contact_stiffness_Nm_per_rad=0.0))
    th_free = fg.static_equilibrium_under_force(40.0, free)
    th = fg.static_equilibrium_under_force(40.0, fm)
    assert np.any(th_free > fm.contact_angle_rad + np.radians(10))
    bound = 40.0 * np.max(fm.r_m) / fm.contact_stiffness_Nm_per_rad + fm.contact_smoothing_rad / 2
    assert np.all(th <= fm.contact_angle_rad + bound + 1e-12)


def test_contact_free_presets_unchanged():
    """thesis: no contact (chapter 4 models none), no compliance, no stress shift."""
    m = S.build_model(THESIS.params, "full")
    assert m.finger.contact_stiffness_Nm_per_rad == 0.0 and m.force.tendon_compliance_m_N == 0.0
    assert float(m.kinetics.stress_shift_M_K_per_N[0]) == 0.0 and float(m.kinetics.stress_shift_A_K_per_N[0]) == 0.0


# ---------------------------------------------------------------- stress shift (§3.2)
def test_stress_shift_per_newton_is_the_coil_shear_stress():
    """kappa = c * tau / F with tau = 8 (F/2) D / (pi d^3) (eq. 3.1 per half), separately for
    the cooling (Ms, Mf) and heating (As, Af) temperatures."""
    from sma_grip_env.physics import thermal

    kin = dataclasses.replace(DEFAULT.params.kinetics, stress_shift_M_K_per_MPa=0.1, stress_shift_A_K_per_MPa=0.05)
    c = DEFAULT.params.coil
    tau_per_N = 8 * 0.5 * c.D_m / (math.pi * c.d_m**3)
    k = thermal.kinetics_k(kin, coil=c)
    assert float(k.stress_shift_M_K_per_N[0]) == pytest.approx(0.1e-6 * tau_per_N, rel=1e-14)
    assert float(k.stress_shift_A_K_per_N[0]) == pytest.approx(0.05e-6 * tau_per_N, rel=1e-14)
    # the shifted cooling curve never rises above the heating curve
    As, Af, Ms, Mf = thermal.shifted_1(k, 0, 0.0, 40.0)
    assert Ms <= Af and Mf <= As


@pytest.mark.slow
def test_fixed_step_matches_reference_with_every_new_term():
    """The default preset (compliance, contact, stress shift all on) against the reference
    (solve_ivp LSODA with xi integrated on its branch, the force at the current state):
    1.7 A x 3 s over 12 s at dt 10 ms."""
    from sma_grip_env.simulate import CurrentProfile, simulate

    prof = CurrentProfile.pulse(1.7, 3.0)
    ref = simulate("default", prof, duration_s=12.0, dt_s=0.01, reference=True).columns
    run = simulate("default", prof, duration_s=12.0, dt_s=0.01).columns
    dth = max(np.max(np.abs(run[f"theta{j}_deg"] - ref[f"theta{j}_deg"])) for j in (1, 2, 3))
    dT = np.max(np.abs(run["temperature_C"] - ref["temperature_C"]))
    assert dth < 0.1, dth
    assert dT < 0.05, dT


# ---------------------------------------------------------------- the thesis preset, as first recorded
def test_thesis_env_equal_to_the_first_pass():
    """The second-pass physics leaves the pinned `thesis` preset alone: observations and
    rewards of SMAGripThesis-v0 in every scene, 1500 random-action steps across resets, equal
    to those recorded at commit 40b7bab (tests/data/thesis_first_pass.npz, written by that
    commit's code with the reward defaults of the time, given here explicitly), to round-off.
    On the machine that recorded it (AVX2) the float32 observations were bit for bit and the
    float64 rewards within 4.4e-16 (the env's ROS2 solves its stage systems by block elimination
    instead of a dense LU since: docs/model.md §5.3, W-solves equal to round-off). Where numpy
    dispatches its float64 transcendentals to AVX-512 loops (SVML's: seen on a Zen 5 host, numpy
    2.4) the numpy forms that build the model and the start state (the finger's inverse
    kinematics, the coil's derived quantities) differ from the AVX2 loops by an ulp, and the
    trajectories by round-off: 2.3e-13 at most in the observations there (scene `fast`) and
    1.3e-15 in the rewards, the test passing as it was with numpy's AVX-512 features disabled
    (NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL"). So: the observations within 2 float32 ulp (a
    rounding of float64 values that differ by round-off may flip) or 1e-12, the rewards within
    1e-14 — a change of the physics moves them by far more."""
    from pathlib import Path

    import gymnasium as gym

    import sma_grip_env  # noqa: F401

    rec = np.load(Path(__file__).parent / "data" / "thesis_first_pass.npz")
    old_reward = dict(shaping=1.0, shaping_thermal=1.0, shaping_gamma=1.0, shaping_thermal_to="As")  # the potential of then
    for scene in ("full", "fast", "quasistatic"):
        env = gym.make("sma_grip_env:SMAGripThesis-v0", scene=scene, reward=old_reward)
        obs, _ = env.reset(seed=3)
        rng = np.random.default_rng(0)
        rows = []
        for _ in range(1500):
            obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, size=(1,)).astype(np.float32))
            rows.append(np.concatenate([obs.astype(np.float64), [r]]))
            if term or trunc:
                obs, _ = env.reset()
        rows = np.array(rows)
        np.testing.assert_allclose(rows[:, :-1], rec[scene][:, :-1], rtol=2.5e-7, atol=1e-12, err_msg=scene)
        np.testing.assert_allclose(rows[:, -1], rec[scene][:, -1], rtol=0.0, atol=1e-14, err_msg=scene)


def test_kernel_applies_the_stress_shift():
    """A loaded austenitic wire cooled to between Ms and Ms + kappa_M F: with the stress shift
    (the default) one control step starts the reverse transformation; stress-free it does
    not begin before Ms."""
    from sma_grip_env.params import override

    for shift, starts in ((True, True), (False, False)):
        pre = DEFAULT if shift else override(DEFAULT, {"kinetics": {"stress_shift_M_K_per_MPa": 0.0,
                                                                    "stress_shift_A_K_per_MPa": 0.0}})
        m = S.build_model(pre.params, "full")
        probe = S.initial_state(m, T_K=400.0, xi=1.0)
        F = float(S.observe(probe, m)["force_N"])
        kM = float(S.build_model(DEFAULT.params).kinetics.stress_shift_M_K_per_N[0])
        assert kM * F > 5.0  # the shift under this load, K
        st = S.initial_state(m, T_K=pre.params.kinetics.Ms_K + 0.5 * kM * F, xi=1.0)
        new = S.step(st, 0.0, 0.02, m)
        assert (float(new.xi) < 1.0 - 1e-6) == starts, (shift, float(new.xi))
