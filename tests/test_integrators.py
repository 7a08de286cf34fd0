"""Fixed-step integrators: convergence order, stiff stability, dispatch.

The steppers are numba-compiled, ``step(f, jac, dfdt, t, y, h, args)`` on one state vector
(batches loop over them inside compiled code: batching is tested on ``system.step`` in
test_simulator.py). Test problems with exact solutions written here:

* scalar, non-autonomous: y' = lam (y - sin t) + cos t, y(t) = sin t + y0 e^{lam t};
* vector, autonomous: damped oscillator y' = A y, y(t) = expm(A t) y0 (scipy.linalg.expm).

Every run goes through ``step_by_method`` with the METHODS ids, so the observed orders also
check the dispatch. Orders expected: ROS2 2 (Verwer, Spee, Blom & Hundsdorfer, SIAM J. Sci. Comput. 20, 1999),
linearly implicit Euler 1, classical RK4 4, explicit Euler 1.
"""

import math

import numba
import numpy as np
import pytest
from scipy.linalg import expm

from sma_grip_env.integrators import METHODS, ros2_step, ros2_step_fused, ros2_step_w, step_by_method
from sma_grip_env.physics.dynamics import finger_dfdt, finger_jac, finger_rhs, finger_stage_1, finger_stage_w, \
    finger_w_factor, finger_w_solve

LAM = -3.0


# ---- test problems (compiled: the steppers call them from compiled code) ------------------
@numba.njit
def f_scalar(t, y, lam, jscale, ft):
    return lam * (y - math.sin(t)) + math.cos(t)


@numba.njit
def jac_scalar(t, y, lam, jscale, ft):
    """jscale x the exact Jacobian (jscale != 1: a W-method's approximate Jacobian)."""
    return np.full((1, 1), jscale * lam)


@numba.njit
def dfdt_scalar(t, y, lam, jscale, ft):
    """ft x the exact df/dt (ft = 0: the time derivative withheld)."""
    return np.full(1, ft * (-lam * math.cos(t) - math.sin(t)))


@numba.njit
def f_lin(t, y, A):
    return A @ y


@numba.njit
def jac_lin(t, y, A):
    return A.copy()


@numba.njit
def dfdt_lin(t, y, A):
    return np.zeros(y.shape[0])


@numba.njit
def integrate(method, f, jac, dfdt, y0, t_end, n, args):
    y = y0.copy()
    h = t_end / n
    for k in range(n):
        y = step_by_method(method, f, jac, dfdt, k * h, y, h, args)
    return y


def exact_scalar(t, y0, lam):
    return np.sin(t) + y0 * np.exp(lam * t)


def orders_scalar(method, t_end=2.0, ns=(160, 320, 640, 1280), lam=LAM, jscale=1.0, ft=1.0):
    y0 = np.array([1.0])
    exact = exact_scalar(t_end, y0, lam)
    errs = np.array([abs(integrate(method, f_scalar, jac_scalar, dfdt_scalar, y0, t_end, n, (lam, jscale, ft))[0]
                         - exact[0])
                     for n in ns])
    return np.log2(errs[:-1] / errs[1:]), errs


A_OSC = np.array([[0.0, 1.0], [-25.0, -2.0]])  # omega = 5 rad/s, zeta = 0.2


@pytest.mark.parametrize("name, order", [("ros2", 2), ("implicit_euler", 1), ("rk4", 4), ("euler", 1)])
@pytest.mark.slow
def test_order_scalar_non_autonomous(name, order):
    """Non-autonomous scalar problem over [0, 2], h = 2/160 ... 2/1280 (h lam = 0.04 ... 0.005;
    ROS2 and implicit Euler are still visibly pre-asymptotic at h lam ~ 0.3): observed order
    2 (ROS2 with df/dt; measured 1.90, 1.95, 1.98), 1 (linearly implicit Euler with df/dt),
    4 (RK4), 1 (Euler)."""
    orders, errs = orders_scalar(METHODS[name])
    assert abs(orders[-1] - order) < 0.1, orders
    assert np.all(np.diff(orders) * np.sign(order - orders[:-1]) >= -0.02)  # converging towards it
    assert errs[-1] < errs[0]


@pytest.mark.parametrize("jscale", [0.5, 0.0, 2.0])
@pytest.mark.slow
def test_ros2_order_two_with_approximate_jacobian(jscale):
    """ROS2 is a W-method: order 2 for ANY Jacobian approximation (here 0.5x, 0 and 2x the exact
    one), which system.py relies on (its finger Jacobian omits gravity and Coriolis)."""
    orders, _ = orders_scalar(METHODS["ros2"], jscale=jscale, ns=(320, 640, 1280, 2560))
    assert abs(orders[-1] - 2) < 0.1, orders


