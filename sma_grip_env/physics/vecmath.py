"""Packed (SIMD) transcendentals over arrays: glibc's vector math library, libmvec.

The lane kernel (:mod:`sma_grip_env.envs.lanes`) evaluates the finger's cosines, sines and
exponentials for a whole block of envs at once. numba calls a scalar libm function per value
(~10 ns each); LLVM vectorizes such calls only through a vector library, and PyPI's llvmlite
exposes none. glibc ships one: libmvec (since 2.22; ``expm1`` since 2.35), whose AVX2 variants
(``_ZGVdN4v_cos`` and so on, the x86-64 vector function ABI) take and return four doubles in
one ``ymm`` register, and on a host with AVX-512F its AVX-512 variants (``_ZGVeN8v_cos``
and so on: eight doubles in one ``zmm`` register). The numba intrinsics here call them
directly; :func:`map_into` runs over an array eight values at a time where it can, then four
at a time, and takes the scalar libm function for the tail.

Accuracy: libmvec's functions are within 4 ulp of the correctly rounded result (glibc's
manual, "Errors in Math Functions"; measured here: cos <= 2 ulp, sin <= 3, exp <= 2, expm1
and log <= 1 against numpy's), so they agree with the scalar libm to a few ulp but not bit for
bit: a kernel that uses them is within ~1e-14 of the scalar kernel, not identical to it. Every
function takes ``vector``: False computes the same thing with the scalar libm (bit for bit the
scalar kernel's values), which is also what runs where libmvec's AVX2 variants are missing.

:data:`AVAILABLE` says whether they are: x86-64 with AVX2, libmvec found, and the environment
variable ``SMA_GRIP_VECTOR_MATH`` not ``0``.
"""

from __future__ import annotations

import ctypes.util
import enum
import math
import os
import platform

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from ._jit import njit, njit_inline


def _available() -> bool:
    if os.environ.get("SMA_GRIP_VECTOR_MATH", "1") == "0":
        return False
    if platform.machine().lower() not in ("x86_64", "amd64") or platform.system() != "Linux":
        return False
    import llvmlite.binding as llvm

    if not llvm.get_host_cpu_features().get("avx2", False):
        return False
    lib = ctypes.util.find_library("mvec")
    if lib is None:
        return False
    try:
        if not _exports(lib, "_ZGVdN4v_"):
            return False
        llvm.load_library_permanently(lib)
    except (OSError, RuntimeError):
        return False
    return True


def _exports(lib: str, prefix: str) -> bool:
    """Whether the library ``lib`` has ``<prefix><name>`` for every function :class:`Fn` names."""
    handle = ctypes.CDLL(lib)
    return all(hasattr(handle, prefix + name) for name in ("cos", "sin", "expm1", "exp", "log", "log1p"))


AVAILABLE = _available()
"""libmvec's AVX2 functions can be called (else every ``vector=True`` runs the scalar libm)."""


def _available8() -> bool:
    import llvmlite.binding as llvm

    return (AVAILABLE and llvm.get_host_cpu_features().get("avx512f", False)
            and _exports(ctypes.util.find_library("mvec"), "_ZGVeN8v_"))


AVAILABLE8 = _available8()
"""Also libmvec's AVX-512 functions (``_ZGVeN8v_<name>``: eight doubles in one ``zmm``
register) can be called: on a host with AVX-512F, :func:`map_span` takes them, eight values per
call (glibc's same accuracy bound; they need not agree with the AVX2 ones bit for bit)."""


def _call_packed(symbol: str, n: int):
    """Codegen of an intrinsic of ``n`` doubles -> n-tuple: one call of libmvec's ``symbol``
    (``<n x double>`` -> ``<n x double>``, the x86-64 vector function ABI)."""

    def codegen(context, builder, signature, args):
        vt = ir.VectorType(ir.DoubleType(), n)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(vt, [vt]), symbol)
        v = ir.Constant(vt, ir.Undefined)
        for k, x in enumerate(args):
            v = builder.insert_element(v, x, ir.Constant(ir.IntType(32), k))
        r = builder.call(fn, [v])
        return context.make_tuple(builder, signature.return_type,
                                  [builder.extract_element(r, ir.Constant(ir.IntType(32), k)) for k in range(n)])

    return codegen


def _packed4(name: str):
    """A numba intrinsic (a, b, c, d) -> 4-tuple calling libmvec's ``_ZGVdN4v_<name>`` once."""

    @intrinsic
    def packed(typingctx, a, b, c, d):
        return types.UniTuple(types.float64, 4)(*([types.float64] * 4)), _call_packed(f"_ZGVdN4v_{name}", 4)

    return packed


def _packed8(name: str):
    """A numba intrinsic of eight doubles -> 8-tuple calling libmvec's ``_ZGVeN8v_<name>`` once."""

    @intrinsic
    def packed(typingctx, a, b, c, d, e, f, g, h):
        return types.UniTuple(types.float64, 8)(*([types.float64] * 8)), _call_packed(f"_ZGVeN8v_{name}", 8)

    return packed


