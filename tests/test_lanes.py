"""The lane kernel (envs/lanes.py) against the scalar env step, and libmvec against libm.

With the scalar libm (``vector=False``) the lanes perform each env's operations in the
scalar kernel's order: the same numbers bit for bit, in every scene and preset, with
randomized parameter sets, partial blocks and split sub-steps. With libmvec (``vector=True``)
each transcendental is within a few ulp of libm's: the trajectories stay within 1e-12 of each
quantity's scale (the issue's bound; measured ~5e-14 over 400 steps, docs/benchmarks.md).
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import sma_grip_env  # noqa: F401
from sma_grip_env.envs import kernel as K
from sma_grip_env.envs import lanes as L
from sma_grip_env.envs import task as tk
from sma_grip_env.physics import vecmath as vm

# a wire without latent heat whose transformation band is 0.2 K wide: heated at full current,
# xi jumps by more than XI_SPLIT within a 5 ms sub-step: the lanes hand those envs to the scalar split steps
NARROW_YAML = """base: default
kinetics: {As_K: 363.0, Af_K: 363.2, Ms_K: 363.2, Mf_K: 363.0}
thermal: {latent_heat_J_kg: 0.0}
"""


def _pair(n, steps, vector, seed=3, **env_kw):
    """Step one batch with kernel.env_step and a copy with lanes.env_step_lanes; returns the
    histories (X, XI, obs) of both. Envs that end are restarted from the scalar side's rows."""
    venv = gym.make_vec("sma_grip_env:SMAGrip-v0", num_envs=n, vectorization_mode="vector_entry_point", **env_kw)
    venv.reset(seed=seed)
    u = venv.unwrapped
    P, Pe, buf = u._core.shared, u._Pe, u._buf
    a_side = [buf.X.copy(), buf.XI.copy(), buf.obs.copy()]
    b_side = [buf.X.copy(), buf.XI.copy(), buf.obs.copy()]
    rng = np.random.default_rng(seed)
    hist = {k: [] for k in ("Xa", "Xb", "XIa", "XIb", "Oa", "Ob")}
    for s in range(steps):
        act = (np.where(((s // 40) + np.arange(n)) % 2 == 0, 1.0, -1.0) if s < steps // 2
               else rng.uniform(-1.0, 1.0, n))
        a_side[0][:, K.X_ACTION] = act
        b_side[0][:, K.X_ACTION] = act
        sa = K.env_step(P, Pe, *a_side)
        sb = L.env_step_lanes(P, Pe, *b_side, vector)
        assert sa == sb
        for k, side in (("a", a_side), ("b", b_side)):
            hist["X" + k].append(side[0].copy())
            hist["XI" + k].append(side[1].copy())
            hist["O" + k].append(side[2].copy())
        out = a_side[0][:, K.X_OUT:]
        done = (out[:, tk.O_TERMINATED] > 0.5) | (out[:, tk.O_TRUNCATED] > 0.5)
        for arr_a, arr_b in zip(a_side, b_side):
            arr_b[done] = arr_a[done]
    return {k: np.array(v) for k, v in hist.items()}


def _same(x, y):
    return bool(np.all((x == y) | (np.isnan(x) & np.isnan(y))))


@pytest.mark.parametrize("preset,scene,n", [("default", "full", 100), ("default", "fast", 40),
                                            ("default", "quasistatic", 40), ("thesis", "full", 64),
                                            ("uncalibrated", "full", 40)])
def test_lanes_with_scalar_libm_are_the_scalar_kernel_bit_for_bit(preset, scene, n):
    # randomized sets, a full block and a partial one (100 = 64 + 36), and the scenes the lanes
    # hand back to the scalar env step (quasi-static)
    h = _pair(n, 150, False, preset=preset, scene=scene, randomization=True)
    assert _same(h["Xa"], h["Xb"])
    assert np.array_equal(h["XIa"], h["XIb"])
    assert np.array_equal(h["Oa"], h["Ob"])


# the shipped PPO policies' env (runs/ppo-default-rand/config.yaml): five physics steps per
# decision, the release interlock, the potential-based shaping paid back inside the decision
PPO_ENV = dict(preset="default", action_repeat=5, markov_observation=True, release_interlock=True,
               reward={"shaping": 1.0, "shaping_thermal": 1.0, "shaping_gamma": 0.998}, randomization=True)


@pytest.mark.parametrize("extra", [dict(markov_observation=True, action_repeat=3), PPO_ENV],
                         ids=["markov-repeat3", "ppo-env"])
def test_lanes_with_action_repeat_bit_for_bit(extra):
    # envs whose episode ends inside a decision stop there while the others go on
    h = _pair(70, 200, False, **extra)
    assert _same(h["Xa"], h["Xb"]) and np.array_equal(h["XIa"], h["XIb"]) and np.array_equal(h["Oa"], h["Ob"])


def test_lanes_split_substeps_bit_for_bit(tmp_path):
    path = tmp_path / "narrow.yaml"
    path.write_text(NARROW_YAML)
    h = _pair(40, 120, False, preset=str(path), randomization=False)
    xi = h["Xa"][:, :, K.X_XI]
    # some env step changed xi by more than 4 XI_SPLIT: one of its four sub-steps split
    assert np.max(np.abs(np.diff(xi, axis=0))) > 4 * 0.1
    assert _same(h["Xa"], h["Xb"]) and np.array_equal(h["Oa"], h["Ob"])


@pytest.mark.skipif(not vm.AVAILABLE, reason="libmvec's AVX2 functions are not available here")
@pytest.mark.parametrize("preset", ["default", "thesis"])
def test_lanes_with_libmvec_stay_within_1e_12_of_each_quantity(preset):
    h = _pair(64, 400, True, preset=preset, randomization=True)
    _within_1e_12(h)


@pytest.mark.skipif(not vm.AVAILABLE, reason="libmvec's AVX2 functions are not available here")
def test_lanes_with_libmvec_in_the_ppo_env():
    _within_1e_12(_pair(64, 200, True, **PPO_ENV))


def _within_1e_12(h):
    Xa, Xb = h["Xa"][:, :, :K.N_STATE], h["Xb"][:, :, :K.N_STATE]
    scale = np.max(np.abs(Xa), axis=(0, 1))
    rel = np.max(np.abs(Xa - Xb), axis=(0, 1)) / np.where(scale > 0, scale, 1.0)
    assert np.all(rel <= 1e-12), rel
    assert np.array_equal(h["XIa"], h["XIb"])  # phases, cycles and step counts unchanged
    assert np.max(np.abs(h["Oa"] - h["Ob"])) <= 1e-5


def test_threaded_lanes_equal_serial_lanes():
    venv = gym.make_vec("sma_grip_env:SMAGrip-v0", num_envs=150, vectorization_mode="vector_entry_point",
                        randomization=True)
    venv.reset(seed=1)
    u = venv.unwrapped
    P, Pe = u._core.shared, u._Pe
    a = [u._buf.X.copy(), u._buf.XI.copy(), u._buf.obs.copy()]
    b = [arr.copy() for arr in a]
    rng = np.random.default_rng(0)
    for _ in range(30):
        act = rng.uniform(-1.0, 1.0, 150)
        a[0][:, K.X_ACTION] = act
        b[0][:, K.X_ACTION] = act
        assert L.env_step_lanes(P, Pe, *a, L.VECTOR_MATH) == L.env_step_lanes_parallel(P, Pe, *b, L.VECTOR_MATH)
    assert _same(a[0], b[0]) and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])


def test_lanes_reject_a_non_finite_action_before_any_work():
    venv = gym.make_vec("sma_grip_env:SMAGrip-v0", num_envs=40, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    u = venv.unwrapped
    X = u._buf.X.copy()
    X[:, K.X_ACTION] = 0.5
    X[7, K.X_ACTION] = np.nan
    before = X.copy()
    assert L.env_step_lanes(u._core.shared, u._Pe, X, u._buf.XI.copy(), u._buf.obs.copy(), True) == K.BAD_ACTION
    assert _same(X, before)


def test_vector_env_steps_lanes_from_min_envs():
    # MIN_ENVS - 1 envs step env by env, MIN_ENVS as lanes: the same trajectories to 1e-12
    n = L.MIN_ENVS
    small = gym.make_vec("sma_grip_env:SMAGrip-v0", num_envs=n - 1, vectorization_mode="vector_entry_point")
    big = gym.make_vec("sma_grip_env:SMAGrip-v0", num_envs=n, vectorization_mode="vector_entry_point")
    small.reset(seed=0)
    big.reset(seed=0)
    for _ in range(100):
        o1, *_ = small.step(np.ones((n - 1, 1), dtype=np.float32))
        o2, *_ = big.step(np.ones((n, 1), dtype=np.float32))
    x1, x2 = small.unwrapped._buf.X[0, :K.N_STATE], big.unwrapped._buf.X[0, :K.N_STATE]
    assert np.allclose(x1, x2, rtol=1e-12, atol=1e-12)
    assert np.allclose(o1[0], o2[0], rtol=1e-6)


# ------------------------------------------------------------------ vecmath
_FUNCS = [("cos", lambda x, o, v: vm.map_into(vm.Fn.cos, x, o, v), math.cos, (-4.0, 4.0)),
          ("sin", lambda x, o, v: vm.map_into(vm.Fn.sin, x, o, v), math.sin, (-4.0, 4.0)),
          ("expm1|x|", lambda x, o, v: vm.map_into(vm.Fn.expm1_abs, x, o, v), lambda t: math.expm1(abs(t)),
           (-30.0, 30.0)),
          ("exp", lambda x, o, v: vm.map_into(vm.Fn.exp, x, o, v), math.exp, (-30.0, 30.0)),
          ("log", lambda x, o, v: vm.map_into(vm.Fn.log, x, o, v), math.log, (1e-6, 1e3)),
          ("log1p", lambda x, o, v: vm.map_into(vm.Fn.log1p, x, o, v), math.log1p, (0.0, 10.0))]


@pytest.mark.parametrize("name,fn,ref,span", _FUNCS, ids=[f[0] for f in _FUNCS])
def test_vecmath_scalar_path_is_libm_and_vector_path_within_4_ulp(name, fn, ref, span):
    # 1031 = 128 * 8 + 4 + 3: with AVX-512 eight at a time, then four, then the scalar tail (with
    # AVX2 alone 257 * 4 and the same tail)
    x = np.random.default_rng(0).uniform(*span, 1031)
    want = np.array([ref(t) for t in x])
    out = np.empty_like(x)
    fn(x, out, False)
    assert np.array_equal(out, want)
    fn(x, out, True)
    ulp = np.abs(out - want) / np.spacing(np.abs(want))
    assert ulp.max() <= 4.0, ulp.max()
    assert np.array_equal(out[1028:], want[1028:])


@pytest.mark.slow
@pytest.mark.skipif(not vm.AVAILABLE, reason="libmvec's AVX2 functions are not available here")
def test_lane_stages_compile_to_packed_simd(tmp_path):
    # a fresh compile of the two stages alone (numba keeps no assembly for functions loaded from
    # its cache), on the default finger with relaxation, Eyring dashpots and Coriolis terms: packed
    # double arithmetic on ymm (AVX2, 4 lanes) or zmm registers (where LLVM targets AVX-512, 8 lanes:
    # on a Zen 5 host 502 and 347 of them, and none on ymm)
    code = textwrap.dedent("""
        import re, numpy as np
        from sma_grip_env.params.presets import load_preset
        from sma_grip_env.physics import finger as fg
        from sma_grip_env.envs import lanes as L
        fm = fg.scalar_model(fg.build_finger_model(load_preset("default").params.finger))
        S = np.zeros(L.N_ROWS * L.LANES)
        L._stage1(S, 0.005, 0.0085, fm, True, True, True)
        L._stage2(S, 0.005, fm, True, True, True)
        for f in (L._stage1, L._stage2):
            asm = f.inspect_asm(f.signatures[0])
            print(f.__name__, len(re.findall(r"\\bv(?:mul|add|sub|div)pd\\b[^\\n]*[yz]mm", asm)))
    """)
    env = {"NUMBA_CACHE_DIR": str(tmp_path), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    counts = dict(line.split() for line in out.strip().splitlines())
    assert int(counts["_stage1"]) > 200 and int(counts["_stage2"]) > 100, counts


def test_vector_math_off_has_a_cache_of_its_own():
    # code cached with libmvec's calls, loaded where SMA_GRIP_VECTOR_MATH=0 leaves libmvec
    # unloaded, crashed on its unresolved symbols: the two settings must not share a cache
    from sma_grip_env.physics import _jit
    on, off = _jit._source_hash({}), _jit._source_hash({"SMA_GRIP_VECTOR_MATH": "0"})
    assert on != off
    assert _jit._source_hash({"SMA_GRIP_VECTOR_MATH": "1"}) == on



# ------------------------------------------------------------------ borrowed arrays
def test_borrowed_array_is_the_same_data_and_leaves_the_owner_alone():
    # physics._jit.borrowed (docs/benchmarks.md "Reference counts, a direct call, AVX-512
    # libmvec"): compiled, the same data, shape and strides without the meminfo — views of it
    # read and write the caller's array, and the caller's array keeps its references (a
    # borrowed array released like an owned one would drop them); in Python the array itself
    import numba

    from sma_grip_env.physics._jit import borrowed

    @numba.njit(error_model="numpy")
    def scale_rows(X, c):
        Y = borrowed(X)
        s = 0.0
        for e in range(Y.shape[0]):
            y = Y[e]
            y[1] = c * y[0]
            s += y[1]
        return s, Y.shape[0], Y.shape[1], Y.strides[0]

    X = np.arange(12.0).reshape(6, 2)
    refs = sys.getrefcount(X)
    for _ in range(1000):
        s, n, m, stride = scale_rows(X, 2.0)
    assert (s, n, m, stride) == (2.0 * X[:, 0].sum(), 6, 2, 16)
    assert np.array_equal(X[:, 1], 2.0 * X[:, 0])
    assert sys.getrefcount(X) == refs
    assert borrowed(X) is X
