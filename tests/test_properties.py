"""Property-based tests of the env's inputs (issue 14): env kwargs, YAML overrides of every
parameter, randomization ranges and action sequences.

The property, for every drawn input: either the env refuses it at construction with a
:class:`ParameterError` that names the key, or it runs 2,000 steps (resetting when an
episode ends) that stay finite and physical:

* every state entry finite (the env raises otherwise), rewards finite Python floats,
  observations inside the observation space;
* T >= T_amb - 1e-9 K (every episode starts at ambient and the current is >= 0: heating);
* 0 <= xi <= 1;
* joint angles inside the contact limits — once the finger parameters carry a contact model
  (a ``contact*`` field: issue 12); today's finger has none (links may overlap), so only
  finiteness is checked for the angles, via ``FingerParams.contact_angle_rad``.

Seeded (``derandomize=True``: the same examples every run, no example database) and sized
to run in well under 60 s together. Values are drawn inside and just outside each range of
:mod:`sma_grip_env.params.limits`, at its ends, and of the wrong type (None, strings, bools,
lists, numpy scalars).
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sma_grip_env.envs.grip_env import SMAGripEnv  # noqa: E402
from sma_grip_env.envs.task import TaskConfig  # noqa: E402
from sma_grip_env.params import DEFAULT  # noqa: E402
from sma_grip_env.params import ParameterError  # noqa: E402
from sma_grip_env.params import limits as L  # noqa: E402

N_STEPS = 2000
T_TOL_K = 1e-9
SETTINGS = dict(derandomize=True, database=None, deadline=None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# ------------------------------------------------------------------ the property
def has_contact_model(finger) -> bool:
    """The finger has joint stops (docs/model.md §2.10): a positive contact stiffness."""
    return getattr(finger, "contact_stiffness_Nm_per_rad", 0.0) > 0.0


#: How far a joint may press into its stop: the stop is a stiff penalty, not a constraint. At
#: the default's 10 N m/rad the largest static tendon torque (~0.2 N m) presses 1.4 deg in;
#: this allows 3x that for impacts, plus the smooth onset.
def contact_allowance_rad(finger) -> float:
    return 3 * 0.2 / finger.contact_stiffness_Nm_per_rad + finger.contact_smoothing_rad


def run_physical(env: SMAGripEnv, actions: np.ndarray) -> None:
    """Step through ``actions`` (resetting at episode ends), checking the invariants."""
    event("ran 2,000 steps")
    obs, _ = env.reset(seed=0)
    space = env.observation_space
    for k, a in enumerate(actions):
        obs, r, te, tr, info = env.step(np.array([a], dtype=np.float32))
        assert type(r) is float and math.isfinite(r), (k, r)
        assert space.contains(obs), (k, obs)
        s = env.state
        T_amb = env.task.preset.params.thermal.T_amb_K
        assert np.all(np.isfinite(np.concatenate([np.ravel(v) for v in s]))), k
        assert float(s.T_K[0]) >= T_amb - T_TOL_K, (k, float(s.T_K[0]), T_amb)
        assert 0.0 <= float(s.xi[0]) <= 1.0, (k, float(s.xi[0]))
        finger = env.task.preset.params.finger
        if has_contact_model(finger):  # issue 12: joint contact
            theta = np.diff(np.concatenate([[0.0], s.q[0]]))
            assert np.all(theta <= np.asarray(finger.contact_angle_rad) + contact_allowance_rad(finger)), (k, theta)
        if te or tr:
            env.reset()


def actions_for(seed: int, mode: str, n: int = N_STEPS) -> np.ndarray:
    """Action programs: uniform random, bang-bang (random periods), full, PWM, out-of-box."""
    rng = np.random.default_rng(seed)
    if mode == "random":
        return rng.uniform(-1, 1, n)
    if mode == "bang_bang":
        period = int(rng.integers(1, 200))
        return np.where((np.arange(n) // period) % 2 == 0, 1.0, -1.0)
    if mode == "full":
        return np.ones(n)
    if mode == "pwm":
        return np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    return rng.uniform(-1e6, 1e6, n)  # out of the box: clipped into [-1, 1]


def assert_names_a_key(exc: ParameterError, keys) -> None:
    """The message names one of ``keys`` ("thermal.R_ohm", or its field name "R_ohm")."""
    msg = str(exc)
    event("refused at construction")
    assert any(k in msg or k.split(".")[-1] in msg for k in keys), f"{msg!r} names none of {keys}"


# ------------------------------------------------------------------ values around a Limit
def _span(lim):
    lo = lim.lo if math.isfinite(lim.lo) else -1e3
    hi = lim.hi if math.isfinite(lim.hi) else 1e3
    return lo, hi


def inside(lim):
    """Values the limit accepts (for a real): its ends, uniform, and log-uniform when lo > 0."""
    if lim.kind == "choice":
        return st.sampled_from(lim.choices)
    if lim.kind == "bool":
        return st.booleans()
    lo, hi = _span(lim)
    lo_in = math.nextafter(lo, math.inf) if lim.lo_open else lo
    hi_in = math.nextafter(hi, -math.inf) if lim.hi_open else hi
    parts = [st.floats(lo_in, hi_in), st.sampled_from([lo_in, hi_in])]
    if lo_in > 0:
        parts.append(st.floats(math.log(lo_in), math.log(hi_in)).map(lambda u: min(max(math.exp(u), lo_in), hi_in)))
    real = st.one_of(*parts)
    if lim.kind == "int":
        return st.integers(int(math.ceil(lo_in)), int(min(hi_in, 1e6)))
    if lim.n:
        return st.lists(real, min_size=lim.n, max_size=lim.n)
    return real


def outside(lim):
    """Values the limit must refuse: beyond its ends, non-finite, wrong types."""
    bad = [st.just("abc"), st.just(True), st.just([1.0]), st.just(float("nan"))]
    if lim.kind != "optional real":   # None is the default there
        bad.append(st.just(None))
    if lim.kind in ("real", "optional real") and not lim.n:
        lo, hi = _span(lim)
        if math.isfinite(lim.lo):
            bad.append(st.just(lo if lim.lo_open else lo - max(abs(lo), 1.0) * 1e-3))
        if math.isfinite(lim.hi):
            bad.append(st.just(hi if lim.hi_open else hi + max(abs(hi), 1.0) * 1e-3))
            bad.append(st.just(1e300))
    return st.one_of(*bad)


def near(lim, nominal):
    """Accepted values near a nominal one: x 1/10..10 (reals), +-20 K (temperatures)."""
    if lim.kind in ("choice", "bool", "text") or nominal is None:
        return inside(lim)
    lo, hi = _span(lim)
    lo_in = math.nextafter(lo, math.inf) if lim.lo_open else lo
    hi_in = math.nextafter(hi, -math.inf) if lim.hi_open else hi

    def one(x):
        if lim.unit == "K":
            return st.floats(-20.0, 20.0).map(lambda d: min(max(x + d, lo_in), hi_in))
        if x == 0:
            return st.sampled_from([0.0, lo_in, min(hi_in, 1.0)])
        return st.floats(-math.log(10), math.log(10)).map(lambda u: min(max(x * math.exp(u), lo_in), hi_in))
    if lim.n:
        return st.tuples(*(one(x) for x in nominal)).map(list)
    if lim.kind == "int":
        return st.integers(int(lo_in), int(min(hi_in, 10 * nominal)))
    return one(nominal)


def value_for(lim, nominal=None):
    """Mostly accepted values (near the nominal 3 in 6, anywhere in range 2 in 6), else refused."""
    if lim.kind == "text":
        return st.just("default")
    return st.one_of(*([near(lim, nominal)] * 3), inside(lim), inside(lim), outside(lim))


# ------------------------------------------------------------------ env kwargs
_ENV_KEYS = [k for k in L.TASK if k not in ("preset",)]
_TASK0 = TaskConfig()


@st.composite
def env_kwargs(draw):
    keys = draw(st.lists(st.sampled_from(_ENV_KEYS), min_size=1, max_size=4, unique=True))
    kw = {}
    for k in keys:
        lim = L.TASK[k]
        if k == "dt_s":   # 2,000 steps of up to 1 s: cost bounded by drawing dt <= 0.1 s when in range
            v = draw(st.one_of(st.floats(1e-4, 0.1), st.floats(1e-4, 0.1), outside(lim)))
        elif k in ("max_episode_s",):
            v = draw(st.one_of(st.floats(0.5, 3600.0), st.floats(0.5, 3600.0), outside(lim)))
        elif k == "stroke_reference_s":
            v = draw(st.one_of(st.floats(0.05, 20.0), st.floats(0.05, 20.0), outside(lim)))
        else:
            v = draw(value_for(lim, getattr(_TASK0, k)))
        if k in ("dt_s", "I_max_A") and draw(st.booleans()):
            v = np.float32(v) if isinstance(v, float) and abs(v) < 1e30 else v   # numpy scalars are numbers
        kw[k] = v
    return kw


@settings(max_examples=200, **SETTINGS)
@given(kw=env_kwargs(), preset=st.sampled_from(["default", "thesis"]), seed=st.integers(0, 2**16),
       mode=st.sampled_from(["random", "bang_bang", "full", "out_of_box"]))
@pytest.mark.slow
def test_env_kwargs_refused_by_name_or_run_physically(kw, preset, seed, mode):
    try:
        env = SMAGripEnv(preset=preset, **kw)
    except ParameterError as exc:
        assert_names_a_key(exc, list(kw))
        return
    run_physical(env, actions_for(seed, mode))


# ------------------------------------------------------------------ YAML overrides
_BLOCKS = {"finger": L.FINGER, "coil": L.COIL, "thermal": L.THERMAL, "kinetics": L.KINETICS, "force": L.FORCE}
_FIELDS = [(b, f) for b, t in _BLOCKS.items() for f in t]


def _plain(v):
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, list):
        return [_plain(x) for x in v]
    return v


@st.composite
def yaml_overrides(draw):
    picks = draw(st.lists(st.sampled_from(_FIELDS), min_size=1, max_size=3, unique=True))
    out: dict = {}
    for block, name in picks:
        nominal = getattr(getattr(DEFAULT.params, block), name)
        out.setdefault(block, {})[name] = _plain(draw(value_for(_BLOCKS[block][name], nominal)))
    return out


@settings(max_examples=150, **SETTINGS)
@given(ov=yaml_overrides(), base=st.sampled_from(["default", "thesis"]), seed=st.integers(0, 2**16),
       mode=st.sampled_from(["random", "bang_bang", "full"]), I_max=st.sampled_from([2.5, 10.0, L.CURRENT_LIMIT_A]))
@pytest.mark.slow
def test_yaml_overrides_refused_by_name_or_run_physically(ov, base, seed, mode, I_max):
    keys = [f"{b}.{f}" for b, fs in ov.items() for f in fs]
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "override.yaml"
        path.write_text(yaml.safe_dump({"base": base, **ov}))
        try:
            env = SMAGripEnv(preset=str(path), I_max_A=I_max, max_episode_s=30.0)
        except ParameterError as exc:
            assert_names_a_key(exc, keys)
            return
    run_physical(env, actions_for(seed, mode))


# ------------------------------------------------------------------ randomization ranges
@st.composite
def randomization(draw):
    out: dict = {"enabled": draw(st.sampled_from([True] * 9 + ["yes"]))}
    for name in draw(st.lists(st.sampled_from(list(L.RANDOMIZATION)[1:]), min_size=1, max_size=4, unique=True)):
        lim = L.RANDOMIZATION[name]
        elem = dataclasses.replace(lim, n=0)
        typical = st.floats(0.5, 2.0) if lim.unit != "K" else st.floats(-20.0, 20.0)
        pair = draw(st.one_of(*([st.lists(typical, min_size=2, max_size=2).map(sorted)] * 4),
                              st.lists(inside(elem), min_size=2, max_size=2).map(sorted),
                              st.lists(inside(elem), min_size=2, max_size=2),
                              outside(lim)))
        out[name] = pair
    return out


@settings(max_examples=60, **SETTINGS)
@given(rnd=randomization(), preset=st.sampled_from(["default", "thesis"]), seed=st.integers(0, 2**16),
       mode=st.sampled_from(["random", "bang_bang"]))
@pytest.mark.slow
def test_randomization_refused_by_name_or_every_draw_runs_physically(rnd, preset, seed, mode):
    try:
        env = SMAGripEnv(preset=preset, randomization=rnd, max_episode_s=10.0)
    except ParameterError as exc:
        assert_names_a_key(exc, ["randomization"])
        return
    run_physical(env, actions_for(seed, mode))


# ------------------------------------------------------------------ action sequences
@settings(max_examples=30, **SETTINGS)
@given(preset=st.sampled_from(["default", "thesis"]), scene=st.sampled_from(["full", "fast", "quasistatic"]),
       I_max=st.floats(0.1, L.CURRENT_LIMIT_A), dt=st.sampled_from([1e-3, 0.02, 0.05]), seed=st.integers(0, 2**16),
       mode=st.sampled_from(["random", "bang_bang", "full", "pwm", "out_of_box"]))
@pytest.mark.slow
def test_action_sequences_run_physically(preset, scene, I_max, dt, seed, mode):
    env = SMAGripEnv(preset=preset, scene=scene, I_max_A=I_max, dt_s=dt, max_episode_s=20.0)
    run_physical(env, actions_for(seed, mode))


@settings(max_examples=30, **SETTINGS)
@given(a=st.one_of(st.text(max_size=3), st.builds(complex, st.floats(-2, 2), st.floats(0.1, 2)),
                   st.just(None), st.booleans(), st.just([1.0, 2.0]), st.just(float("nan")), st.just(float("inf"))))
def test_non_actions_raise_value_error(a):
    env = _action_env()
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(a)


_ENV = []


def _action_env():
    if not _ENV:
        _ENV.append(SMAGripEnv(preset="thesis"))
    return _ENV[0]
