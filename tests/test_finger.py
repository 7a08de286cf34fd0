"""Finger: PRBM kinematics, statics and Lagrangian dynamics (thesis ch. 2 and 4.1, docs/model.md §2).

Every expected value here is computed in this file from the thesis numbers (docs/model.md §2) of the
`thesis` preset (Table 2.1 "15 N" design, Table 2.2 15 N print, docs/model.md §2.5 masses), written
out below, never taken from the code under test:

* rigid links L0..L3 = 33.87, 19.07, 15.01, 14.67 mm (Table 2.2);
* flexures t = 2.1208 mm, L_f = (11.918, 14.670, 10.542) mm (Table 2.1); H = 10 mm,
  w = 15 mm, H_r = 9 mm, E = 78.7 MPa (docs/model.md §4.1);
* PRBM lengths l1 = L_f1/2 + L1 + L_f2/2, l2 = L_f2/2 + L2 + L_f3/2, l3 = L_f3/2 + L3;
  joint 1 at (L0 + L_f1/2, 0); m_i = rho_TPU L_i H w, rho_TPU = 1220 kg/m^3; COM inertia
  J_i = m_i (l_i^2 + H^2)/12; COM of link i at l_i/2; g = 9.81 m/s^2 along -y (docs/model.md §2.5).
"""

import dataclasses
import math

import numba
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sma_grip_env import system as S
from sma_grip_env.params import THESIS
from sma_grip_env.physics import finger as fg

MM = 1e-3
# ---- thesis numbers, written out (Table 2.1, 2.2, docs/model.md §2) -------------------------
L0, L1, L2, L3 = 33.87 * MM, 19.07 * MM, 15.01 * MM, 14.67 * MM
T_FLEX = np.array([2.1208, 2.1208, 2.1208]) * MM
LF = np.array([11.918, 14.670, 10.542]) * MM
H, W, HR, E_TPU, RHO_TPU, G = 10 * MM, 15 * MM, 9 * MM, 78.7e6, 1220.0, 9.81
L_PRBM = np.array([LF[0] / 2 + L1 + LF[1] / 2, LF[1] / 2 + L2 + LF[2] / 2, LF[2] / 2 + L3])
X1 = L0 + LF[0] / 2
K_J = E_TPU * W * T_FLEX**3 / (12 * LF)           # eq. 2.46-2.47
R_ARM = HR - T_FLEX / 2                            # eq. 4.50
MASS = RHO_TPU * np.array([L1, L2, L3]) * H * W     # docs/model.md §2.5
J_COM = MASS * (L_PRBM**2 + H**2) / 12              # docs/model.md §2.6 (replaces eq. 4.10)
DESIGN_DEG = np.array([86.66, 106.68, 76.66])       # docs/model.md §4.1 design angles, sum 270 deg


def undamped_model(gravity=True):
    fp = dataclasses.replace(THESIS.params.finger, alpha_rayleigh_per_s=0.0, beta_rayleigh_s=0.0)
    return fg.build_finger_model(fp, gravity=gravity)


# ---- independent kinematics written from scratch ------------------------------------------
def com_positions(q):
    """COM of links 1..3 (3, 2) in the base frame, from the absolute angles q (eq. 4.3-4.7)."""
    e = np.stack([np.cos(q), np.sin(q)], axis=-1)
    p1 = np.array([X1, 0.0]) + L_PRBM[0] / 2 * e[0]
    p2 = np.array([X1, 0.0]) + L_PRBM[0] * e[0] + L_PRBM[1] / 2 * e[1]
    p3 = np.array([X1, 0.0]) + L_PRBM[0] * e[0] + L_PRBM[1] * e[1] + L_PRBM[2] / 2 * e[2]
    return np.stack([p1, p2, p3])


def com_jacobians(q, eps=1e-6):
    """dp_i/dq (3 links, 2 coords, 3 angles) by central differences."""
    out = np.zeros((3, 2, 3))
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = eps
        out[:, :, j] = (com_positions(q + dq) - com_positions(q - dq)) / (2 * eps)
    return out


