"""Does the finger's block-elimination W solve vectorize across envs? (issue 16, lane experiment 2)

Usage: ``.venv/bin/python scripts/bench_lanes_w.py [--envs 1024] [--block 256] [--rounds 7]``

Since issue 16's second step the ROS2 finger sub-step solves W = I - gamma h J by block
elimination to 3x3 (``physics.dynamics.finger_w_factor`` / ``finger_w_solve``, docs/model.md
§5.3): 18 % of the counted flops of an env-step (``scripts/count_flops.py``). Here the factor
and its two solves run **across envs without rewriting them**: the Jacobian blocks and the
right-hand sides are held as structure of arrays (``M[entry, env]``, contiguous over envs),
and a loop over a block of envs reads each lane's entries into tuples, calls the *same*
compiled leaves (``finger_w_factor`` and ``finger_w_solve_t``, the value form of
``finger_w_solve``; inlined) and stores the lane's solution. Each lane does the scalar code's
operations in its order: checked bit for bit against the leaves run env after env.

What LLVM's loop vectorizer needed to run the lanes in AVX2 registers (numba's assembly is
checked for packed ``ymm`` ``vmulpd`` / ``vaddpd`` / ``vsubpd`` / ``vdivpd``):

* ``error_model="numpy"`` (the package's ``njit``): with numba's default a division carries a
  ZeroDivisionError branch, an early exit the vectorizer refuses;
* a provably non-negative lane index (``np.uint64``): with a signed index numba adds the
  negative-index wraparound select, and ``range(lo, hi)`` loops stay scalar;
* no loops over tuples in the body (an index into a tuple is a ``switch``);
* LLVM's runtime alias checks allowed: the lane loop reads six arrays and writes two, more
  pairs than the default thresholds admit ("too many memory checks needed"), so this script
  raises ``-runtime-memory-check-threshold`` and ``-vectorize-memory-check-threshold`` (process-
  wide LLVM options, set before anything compiles);
* blocks of a few hundred lanes (the checks run once per block).

Timed in the same run, paired rounds (best, and the median of the per-round speedups): the
scalar leaves env after env (as the kernel runs them) against the lane loop, factor + two
solves per env, on random finger states of the default preset (relaxation on). Prints a JSON
summary; exit status 1 if the lanes are not bit-identical.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import llvmlite.binding as llvm
import numpy as np

# before numba compiles anything: the lane loop needs more runtime alias checks than LLVM's defaults
llvm.set_option("", "--runtime-memory-check-threshold=256")
llvm.set_option("", "--vectorize-memory-check-threshold=1024")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numba  # noqa: E402

# the package's error model (``physics._jit``), not cached: the assembly checked is this process's
njit = numba.njit(cache=False, nogil=True, error_model="numpy")


from sma_grip_env import system as S  # noqa: E402
from sma_grip_env.params import PRESETS  # noqa: E402
from sma_grip_env.physics.dynamics import _jac_blocks, _point_1, finger_w_factor, finger_w_solve, \
    finger_w_solve_t  # noqa: E402
from sma_grip_env.physics.finger import scalar_model  # noqa: E402

S_GH = 0.3 * 0.005 * 1.7071067811865475  # gamma h of a 5 ms ROS2 sub-step


@njit
def _blocks_soa(Y, XI, fm, fo):
    """The Jacobian blocks of every env (``_jac_blocks`` at each state) as structure of arrays:
    M, Kq, Bd (9, B) and g (3, B); Kr is the finger's (shared)."""
    B = Y.shape[0]
    M, Kq, Bd, g = np.empty((9, B)), np.empty((9, B)), np.empty((9, B)), np.empty((3, B))
    Kr = (0.0, 0.0, 0.0)
    for e in range(B):
        pt = _point_1(0.0, Y[e], XI[e], XI[e], 0.0, 0.005, fm, fo, True)
        m, kq, bd, kr, gg, _ = _jac_blocks(pt, fm, True)
        for j in range(9):
            M[j, e], Kq[j, e], Bd[j, e] = m[j], kq[j], bd[j]
        for j in range(3):
            g[j, e] = gg[j]
        Kr = kr
    return M, Kq, Bd, Kr, g


@njit
def scalar_envs(M, Kq, Bd, Kr, g, s, X1, X2):
    """The kernel's way: env after env, factor then two solves in place (rows of X1, X2)."""
    for e in range(M.shape[1]):
        blocks = ((M[0, e], M[1, e], M[2, e], M[3, e], M[4, e], M[5, e], M[6, e], M[7, e], M[8, e]),
                  (Kq[0, e], Kq[1, e], Kq[2, e], Kq[3, e], Kq[4, e], Kq[5, e], Kq[6, e], Kq[7, e], Kq[8, e]),
                  (Bd[0, e], Bd[1, e], Bd[2, e], Bd[3, e], Bd[4, e], Bd[5, e], Bd[6, e], Bd[7, e], Bd[8, e]),
                  Kr, (g[0, e], g[1, e], g[2, e]), True)
        F = finger_w_factor(blocks, s)
        finger_w_solve(F, X1[e])
        finger_w_solve(F, X2[e])


