"""Does the kernel's linear algebra vectorize across envs? A measured first piece of issue 16.

Usage: ``.venv/bin/python scripts/bench_lanes.py [--envs 1024] [--rounds 7]``

The ROS2 finger sub-step factors W = I - gamma h J (9x9, partial pivoting) and solves two
right-hand sides with it (``integrators.fixed_step._lu_factor_inplace`` /
``_lu_solve_inplace``): 29 % of the counted flops of an env-step (``scripts/count_flops.py``).
Here the same elimination runs **across envs**: structure of arrays, ``M[row, col, env]``,
the innermost loop over a block of envs, every lane doing the scalar code's operations in
the scalar code's order; where lanes branch differently (the pivot row, the zero
multipliers the scalar factor skips) the lane form computes both and selects, so a lane's
numbers are those of the scalar code (checked bit for bit here, on matrices that pivot
differently in every lane).

Timed in the same run, paired rounds (best and median): the scalar routines one env after
another (as the vector env's kernel runs them) against the lane form on the same matrices,
factor + two solves per env. The compiled lane loop is checked for packed AVX2 instructions
(``vmulpd``/``vsubpd``/``vdivpd``/``vblendvpd`` on ``ymm`` registers) in numba's assembly.

Prints a JSON summary.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from numba import njit  # noqa: E402

from sma_grip_env.integrators.fixed_step import _lu_factor_inplace, _lu_solve_inplace  # noqa: E402

LANES = 64  # envs per block (--lanes): LLVM's loop vectorizer runs its packed body only for trip
            # counts of at least vector width x interleave (4 doubles x up to 4), so blocks of 8 envs
            # stay in its scalar remainder loop


@njit(cache=False, nogil=True, error_model="numpy")
def scalar_many(W, B1, B2):
    """The kernel's routines, env after env: factor W[e], solve B1[e] and B2[e] in place."""
    for e in range(W.shape[0]):
        LU, piv = _lu_factor_inplace(W[e])
        _lu_solve_inplace(LU, piv, B1[e])
        _lu_solve_inplace(LU, piv, B2[e])


@njit(cache=False, nogil=True, error_model="numpy")
def _lanes_block(M, x1, x2, piv, big, inv, fac):
    """Factor M (n, n, L) and solve x1, x2 (n, L) in place, lane by lane the scalar code's
    arithmetic (see the module docstring); piv (n, L) int64, big/inv/fac (L,) scratch."""
    n = M.shape[0]
    L = M.shape[2]
    for c in range(n):
        for l in range(L):
            big[l] = abs(M[c, c, l])
            piv[c, l] = c
        for r in range(c + 1, n):
            for l in range(L):
                v = abs(M[r, c, l])
                take = v > big[l]
                big[l] = v if take else big[l]
                piv[c, l] = r if take else piv[c, l]
        for r in range(c + 1, n):   # the row swap as selects: row r trades with row c where piv == r
            anyr = False
            for l in range(L):
                anyr = anyr or piv[c, l] == r
            if not anyr:
                continue
            for k in range(c, n):
                for l in range(L):
                    sel = piv[c, l] == r
                    a = M[c, k, l]
                    b = M[r, k, l]
                    M[c, k, l] = b if sel else a
                    M[r, k, l] = a if sel else b
        for l in range(L):
            inv[l] = 1.0 / M[c, c, l]
        for r in range(c + 1, n):
            for l in range(L):
                fac[l] = M[r, c, l] * inv[l]
                M[r, c, l] = fac[l]
            nz = False
            for l in range(L):
                nz = nz or fac[l] != 0.0
            if not nz:   # no lane has a multiplier: every lane skips, as the scalar code does
                continue
            for k in range(c + 1, n):
                for l in range(L):
                    new = M[r, k, l] - fac[l] * M[c, k, l]
                    M[r, k, l] = new if fac[l] != 0.0 else M[r, k, l]   # the scalar code skips fac == 0
    for x in (x1, x2):
        for c in range(n):
            for r in range(c + 1, n):
                anyr = False
                for l in range(L):
                    anyr = anyr or piv[c, l] == r
                if not anyr:
                    continue
                for l in range(L):
                    sel = piv[c, l] == r
                    a = x[c, l]
                    b = x[r, l]
                    x[c, l] = b if sel else a
                    x[r, l] = a if sel else b
            for r in range(c + 1, n):
                for l in range(L):
                    x[r, l] -= M[r, c, l] * x[c, l]
        for c in range(n - 1, -1, -1):
            for l in range(L):
                fac[l] = x[c, l]
            for k in range(c + 1, n):
                for l in range(L):
                    fac[l] -= M[c, k, l] * x[k, l]
            for l in range(L):
                x[c, l] = fac[l] / M[c, c, l]


