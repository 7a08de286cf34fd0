"""Can the kernel's transcendentals vectorize? A measured probe for issue 16's 1e-12 route.

Usage: ``.venv/bin/python scripts/bench_vector_cos.py [--n 1000000] [--rounds 5]``

The kernel's cos, sin, cosh, sinh and ``**`` are glibc's scalar functions (~3 µs of an
env-step: ``scripts/count_flops.py``), and numba vectorizes math calls only through Intel's
SVML, which PyPI's llvmlite lacks. Here a cosine written in the kernel's own language — the
Cephes algorithm (Moshier): reduction by pi/4 in three parts, the octant by integer
arithmetic, both polynomials evaluated and one selected, so every lane runs the same
instructions — is compiled by numba in a loop over an array, and checked:

* accuracy against ``math.cos`` (glibc) over the finger's angle range and beyond: the largest
  difference in units of the last place (ulp) and in relative terms, and the share of
  arguments where the two agree bit for bit;
* speed: ns per value of that loop against the same loop calling ``math.cos`` (best of the
  rounds), and whether the loop compiled to packed AVX2 (``ymm``) arithmetic.

Prints a JSON summary.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time

import numpy as np
from numba import njit

# Cephes (Moshier) sin.c / cos: pi/4 in three parts and the two minimax polynomials
FOPI = 1.27323954473516268615           # 4 / pi
DP1, DP2, DP3 = 7.85398125648498535156e-1, 3.77489470793079817668e-8, 2.69515142907905952645e-15
S0, S1, S2, S3, S4, S5 = (1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6,
                          -1.98412698295895385996e-4, 8.33333333332211858878e-3, -1.66666666666666307295e-1)
C0, C1, C2, C3, C4, C5 = (-1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7,
                          2.48015872888517045348e-5, -1.38888888888730564116e-3, 4.16666666666665929218e-2)


@njit(inline="always", error_model="numpy")
def cephes_cos_1(x):
    """cos x for |x| < 2^30, branch-free: the octant's polynomial selected, its sign applied."""
    a = abs(x)
    j = np.int64(a * FOPI)
    j += j & 1
    y = float(j)
    j = j & 7
    s = 1.0
    if j > 3:
        j -= 4
        s = -s
    if j > 1:
        s = -s
    z = ((a - y * DP1) - y * DP2) - y * DP3
    zz = z * z
    ps = z + z * zz * (((((S0 * zz + S1) * zz + S2) * zz + S3) * zz + S4) * zz + S5)
    pc = 1.0 - 0.5 * zz + zz * zz * (((((C0 * zz + C1) * zz + C2) * zz + C3) * zz + C4) * zz + C5)
    r = ps if (j == 1 or j == 2) else pc
    return s * r


@njit(error_model="numpy")
def loop_cephes(x, out):
    for k in range(x.shape[0]):
        out[k] = cephes_cos_1(x[k])


@njit(error_model="numpy")
def loop_libm(x, out):
    for k in range(x.shape[0]):
        out[k] = math.cos(x[k])


def _ulp_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| in ulps of b (float64)."""
    return np.abs(a - b) / np.spacing(np.abs(b))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    if args.n < 1 or args.rounds < 1:
        ap.error("--n and --rounds must be >= 1")
    rng = np.random.default_rng(0)
    out = {}
    for name, lo, hi in (("finger angles [-3.2, 3.2]", -3.2, 3.2), ("[-100, 100]", -100.0, 100.0)):
        x = rng.uniform(lo, hi, args.n)
        got, want = np.empty_like(x), np.empty_like(x)
        loop_cephes(x, got)
        loop_libm(x, want)
        d = _ulp_diff(got, want)
        rel = np.abs(got - want) / np.maximum(np.abs(want), 1e-300)
        tc, tl = math.inf, math.inf
        for _ in range(args.rounds):
            t0 = time.perf_counter()
            loop_cephes(x, got)
            tc = min(tc, time.perf_counter() - t0)
            t0 = time.perf_counter()
            loop_libm(x, want)
            tl = min(tl, time.perf_counter() - t0)
        out[name] = {"max_ulp": float(d.max()), "max_rel": float(rel.max()),
                     "share_bit_identical": float(np.mean(got == want)),
                     "ns_per_value_vector_cos": 1e9 * tc / x.size, "ns_per_value_libm_cos": 1e9 * tl / x.size,
                     "speedup": tl / tc}
    asm = "\n".join(loop_cephes.inspect_asm().values())
    out["packed_ymm_in_loop"] = {op: len(re.findall(rf"\b{op}\b[^\n]*ymm", asm))
                                 for op in ("vmulpd", "vaddpd", "vsubpd", "vblendvpd", "vcvttpd2dq", "vandpd")}
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