def mass_matrix_fd(q):
    """M = sum_i m_i Jp_i^T Jp_i + diag(J_i): kinetic energy of eq. 4.9 with COM inertia."""
    Jp = com_jacobians(q)
    return np.einsum("i,iak,ial->kl", MASS, Jp, Jp) + np.diag(J_COM)


def gravity_potential(q):
    """U_g = sum_i m_i g y_i (eq. 4.12)."""
    return G * np.sum(MASS * com_positions(q)[:, 1])


def grad_fd(fun, x, eps=1e-6):
    g = np.zeros(3)
    for j in range(3):
        dx = np.zeros(3)
        dx[j] = eps
        g[j] = (fun(x + dx) - fun(x - dx)) / (2 * eps)
    return g


def coriolis_fd(q, qd, eps=1e-4):
    """c = (dM/dt) qd - 1/2 d(qd^T M qd)/dq from the finite-difference mass matrix
    (Euler-Lagrange equations of section 4.1.1 applied to T = 1/2 qd^T M(q) qd)."""
    dM = np.zeros((3, 3, 3))  # dM/dq_j
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = eps
        dM[j] = (mass_matrix_fd(q + dq) - mass_matrix_fd(q - dq)) / (2 * eps)
    Mdot = np.einsum("jkl,j->kl", dM, qd)
    return Mdot @ qd - 0.5 * np.einsum("k,jkl,l->j", qd, dM, qd)


RNG_Q = [np.radians([40.0, 95.0, 160.0]), np.radians([-20.0, 30.0, 10.0]), np.radians([86.66, 193.34, 270.0])]


def test_model_arrays_match_spec_numbers():
    """l_i, joint-1 offset, K_i (eq. 2.46-2.47), r_i (eq. 4.50) from the Table 2.1/2.2 numbers."""
    fm = fg.build_finger_model(THESIS.params.finger)
    np.testing.assert_allclose(fm.l_m, L_PRBM, rtol=1e-12)
    assert fm.joint1_x_m == pytest.approx(X1, rel=1e-12)
    np.testing.assert_allclose(fm.K_Nm_per_rad, K_J, rtol=1e-12)
    np.testing.assert_allclose(fm.r_m, R_ARM, rtol=1e-12)
    # eq. 4.28 written out
    k1, k2, k3 = K_J
    np.testing.assert_allclose(fm.K_abs_Nm_per_rad, [[k1 + k2, -k2, 0], [-k2, k2 + k3, -k3], [0, -k3, k3]], rtol=1e-12)


def test_rayleigh_damping_held_at_q0():
    """Section 4.1.2-4.1.3, Table 4.1: B = alpha M(q = 0) + beta K_abs with alpha = 396.49 1/s,
    beta = 1.893e-3 s, M(0) from the COM finite differences of this file, held constant."""
    fm = fg.build_finger_model(THESIS.params.finger)
    k1, k2, k3 = K_J
    K_abs = np.array([[k1 + k2, -k2, 0], [-k2, k2 + k3, -k3], [0, -k3, k3]])
    np.testing.assert_allclose(fm.B_Nms_per_rad, 396.49 * mass_matrix_fd(np.zeros(3)) + 1.893e-3 * K_abs, rtol=1e-7)


@pytest.mark.parametrize("q", RNG_Q)
def test_mass_matrix_from_com_velocities(q):
    """Lagrangian check (section 4.1.1, eq. 4.9 with the COM inertia of docs/model.md §2.5): M(q) from
    finite differences of the COM positions written in this file."""
    fm = fg.build_finger_model(THESIS.params.finger)
    M_ref = mass_matrix_fd(q)
    np.testing.assert_allclose(fg.mass_matrix(q, fm), M_ref, rtol=1e-7, atol=1e-13)
    # and the kinetic energy it defines
    qd = np.array([3.0, -7.0, 11.0])
    assert fg.kinetic_energy(q, qd, fm) == pytest.approx(0.5 * qd @ M_ref @ qd, rel=1e-7)