@pytest.mark.slow
def test_ros2_dfdt_term_is_used_and_helps():
    """The f_t terms (t as an extra state): on a stiff forced problem (lam = -200, h = 0.05)
    they change the result and make it more accurate."""
    lam, y0, t_end, n = -200.0, np.array([0.0]), 1.0, 20
    exact = exact_scalar(t_end, y0, lam)[0]
    r2 = METHODS["ros2"]
    with_ft = integrate(r2, f_scalar, jac_scalar, dfdt_scalar, y0, t_end, n, (lam, 1.0, 1.0))[0]
    without = integrate(r2, f_scalar, jac_scalar, dfdt_scalar, y0, t_end, n, (lam, 1.0, 0.0))[0]
    assert abs(with_ft - exact) < abs(without - exact)
    assert abs(with_ft - exact) < 1e-3


@pytest.mark.parametrize("name, order, ns", [("ros2", 2, (320, 640, 1280, 2560)),
                                             ("implicit_euler", 1, (320, 640, 1280, 2560)),
                                             ("rk4", 4, (80, 160, 320, 640))])
@pytest.mark.slow
def test_order_vector_oscillator(name, order, ns):
    """Damped oscillator over [0, 2]: the same orders on a 2-state system."""
    y0, t_end = np.array([1.0, 0.0]), 2.0
    exact = expm(A_OSC * t_end) @ y0
    errs = np.array([np.linalg.norm((integrate(METHODS[name], f_lin, jac_lin, dfdt_lin, y0, t_end, n, (A_OSC,)) - exact))
                     for n in ns])
    orders = np.log2(errs[:-1] / errs[1:])
    assert abs(orders[-1] - order) < 0.1, orders


@pytest.mark.slow
def test_ros2_single_step_stability_function():
    """ROS2 on y' = lam y, z = h lam: R(z) = (1 + (1 - 2g) z + (g^2 - 2g + 1/2) z^2)/(1 - g z)^2,
    g = 1 + 1/sqrt(2), derived here from the scheme; |R| < 1 for z < 0 and, since
    g^2 - 2g + 1/2 = 0, R(-inf) = 0 (L-stable)."""
    g = 1 + 1 / np.sqrt(2)
    assert abs(g * g - 2 * g + 0.5) < 1e-12
    for z in (-0.1, -1.0, -10.0, -1e4, 0.3):
        R = (1 + (1 - 2 * g) * z + (g * g - 2 * g + 0.5) * z * z) / (1 - g * z) ** 2
        y1 = integrate(METHODS["ros2"], f_lin, jac_lin, dfdt_lin, np.array([1.0]), 1.0, 1, (np.array([[z]]),))
        assert y1[0] == pytest.approx(R, rel=1e-12)
        if z < 0:
            assert abs(R) < 1


@pytest.mark.slow
def test_stiff_stability_ros2_bounded_rk4_blows_up():
    """h lam = -1e4: ROS2 (L-stable) and implicit Euler decay, explicit RK4 explodes."""
    A = np.array([[-1e4]])
    y0 = np.array([1.0])
    y_ros = integrate(METHODS["ros2"], f_lin, jac_lin, dfdt_lin, y0, 50.0, 50, (A,))
    y_ie = integrate(METHODS["implicit_euler"], f_lin, jac_lin, dfdt_lin, y0, 50.0, 50, (A,))
    y_rk = integrate(METHODS["rk4"], f_lin, jac_lin, dfdt_lin, y0, 50.0, 50, (A,))
    assert abs(y_ros[0]) < 1e-6 and abs(y_ie[0]) < 1e-100
    assert not np.isfinite(y_rk[0]) or abs(y_rk[0]) > 1e100
    # a stiff oscillator like the finger's fast modes (omega = 1e4 rad/s, h omega = 100)
    A2 = np.array([[0.0, 1.0], [-1e8, -2e3]])
    y = integrate(METHODS["ros2"], f_lin, jac_lin, dfdt_lin, np.array([1.0, 0.0]), 1.0, 100, (A2,))
    assert np.all(np.abs(y) <= np.array([1.0, 1e4]))


# ---- ROS2 with the first stage from one call (the finger's fused evaluation) ---------------
@numba.njit
def _ros2_three_calls(t, y, h, args):
    return ros2_step(finger_rhs, finger_jac, finger_dfdt, t, y, h, args)


@numba.njit
def _ros2_one_stage_call(t, y, h, args):
    return ros2_step_fused(finger_stage_1, finger_rhs, t, y, h, args)


