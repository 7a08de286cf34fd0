"""The vector env's step with the envs as lanes: one pass over the batch per stage.

:func:`sma_grip_env.envs.kernel.env_step` runs each env's step to its end before the next
env's. Here (:func:`env_step_lanes`) the batch runs in lock-step through each physics
sub-step, in passes over all envs (docs/model.md §5.1, §5.3; docs/benchmarks.md "Lanes"):

1. the tendon force at (y, xi) for the block — the stress shift's and ROS2's first stage's —
   by the series-compliance solve in lock-step (:func:`_tendon`: each env iterates
   :func:`sma_grip_env.physics.tendon.tendon_iterate_1` to its own stop);
2. the thermal sub-step: the enthalpy step's two Churchill-Chu coefficients for the block
   (:func:`_churchill_chu`, the law's pieces with libmvec's log / exp / log1p between them),
   its predictor's and corrector's solves for the block (:func:`_enthalpy`: the start and the
   curves' cosines over the block, then the Newton iterations of the wires that transform,
   moved together and run in lock-step with their sines and cosines over them alone); any
   other thermal law per env as :func:`sma_grip_env.physics.thermal.substep_1`;
3. the links' cosines and sines and the Eyring dashpots' ``expm1`` for the whole block
   (:mod:`sma_grip_env.physics.vecmath`: libmvec, four envs per call, eight with AVX-512);
4. per lane, in structure-of-arrays rows: the shared terms, f, f_t, the Jacobian blocks, the
   W factor and the first stage (:func:`sma_grip_env.physics.dynamics.rhs_t`,
   :func:`~sma_grip_env.physics.dynamics.dfdt_t`, ``finger_w_factor``, ``finger_w_solve_t``,
   :func:`sma_grip_env.integrators.fixed_step.ros2_stage1_t`): the same leaves as the scalar
   kernel, on values, compiled to packed AVX2 arithmetic;
5. the tendon force at the second stage's point (as in 1.), 3. again there, then per lane the
   second stage and the update; after the last sub-step 1. once more for the force the
   bookkeeping reads.

An env whose wire transforms by more than ``XI_SPLIT`` in a sub-step takes the scalar
kernel's split steps (:func:`sma_grip_env.system.finger_substep_1`) from its saved state.
The per-env parts are the scalar kernel's functions; the lane parts call the same leaf
equations in the same order, so with ``vector=False`` (the scalar libm in passes 2 and 3) the
results are the scalar kernel's bit for bit, and with libmvec they differ by its few ulp per
transcendental (tests/test_lanes.py measures both). With ``action_repeat > 1`` the block runs
its physics steps in turn, an env whose episode ends inside the decision stopping there (its
row keeps that step's values; the others go on). Steps the lanes do not cover — another
integrator, the quasi-static scene — run the scalar kernel's env step.
"""

from __future__ import annotations

import math

import llvmlite.binding as _llvm
import numpy as np

from .. import system as sy
from ..integrators import Integrator
from ..integrators.fixed_step import ROS2_GAMMA, ros2_k2_t, ros2_point_t, ros2_stage1_t, ros2_update_t
from ..physics import coil
from ..physics import dynamics as dyn
from ..physics import finger as fg
from ..physics import kinetics as kn
from ..physics import tendon as td
from ..physics import thermal
from ..physics import vecmath as vm
from ..physics._jit import borrowed, njit, njit_inline, njit_parallel, prange
from . import task as tk
from .kernel import (BAD_ACTION, NON_FINITE, OK, X_ACTION, X_OUT, X_Q, X_T, X_XI, _actions_finite, _env_params,
                     _env_step_one, _excursion, _shared_params, after_physics_from_1, ends_1, finish_1, put_physics_1,
                     X_BOOK)

# A lane loop reads and writes dozens of rows; LLVM's loop vectorizer checks at run time that
# they do not overlap, and by default gives up beyond 8 such checks ("too many memory checks
# needed"). Raised for the process (it only lets more loops vectorize; scripts/bench_lanes_w.py).
_llvm.set_option("", "--runtime-memory-check-threshold=256")
_llvm.set_option("", "--vectorize-memory-check-threshold=1024")

VECTOR_MATH = vm.AVAILABLE
"""Whether the vector env's lanes take libmvec's transcendentals (``SMA_GRIP_VECTOR_MATH=0``
turns them off: the lanes then give the scalar kernel's numbers bit for bit)."""

LANES = 64
"""Envs per block: the lane loops run over exactly this many (a short block is padded with
copies of its first env), so every scratch row is at a constant offset in one array and the
compiler sees that the rows do not overlap (with a run-time block length and 2-D rows LLVM's
vectorizer needs thousands of overlap checks and gives up)."""

MIN_ENVS = 32
"""Smallest batch the vector env steps as lanes (a block of fewer envs still computes
:data:`LANES` lanes; below this the scalar env step is faster)."""