def test_mass_matrix_13_entry_is_eq_4_27_not_eq_4_24():
    """The (1,3) entry is m3 l1 l3/2 cos(q1 - q3) (eq. 4.27, and the COM finite differences),
    not m3 l1 l3 cos (the q3'' coefficient printed in eq. 4.24)."""
    fm = fg.build_finger_model(THESIS.params.finger)
    q = RNG_Q[0]
    m13_424 = MASS[2] * L_PRBM[0] * L_PRBM[2] * np.cos(q[0] - q[2])
    M = fg.mass_matrix(q, fm)
    assert M[0, 2] == pytest.approx(m13_424 / 2, rel=1e-12)
    assert mass_matrix_fd(q)[0, 2] == pytest.approx(m13_424 / 2, rel=1e-7)
    assert abs(M[0, 2] - m13_424) > 0.4 * abs(m13_424)


@pytest.mark.parametrize("q", RNG_Q)
def test_coriolis_from_lagrangian(q):
    """c(q, q') = M' q' - 1/2 d(q'^T M q')/dq (Euler-Lagrange, section 4.1.1), with M from the
    COM finite differences above."""
    fm = fg.build_finger_model(THESIS.params.finger)
    qd = np.array([4.0, -9.0, 13.0])
    np.testing.assert_allclose(fg.coriolis(q, qd, fm), coriolis_fd(q, qd), rtol=1e-5, atol=1e-10)


@pytest.mark.parametrize("q", RNG_Q)
def test_gravity_torque_and_potential_from_scratch(q):
    """g(q) = dU_g/dq with U_g = sum m_i g y_i (eq. 4.12); potential_energy = U_e + U_g with
    U_e = 1/2 sum K_i theta_i^2 (eq. 4.13)."""
    fm = fg.build_finger_model(THESIS.params.finger)
    np.testing.assert_allclose(fg.gravity_torque(q, fm), grad_fd(gravity_potential, q), rtol=1e-7, atol=1e-12)
    theta = np.diff(q, prepend=0.0)
    U = 0.5 * np.sum(K_J * theta**2) + gravity_potential(q)
    assert fg.potential_energy(q, fm) == pytest.approx(U, rel=1e-12)
    # gravity off
    fm0 = fg.build_finger_model(THESIS.params.finger, gravity=False)
    np.testing.assert_allclose(fg.gravity_torque(q, fm0), 0.0)


def test_tendon_generalized_force():
    """Q = A^T r F: virtual work F dDelta = F sum r_i dtheta_i; for equal r_i it is (0, 0, F r)
    in absolute coordinates (eq. 4.49-4.50)."""
    fm = fg.build_finger_model(THESIS.params.finger)
    F = 12.5
    Q = fg.tendon_generalized_force(F, fm)
    np.testing.assert_allclose(Q, [0.0, 0.0, F * R_ARM[0]], atol=1e-15)
    # generic: Q_j = d(F Delta)/dq_j with Delta(q) = sum r_i theta_i(q)
    fm2 = fm._replace(r_m=np.array([0.007, 0.008, 0.0065]))
    ex = lambda q: F * np.sum(fm2.r_m * np.diff(q, prepend=0.0))
    np.testing.assert_allclose(fg.tendon_generalized_force(F, fm2), grad_fd(ex, RNG_Q[0]), rtol=1e-8)


# ---- energy conservation ------------------------------------------------------------------
def _thesis_eq_4_24_to_4_26_velocity_terms(q, qd):
    """The velocity-product terms exactly as printed in eq. 4.24-4.26 (PRBM lengths)."""
    (l1, l2, l3), (m1, m2, m3) = L_PRBM, MASS
    s21, s31, s32 = np.sin(q[1] - q[0]), np.sin(q[2] - q[0]), np.sin(q[2] - q[1])
    return np.array([
        qd[1] ** 2 * l1 * l2 * s21 * (m2 / 2 + m3) + qd[2] ** 2 * l1 * l3 * s31 * m3 / 2,
        -qd[0] ** 2 * l1 * l2 * s21 * (m2 / 2 + m3) + qd[2] ** 2 * l2 * l3 * s32 * m3,
        -qd[0] ** 2 * l1 * l3 * s31 * m3 / 2 - qd[1] ** 2 * l2 * l3 * s32 * m3 / 2,
    ])