@pytest.mark.parametrize("preset", ["default", "thesis", "uncalibrated"])
def test_fused_first_stage_is_the_three_evaluations(preset):
    """``physics.dynamics.finger_stage_1`` (the tendon force, M(q), the stops and the Maxwell
    branches computed once) returns what ``finger_rhs``, ``finger_jac`` and ``finger_dfdt``
    return, bit for bit, and ``ros2_step_fused`` over it the step of ``ros2_step`` — the env's
    ROS2 path against the generic one: default (contact stops, Eyring relaxation, compliant
    tendon), thesis and uncalibrated fingers, joints inside and beyond their stops, xi ramping."""
    from sma_grip_env import system as S
    from sma_grip_env.params import PRESETS
    from sma_grip_env.physics.finger import scalar_model

    model = S.build_model(PRESETS[preset].params)
    fm, fo = scalar_model(model.finger), model.force
    rng = np.random.default_rng(3)
    thc = np.asarray(model.finger.contact_angle_rad)
    n_contact = 0
    for k in range(12):
        theta = rng.uniform(0.0, 1.2, 3) if k % 2 else thc + rng.uniform(-0.02, 0.08, 3)
        n_contact += int(np.any(theta > thc))
        q = np.cumsum(theta)
        for relax in (True, False):
            y = np.concatenate([q, rng.uniform(-5, 5, 3)] + ([theta - rng.uniform(0, 0.05, 3)] if relax else []))
            args = (0.2 + 0.05 * k, 0.3 + 0.05 * k, 0.01, 0.005, fm, fo, True, relax)
            t = 0.0125
            f, J, ft = finger_stage_1(t, y, *args)
            np.testing.assert_array_equal(f, finger_rhs(t, y, *args))
            np.testing.assert_array_equal(J, finger_jac(t, y, *args))
            np.testing.assert_array_equal(ft, finger_dfdt(t, y, *args))
            np.testing.assert_array_equal(_ros2_one_stage_call(t, y, 0.005, args), _ros2_three_calls(t, y, 0.005, args))
    assert n_contact >= 6   # the stops were in play


# ---- ROS2 with the finger's own W solve (block elimination to 3x3) --------------------------
@numba.njit
def _w_solve_structured(t, y, s, b, args):
    f, blocks, ft = finger_stage_w(t, y, *args)
    x = b.copy()
    finger_w_solve(finger_w_factor(blocks, s), x)
    return f, ft, x


@numba.njit
def _ros2_structured(t, y, h, args):
    return ros2_step_w(finger_stage_w, finger_w_factor, finger_w_solve, finger_rhs, t, y, h, args)


@pytest.mark.parametrize("preset", ["default", "thesis", "uncalibrated"])
def test_structured_w_solve_is_the_dense_solve(preset):
    """``physics.dynamics.finger_w_factor`` / ``finger_w_solve`` (W = I - s J reduced to a 3x3
    system by block elimination, docs/model.md §5.3) solve what a dense solve of the 9x9 (6x6
    without relaxation) W built from ``finger_jac`` solves — to round-off: ``numpy.linalg.solve``
    (LAPACK's LU, an independent solver) is the reference, for s from 1e-5 to 1 (the sub-steps
    of every scene, and far beyond: the Eyring dashpot's slope makes 1 + s g span 1..1e13), with
    joints inside and beyond their stops; ``ros2_step_w`` over it equals the dense ``ros2_step``
    to the same round-off, and the stage's f and f_t are ``finger_rhs``'s and ``finger_dfdt``'s
    bit for bit."""
    from sma_grip_env import system as S
    from sma_grip_env.params import PRESETS
    from sma_grip_env.physics.finger import scalar_model

    model = S.build_model(PRESETS[preset].params)
    fm, fo = scalar_model(model.finger), model.force
    rng = np.random.default_rng(5)
    thc = np.asarray(model.finger.contact_angle_rad)
    worst_solve = worst_step = worst_back = 0.0
    for k in range(12):
        theta = rng.uniform(0.0, 1.2, 3) if k % 2 else thc + rng.uniform(-0.02, 0.08, 3)
        q = np.cumsum(theta)
        for relax in (True, False):
            # over-strains up to 10 flow angles: cosh up to ~1e4 in the Eyring slope
            y = np.concatenate([q, rng.uniform(-5, 5, 3)] + ([theta - rng.uniform(-0.3, 0.3, 3)] if relax else []))
            args = (0.2 + 0.05 * k, 0.3 + 0.05 * k, 0.01, 0.005, fm, fo, True, relax)
            t = 0.0125
            for s in (1e-5, 1e-3, 0.0085, 0.1, 1.0):
                b = rng.normal(size=y.shape[0]) * np.r_[np.full(3, 0.1), np.full(3, 10.0), np.full(y.shape[0] - 6, 0.1)]
                W = np.eye(y.shape[0]) - s * finger_jac(t, y, *args)
                ref = np.linalg.solve(W, b)
                f, ft, x = _w_solve_structured(t, y, s, b, args)
                np.testing.assert_array_equal(f, finger_rhs(t, y, *args))
                np.testing.assert_array_equal(ft, finger_dfdt(t, y, *args))
                # W's condition number bounds what any backward-stable solve can agree to
                err = np.max(np.abs(x - ref)) / (np.max(np.abs(ref)) * np.linalg.cond(W, np.inf))
                worst_solve = max(worst_solve, err)
                # and the backward error, which cond(W) (1e6..1e11 here: q in rad, v in rad/s)
                # does not loosen: a 1e-8 relative slip in one block gives 4e-11..2e-9
                back = np.max(np.abs(W @ x - b)) / (np.linalg.norm(W, np.inf) * np.max(np.abs(x)))
                worst_back = max(worst_back, back)
            ys, yd = _ros2_structured(t, y, 0.005, args), _ros2_three_calls(t, y, 0.005, args)
            worst_step = max(worst_step, np.max(np.abs(ys - yd) / np.maximum(np.abs(yd), 1e-3)))
    assert worst_solve < 1e-15, worst_solve
    assert worst_back < 50 * np.finfo(float).eps, worst_back
    assert worst_step < 1e-12, worst_step