# the block's scratch rows, each LANES long, in one float array (:func:`_scratch`)
R_Y = 0            # y = (q, q', theta_v) (theta_v 0 without relaxation)
R_YS = 9           # the second stage's point
R_K1 = 18          # k1
R_FT = 27          # g h f_t (its entries 3..5; the others are 0)
R_W = 30           # the W factor (finger_w_factor): M 9, Ke 9, adj 9, d 3, g 3, kd 3, s, det
N_FACTOR = 38
R_FR = R_W + N_FACTOR  # the tendon force and its slopes at the stage's point (tendon_1)
R_C = R_FR + 4     # cos q_j
R_S = R_C + 3      # sin q_j
R_U = R_S + 3      # the Maxwell branches' u
R_M = R_U + 3      # expm1(|u|)
R_XA = R_M + 3     # xi at the sub-step's start
R_XB = R_XA + 1    # xi at its end
# Churchill-Chu's pieces (physics.thermal.churchill_chu_*_1): the logs' arguments, the logs,
# the exponentials' arguments and values, the coefficient, the wire's diameter
R_CA = R_XB + 1
R_CB = R_CA + 1
R_LR = R_CB + 1
R_LG = R_LR + 1
R_EK = R_LG + 1
R_EX = R_EK + 1
R_H = R_EX + 1
R_D = R_H + 1
# the tendon solves' lock-step state (physics.tendon.tendon_bracket_1 / tendon_iterate_1): the
# point's xi, u, the bracket, the iterate, the tolerance, whether the env still iterates,
# whether its solve ended exactly on the root, whether it solves at all, the law there
R_TXI = R_D + 1
R_TU = R_TXI + 1
R_TLO = R_TU + 1
R_THI = R_TLO + 1
R_TD = R_THI + 1
R_TTOL = R_TD + 1
R_TACT = R_TTOL + 1
R_TEX = R_TACT + 1
R_TLIVE = R_TEX + 1
R_TF = R_TLIVE + 1  # 3 rows: F, dF/d(delta), dF/d(xi) of the coil law
# the coil law's evaluation at a row of stretches (_law): the iteration's point, the martensite
# table's segment there, the table's values at its ends, the law (F, dF/d(delta), dF/d(xi))
R_TP = R_TF + 3
R_TJ = R_TP + 1
R_TT0 = R_TJ + 1
R_TT1 = R_TT0 + 1
R_TL = R_TT1 + 1
R_TN = R_TL + 3    # 5 rows: an iteration's next point, bracket, whether exact, whether it stops
# the enthalpy solve's (_enthalpy: physics.thermal._solve_enthalpy_1): its arguments E, C, the
# latent heat, xi_prev, As, Af, Ms, Mf; whether the lane solves; the result T, xi; the curves'
# arguments s and then pi s / cos(pi s) of the heating and the cooling curve
R_NE = R_TN + 5
R_NC = R_NE + 1
R_NML = R_NC + 1
R_NXP = R_NML + 1
R_NAS = R_NXP + 1   # As, Af, Ms, Mf
R_NON = R_NAS + 4
R_NT = R_NON + 1
R_NX = R_NT + 1
R_NSH = R_NX + 1
R_NSC = R_NSH + 1
R_NPH = R_NSC + 1
R_NPC = R_NPH + 1
N_ROWS = R_NPC + 1

# the rows of _enthalpy's compacted Newton iterations (the lanes still solving, in Q): first the
# rows a lane carries into its next iteration (N_Q_KEEP: moved when the lanes before it stop) — the
# solve's arguments as in R_NE.., T, the bracket, the tolerance, the residual, the branch slope's
# (w, s, pi s -> sin) —, then the rows each iteration rewrites: xi and the curves, their s and
# pi s -> cos, whether the lane stops
Q_E, Q_C, Q_ML, Q_XP, Q_AS, Q_AF, Q_MS, Q_MF = 0, 1, 2, 3, 4, 5, 6, 7
Q_T, Q_A, Q_B, Q_TOL, Q_F, Q_W, Q_SS, Q_SN = 8, 9, 10, 11, 12, 13, 14, 15
N_Q_KEEP = 16
Q_X, Q_XH, Q_XC, Q_SH, Q_SC, Q_PH, Q_PC, Q_STOP = 16, 17, 18, 19, 20, 21, 22, 23
N_Q = 24

# rows of _lanes' per-env values V that _solve_args reads or writes (T, the current, the stress
# shifts, the enthalpy step's G at its start, xi of its predictor, T, P and G at its midpoint)
V_T, V_CUR, V_SA, V_SM, V_G0, V_XP, V_TM, V_PM, V_GM = 0, 3, 5, 6, 7, 8, 9, 10, 11


@njit_inline
def lanes_apply(stp):
    """Whether the lanes cover a step of these switches (ROS2 and a dynamic finger); else
    :func:`env_step_lanes` runs the scalar env step."""
    return stp.integrator == Integrator.ros2 and stp.finger_dynamics


@njit_inline
def _a(r, j):
    """Index of lane ``j`` of scratch row ``r``."""
    return r * LANES + j


@njit_inline
def _get9(S, r, j):
    return (S[_a(r, j)], S[_a(r + 1, j)], S[_a(r + 2, j)], S[_a(r + 3, j)], S[_a(r + 4, j)], S[_a(r + 5, j)],
            S[_a(r + 6, j)], S[_a(r + 7, j)], S[_a(r + 8, j)])


@njit_inline
def _put9(S, r, j, v):
    S[_a(r, j)], S[_a(r + 1, j)], S[_a(r + 2, j)], S[_a(r + 3, j)], S[_a(r + 4, j)], S[_a(r + 5, j)], \
        S[_a(r + 6, j)], S[_a(r + 7, j)], S[_a(r + 8, j)] = v


@njit_inline
def _put_factor(S, j, F):
    M, Ke, s, d, g, kd, adj, det, _ = F
    _put9(S, R_W, j, M)
    _put9(S, R_W + 9, j, Ke)
    _put9(S, R_W + 18, j, adj)
    S[_a(R_W + 27, j)], S[_a(R_W + 28, j)], S[_a(R_W + 29, j)] = d
    S[_a(R_W + 30, j)], S[_a(R_W + 31, j)], S[_a(R_W + 32, j)] = g
    S[_a(R_W + 33, j)], S[_a(R_W + 34, j)], S[_a(R_W + 35, j)] = kd
    S[_a(R_W + 36, j)] = s
    S[_a(R_W + 37, j)] = det


@njit_inline
def _factor(S, j, relax):
    return (_get9(S, R_W, j), _get9(S, R_W + 9, j), S[_a(R_W + 36, j)],
            (S[_a(R_W + 27, j)], S[_a(R_W + 28, j)], S[_a(R_W + 29, j)]),
            (S[_a(R_W + 30, j)], S[_a(R_W + 31, j)], S[_a(R_W + 32, j)]),
            (S[_a(R_W + 33, j)], S[_a(R_W + 34, j)], S[_a(R_W + 35, j)]), _get9(S, R_W + 18, j),
            S[_a(R_W + 37, j)], relax)


