"""Count the floating-point operations of one env-step of the compiled kernel, from its code.

Usage: ``.venv/bin/python scripts/count_flops.py [--preset default] [--scene full] [--samples 40]``

The env step of the vector env (``envs.kernel._env_step_one``: ``action_repeat`` physics
steps of ``transition_1`` — the thermal sub-steps, the ROS2 finger sub-steps, the
bookkeeping — and the observation) is run as **Python**: every numba function of the package
is swapped for the Python function it was compiled from (``Dispatcher.py_func``), the state is
held as :class:`Counted` floats in object arrays and the parameters as Python floats, and
``math`` in the package's modules is a counting shim. Each arithmetic operation the code
performs on a value that depends on the state is then counted, on the code path the state
takes (phases, regimes, Newton iterations, zero multipliers skipped in the LU). Operations
on parameters alone (e.g. ``fm.r_m[0] - fm.r_m[1]``, ``dt / n_sub``) and integer
arithmetic are not counted: the count is a slight underestimate of the code's arithmetic.

The states are taken along a closed-loop episode (the tuned thermostat, default preset,
scene ``full``), every ``n``-th env step, and each counted step is checked against the
compiled kernel from the same state (the Python run must reproduce its outputs: the counts
are of the code that produced them).

Conventions: add, sub, mul, div, sqrt and neg are one flop each (div and sqrt cost more
cycles; they are listed apart); comparisons, abs, min/max are not flops (listed apart);
the transcendental calls (exp, log, pow, cos, sin, cosh, ...) are listed by name, each
~10-40 flops of a vector math library, and not included in the flop total.

Then, in the same run, the compiled kernel is timed: ``kernel.env_step`` (serial, one
thread) over the same closed-loop episode in ``--envs`` envs at once (64; only the kernel
calls are timed: mean µs per env-step over the episode, and the median call), the same for
the lanes the vector env steps with (``envs.lanes.env_step_lanes``, with libmvec and with the
scalar libm: the same operations, so the same flop count), and the
machine's practical peak is measured as numpy's float64 matrix product (OpenBLAS dgemm,
n = 1536, one thread: 2 n^3 flops per product, best of 5). The fraction of peak is the
counted flops per env-step / the kernel's mean time / the dgemm rate.

The transcendental calls are timed too: each kind (cos, sin, cosh, sinh, expm1, exp, log, log1p,
``**`` with a fractional exponent) in a compiled loop over 10^6 arguments of the kernel's range
(independent calls: the throughput, a lower bound of their cost in the kernel), and
``transcendental_floor_us`` = sum of count x ns per call: the part of an env-step that
vectorizing the arithmetic cannot shorten while these stay scalar libm calls.

Writes a JSON summary to stdout (and ``--json PATH``, atomically).
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import sys
import tempfile
import types
import time
from pathlib import Path

# one BLAS thread for the peak reference (set before numpy loads OpenBLAS)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

COUNTS: collections.Counter = collections.Counter()
BY_FUNCTION: collections.Counter = collections.Counter()   # flops by the innermost package function
_STACK: list[str] = ["<env step>"]
_FLOP_OPS = {"add", "radd", "sub", "rsub", "mul", "rmul", "truediv", "rtruediv", "neg", "math.sqrt"}


def _count(name: str) -> None:
    COUNTS[name] += 1
    if name in _FLOP_OPS:
        BY_FUNCTION[_STACK[-1]] += 1


def _v(x):
    return float(x)


class Counted(float):
    """A float that counts the operations done on it (the result is Counted again)."""

    def _op(name):  # noqa: N805
        fn = getattr(float, f"__{name}__")

        def binary(self, other):
            if not isinstance(other, (int, float, np.floating, np.integer)):
                return NotImplemented
            _count(name)
            r = fn(float(self), float(other))
            return r if r is NotImplemented else (Counted(r) if isinstance(r, float) else r)
        return binary

    for _n in ("add", "radd", "sub", "rsub", "mul", "rmul", "truediv", "rtruediv", "pow", "rpow", "mod",
               "rmod", "floordiv", "rfloordiv"):
        locals()[f"__{_n}__"] = _op(_n)
    del _n

    def _cmp(name):  # noqa: N805
        fn = getattr(float, f"__{name}__")

        def compare(self, other):
            COUNTS["compare"] += 1
            return fn(float(self), float(other))
        return compare

    for _n in ("lt", "le", "gt", "ge", "eq", "ne"):
        locals()[f"__{_n}__"] = _cmp(_n)
    del _n
    __hash__ = float.__hash__

    def __neg__(self):
        _count("neg")
        return Counted(-float(self))

    def __pos__(self):
        return self

    def __abs__(self):
        COUNTS["abs"] += 1
        return Counted(abs(float(self)))


def _group(counts):
    add = sum(counts[k] for k in ("add", "radd", "sub", "rsub"))
    mul = counts["mul"] + counts["rmul"]
    div = counts["truediv"] + counts["rtruediv"]
    sqrt = counts["math.sqrt"]
    neg = counts["neg"]
    transc = {k: v for k, v in counts.items() if k.startswith("math.") and k != "math.sqrt"}
    powers = counts["pow"] + counts["rpow"]
    if powers:
        transc["pow (**)"] = powers
    return {"flops": add + mul + div + sqrt + neg, "add_sub": add, "mul": mul, "div": div, "sqrt": sqrt, "neg": neg,
            "compare": counts["compare"], "abs": counts["abs"], "transcendental": dict(sorted(transc.items()))}


class _CountingMath(types.ModuleType):
    """``math`` with counted, Counted-returning functions."""

    def __getattr__(self, name):
        f = getattr(math, name)
        if not callable(f) or name in ("isfinite", "isnan", "isinf", "ceil", "floor", "trunc", "copysign"):
            return f

        def counted(*a):
            _count(f"math.{name}")
            r = f(*(float(x) for x in a))
            return Counted(r) if isinstance(r, float) else r
        return counted


class _ObjectNumpy(types.ModuleType):
    """``numpy`` whose array constructors make object arrays (so Counted values stay Counted)."""

    def __getattr__(self, name):
        return getattr(np, name)

    @staticmethod
    def empty(shape, dtype=float):
        if dtype in (float, np.float64):
            return np.full(shape, Counted(np.nan), dtype=object)
        return np.empty(shape, dtype=dtype)

    @staticmethod
    def zeros(shape, dtype=float):
        if dtype in (float, np.float64):
            return np.full(shape, Counted(0.0), dtype=object)
        return np.zeros(shape, dtype=dtype)

    @staticmethod
    def array(obj, dtype=None):
        a = np.array(obj, dtype=object)
        return a if dtype in (None, float, np.float64) else np.array(obj, dtype=dtype)


def _attributed(fn, name):
    def call(*a, **kw):
        _STACK.append(name)
        try:
            return fn(*a, **kw)
        finally:
            _STACK.pop()
    call.__wrapped__ = fn
    return call


def _python_kernel():
    """Swap every compiled function of the package for its Python source function, and
    ``math`` / ``numpy`` in the package's modules for the counting shims."""
    from numba.core.registry import CPUDispatcher

    mods = [m for n, m in sys.modules.items() if n.startswith("sma_grip_env") and m is not None]
    cmath, onp = _CountingMath("math"), _ObjectNumpy("numpy")
    for m in mods:
        for k, v in list(vars(m).items()):
            if isinstance(v, CPUDispatcher):
                setattr(m, k, _attributed(v.py_func, f"{v.py_func.__module__.removeprefix('sma_grip_env.')}."
                                                     f"{v.py_func.__name__}"))
                g = v.py_func.__globals__
                if "_as_member" in g:  # the layout's generated unpackers (numba intrinsic)
                    g["_as_member"] = lambda value, cls: cls(value)
            elif v is math:
                setattr(m, k, cmath)
            elif v is np:
                setattr(m, k, onp)