def _finger_sub_steps(preset, seed, n):
    """``n`` random finger states of ``preset`` with their sub-step arguments (xi ramping either
    way over a 5 ms sub-step) and the tendon force at the sub-step's start: (t, y, args, Fr)."""
    from sma_grip_env import system as S
    from sma_grip_env.params import PRESETS
    from sma_grip_env.physics import finger as fg
    from sma_grip_env.physics.finger import scalar_model

    model = S.build_model(PRESETS[preset].params)
    fm, fo = scalar_model(model.finger), model.force
    rng = np.random.default_rng(seed)
    for k in range(n):
        theta = rng.uniform(0.0, 1.2, 3)
        y = np.concatenate([np.cumsum(theta), rng.uniform(-5, 5, 3), theta - rng.uniform(-0.05, 0.05, 3)])
        xa, xb = rng.uniform(0, 1, 2)
        t = 0.005 * k
        yield t, y, (xa, xb, t, 0.005, fm, fo, True, True), \
            S.tendon_1(fg.excursion_1(y[0], y[1] - y[0], y[2] - y[1], fm.r_m), xa, fo)


@pytest.mark.parametrize("preset", ["default", "thesis"])
def test_finger_step_with_the_stress_shifts_tendon_is_the_same_step(preset):
    """``system.finger_step(..., tendon)`` (through ``finger_step_into``): ROS2's first stage takes the tendon force and its
    slopes that the env step computed for the stress shift at the same point (t = t_a,
    xi = xi_a) instead of solving for them again — bit for bit the step without it, with the
    compliant tendon (default) and the rigid one (thesis), xi ramping both ways."""
    from sma_grip_env import system as S
    from sma_grip_env.integrators import Integrator

    for t, y, args, Fr in _finger_sub_steps(preset, 11, 16):
        np.testing.assert_array_equal(S.finger_step(Integrator.ros2, t, y, 0.005, args, Fr),
                                      S.finger_step(Integrator.ros2, t, y, 0.005, args))
        # and the step does take it (a force 1 % off moves the step)
        off = (Fr[0] * 1.01 + 1e-3,) + tuple(Fr[1:])
        assert not np.array_equal(S.finger_step(Integrator.ros2, t, y, 0.005, args, off),
                                  S.finger_step(Integrator.ros2, t, y, 0.005, args))


@pytest.mark.parametrize("preset", ["default", "thesis"])
def test_finger_step_into_is_the_allocating_ros2_step(preset):
    """``system.finger_step_into`` (the env step's in-place, allocation-free sub-step:
    ``integrators.ros2_step_w_into`` over one scratch array, the stage from
    ``physics.dynamics.finger_stage_w_into``) gives the new state of the allocating
    ``integrators.ros2_step_w`` over ``finger_stage_w`` / ``finger_rhs`` (fresh arrays at every
    stage) bit for bit — with and without the stress shift's tendon force handed to the first
    stage — and the scratch array's contents do not matter (NaN before each step)."""
    from sma_grip_env import system as S
    from sma_grip_env.integrators import Integrator

    for t, y, args, Fr in _finger_sub_steps(preset, 13, 12):
        ref = ros2_step_w(finger_stage_w, finger_w_factor, finger_w_solve, finger_rhs, t, y, 0.005, args)
        for tendon in (Fr, None):
            work = np.full((4, y.shape[0]), np.nan)
            yi = y.copy()
            if tendon is None:
                S.finger_step_into(Integrator.ros2, t, yi, 0.005, args, work)
            else:
                S.finger_step_into(Integrator.ros2, t, yi, 0.005, args, work, tendon)
            np.testing.assert_array_equal(yi, ref)
            assert not np.array_equal(yi, y)