@njit_inline
def _point_lane(S, r_y, j, fm, eyring):
    """:func:`sma_grip_env.physics.dynamics._point_from` of lane ``j`` at the point in rows
    ``r_y``.. from the block's transcendentals there (cos / sin of the link angles, the Maxwell
    arguments u and expm1(|u|): :func:`_transcendentals`) and the tendon force (row R_FR)."""
    y = _get9(S, r_y, j)
    tr = fg.link_trig_from(S[_a(R_C, j)], S[_a(R_C + 1, j)], S[_a(R_C + 2, j)], S[_a(R_S, j)], S[_a(R_S + 1, j)],
                           S[_a(R_S + 2, j)])
    u0, u1, u2 = S[_a(R_U, j)], S[_a(R_U + 1, j)], S[_a(R_U + 2, j)]
    m0, m1, m2 = S[_a(R_M, j)], S[_a(R_M + 1, j)], S[_a(R_M + 2, j)]
    w0 = w1 = w2 = (0.0, 0.0)
    if eyring:
        tau, phi = fm.relax_time_s, fm.relax_flow_angle_rad
        w0 = fg.maxwell_rate_from(u0, m0, tau, phi)
        w1 = fg.maxwell_rate_from(u1, m1, tau, phi)
        w2 = fg.maxwell_rate_from(u2, m2, tau, phi)
    Fr = (S[_a(R_FR, j)], S[_a(R_FR + 1, j)], S[_a(R_FR + 2, j)], S[_a(R_FR + 3, j)])
    return y, dyn.point_terms(y[0], y[1] - y[0], y[2] - y[1], Fr, tr, (w0, w1, w2), fm)


@njit
def _transcendentals(S, r_y, fm, eyring, vector):
    """Pass 2: cos / sin of the link angles (rows r_y..r_y+2) and, with the Eyring dashpots,
    u and expm1(|u|) of the three Maxwell branches, for every lane."""
    for r in range(3):
        _map_row(vm.Fn.cos, S, r_y + r, R_C + r, vector)
        _map_row(vm.Fn.sin, S, r_y + r, R_S + r, vector)
    if eyring:
        phi = fm.relax_flow_angle_rad
        for j0 in range(LANES):
            j = np.uint64(j0)
            q0, q1, q2 = S[_a(r_y, j)], S[_a(r_y + 1, j)], S[_a(r_y + 2, j)]
            S[_a(R_U, j)] = fg.maxwell_flow_u(q0 - S[_a(r_y + 6, j)], phi)
            S[_a(R_U + 1, j)] = fg.maxwell_flow_u((q1 - q0) - S[_a(r_y + 7, j)], phi)
            S[_a(R_U + 2, j)] = fg.maxwell_flow_u((q2 - q1) - S[_a(r_y + 8, j)], phi)
        for r in range(3):
            _map_row(vm.Fn.expm1_abs, S, R_U + r, R_M + r, vector)


@njit_inline
def _map_row(fn, S, r_in, r_out, vector):
    """Row ``r_out`` = fn(row ``r_in``) over the block (:func:`sma_grip_env.physics.vecmath.map_span`)."""
    vm.map_span(fn, S, _a(r_in, 0), S, _a(r_out, 0), LANES, vector)


@njit
def _churchill_chu(S, vector):
    """h of :func:`sma_grip_env.physics.thermal.churchill_chu_h_1` for every lane (row R_H) from
    the arguments of its logarithms (rows R_CA, R_CB) and the diameter (R_D): its pieces, the
    transcendentals between them over the block (libmvec with ``vector``)."""
    _map_row(vm.Fn.log, S, R_CA, R_LR, vector)
    _map_row(vm.Fn.log, S, R_CB, R_LG, vector)
    for j0 in range(LANES):
        j = np.uint64(j0)
        S[_a(R_EK, j)], S[_a(R_EX, j)] = thermal.churchill_chu_exps_1(S[_a(R_LR, j)])
    _map_row(vm.Fn.exp, S, R_EK, R_EK, vector)
    _map_row(vm.Fn.exp, S, R_EX, R_EX, vector)
    _map_row(vm.Fn.log1p, S, R_EX, R_EX, vector)
    for j0 in range(LANES):
        j = np.uint64(j0)
        S[_a(R_EX, j)] = thermal.churchill_chu_nu_arg_1(S[_a(R_LR, j)], S[_a(R_LG, j)], S[_a(R_EX, j)])
    _map_row(vm.Fn.exp, S, R_EX, R_EX, vector)
    for j0 in range(LANES):
        j = np.uint64(j0)
        S[_a(R_H, j)] = thermal.churchill_chu_from_1(S[_a(R_EK, j)], S[_a(R_EX, j)], S[_a(R_D, j)])