@numba.njit(cache=True)
def _rhs_chain(t, y, fm, mode, l, m):
    """q'' = M(q)^-1 (-K_abs q - c(q, q') - g(q)), the undamped unforced chain, with the
    package's compiled M, c, g (the hot-path forms). mode 0: c as implemented; 1: c halved;
    2: the velocity terms printed in eq. 4.24-4.26 (instead of c)."""
    q = y[0:3]
    qd = y[3:6]
    if mode == 2:
        s21, s31, s32 = math.sin(q[1] - q[0]), math.sin(q[2] - q[0]), math.sin(q[2] - q[1])
        c = np.array([
            qd[1] ** 2 * l[0] * l[1] * s21 * (m[1] / 2 + m[2]) + qd[2] ** 2 * l[0] * l[2] * s31 * m[2] / 2,
            -qd[0] ** 2 * l[0] * l[1] * s21 * (m[1] / 2 + m[2]) + qd[2] ** 2 * l[1] * l[2] * s32 * m[2],
            -qd[0] ** 2 * l[0] * l[2] * s31 * m[2] / 2 - qd[1] ** 2 * l[1] * l[2] * s32 * m[2] / 2])
    else:
        c = fg.coriolis_1(q, qd, fm) * (0.5 if mode == 1 else 1.0)
    f = -(fm.K_abs_Nm_per_rad @ q) - c - fg.gravity_1(q, fm)
    out = np.empty(6)
    out[0:3] = qd
    out[3:6] = np.linalg.solve(fg.mass_matrix_1(q, fm), f)
    return out


def _energy_drift(fm, mode, t_end):
    q0 = fg.q_from_theta(np.radians([40.0, 50.0, 30.0]))
    y0 = np.concatenate([q0, [20.0, -30.0, 45.0]])  # rad/s: kinetic energy ~ 1/4 of the total
    sol = solve_ivp(_rhs_chain, (0.0, t_end), y0, method="DOP853", rtol=1e-12, atol=1e-14,
                    t_eval=np.linspace(0.0, t_end, 201), args=(fm, mode, L_PRBM, MASS))
    q, qd = sol.y[:3].T, sol.y[3:].T
    # energies from the package's array forms (batched over the time points)
    E = fg.kinetic_energy(q, qd, fm) + fg.potential_energy(q, fm)
    # a wrong model may blow up before t_end (the solver then stops): report the drift so far
    return np.max(np.abs(E - E[0])) / abs(E[0]), sol.success


def test_compiled_and_array_forms_agree():
    """The energy test integrates the compiled M, c, g; the Lagrangian tests check the array
    forms: they must be the same functions."""
    fm = fg.build_finger_model(THESIS.params.finger)
    rng = np.random.default_rng(2)
    q, qd = rng.uniform(-2, 2, (5, 3)), rng.uniform(-20, 20, (5, 3))
    for k in range(5):
        np.testing.assert_array_equal(fg.mass_matrix(q, fm)[k], fg.mass_matrix_1(q[k], fm))
        np.testing.assert_array_equal(fg.coriolis(q, qd, fm)[k], fg.coriolis_1(q[k], qd[k], fm))
        np.testing.assert_array_equal(fg.gravity_torque(q, fm)[k], fg.gravity_1(q[k], fm))


