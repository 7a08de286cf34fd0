"""The learnability options of the task (issue 13): the decision interval (``action_repeat``)
and the Markov observation (``markov_observation``) — same physics, same objective.

Everything is checked against the plain env (``action_repeat=1``) stepped by hand: the
decision-level env must be that env with the action held for ``k`` physics steps.
"""

from __future__ import annotations

import numpy as np
import pytest

import sma_grip_env  # noqa: F401  (registers the ids)
from sma_grip_env.envs import task as tk
from sma_grip_env.envs.grip_env import SMAGripEnv
from sma_grip_env.envs.observation import N_OBS, N_OBS_MARKOV, OBS_NAMES
from sma_grip_env.envs.vector_env import SMAGripVectorEnv
from sma_grip_env.params import ParameterError
from sma_grip_env.physics import finger as fg

FAST = {"scene": "fast"}
T_C, GRIP, HOLDING = OBS_NAMES.index("temperature_C"), OBS_NAMES.index("grip_command"), OBS_NAMES.index("holding")
SHAPED = {"shaping": 1.0, "shaping_thermal": 1.0}


def relay(obs, T_on_C: float = 95.0) -> float:
    """A bang-bang policy of the observation: full current while closing or holding below T_on_C."""
    return 1.0 if obs[GRIP] > 0.5 and obs[T_C] < T_on_C else -1.0


def _potential(env: SMAGripEnv) -> float:
    st, bk, task = env.state, env.book, env.task
    ex = fg.tendon_excursion(fg.theta_from_q(st.q), task.model.finger)
    return float(tk.potential(bk.phase, bk.cycle, ex, st.T_K, task)[0])


@pytest.mark.parametrize("k", [2, 5])
def test_action_repeat_is_the_plain_env_with_the_action_held(k):
    """Observations, termination, cycle metrics and the summed unshaped reward of a whole episode
    (three cycles, a relay policy) equal those of the plain env stepped k times per decision."""
    dec = SMAGripEnv(action_repeat=k, **FAST)
    ref = SMAGripEnv(**FAST)
    o_d, _ = dec.reset(seed=0)
    o_r, _ = ref.reset(seed=0)
    cyc_d, cyc_r = [], []
    for _ in range(100_000):
        a = np.array([relay(o_d)], dtype=np.float32)
        o_d, r_d, te_d, tr_d, i_d = dec.step(a)
        r_sum, cost = 0.0, 0.0
        for _ in range(k):
            o_r, r, te_r, tr_r, i_r = ref.step(a)
            r_sum += r
            cost += i_r["cost"]
            if "cycle" in i_r:
                cyc_r.append(i_r["cycle"])
            if te_r or tr_r:
                break
        if "cycle" in i_d:
            cyc_d.append(i_d["cycle"])
        np.testing.assert_array_equal(o_d, o_r)
        assert (te_d, tr_d) == (te_r, tr_r)
        assert r_d == pytest.approx(r_sum, rel=1e-12, abs=1e-12)
        assert i_d["cost"] == cost
        if te_d or tr_d:
            break
    assert te_d and len(cyc_d) == 3
    assert cyc_d == cyc_r
    assert i_d["episode_metrics"]["episode_steps"] == i_r["episode_metrics"]["episode_steps"]


def test_action_repeat_shaping_is_potential_based_per_decision():
    """With shaping and discount g, a decision pays the plain env's rewards summed at g = 1 plus
    (g - 1) phi(end): g phi(end) - phi(start) over the decision (Ng et al. 1999 at the decision
    level), so the discounted shaping of an episode telescopes."""
    g, k = 0.97, 4
    dec = SMAGripEnv(action_repeat=k, reward={**SHAPED, "shaping_gamma": g}, **FAST)
    ref = SMAGripEnv(reward={**SHAPED, "shaping_gamma": 1.0}, **FAST)
    o_d, _ = dec.reset(seed=0)
    ref.reset(seed=0)
    for n in range(400):
        a = np.array([relay(o_d)], dtype=np.float32)
        o_d, r_d, te, tr, _ = dec.step(a)
        r_sum = sum(ref.step(a)[1] for _ in range(k))
        assert r_d == pytest.approx(r_sum + (g - 1.0) * _potential(ref), rel=1e-10, abs=1e-10), n
        assert not (te or tr)