@njit
def _tendon(S, r_y, fm, fo):
    """:func:`sma_grip_env.physics.tendon.tendon_1` of every lane at the link angles in rows
    r_y..r_y+2 and xi in row R_TXI, into rows R_FR..: the same solve in lock-step — each lane
    iterates :func:`~sma_grip_env.physics.tendon.tendon_iterate_1`'s pieces until its own stop,
    the lanes that stopped carry their values through the block's remaining iterations
    unchanged; the coil's law at each iteration's points by :func:`_law`."""
    c = fo.tendon_compliance_m_N
    for j0 in range(LANES):
        j = np.uint64(j0)
        q0, q1, q2 = S[_a(r_y, j)], S[_a(r_y + 1, j)], S[_a(r_y + 2, j)]
        S[_a(R_TU, j)] = fo.delta0_m - fg.excursion_1(q0, q1 - q0, q2 - q1, fm.r_m)
    _law(S, R_TU, fo)
    for j0 in range(LANES):
        j = np.uint64(j0)
        u = S[_a(R_TU, j)]
        F, kd, kx = S[_a(R_TL, j)], S[_a(R_TL + 1, j)], S[_a(R_TL + 2, j)]
        lo, hi, d, tol = td.tendon_bracket_1(u, c, F, kd)
        live = c != 0.0 and F > 0.0
        S[_a(R_TLO, j)], S[_a(R_THI, j)], S[_a(R_TD, j)], S[_a(R_TTOL, j)] = lo, hi, d, tol
        S[_a(R_TLIVE, j)] = 1.0 if live else 0.0
        S[_a(R_TACT, j)] = 1.0 if live else 0.0
        S[_a(R_TEX, j)] = 0.0
        # the rigid tendon's result, and the slack coil's (tendon_1's early returns)
        rigid = c == 0.0
        S[_a(R_FR, j)] = F if rigid else 0.0
        S[_a(R_FR + 1, j)] = -kd if rigid else 0.0
        S[_a(R_FR + 2, j)] = kx if rigid else 0.0
        S[_a(R_FR + 3, j)] = u
    if c == 0.0:
        return
    for _ in range(td.TENDON_SOLVE_MAX_ITER):
        for j0 in range(LANES):
            j = np.uint64(j0)
            S[_a(R_TP, j)] = td.tendon_point_1(S[_a(R_TD, j)], S[_a(R_TLO, j)], S[_a(R_THI, j)])
        _law(S, R_TP, fo)
        for j0 in range(LANES):  # the iteration's rest for every lane (packed) ...
            j = np.uint64(j0)
            d, lo, hi, exact, stop = td.tendon_advance_1(S[_a(R_TP, j)], S[_a(R_TLO, j)], S[_a(R_THI, j)],
                                                         S[_a(R_TU, j)], c, S[_a(R_TTOL, j)], S[_a(R_TL, j)],
                                                         S[_a(R_TL + 1, j)])
            S[_a(R_TN, j)], S[_a(R_TN + 1, j)], S[_a(R_TN + 2, j)] = d, lo, hi
            S[_a(R_TN + 3, j)], S[_a(R_TN + 4, j)] = 1.0 if exact else 0.0, 1.0 if stop else 0.0
        n_act = 0
        for j0 in range(LANES):  # ... taken by the lanes still iterating (as one loop, LLVM packs neither)
            j = np.uint64(j0)
            act = S[_a(R_TACT, j)] > 0.0
            S[_a(R_TD, j)] = S[_a(R_TN, j)] if act else S[_a(R_TD, j)]
            S[_a(R_TLO, j)] = S[_a(R_TN + 1, j)] if act else S[_a(R_TLO, j)]
            S[_a(R_THI, j)] = S[_a(R_TN + 2, j)] if act else S[_a(R_THI, j)]
            S[_a(R_TF, j)] = S[_a(R_TL, j)] if act else S[_a(R_TF, j)]
            S[_a(R_TF + 1, j)] = S[_a(R_TL + 1, j)] if act else S[_a(R_TF + 1, j)]
            S[_a(R_TF + 2, j)] = S[_a(R_TL + 2, j)] if act else S[_a(R_TF + 2, j)]
            S[_a(R_TEX, j)] = S[_a(R_TN + 3, j)] if act else S[_a(R_TEX, j)]
            go = act and not S[_a(R_TN + 4, j)] > 0.0
            S[_a(R_TACT, j)] = 1.0 if go else 0.0
            n_act += 1 if go else 0
        if n_act == 0:
            break
    _law(S, R_TD, fo)
    for j0 in range(LANES):
        j = np.uint64(j0)
        exact = S[_a(R_TEX, j)] > 0.0
        r = R_TF if exact else R_TL
        F, dF, dFx, d = td.tendon_result_1(S[_a(r, j)], S[_a(r + 1, j)], S[_a(r + 2, j)], S[_a(R_TD, j)], c)
        live = S[_a(R_TLIVE, j)] > 0.0
        S[_a(R_FR, j)] = F if live else S[_a(R_FR, j)]
        S[_a(R_FR + 1, j)] = dF if live else S[_a(R_FR + 1, j)]
        S[_a(R_FR + 2, j)] = dFx if live else S[_a(R_FR + 2, j)]
        S[_a(R_FR + 3, j)] = d if live else S[_a(R_FR + 3, j)]


@njit
def _law(S, r_d, fo):
    """:func:`sma_grip_env.physics.tendon.tendon_force_1` of every lane at the coil stretch in
    row r_d and xi in row R_TXI, into rows R_TL..R_TL+2, in three loops: the martensite table's
    segments (packed), the table's reads, the law's arithmetic (packed; LLVM packs neither loop
    with the reads inside, as it cannot rule out that they alias the stores to S)."""
    if fo.model == td.ForceLaw.two_state:
        st, sp, table = fo.table_start_m, fo.table_step_m, fo.table_N
        n = table.shape[0]
        for j0 in range(LANES):
            j = np.uint64(j0)
            S[_a(R_TJ, j)] = coil.table_segment_1(S[_a(r_d, j)], st, sp, n)
        for j0 in range(LANES):
            j = np.uint64(j0)
            k = int(S[_a(R_TJ, j)])
            S[_a(R_TT0, j)], S[_a(R_TT1, j)] = table[k], table[k + 1]
    for j0 in range(LANES):
        j = np.uint64(j0)
        S[_a(R_TL, j)], S[_a(R_TL + 1, j)], S[_a(R_TL + 2, j)] = td.tendon_force_segment_1(
            S[_a(r_d, j)], S[_a(R_TXI, j)], fo, S[_a(R_TJ, j)], S[_a(R_TT0, j)], S[_a(R_TT1, j)])


@njit_inline
def _put_solve(S, j, on, args, mL, xi_prev):
    """Lane j's solve arguments (``args`` = E, C, As, Af, Ms, Mf of
    :func:`sma_grip_env.physics.thermal.enthalpy_trapezoid_args_1`) into rows R_NE..; ``on``
    False: the lane does not solve (its rows hold a harmless problem, its result is not read)."""
    E, C, As, Af, Ms, Mf = args if on else (0.0, 1.0, 0.0, 1.0, 1.0, 0.0)
    S[_a(R_NE, j)], S[_a(R_NC, j)] = E, C
    S[_a(R_NML, j)], S[_a(R_NXP, j)] = (mL, xi_prev) if on else (0.0, 0.0)
    S[_a(R_NAS, j)], S[_a(R_NAS + 1, j)], S[_a(R_NAS + 2, j)], S[_a(R_NAS + 3, j)] = As, Af, Ms, Mf
    S[_a(R_NON, j)] = 1.0 if on else 0.0