@pytest.mark.parametrize("preset", ["thesis", "default"])
def test_running_ode_is_the_tested_lagrangian(preset):
    """The finger ODE the simulator integrates (``finger_rhs``) is M(q) q'' = Q_tendon
    - K_abs q - B q' - c(q, q') - g(q) (eq. 4.36) with the array forms of M, c, g that the
    Lagrangian and energy tests above check (all from the same compiled entries), to
    round-off; and it uses the excursion of ``tendon_excursion`` (eq. 4.49-4.50). Relaxation
    and contact off (their terms are tested in test_fidelity)."""
    from sma_grip_env.params import PRESETS

    p = PRESETS[preset].params
    fp = dataclasses.replace(p.finger, relax_stiffness_ratio=0.0, contact_stiffness_Nm_per_rad=0.0)
    model = S.build_model(dataclasses.replace(p, finger=fp))
    fm = model.finger
    rng = np.random.default_rng(5)
    for q, qd, xi in zip(rng.uniform(-1.5, 1.5, (4, 3)), rng.uniform(-20, 20, (4, 3)), (0.0, 0.4, 0.8, 1.0)):
        y = np.concatenate([q, qd])
        a = S.finger_rhs(0.0, y, xi, xi, 0.0, 1.0, fg.scalar_model(fm), model.force, True, False)[3:6]
        F = S.tendon(fg.tendon_excursion(fg.theta_from_q(q), fm), xi, model)[0]
        rhs = (fg.tendon_generalized_force(F, fm) - fm.K_abs_Nm_per_rad @ q - fm.B_Nms_per_rad @ qd
               - fg.coriolis(q, qd, fm) - fg.gravity_torque(q, fm))
        np.testing.assert_allclose(a, np.linalg.solve(fg.mass_matrix(q, fm), rhs), rtol=1e-10, atol=1e-9)
        assert np.max(np.abs(fg.coriolis(q, qd, fm))) > 1e-4  # the velocity terms are in play


@pytest.mark.slow
def test_energy_conserved_undamped_unforced_chain():
    """docs/model.md §2.6: the undamped (alpha = beta = 0), unforced chain with gravity conserves
    kinetic + potential energy. Large deflection (40, 50, 30) deg, fast initial velocities,
    DOP853 rtol 1e-12 atol 1e-14 over 1 s (~45 periods of the slowest mode)."""
    fm = undamped_model(gravity=True)
    drift, ok = _energy_drift(fm, 0, 1.0)
    assert ok
    assert drift < 1e-6, drift


@pytest.mark.parametrize("wrong", ["half", "eq_4_24_to_4_26"])
def test_energy_check_detects_wrong_coriolis(wrong):
    """The conservation test can fail: halving c, or the velocity terms as printed in the
    thesis's eq. 4.24-4.26 (signs/factors that do not follow from eq. 4.23), break energy
    conservation by orders of magnitude (drift > 1e-3 in 0.2 s versus < 1e-6 in 1 s; measured:
    halved c 0.16, eq. 4.24-4.26 energy grows ~2300x and the solver stops at 0.08 s; the
    correct c: 4e-12 over 1 s)."""
    fm = undamped_model(gravity=True)
    drift, _ = _energy_drift(fm, {"half": 1, "eq_4_24_to_4_26": 2}[wrong], 0.2)
    assert drift > 1e-3, drift


# ---- kinematics -----------------------------------------------------------------------------
def test_forward_kinematics_design_pose():
    """docs/model.md §2.3, §4.1 / Tables 2.1, 2.2: the design angles with the 15 N print links land at the design
    pose Q = (15, 6) mm, Theta = 270 deg (docs/model.md §4.1: (14.8, 6.0) mm)."""
    fm = fg.build_finger_model(THESIS.params.finger)
    th = np.radians(DESIGN_DEG)
    Qx, Qy, Th = fg.forward_kinematics(th, fm)
    assert abs(Qx / MM - 15.0) < 0.5 and abs(Qy / MM - 6.0) < 0.5
    assert Qx / MM == pytest.approx(14.8, abs=0.1) and Qy / MM == pytest.approx(6.0, abs=0.1)
    assert np.degrees(Th) == pytest.approx(270.0, abs=1e-9)
    # eq. 2.5 plus the joint-1 offset, written out
    q = np.cumsum(th)
    assert Qx == pytest.approx(X1 + np.sum(L_PRBM * np.cos(q)), rel=1e-12)
    assert Qy == pytest.approx(np.sum(L_PRBM * np.sin(q)), abs=1e-15)
    # joint_positions ends at the tip and starts at joint 1
    pts = fg.joint_positions(th, fm)
    np.testing.assert_allclose(pts[0], [X1, 0.0], atol=1e-15)
    np.testing.assert_allclose(pts[-1], [Qx, Qy], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(np.diff(pts, axis=0), axis=1), L_PRBM, rtol=1e-12)


