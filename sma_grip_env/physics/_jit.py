"""The project's numba settings in one place.

numba compiles the hot-path equations (issue: speed targets; a numpy implementation ran
~100x slower than the CartPole yardstick). ``fastmath`` stays off so results match the
reference to round-off.

Cache: numba's on-disk cache only checks the source file of the function it compiled, not
the modules that function calls, so after an edit of, say, ``physics/thermal.py`` a cached
``system._step_kernel`` would silently run the old equations. The cache therefore lives in
a folder keyed by a hash of every source file of the package (``__pycache__/numba-<hash>``
next to this package; with ``SMA_GRIP_VECTOR_MATH=0`` a folder of its own); an explicit
``NUMBA_CACHE_DIR`` is respected as given.
"""

import hashlib
import os
from pathlib import Path

import numba as nb
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, overload


def _source_hash(environ=os.environ) -> str:
    h = hashlib.sha256()
    root = Path(__file__).resolve().parents[1]
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    # code compiled with libmvec's calls (physics.vecmath) is not the code compiled without
    # them: loaded where SMA_GRIP_VECTOR_MATH=0 left libmvec unloaded, it would call unresolved
    # symbols
    if environ.get("SMA_GRIP_VECTOR_MATH", "1") == "0":
        h.update(b"SMA_GRIP_VECTOR_MATH=0")
    return h.hexdigest()[:16]


if not os.environ.get("NUMBA_CACHE_DIR"):
    nb.config.CACHE_DIR = str(Path(__file__).resolve().parents[1] / "__pycache__" / f"numba-{_source_hash()}")

# error_model="numpy": a float division by zero gives inf/nan (which the callers' finiteness
# checks report) instead of raising ZeroDivisionError inside compiled code — nothing on the
# kernel path may raise (an exception on a worker thread of the threaded vector step is lost).
njit = nb.njit(cache=True, nogil=True, error_model="numpy")

# Inlined into their callers: functions that take other compiled functions as arguments
# (generic integrators, solvers), so that the function arguments resolve at compile time
# and the callers stay cacheable; and small leaf equations on the hot path, because numba
# reference-counts every array an argument holds at every call that is not inlined.
# Inlining is paid at compile time: numba types and lowers an inlined function again at every
# call site, transitively, so a large function reached from several sites of one kernel is
# a plain njit (thermal._enthalpy_once_1 / _solve_enthalpy_1, system.finger_step,
# envs.kernel._env_step_one): inlined, the enthalpy solver alone appeared four times in the
# env step, whose cold compile took ~60 s instead of ~20 s.
njit_inline = nb.njit(cache=True, nogil=True, inline="always", error_model="numpy")

def entry_point(dispatcher, args):
    """``dispatcher``'s compiled function for the types of ``args`` (compiled or loaded from the
    cache first), to call without numba's per-call type resolution — which for NamedTuples of
    arrays costs far more than a small kernel (a step, an ODE right-hand side). The same machine
    code the dispatcher would run; the caller guarantees that later arguments have the same
    types (array layout, dtype and writeability included)."""
    tys = tuple(dispatcher.typeof_pyval(a) for a in args)
    dispatcher.compile(tys)
    cres = dispatcher.overloads.get(tys)
    return dispatcher if cres is None else cres.entry_point


def borrowed(arr):
    """``arr`` without its memory's reference count: the same data, shape and strides, no
    meminfo, so that the views taken of it (``X[e]``, ``work[0]``) and the calls it is passed
    through count no references. numba's reference counts are atomic increments and
    decrements, and the views and calls of one env step made hundreds of them (profiled: ~17 %
    of a single env's step, ~2 % of the lanes'). The caller keeps ``arr`` alive while the
    result is used (an argument of the caller, or an array it uses again after the last use
    of the result). In Python (a kernel's ``py_func``, ``scripts/count_flops.py``) it is
    ``arr`` itself."""
    return arr


@intrinsic
def _borrowed(typingctx, arr):
    def codegen(context, builder, signature, args):
        a = cgutils.create_struct_proxy(arr)(context, builder, value=args[0])
        a.meminfo = cgutils.get_null_value(a.meminfo.type)
        a.parent = cgutils.get_null_value(a.parent.type)
        return a._getvalue()
    return arr(arr), codegen


@overload(borrowed, inline="always")
def _borrowed_compiled(arr):
    if isinstance(arr, types.Array):
        return lambda arr: _borrowed(arr)


# Batch drivers whose items are independent (the vector env's step) run their loop with
# ``prange`` over numba's threads.
njit_parallel = nb.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
prange = nb.prange

# Array forms of compiled scalar leaves: a numpy ufunc built from the leaf (broadcasting,
# any shape), compiled for the argument types on first call and cached.
vectorize = nb.vectorize(cache=True)