def _time_transcendentals() -> dict[str, float]:
    """ns per call of the kernel's transcendental functions (compiled loops, best of 5)."""
    from numba import njit

    def loop(fn):
        @njit(cache=False)
        def run(x):
            s = 0.0
            for v in x:
                s += fn(v)
            return s
        return run

    @njit(cache=False)
    def power(v):
        return v ** 1.75

    rng = np.random.default_rng(1)
    angles, small, film = rng.uniform(-1.5, 1.5, 10**6), rng.uniform(-0.5, 0.5, 10**6), rng.uniform(0.9, 1.6, 10**6)
    cases = {"math.cos": (njit(lambda v: math.cos(v)), angles), "math.sin": (njit(lambda v: math.sin(v)), angles),
             "math.cosh": (njit(lambda v: math.cosh(v)), small), "math.sinh": (njit(lambda v: math.sinh(v)), small),
             "math.expm1": (njit(lambda v: math.expm1(abs(v))), small), "pow (**)": (power, film),
             "math.exp": (njit(lambda v: math.exp(v)), small), "math.log": (njit(lambda v: math.log(v)), film),
             "math.log1p": (njit(lambda v: math.log1p(v)), film)}
    out = {}
    for name, (fn, x) in cases.items():
        run = loop(fn)
        run(x)
        best = math.inf
        for _ in range(5):
            t0 = time.perf_counter()
            run(x)
            best = min(best, time.perf_counter() - t0)
        out[name] = best / x.size * 1e9
    return out