def test_straight_finger_tip():
    """theta = 0: tip at (L0 + L_f1/2 + l1 + l2 + l3, 0)."""
    fm = fg.build_finger_model(THESIS.params.finger)
    np.testing.assert_allclose(fg.forward_kinematics(np.zeros(3), fm), [X1 + L_PRBM.sum(), 0, 0], atol=1e-15)


def test_inverse_kinematics_round_trip():
    """eq. 2.14-2.23 (elbow up, theta2 > 0) inverts eq. 2.5 on random reachable poses, batched."""
    fm = fg.build_finger_model(THESIS.params.finger)
    rng = np.random.default_rng(0)
    th = np.column_stack([rng.uniform(-0.5, 1.7, 200), rng.uniform(0.05, 2.5, 200), rng.uniform(-0.5, 1.7, 200)])
    Qx, Qy, Th = np.moveaxis(fg.forward_kinematics(th, fm), -1, 0)
    back = fg.inverse_kinematics(Qx, Qy, Th, fm)
    np.testing.assert_allclose(back, th, atol=1e-9)
    # the design pose (15, 6) mm, 270 deg gives theta2 > 0 near the design angles
    th_d = fg.inverse_kinematics(15 * MM, 6 * MM, np.radians(270.0), fm)
    assert th_d[1] > 0
    np.testing.assert_allclose(np.degrees(th_d), DESIGN_DEG, atol=1.5)
    with pytest.raises(ValueError):
        fg.inverse_kinematics(0.5, 0.5, 0.0, fm)


def test_jacobian_matches_finite_differences_and_determinant():
    """eq. 2.26 is dQ/dtheta of eq. 2.5; det J = l1 l2 sin(theta2) (eq. 2.35)."""
    fm = fg.build_finger_model(THESIS.params.finger)
    rng = np.random.default_rng(1)
    for th in rng.uniform(-2.0, 2.0, (10, 3)):
        Jfd = np.column_stack([
            (fg.forward_kinematics(th + d, fm) - fg.forward_kinematics(th - d, fm)) / 2e-6
            for d in np.eye(3) * 1e-6])
        Jc = fg.jacobian(th, fm)
        np.testing.assert_allclose(Jc, Jfd, atol=1e-9)
        assert np.linalg.det(Jc) == pytest.approx(L_PRBM[0] * L_PRBM[1] * np.sin(th[1]), rel=1e-9, abs=1e-15)


def test_tip_moment_maps_to_equal_joint_torques():
    """eq. 2.44: tau = J^T (0, 0, M) = (M, M, M) for a pure tip moment; a tip force maps to
    the cross products of the lever arms (virtual work, eq. 2.37-2.43)."""
    fm = fg.build_finger_model(THESIS.params.finger)
    th = np.radians(DESIGN_DEG)
    Mz = 0.1191  # N m, = 15 N x (9 - 2.1208/2) mm
    np.testing.assert_allclose(np.swapaxes(fg.jacobian(th, fm), -1, -2) @ [0, 0, Mz], [Mz] * 3, rtol=1e-14)
    Fxy = np.array([3.0, -2.0])
    pts = fg.joint_positions(th, fm)
    lever = pts[-1] - pts[:3]
    tau_ref = lever[:, 0] * Fxy[1] - lever[:, 1] * Fxy[0]
    np.testing.assert_allclose(fg.jacobian(th, fm).T @ [Fxy[0], Fxy[1], 0.0], tau_ref, rtol=1e-12)


def test_tendon_excursion():
    """Delta = sum r_i theta_i (docs/model.md §2.4): 270 deg of bending pulls r * 3 pi/2 = 37.4 mm."""
    fm = fg.build_finger_model(THESIS.params.finger)
    assert fg.tendon_excursion(np.radians(DESIGN_DEG), fm) == pytest.approx(R_ARM[0] * 1.5 * np.pi, rel=1e-12)