@njit
def _lane_block(M, Kq, Bd, Kr, g, s, X1, X2, lo, hi):
    """Lanes lo..hi-1: the same leaves on each lane's entries, right-hand sides as (9, B) SoA."""
    for e0 in range(lo, hi):
        e = np.uint64(e0)  # provably non-negative: no wraparound select, so the loop vectorizes
        blocks = ((M[0, e], M[1, e], M[2, e], M[3, e], M[4, e], M[5, e], M[6, e], M[7, e], M[8, e]),
                  (Kq[0, e], Kq[1, e], Kq[2, e], Kq[3, e], Kq[4, e], Kq[5, e], Kq[6, e], Kq[7, e], Kq[8, e]),
                  (Bd[0, e], Bd[1, e], Bd[2, e], Bd[3, e], Bd[4, e], Bd[5, e], Bd[6, e], Bd[7, e], Bd[8, e]),
                  Kr, (g[0, e], g[1, e], g[2, e]), True)
        F = finger_w_factor(blocks, s)
        x = finger_w_solve_t(F, (X1[0, e], X1[1, e], X1[2, e], X1[3, e], X1[4, e], X1[5, e], X1[6, e], X1[7, e],
                                 X1[8, e]))
        X1[0, e], X1[1, e], X1[2, e], X1[3, e], X1[4, e], X1[5, e], X1[6, e], X1[7, e], X1[8, e] = x
        z = finger_w_solve_t(F, (X2[0, e], X2[1, e], X2[2, e], X2[3, e], X2[4, e], X2[5, e], X2[6, e], X2[7, e],
                                 X2[8, e]))
        X2[0, e], X2[1, e], X2[2, e], X2[3, e], X2[4, e], X2[5, e], X2[6, e], X2[7, e], X2[8, e] = z


@njit
def lanes(M, Kq, Bd, Kr, g, s, X1, X2, block):
    B = M.shape[1]
    for lo in range(0, B, block):
        _lane_block(M, Kq, Bd, Kr, g, s, X1, X2, lo, min(lo + block, B))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=1024)
    p.add_argument("--block", type=int, default=256)
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--reps", type=int, default=200, help="factor + solves per env and timed pass")
    a = p.parse_args(argv)
    model = S.build_model(PRESETS["default"].params)
    fm, fo = scalar_model(model.finger), model.force
    rng = np.random.default_rng(3)
    B = a.envs
    thc = np.asarray(model.finger.contact_angle_rad)
    theta = np.where(rng.random((B, 1)) < 0.5, rng.uniform(0.0, 1.2, (B, 3)), thc + rng.uniform(-0.02, 0.08, (B, 3)))
    Y = np.concatenate([np.cumsum(theta, axis=1), rng.uniform(-5, 5, (B, 3)), theta - rng.uniform(-0.3, 0.3, (B, 3))],
                       axis=1)
    M, Kq, Bd, Kr, g = _blocks_soa(np.ascontiguousarray(Y), rng.uniform(0, 1, B), fm, fo)
    R1, R2 = rng.normal(size=(B, 9)), rng.normal(size=(B, 9))
    # bit for bit: the lane loop against the scalar leaves
    S1, S2 = R1.copy(), R2.copy()
    scalar_envs(M, Kq, Bd, Kr, g, S_GH, S1, S2)
    L1, L2 = np.ascontiguousarray(R1.T), np.ascontiguousarray(R2.T)
    lanes(M, Kq, Bd, Kr, g, S_GH, L1, L2, a.block)
    identical = bool(np.array_equal(S1, L1.T) and np.array_equal(S2, L2.T))

    def t_scalar():
        X1, X2 = R1.copy(), R2.copy()
        t0 = time.perf_counter()
        for _ in range(a.reps):
            scalar_envs(M, Kq, Bd, Kr, g, S_GH, X1, X2)
        return (time.perf_counter() - t0) / (a.reps * B) * 1e6

    def t_lanes():
        X1, X2 = np.ascontiguousarray(R1.T), np.ascontiguousarray(R2.T)
        t0 = time.perf_counter()
        for _ in range(a.reps):
            lanes(M, Kq, Bd, Kr, g, S_GH, X1, X2, a.block)
        return (time.perf_counter() - t0) / (a.reps * B) * 1e6

    ts, tl = [], []
    for _ in range(a.rounds):
        ts.append(t_scalar())
        tl.append(t_lanes())
    ts, tl = np.array(ts), np.array(tl)
    asm = "\n".join(_lane_block.inspect_asm().values())
    packed = {op: len(re.findall(rf"\b{op}\w*\b[^\n]*ymm", asm)) for op in ("vmulpd", "vaddpd", "vsubpd", "vdivpd",
                                                                              "vfmadd", "vfmsub", "vfnmadd")}
    scalar_ops = {op: len(re.findall(rf"\b{op}\b", asm)) for op in ("vmulsd", "vaddsd", "vsubsd", "vdivsd")}
    print(json.dumps({"envs": B, "block": a.block, "rounds": a.rounds, "bit_identical_to_scalar_leaves": identical,
                      "scalar_us_per_env_best": float(ts.min()), "lanes_us_per_env_best": float(tl.min()),
                      "speedup_median_of_rounds": float(np.median(ts / tl)),
                      "packed_ymm_instructions_in_lane_code": packed,
                      "scalar_sd_instructions_in_lane_code": scalar_ops}, indent=2))
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