@njit
def _enthalpy(S, Q, I, vector):
    """:func:`sma_grip_env.physics.thermal._solve_enthalpy_1` of the lanes with row R_NON set
    (arguments in rows R_NE.., result T, xi in rows R_NT, R_NX): the start for the block, the
    cosines of its two curves over it (libmvec with ``vector``); then the lanes that iterate
    (a wire inside its transformation band) copied to the front of ``Q`` and iterated there in
    lock-step, the sines and cosines of each iteration over those lanes only; a lane that stops
    returns its result at once and the lanes after it move up over it (the iterations run over
    the lanes still solving: at 1024 envs the slowest lane of a block took about twice the
    iterations of the mean, docs/benchmarks.md). The same operations per lane as the scalar solve."""
    n_band = 0
    for j0 in range(LANES):
        j = np.uint64(j0)
        As, Af, Ms, Mf = S[_a(R_NAS, j)], S[_a(R_NAS + 1, j)], S[_a(R_NAS + 2, j)], S[_a(R_NAS + 3, j)]
        T = (S[_a(R_NE, j)] - S[_a(R_NML, j)] * S[_a(R_NXP, j)]) / S[_a(R_NC, j)]
        sh, sc = kn.cosine_curve_arg_1(T, As, Af), kn.cosine_curve_arg_1(T, Mf, Ms)
        S[_a(R_NT, j)], S[_a(R_NSH, j)], S[_a(R_NSC, j)] = T, sh, sc
        S[_a(R_NPH, j)], S[_a(R_NPC, j)] = math.pi * sh, math.pi * sc
        n_band += 0 if (sh == 0.0 or sh == 1.0) and (sc == 0.0 or sc == 1.0) else 1
    if n_band > 0:  # (else no curve reads its cosine: every wire at an end of both bands)
        _map_row(vm.Fn.cos, S, R_NPH, R_NPH, vector)
        _map_row(vm.Fn.cos, S, R_NPC, R_NPC, vector)
    m = 0
    for j0 in range(LANES):
        j = np.uint64(j0)
        xp, mL = S[_a(R_NXP, j)], S[_a(R_NML, j)]
        xh = kn.cosine_curve_from_1(S[_a(R_NSH, j)], S[_a(R_NPH, j)])
        xc = kn.cosine_curve_from_1(S[_a(R_NSC, j)], S[_a(R_NPC, j)])
        x = min(max(xp, xh), xc)
        S[_a(R_NX, j)] = x
        if S[_a(R_NON, j)] > 0.0 and not (mL == 0.0 or x == xp):  # (the solve's early return)
            I[m] = j0
            k = np.uint64(m)
            for r in range(8):
                Q[_a(Q_E + r, k)] = S[_a(R_NE + r, j)]
            Q[_a(Q_T, k)], Q[_a(Q_X, k)], Q[_a(Q_XH, k)], Q[_a(Q_XC, k)] = S[_a(R_NT, j)], x, xh, xc
            Q[_a(Q_A, k)], Q[_a(Q_B, k)], Q[_a(Q_TOL, k)] = thermal.enthalpy_bracket_1(S[_a(R_NE, j)],
                                                                                     S[_a(R_NC, j)], mL)
            m += 1
    for _ in range(thermal.ENTHALPY_SOLVE_MAX_ITER):
        if m == 0:
            return
        for k0 in range(m):  # the residual and the bracket; the branch slope's argument (packed)
            k = np.uint64(k0)
            T = Q[_a(Q_T, k)]
            f, a, b, stop = thermal.enthalpy_residual_1(T, Q[_a(Q_X, k)], Q[_a(Q_E, k)], Q[_a(Q_C, k)],
                                                        Q[_a(Q_ML, k)], Q[_a(Q_A, k)], Q[_a(Q_B, k)], Q[_a(Q_TOL, k)])
            w, sl = kn.branch_slope_arg_1(T, Q[_a(Q_XP, k)], Q[_a(Q_XH, k)], Q[_a(Q_XC, k)], Q[_a(Q_AS, k)],
                                          Q[_a(Q_AF, k)], Q[_a(Q_MS, k)], Q[_a(Q_MF, k)])
            Q[_a(Q_F, k)], Q[_a(Q_A, k)], Q[_a(Q_B, k)], Q[_a(Q_STOP, k)] = f, a, b, 1.0 if stop else 0.0
            Q[_a(Q_W, k)], Q[_a(Q_SS, k)], Q[_a(Q_SN, k)] = w, sl, math.pi * sl
        # the lanes that stop return T and xi; the others move up, in order, over them (so that
        # the iteration's rest and its transcendentals run over the lanes still solving only)
        w = 0
        for k0 in range(m):
            k = np.uint64(k0)
            if Q[_a(Q_STOP, k)] > 0.0:
                j = np.uint64(I[k0])
                S[_a(R_NT, j)], S[_a(R_NX, j)] = Q[_a(Q_T, k)], Q[_a(Q_X, k)]
                continue
            if w != k0:
                kw = np.uint64(w)
                for r in range(N_Q_KEEP):
                    Q[_a(r, kw)] = Q[_a(r, k)]
                I[w] = I[k0]
            w += 1
        m = w
        if m == 0:
            return
        m4 = (m + 3) // 4 * 4  # (libmvec for every lane: the lanes up to m4 hold finite values, Q's zeros
        # or lanes moved up)
        vm.map_span(vm.Fn.sin, Q, _a(Q_SN, 0), Q, _a(Q_SN, 0), m4, vector)
        for k0 in range(m):  # the Newton step; the curves' arguments at the new T
            k = np.uint64(k0)
            slope = kn.cosine_slope_from_1(Q[_a(Q_W, k)], Q[_a(Q_SS, k)], Q[_a(Q_SN, k)])
            T = thermal.enthalpy_newton_1(Q[_a(Q_T, k)], Q[_a(Q_F, k)], Q[_a(Q_C, k)], Q[_a(Q_ML, k)], slope,
                                          Q[_a(Q_A, k)], Q[_a(Q_B, k)])
            sh, sc = kn.cosine_curve_arg_1(T, Q[_a(Q_AS, k)], Q[_a(Q_AF, k)]), kn.cosine_curve_arg_1(
                T, Q[_a(Q_MF, k)], Q[_a(Q_MS, k)])
            Q[_a(Q_T, k)], Q[_a(Q_SH, k)], Q[_a(Q_SC, k)] = T, sh, sc
            Q[_a(Q_PH, k)], Q[_a(Q_PC, k)] = math.pi * sh, math.pi * sc
        vm.map_span(vm.Fn.cos, Q, _a(Q_PH, 0), Q, _a(Q_PH, 0), m4, vector)
        vm.map_span(vm.Fn.cos, Q, _a(Q_PC, 0), Q, _a(Q_PC, 0), m4, vector)
        for k0 in range(m):  # xi and the curves at the new T
            k = np.uint64(k0)
            xh = kn.cosine_curve_from_1(Q[_a(Q_SH, k)], Q[_a(Q_PH, k)])
            xc = kn.cosine_curve_from_1(Q[_a(Q_SC, k)], Q[_a(Q_PC, k)])
            Q[_a(Q_X, k)], Q[_a(Q_XH, k)], Q[_a(Q_XC, k)] = min(max(Q[_a(Q_XP, k)], xh), xc), xh, xc
    for k0 in range(m):  # (the iterations ran out: the solve returns where it stands)
        k = np.uint64(k0)
        j = np.uint64(I[k0])
        S[_a(R_NT, j)], S[_a(R_NX, j)] = Q[_a(Q_T, k)], Q[_a(Q_X, k)]