def _episode_us(args, step, K, SMAGripVectorEnv, make_controller) -> tuple[float, float, int]:
    """(mean, median-call) µs per env-step of ``step(P, Pe, X, XI, obs)`` over the closed-loop
    episode in ``--envs`` envs at once (only the kernel calls timed), and the episode's steps."""
    venv = SMAGripVectorEnv(num_envs=args.envs, preset=args.preset, scene=args.scene)
    obs, _ = venv.reset(seed=0)
    ctl = make_controller("thermostat-tuned")
    ctl.reset(venv)
    P, Pe, buf = venv._core.shared, venv._Pe, venv._buf
    total, steps, per_call = 0.0, 0, []
    while True:
        buf.X[:, K.X_ACTION] = K.real_actions(ctl.act(obs), args.envs)
        t0 = time.perf_counter()
        status = step(P, Pe, buf.X, buf.XI, buf.obs)
        dt = time.perf_counter() - t0
        if status != K.OK:
            raise RuntimeError(f"kernel status {status} at step {steps}")
        total += dt
        per_call.append(dt)
        steps += 1
        obs = buf.obs
        if (buf.out[:, K.tk.O_TERMINATED] > 0.5).any() or (buf.out[:, K.tk.O_TRUNCATED] > 0.5).any():
            break
    return 1e6 * total / (steps * args.envs), 1e6 * float(np.median(per_call)) / args.envs, steps