# ---- statics ---------------------------------------------------------------------------------
@pytest.mark.parametrize("F", [2.0, 15.0])
def test_static_equilibrium_constant_force_no_gravity(F):
    """docs/model.md §2.7: theta_i = F r_i / K_i with gravity off (eq. 2.45, 2.48, 4.50). A constant
    tendon force is made with the package's own linear coil law (eq. 4.47 at xi = 1,
    F = k (delta0 - Delta)) and a soft, preloaded coil: k = 1e-6 N/m, delta0 = F/k, so that
    F = k delta0 / (1 + k sum r^2/K) = F (1 - 2.5e-9)."""
    model = S.build_model(THESIS.params, S.Scene("nograv", gravity=False))
    k = 1e-6
    model = model._replace(force=model.force._replace(model=S.td.ForceLaw.thesis, k_N_m=k, delta0_m=F / k, delta_max_m=F / k))
    th = S.equilibrium_theta(np.array(1.0), model)
    np.testing.assert_allclose(th, F * R_ARM / K_J, rtol=1e-8)
    F_exact = k * (F / k) / (1 + k * np.sum(R_ARM**2 / K_J))
    np.testing.assert_allclose(th, F_exact * R_ARM / K_J, rtol=1e-12)


def test_equilibrium_theta_thesis_force_law_no_gravity():
    """With the eq. 4.47 law (delta0 = delta_max = 90 mm), gravity off: theta_i = F r_i / K_i
    and F = k (xi delta_max - Delta), so F = k xi delta_max / (1 + k sum r_i^2 / K_i)."""
    model = S.build_model(THESIS.params, S.Scene("nograv", gravity=False))
    k, dmax = 256.54, 0.090
    xi = np.array([0.3, 0.6, 1.0])
    th = S.equilibrium_theta(xi, model)
    F = k * xi * dmax / (1 + k * np.sum(R_ARM**2 / K_J))
    np.testing.assert_allclose(th, F[:, None] * R_ARM / K_J, rtol=1e-10)
    # xi = 1: F = 14.08 N, i.e. the force the thesis run settles at (docs/model.md §7.4: ~14 N)
    assert F[-1] == pytest.approx(14.08, abs=0.01)
    # xi small: the clamped force law gives zero tendon force and a straight finger
    np.testing.assert_allclose(S.equilibrium_theta(np.array(0.0), model), 0.0, atol=1e-15)


@pytest.mark.parametrize("xi", [0.0, 0.5, 1.0])
def test_static_equilibrium_with_gravity_residual(xi):
    """Gravity on: K theta + dU_g/dtheta - r F(Delta) = 0 (docs/model.md §2.7), with dU_g/dtheta from the
    finite differences of U_g(q(theta)) written in this file and F from eq. 4.47 by hand."""
    model = S.build_model(THESIS.params, "full")
    th = S.equilibrium_theta(np.array(xi), model)
    delta = 0.090 - np.sum(R_ARM * th)
    F = max(0.0, 256.54 * (xi * 0.090 - (0.090 - delta)))
    dUg = grad_fd(lambda t: gravity_potential(np.cumsum(t)), th)
    res = K_J * th + dUg - R_ARM * F
    assert np.max(np.abs(res)) < 1e-9  # N m, against torques ~0.1 N m
    if xi == 0.0:
        # the finger sags under its own weight: every link points below the x axis (q < 0)
        q = np.cumsum(th)
        assert np.all(q < 0) and np.all(np.abs(np.degrees(q)) < 10)


def _thesis_eq_4_30(q, qd):
    """The Coriolis/centrifugal vector [C] exactly as printed in eq. 4.30 (PRBM lengths)."""
    (l1, l2, l3), (m1, m2, m3) = L_PRBM, MASS
    s21, s31, s32 = np.sin(q[1] - q[0]), np.sin(q[2] - q[0]), np.sin(q[2] - q[1])
    return np.array([
        -qd[1] ** 2 * l1 * l2 * s21 * (m2 / 2 + m3) - qd[2] ** 2 * l1 * l3 * s31 * m3 / 2,
        qd[0] ** 2 * l1 * l2 * s21 * (m2 / 2 + m3) - qd[2] ** 2 * l2 * l3 * s32 * m3 / 2,
        qd[0] ** 2 * l1 * l3 * s31 * m3 / 2 + qd[1] ** 2 * l2 * l3 * s32 * m3 / 2,
    ])