@njit_inline
def _shift_args(S, j, real, thr, kinr, V, CC, linear):
    """Lane j's stress shifts (V's rows SA, SM) from the tendon force in rows R_FR.., whether its
    enthalpy step takes Churchill-Chu (``CC[j]``, False past the batch: ``real``) and then the
    arguments of the coefficient's logarithms at its T (rows R_CA, R_CB; 1 and the diameter 1
    where not). Selects, no branch per lane (the loop over the block was 1-4 % of the kernel)."""
    _, _, V[V_SA, j], V[V_SM, j] = sy.stress_shift_from_1(kinr, 0, sy.shifts_1(kinr, 0), (
        S[_a(R_FR, j)], S[_a(R_FR + 1, j)], S[_a(R_FR + 2, j)], S[_a(R_FR + 3, j)]))
    cc = real & (not linear) & (thr.convection == thermal.Convection.churchill_chu)
    ca, cb = thermal.churchill_chu_logs_1(V[V_T, j], thr.T_amb_K[0], thr.d_m[0])
    CC[j] = cc
    S[_a(R_CA, j)], S[_a(R_CB, j)], S[_a(R_D, j)] = (ca, cb, thr.d_m[0]) if cc else (1.0, 1.0, 1.0)


@njit_inline
def _solve_args(S, j, stage, thr, kinr, h, V, cc):
    """Lane j's enthalpy solve arguments (:func:`_put_solve`) for the predictor (``stage`` 0: P and
    G at the sub-step's start, G kept as G0) or the corrector (1: at the predictor's midpoint),
    P and G kept in V's rows PM, GM (the rows of :func:`_lanes`). Selects, no branch per lane: with
    the parameter set read outside the loop the kernel ran 2-4 % faster than with its reads and
    branches per lane (docs/benchmarks.md "Lanes, sixth step")."""
    T, CUR, SA, SM, XP, TM = V[V_T, j], V[V_CUR, j], V[V_SA, j], V[V_SM, j], V[V_XP, j], V[V_TM, j]
    xa = S[_a(R_XA, j)]
    first = stage == 0
    G = thermal.conductance_from_1(thr, 0, T if first else TM, S[_a(R_H, j)])
    P = CUR * CUR * thermal.resistance_1(thr, 0, xa if first else 0.5 * (xa + XP))
    V[V_G0, j] = G if first else V[V_G0, j]
    V[V_PM, j], V[V_GM, j] = P, G
    _put_solve(S, j, cc, thermal.enthalpy_trapezoid_args_1(thr, kinr, 0, T, xa, h, SA, SM, P, G), thr.latent_heat_J[0],
               xa)


@njit
def _stage1(S, h, gh, fm, coriolis, relax, eyring):
    """Pass 3: ROS2's first stage of every lane (:func:`sma_grip_env.system.finger_step_into`'s
    operations on values): k1 = W^-1 (f + g h f_t), g h f_t and the second stage's point."""
    for j0 in range(LANES):
        j = np.uint64(j0)
        y, pt = _point_lane(S, R_Y, j, fm, eyring)
        f = dyn.rhs_t(y, pt, fm, coriolis, relax)
        a0, a1, a2 = dyn.dfdt_t(pt, S[_a(R_XA, j)], S[_a(R_XB, j)], h, fm)
        F = dyn.finger_w_factor(dyn._jac_blocks(pt, fm, relax), gh)
        ft, k1 = ros2_stage1_t(f, (0.0, 0.0, 0.0, a0, a1, a2, 0.0, 0.0, 0.0), gh)
        k1 = dyn.finger_w_solve_t(F, k1)
        _put9(S, R_K1, j, k1)
        S[_a(R_FT, j)], S[_a(R_FT + 1, j)], S[_a(R_FT + 2, j)] = ft[3], ft[4], ft[5]
        _put9(S, R_YS, j, ros2_point_t(y, h, k1))
        _put_factor(S, j, F)


@njit
def _stage2(S, h, fm, coriolis, relax, eyring):
    """Pass 5: ROS2's second stage and update of every lane, y advanced in its rows."""
    for j0 in range(LANES):
        j = np.uint64(j0)
        ys, pt = _point_lane(S, R_YS, j, fm, eyring)
        k1 = _get9(S, R_K1, j)
        # g h f_t is 0 outside the accelerations (0 * g h, as the scalar stage computes it)
        k2 = ros2_k2_t(dyn.rhs_t(ys, pt, fm, coriolis, relax), k1,
                       (0.0, 0.0, 0.0, S[_a(R_FT, j)], S[_a(R_FT + 1, j)], S[_a(R_FT + 2, j)], 0.0, 0.0, 0.0))
        k2 = dyn.finger_w_solve_t(_factor(S, j, relax), k2)
        _put9(S, R_Y, j, ros2_update_t(_get9(S, R_Y, j), h, k1, k2))