class Fn(enum.IntEnum):
    """The functions :func:`map_into` applies."""

    cos = 0
    sin = 1
    expm1_abs = 2  # expm1(|x|)
    exp = 3
    log = 4
    log1p = 5


@njit_inline
def _scalar(fn, x):
    if fn == Fn.cos:
        return math.cos(x)
    if fn == Fn.sin:
        return math.sin(x)
    if fn == Fn.expm1_abs:
        return math.expm1(abs(x))
    if fn == Fn.exp:
        return math.exp(x)
    if fn == Fn.log:
        return math.log(x)
    return math.log1p(x)


if AVAILABLE:
    _cos4, _sin4, _expm1_4 = _packed4("cos"), _packed4("sin"), _packed4("expm1")
    _exp4, _log4, _log1p4 = _packed4("exp"), _packed4("log"), _packed4("log1p")

    @njit_inline
    def _packed(fn, a, b, c, d):
        if fn == Fn.cos:
            return _cos4(a, b, c, d)
        if fn == Fn.sin:
            return _sin4(a, b, c, d)
        if fn == Fn.expm1_abs:
            return _expm1_4(abs(a), abs(b), abs(c), abs(d))
        if fn == Fn.exp:
            return _exp4(a, b, c, d)
        if fn == Fn.log:
            return _log4(a, b, c, d)
        return _log1p4(a, b, c, d)
else:  # never called (map_span ANDs vector with AVAILABLE); the scalar form keeps the code typable
    @njit_inline
    def _packed(fn, a, b, c, d):
        return _scalar(fn, a), _scalar(fn, b), _scalar(fn, c), _scalar(fn, d)


if AVAILABLE8:
    _cos8, _sin8, _expm1_8 = _packed8("cos"), _packed8("sin"), _packed8("expm1")
    _exp8, _log8, _log1p8 = _packed8("exp"), _packed8("log"), _packed8("log1p")

    @njit_inline
    def _packed_8(fn, a, b, c, d, e, f, g, h):
        if fn == Fn.cos:
            return _cos8(a, b, c, d, e, f, g, h)
        if fn == Fn.sin:
            return _sin8(a, b, c, d, e, f, g, h)
        if fn == Fn.expm1_abs:
            return _expm1_8(abs(a), abs(b), abs(c), abs(d), abs(e), abs(f), abs(g), abs(h))
        if fn == Fn.exp:
            return _exp8(a, b, c, d, e, f, g, h)
        if fn == Fn.log:
            return _log8(a, b, c, d, e, f, g, h)
        return _log1p8(a, b, c, d, e, f, g, h)
else:  # never called (map_span ANDs vector with AVAILABLE8)
    @njit_inline
    def _packed_8(fn, a, b, c, d, e, f, g, h):
        return (_scalar(fn, a), _scalar(fn, b), _scalar(fn, c), _scalar(fn, d), _scalar(fn, e), _scalar(fn, f),
                _scalar(fn, g), _scalar(fn, h))


@njit
def map_into(fn, x, out, vector):
    """out[i] = fn(x[i]) for 1-D arrays of one length (``fn`` a :class:`Fn`; ``out`` may be
    ``x``): :func:`map_span` over the whole arrays."""
    map_span(fn, x, 0, out, 0, x.shape[0], vector)


@njit_inline
def map_span(fn, x, i, out, o, n, vector):
    """out[o + k] = fn(x[i + k]) for k < n (``fn`` a :class:`Fn`; the spans are the same or do
    not overlap), without slicing the arrays: with ``vector``, libmvec eight at a time where
    :data:`AVAILABLE8`, then four at a time where :data:`AVAILABLE`, and the scalar libm for
    the tail; else the scalar libm throughout."""
    k0 = 0
    if vector and AVAILABLE8:
        n8 = n - n % 8
        for k in range(0, n8, 8):
            a, b = np.uint64(i + k), np.uint64(o + k)
            out[b], out[b + 1], out[b + 2], out[b + 3], out[b + 4], out[b + 5], out[b + 6], out[b + 7] = _packed_8(
                fn, x[a], x[a + 1], x[a + 2], x[a + 3], x[a + 4], x[a + 5], x[a + 6], x[a + 7])
        k0 = n8
    if vector and AVAILABLE:
        n4 = n - (n - k0) % 4
        for k in range(k0, n4, 4):
            a, b = np.uint64(i + k), np.uint64(o + k)
            out[b], out[b + 1], out[b + 2], out[b + 3] = _packed(fn, x[a], x[a + 1], x[a + 2], x[a + 3])
        k0 = n4
    for k in range(k0, n):
        out[o + k] = _scalar(fn, x[i + k])