@pytest.mark.parametrize("q", RNG_Q)
def test_coriolis_equals_printed_eq_4_30(q):
    """The printed matrix form eq. 4.30 is consistent with the mass matrix eq. 4.27 (it is the
    velocity terms of eq. 4.24-4.26 that are not): the code's c equals eq. 4.30, while the
    eq. 4.24-4.26 terms differ."""
    fm = fg.build_finger_model(THESIS.params.finger)
    qd = np.array([4.0, -9.0, 13.0])
    np.testing.assert_allclose(fg.coriolis(q, qd, fm), _thesis_eq_4_30(q, qd), rtol=1e-12, atol=1e-18)
    assert np.max(np.abs(_thesis_eq_4_24_to_4_26_velocity_terms(q, qd) - _thesis_eq_4_30(q, qd))) > 1e-6


@pytest.mark.parametrize("preset", ["thesis", "default"])
def test_tuple_form_of_the_finger_model_holds_the_same_numbers(preset):
    """The compiled kernels run on the tuple form (from the env's flat parameter array or
    converted from the array form): both must equal the array model field by field."""
    from sma_grip_env.params.presets import load_preset

    from sma_grip_env.envs import kernel as K
    from sma_grip_env.envs.task import compile_task, TaskConfig

    fm = S.build_model(load_preset(preset).params).finger
    flat = fg.FLAT.pack(fm)
    assert flat.size == 3 * 7 + 9 * 3 + 6   # seven 3-vectors, three 3x3 matrices, six scalars
    from_env = K._shared_params(K.pack_shared(compile_task(TaskConfig(preset=preset))))[0]
    for tup in (fg.scalar_model(fm), fg.FLAT.unpack(flat)[0], from_env):
        for name in fm._fields:
            np.testing.assert_array_equal(np.asarray(getattr(tup, name)), np.asarray(getattr(fm, name)), err_msg=name)
    # and the equations give the same numbers on either form
    q = np.array([0.3, 0.7, 1.2])
    assert fg.mass_matrix_1(q, fm).tolist() == fg.mass_matrix_1(q, fg.scalar_model(fm)).tolist()


# ---- the hot path's trigonometry and the Eyring dashpot, against the libm functions --------
def test_link_trig_differences_are_the_libm_values():
    """``link_trig_1`` forms cos / sin of q_j - q_k by angle addition from the links' own
    cosines and sines (six libm calls instead of nine per point): within 4e-16 absolute of
    ``math.cos`` / ``math.sin`` of the difference, over the finger's range and beyond."""
    from sma_grip_env.physics import finger as fg

    rng = np.random.default_rng(7)
    worst = 0.0
    for q in rng.uniform(-4.0, 4.0, size=(2000, 3)):
        c, s, cd, sd = fg.link_trig_1(*q)
        assert c == tuple(math.cos(x) for x in q) and s == tuple(math.sin(x) for x in q)
        for v, (j, k) in zip(range(3), ((0, 1), (0, 2), (1, 2))):
            worst = max(worst, abs(cd[v] - math.cos(q[j] - q[k])), abs(sd[v] - math.sin(q[j] - q[k])))
    assert worst < 4e-16, worst


def test_eyring_dashpot_from_one_expm1_is_sinh_and_cosh():
    """``maxwell_rate_1`` takes sinh and cosh of the over-strain from one ``expm1``: within
    4 ulp (relative 1e-15) of ``math.sinh`` / ``math.cosh`` from 1e-300 to the cap of 30 flow
    angles, both signs (no cancellation near zero: the linear dashpot's limit is kept)."""
    from sma_grip_env.physics import finger as fg

    tau, phi = 7.0, 0.02
    u = np.concatenate([np.geomspace(1e-300, fg.MAXWELL_FLOW_CAP, 4000), np.linspace(0.0, 30.0, 3001)])
    worst = 0.0
    for x in np.concatenate([u, -u]):
        rate, slope = fg.maxwell_rate_1(x * phi, tau, phi)
        ur = x * phi / phi
        worst = max(worst, abs(rate - phi / tau * math.sinh(ur)) / max(abs(phi / tau * math.sinh(ur)), 1e-320),
                    abs(slope - math.cosh(ur) / tau) / (math.cosh(ur) / tau))
    assert worst < 1e-15, worst