@njit(cache=False, nogil=True, error_model="numpy")
def lanes_many(Ms, X1, X2):
    """Every block of L envs: Ms (blocks, n, n, L), X1/X2 (blocks, n, L)."""
    n = Ms.shape[1]
    L = Ms.shape[3]
    piv = np.empty((n, L), dtype=np.int64)
    big = np.empty(L)
    inv = np.empty(L)
    fac = np.empty(L)
    for b in range(Ms.shape[0]):
        _lanes_block(Ms[b], X1[b], X2[b], piv, big, inv, fac)


def to_lanes(A, lanes):
    """(E, ...) -> (E / lanes, ..., lanes), lane last."""
    E = A.shape[0]
    return np.ascontiguousarray(np.moveaxis(A.reshape(E // lanes, lanes, *A.shape[1:]), 1, -1))


def from_lanes(A):
    return np.moveaxis(A, -1, 1).reshape(-1, *A.shape[1:-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--case", choices=("pivoting", "dominant"), default="pivoting",
                    help="pivoting: the pivot rows differ lane by lane (the selects run); dominant: "
                         "diagonally dominant W, no lane pivots (the swaps are skipped)")
    ap.add_argument("--lanes", type=int, default=LANES, help=f"envs per block (default {LANES})")
    args = ap.parse_args(argv)
    lanes = args.lanes
    if lanes < 1 or args.envs < lanes or args.envs % lanes:
        ap.error(f"--envs must be a positive multiple of --lanes ({lanes})")
    if args.rounds < 1:
        ap.error("--rounds must be >= 1")
    rng = np.random.default_rng(0)
    E, n = args.envs, 9
    # W-like matrices: identity minus a random stiff part, scaled per env so the pivot rows differ
    W = np.eye(n) - rng.standard_normal((E, n, n)) * rng.uniform(0.1, 10.0, (E, 1, 1))
    if args.case == "dominant":
        W += np.eye(n) * (np.abs(W).sum(axis=2, keepdims=True) + 1.0)
    W[::7, 3, :] = 0.0   # zero multipliers in some envs (the skipped branch)
    W[::7, 3, 3] = 1.0
    B1, B2 = rng.standard_normal((E, n)), rng.standard_normal((E, n))

    def run_scalar():
        w, b1, b2 = W.copy(), B1.copy(), B2.copy()
        t = time.perf_counter()
        scalar_many(w, b1, b2)
        return time.perf_counter() - t, w, b1, b2

    def run_lanes():
        w, b1, b2 = to_lanes(W, lanes), to_lanes(B1, lanes), to_lanes(B2, lanes)
        t = time.perf_counter()
        lanes_many(w, b1, b2)
        return time.perf_counter() - t, from_lanes(w), from_lanes(b1), from_lanes(b2)

    run_scalar(), run_lanes()   # compile
    ts, tl = [], []
    for _ in range(args.rounds):
        a = run_scalar()
        b = run_lanes()
        ts.append(a[0])
        tl.append(b[0])
    same = all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a[1:], b[1:]))
    ratios = np.array(ts) / np.array(tl)
    asm = "\n".join([*lanes_many.inspect_asm().values(), *_lanes_block.inspect_asm().values()])
    packed = {op: len(re.findall(rf"\b{op}\b[^\n]*ymm", asm)) for op in ("vmulpd", "vsubpd", "vdivpd", "vblendvpd",
                                                                         "vandpd", "vcmpltpd", "vcmpnlepd", "vmovupd")}
    scalar_ops = {op: len(re.findall(rf"\b{op}\b", asm)) for op in ("vmulsd", "vsubsd", "vdivsd")}
    out = {"case": args.case, "envs": E, "lanes": lanes, "rounds": args.rounds, "bit_identical": bool(same),
           "scalar_us_per_env_best": 1e6 * min(ts) / E, "lanes_us_per_env_best": 1e6 * min(tl) / E,
           "speedup_median_of_rounds": float(np.median(ratios)), "speedup_min": float(ratios.min()),
           "speedup_max": float(ratios.max()),
           "packed_ymm_instructions_in_lane_code": packed, "scalar_sd_instructions_in_lane_code": scalar_ops}
    print(json.dumps(out, indent=2))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