def test_markov_observation_appends_the_relaxation_state_cycles_and_time_left():
    env = SMAGripEnv(markov_observation=True, action_repeat=5)
    plain = SMAGripEnv(action_repeat=5)
    assert env.observation_space.shape == (N_OBS_MARKOV,) and env.observation_space.dtype == np.float32
    o, _ = env.reset(seed=0)
    p, _ = plain.reset(seed=0)
    for _ in range(300):
        a = np.array([relay(o)], dtype=np.float32)
        o, *_ = env.step(a)
        p, *_ = plain.step(a)
        np.testing.assert_array_equal(o[:N_OBS], p)
        np.testing.assert_array_equal(o[N_OBS:N_OBS + 3], env.state.theta_v[0].astype(np.float32))
        assert o[N_OBS + 3] == env.config.n_cycles - env.book.cycle[0]
        assert o[N_OBS + 4] == pytest.approx(env.config.max_episode_s - env.book.ep_steps[0] * env.config.dt_s,
                                             abs=1e-4)
    assert env.book.cycle[0] >= 1 and o[N_OBS + 3] < env.config.n_cycles   # a cycle was completed on the way
    assert np.any(o[N_OBS:N_OBS + 3] != o[2:5])                           # the relaxed angles lag the joints


def test_vector_env_with_the_options_matches_single_envs():
    kw = {"action_repeat": 3, "markov_observation": True, "randomization": True, **FAST}
    venv = SMAGripVectorEnv(num_envs=3, **kw)
    envs = [SMAGripEnv(**kw) for _ in range(3)]
    ov, _ = venv.reset(seed=5)
    os_ = [e.reset(seed=5 + i)[0] for i, e in enumerate(envs)]
    for _ in range(200):
        a = np.array([[relay(o)] for o in ov], dtype=np.float32)
        ov, rv, tev, trv, _ = venv.step(a)
        for i, e in enumerate(envs):
            o, r, te, tr, _ = e.step(a[i])
            np.testing.assert_array_equal(ov[i], o)
            assert rv[i] == r and tev[i] == te and trv[i] == tr


def test_decision_interval_longer_than_the_hold_is_rejected():
    with pytest.raises(ParameterError, match="action_repeat"):
        SMAGripEnv(action_repeat=60)          # 1.2 s > t_hold_s = 1 s
    for bad in (0, 1.5, True, "5"):
        with pytest.raises(ParameterError, match="action_repeat"):
            SMAGripEnv(action_repeat=bad)


def test_docstring_observation_tables_are_generated_from_the_layout():
    from sma_grip_env.envs.observation import OBS_TABLE_MARKOV

    doc = SMAGripEnv.__doc__
    for i, (name, unit, lo, hi) in enumerate(OBS_TABLE_MARKOV):
        assert f"| {i} | {name}" in doc and f"| {unit} | {lo:g} | {hi:g} |" in doc
    assert "{observation_table}" not in doc and "{markov_rows}" not in doc


def test_release_interlock_is_the_plain_env_with_the_current_off_while_releasing():
    """With ``release_interlock`` the action is ignored while the finger opens: a relay that asks
    for full current while releasing (which would keep the finger shut) runs the episode of the
    plain env with "off" in those steps. The optimal controller's schedule is zero there only
    where its pre-heat search (plain env) chooses none: measured on the default env, none in any
    of the 3 cycles (bound 20.153 s, the same as the interlocked env's); on randomized episodes
    it is chosen (seed 0: I_max for 20.1 ms at the end of cycle 2's opening; docs/controllers.md)."""
    env = SMAGripEnv(release_interlock=True, **FAST)
    ref = SMAGripEnv(**FAST)
    o, _ = env.reset(seed=0)
    o_r, _ = ref.reset(seed=0)
    n_released = 0
    for _ in range(20_000):
        released = o_r[GRIP] < 0.5
        n_released += released
        a = np.array([1.0 if released else relay(o, 105.0)], dtype=np.float32)   # full current while releasing
        o, r, te, tr, info = env.step(a)
        o_r, r_r, te_r, tr_r, info_r = ref.step(np.array([-1.0 if released else relay(o_r, 105.0)], dtype=np.float32))
        np.testing.assert_array_equal(o, o_r)
        assert (r, te, tr, info["current_A"]) == (r_r, te_r, tr_r, info_r["current_A"])
        if te or tr:
            break
    assert n_released > 0 and info["episode_metrics"]["cycles_completed"] >= 1