@njit
def _lanes(lo, hi, Pe, X, XI, obs, fm, fo, tkk, stp, vector):
    """Envs ``lo``..``hi - 1`` (at most :data:`LANES`) of :func:`env_step_lanes` (lanes_apply(stp)
    holds); lanes past ``hi - lo`` compute copies of the first env and are discarded."""
    n = hi - lo
    X, XI, obs = borrowed(X), borrowed(XI), borrowed(obs)  # (the caller holds the arrays)
    relax = stp.relaxation
    ny = 9 if relax else 6
    eyring = relax and fm.relax_flow_angle_rad > 0.0
    h = tkk.dt_s / stp.n_substeps
    gh = ROS2_GAMMA * h
    per_env = Pe.shape[1] > 1
    thr0, kin0 = _env_params(Pe, 0)  # (the parameters of every env where not per_env)
    S = np.zeros(N_ROWS * LANES)
    Q = np.zeros(N_Q * LANES)
    I = np.empty(LANES, dtype=np.int64)
    # the per-env values, rows of one array (one allocation): T at the sub-step, at the step's
    # start, the excursion there, the current, the Joule heat; the stress shifts; the enthalpy
    # step's G at its start, xi of its predictor, T, P and G at its midpoint; the decision's
    # current, reward, shaping payback, cost and the force after its last step; the state
    # saved for a split sub-step
    V = np.zeros((26, LANES))  # (LANES columns: a loop over the block reads every lane's)
    T, T0, EX0, CUR, J, SA, SM, G0, XP, TM, PM, GM = V[V_T], V[1], V[2], V[V_CUR], V[4], V[V_SA], V[V_SM], V[V_G0], \
        V[V_XP], V[V_TM], V[V_PM], V[V_GM]
    CUR0, reward, payback, cost, Fend = V[12], V[13], V[14], V[15], V[16]
    SAVE = V[17:]
    B = np.zeros((5, LANES), dtype=np.bool_)  # flags: split, Churchill-Chu, live, cycle done, truncated
    split, CC, live, cycle_done, truncated = B[0], B[1], B[2], B[3], B[4]
    live[:] = True  # still inside its env step (action_repeat physics steps)
    ysplit = np.empty(ny)
    work = np.empty((4, ny))
    for j in range(LANES):
        x = X[lo + (j if j < n else 0)]
        for r in range(ny):
            S[_a(R_Y + r, j)] = x[X_Q + r]
        S[_a(R_XA, j)] = x[X_XI]
    for j in range(n):
        x = X[lo + j]
        T[j] = x[X_T]
        CUR0[j] = tk.current_1(x[X_ACTION], tkk)
    status = OK
    for rep in range(stp.action_repeat):
        # (one physics step of dt_s for every env still in its step; kernel._env_step_one's loop)
        for j in range(n):
            if not live[j]:  # (its step ended: its rows keep their last physics step's values)
                continue
            x = X[lo + j]
            T0[j] = x[X_T]
            EX0[j] = _excursion(x, fm.r_m)
            J[j] = 0.0
            CUR[j] = 0.0 if stp.release_interlock and not tk.grip_command_1(XI[lo + j, tk.I_PHASE]) else CUR0[j]
        for k in range(stp.n_substeps):
            # 1. per env: the stress shift's tendon force (ROS2's first stage's), the thermal sub-step
            # (the Churchill-Chu coefficients of the enthalpy step over the block)
            for j in range(LANES):
                S[_a(R_TXI, j)] = S[_a(R_XA, j)]
            _tendon(S, R_Y, fm, fo)  # at (y, xa): the stress shift's force and ROS2's first stage's
            if per_env:  # the stress shifts; the Churchill-Chu logarithms' arguments at T
                for j0 in range(LANES):
                    thr, kinr = _env_params(Pe, lo + (j0 if j0 < n else 0))
                    _shift_args(S, np.uint64(j0), j0 < n, thr, kinr, V, CC, stp.linear_thermal)
            else:
                for j0 in range(LANES):
                    _shift_args(S, np.uint64(j0), j0 < n, thr0, kin0, V, CC, stp.linear_thermal)
            _churchill_chu(S, vector)
            for stage in range(2):  # the enthalpy step's predictor (P and G at its start), then its corrector
                if per_env:  # (at the midpoint): the solve's arguments for every lane (the lanes past n,
                    for j0 in range(LANES):  # and the other thermal laws', are not read)
                        thr, kinr = _env_params(Pe, lo + (j0 if j0 < n else 0))
                        _solve_args(S, np.uint64(j0), stage, thr, kinr, h, V, CC[j0])
                else:  # (one set: its modes and values read outside the loop, not per lane)
                    for j0 in range(LANES):
                        _solve_args(S, np.uint64(j0), stage, thr0, kin0, h, V, CC[j0])
                _enthalpy(S, Q, I, vector)
                if stage == 0:
                    for j in range(n):  # the predictor's T and xi; the Churchill-Chu coefficient at its midpoint
                        if CC[j]:
                            thr, kinr = _env_params(Pe, lo + j if per_env else 0)
                            XP[j] = S[_a(R_NX, j)]
                            TM[j] = 0.5 * (T[j] + S[_a(R_NT, j)])
                            S[_a(R_CA, j)], S[_a(R_CB, j)] = thermal.churchill_chu_logs_1(TM[j], thr.T_amb_K[0],
                                                                                          thr.d_m[0])
                    _churchill_chu(S, vector)
            any_split = False
            for j in range(n):  # the corrector's step (else the scalar sub-step)
                thr, kinr = _env_params(Pe, lo + j if per_env else 0)
                xa = S[_a(R_XA, j)]
                i = CUR[j]
                if CC[j]:
                    T1, x1, dJ, _, _, Gm = thermal.enthalpy_corrector_from_1(thr, 0, T[j], xa, h, PM[j], GM[j], G0[j],
                                                                             S[_a(R_NT, j)], S[_a(R_NX, j)])
                    if not (0.5 * h * Gm <= thr.heat_capacity_J_K[0]):  # enthalpy_step_1 splits this step
                        T1, x1, dJ, _, _ = thermal.enthalpy_step_1(thr, kinr, 0, T[j], xa, i, h, SA[j], SM[j])
                else:
                    T1, x1, dJ, _, _ = thermal.substep_1(thr, kinr, 0, T[j], xa, i, h, SA[j], SM[j], stp.linear_thermal)
                J[j] += dJ
                T[j] = T1
                S[_a(R_XB, j)] = x1
                split[j] = not (abs(x1 - xa) <= sy.XI_SPLIT)
                if split[j]:
                    any_split = True
                    for r in range(9):
                        SAVE[r, j] = S[_a(R_Y + r, j)]
            for j in range(n, LANES):
                S[_a(R_XB, j)] = S[_a(R_XA, j)]
            # 2.-3. ROS2's first stage
            _transcendentals(S, R_Y, fm, eyring, vector)
            _stage1(S, h, gh, fm, stp.coriolis, relax, eyring)
            # 4. the tendon force at the second stage's point (t + h: xi as finger_rhs_into computes it)
            t, ta = k * h, k * h
            for j in range(LANES):
                xa, xb = S[_a(R_XA, j)], S[_a(R_XB, j)]
                S[_a(R_TXI, j)] = xa + ((t + h) - ta) / h * (xb - xa)
            _tendon(S, R_YS, fm, fo)
            _transcendentals(S, R_YS, fm, eyring, vector)
            # 5. the second stage and update
            _stage2(S, h, fm, stp.coriolis, relax, eyring)
            if any_split:  # the scalar kernel's split steps, from the saved state
                for j in range(n):
                    if split[j]:
                        for r in range(ny):
                            ysplit[r] = SAVE[r, j]
                        sy.finger_substep_1(stp.integrator, k, h, ysplit, S[_a(R_XA, j)], S[_a(R_XB, j)], fm, fo,
                                           stp.coriolis, relax, work, False, (0.0, 0.0, 0.0, 0.0))
                        for r in range(ny):
                            S[_a(R_Y + r, j)] = ysplit[r]
            for j in range(LANES):
                S[_a(R_XA, j)] = S[_a(R_XB, j)]
        for j in range(LANES):
            S[_a(R_TXI, j)] = S[_a(R_XA, j)]
        _tendon(S, R_Y, fm, fo)  # the force after the step (after_physics_1's)
        any_live = False
        for j in range(n):
            if not live[j]:
                continue
            e = lo + j
            x = X[e]
            bi = XI[e]
            o = x[X_OUT:]
            for r in range(ny):
                x[X_Q + r] = S[_a(R_Y + r, j)]
            put_physics_1(x, T[j], S[_a(R_XA, j)], relax)
            finite, ex, F = after_physics_from_1(x, bi, T0[j], EX0[j], T[j], _excursion(x, fm.r_m), S[_a(R_FR, j)],
                                                 J[j], tkk, o)
            Fend[j] = F
            if not finite:
                status = NON_FINITE
            reward[j] += o[tk.O_REWARD]
            cost[j] += o[tk.O_COST]
            cycle_done[j] = cycle_done[j] or o[tk.O_CYCLE_DONE] > 0.5
            terminated, truncated[j] = ends_1(bi, o, tkk)
            if terminated or truncated[j] or not finite:
                live[j] = False
            else:
                any_live = True
                if rep < stp.action_repeat - 1 and tkk.reward_shaping_gamma != 1.0:
                    # the inner step's phi is paid at gamma = 1: shaping telescopes over the decision
                    payback[j] += (1.0 - tkk.reward_shaping_gamma) * tk.potential_1(bi[tk.I_PHASE], bi[tk.I_CYCLE],
                                                                                    ex, x[X_T], tkk)
        if not any_live:
            break
    for j in range(n):
        e = lo + j
        x = X[e]
        bi = XI[e]
        o = x[X_OUT:]
        if stp.action_repeat > 1:
            x[X_BOOK + tk.B_EP_RETURN] += payback[j]
            o[tk.O_REWARD] = reward[j] + payback[j]
            o[tk.O_COST] = cost[j]
            o[tk.O_CYCLE_DONE] = 1.0 if cycle_done[j] else 0.0
        finish_1(x, bi, o, obs[e], truncated[j], CUR[j], x[X_T], x[X_XI], Fend[j], fm, tkk, stp)
    return status