def _time_kernel(args, K, SMAGripVectorEnv, make_controller) -> dict:
    """µs per env-step of the compiled ``kernel.env_step`` (serial) and of the lanes
    (``envs.lanes.env_step_lanes``, serial, with libmvec and with the scalar libm) over the same
    closed-loop episode as the count, in ``--envs`` envs at once, and the dgemm peak."""
    from sma_grip_env.envs import lanes

    mean, median, steps = _episode_us(args, K.env_step, K, SMAGripVectorEnv, make_controller)
    out = {"kernel_envs": args.envs, "kernel_steps": steps, "kernel_us_per_env_step_mean": mean,
           "kernel_us_per_env_step_median_call": median}
    for name, vector in (("lanes", lanes.VECTOR_MATH), ("lanes_scalar_libm", False)):
        m, _, _ = _episode_us(args, lambda P, Pe, X, XI, o, v=vector: lanes.env_step_lanes(P, Pe, X, XI, o, v), K,
                              SMAGripVectorEnv, make_controller)
        out[f"{name}_us_per_env_step_mean"] = m
    rng = np.random.default_rng(0)
    n = 1536
    a, b = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    out["dgemm_gflops_1_thread"] = 2 * n**3 / best / 1e9
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="default")
    ap.add_argument("--scene", default="full")
    ap.add_argument("--samples", type=int, default=40, help="env steps counted, spread over one episode")
    ap.add_argument("--envs", type=int, default=64, help="envs of the timed kernel (each the same episode)")
    ap.add_argument("--json", default="", help="also write the summary here")
    args = ap.parse_args(argv)
    for key in ("samples", "envs"):
        if getattr(args, key) < 1:
            ap.error(f"--{key} must be >= 1")

    from sma_grip_env.controllers.registry import make_controller
    from sma_grip_env.envs import kernel as K
    from sma_grip_env.envs.vector_env import SMAGripVectorEnv

    env = SMAGripVectorEnv(num_envs=1, preset=args.preset, scene=args.scene)
    ctl = make_controller("thermostat-tuned")
    obs, _ = env.reset(seed=0)
    ctl.reset(env)
    snaps = []
    done = False
    while not done:
        a = ctl.act(obs)
        buf = env._buf
        snaps.append((buf.X.copy(), buf.XI.copy(), np.asarray(a, dtype=np.float64).reshape(1, -1)))
        obs, _, te, tr, _ = env.step(a)
        done = bool(te[0] or tr[0])
    n_steps = len(snaps)
    picks = np.unique(np.linspace(0, n_steps - 1, args.samples).round().astype(int))

    P, Pe = env._core.shared, env._Pe
    # compiled reference of each picked step (from the same state)
    refs = []
    for j in picks:
        X, XI, a = (s.copy() for s in snaps[j])
        X[:, K.X_ACTION] = K.real_actions(a, 1)
        o = np.zeros_like(env._buf.obs)
        K._env_step_at(0, P, Pe, X, XI, o)
        refs.append((X, XI, o))

    timing = _time_kernel(args, K, SMAGripVectorEnv, make_controller)
    _python_kernel()
    per_step = []
    worst = 0.0
    for j, (Xr, XIr, orf) in zip(picks, refs):
        X, XI, a = (s.copy() for s in snaps[j])
        X[:, K.X_ACTION] = K.real_actions(a, 1)
        Xo = np.array([[Counted(float(v)) for v in X[0]]], dtype=object)
        o = np.zeros(env._buf.obs.shape, dtype=np.float32)
        COUNTS.clear()
        BY_FUNCTION.clear()
        fm, fo, tkk, stp = K._shared_params(P.astype(object))
        K._env_step_one(0, Pe.astype(object), Xo, XI, o, fm, fo, tkk, stp)
        per_step.append({**_group(COUNTS), "by_function": dict(BY_FUNCTION)})
        got = np.array([float(v) for v in Xo[0]])
        with np.errstate(invalid="ignore"):
            d = np.nanmax(np.abs(got - Xr[0]) / np.maximum(np.abs(Xr[0]), 1e-300))
        worst = max(worst, float(d))
        if not (np.array_equal(XI, XIr) and np.array_equal(o, orf)):
            worst = max(worst, float(np.max(np.abs(o.astype(float) - orf.astype(float)))))
    flops = np.array([s["flops"] for s in per_step])
    keys = sorted({k for s in per_step for k in s["transcendental"]})
    summary = {
        "preset": args.preset, "scene": args.scene, "episode_steps": n_steps, "counted_steps": len(per_step),
        "python_vs_compiled_max_rel_diff": worst,
        "flops_per_env_step": {"mean": float(flops.mean()), "min": int(flops.min()), "max": int(flops.max()),
                               "median": float(np.median(flops))},
        "mean_breakdown": {k: float(np.mean([s[k] for s in per_step])) for k in
                           ("add_sub", "mul", "div", "sqrt", "neg", "compare", "abs")},
        "mean_flops_by_function": dict(sorted(
            ((f, float(np.mean([s["by_function"].get(f, 0) for s in per_step])))
             for f in {f for s in per_step for f in s["by_function"]}), key=lambda kv: -kv[1])),
        "mean_transcendental": {k: float(np.mean([s["transcendental"].get(k, 0) for s in per_step])) for k in keys},
    }
    summary.update(timing)
    ns = _time_transcendentals()
    summary["transcendental_ns_per_call"] = ns
    summary["transcendental_floor_us"] = sum(summary["mean_transcendental"].get(k, 0.0) * v for k, v in ns.items()) / 1e3
    summary["gflops_in_kernel"] = summary["flops_per_env_step"]["mean"] / timing["kernel_us_per_env_step_mean"] / 1e3
    summary["fraction_of_dgemm_peak"] = summary["gflops_in_kernel"] / timing["dgemm_gflops_1_thread"]
    summary["gflops_in_lanes"] = summary["flops_per_env_step"]["mean"] / timing["lanes_us_per_env_step_mean"] / 1e3
    summary["lanes_fraction_of_dgemm_peak"] = summary["gflops_in_lanes"] / timing["dgemm_gflops_1_thread"]
    text = json.dumps(summary, indent=2)
    print(text)
    if args.json:
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(args.json)) or ".", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(text + "\n")
        os.replace(tmp, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