@njit
def _block(P, Pe, X, XI, obs, lo, hi, vector):
    """Envs lo..hi-1 of the batch: the lanes, or the scalar env step where they do not apply."""
    fm, fo, tkk, stp = _shared_params(borrowed(P))  # (borrowed: the force table, a view of P, counts no references)
    if lanes_apply(stp):
        return _lanes(lo, hi, Pe, X, XI, obs, fm, fo, tkk, stp, vector)
    status = OK
    for e in range(lo, hi):
        if _env_step_one(e, Pe, X, XI, obs, fm, fo, tkk, stp) != OK:
            status = NON_FINITE
    return status


@njit
def env_step_lanes(P, Pe, X, XI, obs, vector):
    """:func:`sma_grip_env.envs.kernel.env_step` with the envs as lanes (the module docstring),
    in blocks of :data:`LANES` envs: the same arguments and status codes; ``vector`` takes
    libmvec's transcendentals (where :data:`~sma_grip_env.physics.vecmath.AVAILABLE`)."""
    block = LANES
    if not _actions_finite(X):
        return BAD_ACTION
    B = X.shape[0]
    status = OK
    for lo in range(0, B, block):
        if _block(P, Pe, X, XI, obs, lo, min(lo + block, B), vector) != OK:
            status = NON_FINITE
    return status


@njit_parallel
def env_step_lanes_parallel(P, Pe, X, XI, obs, vector):
    """:func:`env_step_lanes` with its blocks spread over numba's threads (independent envs:
    the same results)."""
    block = LANES
    if not _actions_finite(X):
        return BAD_ACTION
    B = X.shape[0]
    n_blocks = (B + block - 1) // block
    n_bad = 0
    for b in prange(n_blocks):
        if _block(P, Pe, X, XI, obs, b * block, min((b + 1) * block, B), vector) != OK:
            n_bad += 1
    return NON_FINITE if n_bad > 0 else OK
