"""Regression tests of the ten cases of issue 14 (bad input at the edges), each as a class:
one clear error naming the key, or a run that stays physical; no traceback, no file left
behind by a failed CLI command. Also the limit tables themselves and docs/model.md "Limits".
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import sma_grip_env  # noqa: F401 (registers the envs)
from sma_grip_env import system as S
from sma_grip_env.cli import main
from sma_grip_env.envs.grip_env import SMAGripEnv
from sma_grip_env.envs.task import Randomization, RewardWeights, TaskConfig
from sma_grip_env.envs.vector_env import SMAGripVectorEnv
from sma_grip_env.params import DEFAULT, THESIS, FingerParams, ParameterError, override
from sma_grip_env.params import limits as L
from sma_grip_env.params.base import Limit, coerce
from sma_grip_env.params.sma import CoilParams, ForceParams, KineticsParams, ThermalParams
from sma_grip_env.physics import thermal

ROOT = Path(__file__).resolve().parents[1]
ENV = "sma_grip_env:SMAGrip-v0"


# ------------------------------------------------------------------ 1. thermal step at huge currents
@pytest.mark.parametrize("preset", [DEFAULT, override(DEFAULT, {"thermal": {"emissivity": 1.0}})], ids=["default", "eps1"])
@pytest.mark.parametrize("h", [5e-3, 0.02, 0.5])
def test_enthalpy_step_stays_above_ambient_and_monotone_in_current(preset, h):
    """The trapezoid's factor (m c - h G/2)/(m c + h G/2) went negative at 2000 A (G of the
    predictor's huge temperature): -89 K after one step (docs/model.md §5.2). Split steps keep
    T >= T_amb and T_1 increasing in the current, up to the accepted limit (and far beyond
    it for the ambient floor)."""
    p = preset.params
    I = np.linspace(0.0, L.CURRENT_LIMIT_A, 801)
    T1, xi1, _ = thermal.step_enthalpy(np.full_like(I, p.thermal.T_amb_K), np.zeros_like(I), I, h, p.coil, p.thermal,
                                       p.kinetics)
    assert np.all(T1 >= p.thermal.T_amb_K - 1e-9)
    assert np.all(np.diff(T1) >= 0.0)
    assert np.all((xi1 >= 0) & (xi1 <= 1))
    huge = np.array([100.0, 500.0, 2000.0, 5000.0])
    T1, _, e = thermal.step_enthalpy(np.full(4, p.thermal.T_amb_K), np.zeros(4), huge, h, p.coil, p.thermal, p.kinetics)
    assert np.all(T1 > p.thermal.T_amb_K + 100.0)   # at 5000 A the old step did not heat at all
    assert np.all(np.isfinite(T1))


def test_thermal_split_never_triggers_on_nominal_steps():
    p = DEFAULT.params
    k = thermal.thermal_k(p.coil, p.thermal)
    G = thermal.conductance_W_K(np.linspace(p.thermal.T_amb_K, 500.0, 50), p.coil, p.thermal)
    assert np.max(0.5 * 5e-3 * G) < 1e-2 * k.heat_capacity_J_K[0]   # far from h G = 2 m c


def test_current_beyond_the_limit_is_refused():
    with pytest.raises(ParameterError, match="I_max_A"):
        gym.make(ENV, I_max_A=2000.0)
    with pytest.raises(ParameterError, match="I_max_A"):
        gym.make(ENV, I_max_A=L.CURRENT_LIMIT_A * 1.001)
    env = gym.make(ENV, I_max_A=L.CURRENT_LIMIT_A, max_episode_s=10.0)
    env.reset(seed=0)
    for k in range(500):
        _, r, te, tr, _ = env.step(np.array([1.0 if (k // 25) % 2 == 0 else -1.0], dtype=np.float32))
        u = env.unwrapped
        assert u.state.T_K[0] >= u.task.preset.params.thermal.T_amb_K - 1e-9 and 0 <= u.state.xi[0] <= 1
        if te or tr:
            env.reset()


# ------------------------------------------------------------------ 2. NaN rewards from finite weights
@pytest.mark.parametrize("reward", [dict(time=1e307), dict(shaping=1e308), dict(damage=-1.0), dict(energy=np.nan)])
def test_reward_weights_out_of_range_are_refused(reward):
    with pytest.raises(ParameterError, match=f"reward.{next(iter(reward))}"):
        gym.make(ENV, reward=reward)


def test_largest_reward_weights_give_finite_rewards():
    big = {k: 1e6 for k, lim in L.REWARD.items() if k != "shaping_gamma" and lim.kind == "real"} | {"shaping_gamma": 1.0}
    env = SMAGripEnv(reward=big, T_max_C=100.0, T_damage_C=110.0, max_episode_s=5.0, I_max_A=L.CURRENT_LIMIT_A)
    env.reset(seed=0)
    for _ in range(250):
        _, r, te, tr, _ = env.step(np.array([1.0], dtype=np.float32))
        assert math.isfinite(r)
        if te or tr:
            break
    assert te   # the damage temperature ended it (the inf * 0 term of the old reward)


# ------------------------------------------------------------------ 3. unbounded parameters
@pytest.mark.parametrize("kw", [dict(stroke_reference_s=1e6), dict(stroke_reference_s=1e300), dict(dt_s=1000.0),
                                dict(dt_s=1e-310), dict(max_episode_s=1e9), dict(t_hold_s=1e300),
                                dict(n_cycles=10**9)])
def test_unbounded_parameters_are_refused(kw):
    with pytest.raises(ParameterError, match=next(iter(kw))):
        gym.make(ENV, **kw)


# ------------------------------------------------------------------ 4. randomization
@pytest.mark.parametrize("rnd, key", [
    ({"enabled": True, "T_amb_offset_K": (0, 100)}, "T_amb_offset_K"),
    ({"convection_scale": (2, 1)}, "convection_scale"),
    ({"convection_scale": (-1, -1)}, "convection_scale"),
    ({"transformation_offset_K": (-60.0, 0.0)}, "transformation_offset_K"),   # Mf below ambient at a corner
    ({"resistance_scale": "x"}, "resistance_scale"),
    ("yes", "randomization"),
])
def test_randomization_checked_at_construction(rnd, key):
    for make in (lambda: SMAGripEnv(randomization=rnd), lambda: SMAGripVectorEnv(num_envs=2, randomization=rnd)):
        with pytest.raises(ParameterError, match=key):
            make()


def test_randomization_corners_cover_the_box():
    corners = list(Randomization(convection_scale=(0.5, 2.0)).corners())
    assert len(corners) == 16
    assert {c["convection_scale"] for c in corners} == {0.5, 2.0}


def test_reward_must_be_a_mapping():
    with pytest.raises(ParameterError, match="reward"):
        gym.make(ENV, reward="x")


# ------------------------------------------------------------------ 5. types
@pytest.mark.parametrize("kw, key", [
    (dict(scene=["full"]), "scene"), (dict(hold_fraction=None), "hold_fraction"), (dict(T_max_C="abc"), "T_max_C"),
    (dict(dt_s=True), "dt_s"), (dict(n_cycles=True), "n_cycles"), (dict(n_cycles=2.0), "n_cycles"),
    (dict(I_max_A=np.bool_(True)), "I_max_A"), (dict(dt_s=[0.02]), "dt_s"), (dict(preset=5), "preset"),
])
def test_wrong_types_are_refused_by_name(kw, key):
    with pytest.raises(ParameterError, match=key):
        gym.make(ENV, **kw)


def test_numpy_scalars_are_numbers():
    env = gym.make(ENV, dt_s=np.float32(0.02), n_cycles=np.int64(3), I_max_A=np.float64(2.5))
    cfg = env.unwrapped.config
    assert type(cfg.dt_s) is float and type(cfg.n_cycles) is int and type(cfg.I_max_A) is float
    assert cfg.dt_s == float(np.float32(0.02))


# ------------------------------------------------------------------ 6. YAML overrides
@pytest.mark.parametrize("ov, key", [
    ({"coil": {"d_m": 5.0e-324}}, "coil.d_m"), ({"coil": {"n_loops": 6.8e-05}}, "coil.n_loops"),
    ({"finger": {"relax_flow_angle_rad": [0.0185]}}, "finger.relax_flow_angle_rad"),
    ({"finger": {"g_m_s2": 1.0e+6}}, "finger.g_m_s2"), ({"force": {"k_N_m": 1.0e+10}}, "force.k_N_m"),
    ({"sources": 5}, "sources"), ({"thermal": {"R_ohm": [3.8]}}, "thermal.R_ohm"),
    # in range, but no static equilibrium (without the contact stops the finger folds): says so
    ({"finger": {"E_Pa": 1e6, "contact_stiffness_Nm_per_rad": 0.0}}, "finger.E_Pa"),
])
def test_yaml_overrides_fail_cleanly(tmp_path, ov, key):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"base": "default", **ov}))
    with pytest.raises(ParameterError, match=re.escape(key)):
        gym.make(ENV, preset=str(path))
    assert main(["simulate", "--preset", str(path), "--current", "1", "--on-time", "1", "--duration", "1",
                 "--out", str(tmp_path / "o.csv")]) == 2
    assert not (tmp_path / "o.csv").exists()


def test_env_refuses_a_coil_that_cannot_make_its_task(tmp_path):
    """Two loops: the tendon's compliance lets the model find an equilibrium (simulate runs it),
    but the env's task cannot be built on it, and says which override is to blame."""
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"base": "default", "coil": {"n_loops": 2.0}}))
    with pytest.raises(ParameterError, match=re.escape("coil.n_loops")):
        gym.make(ENV, preset=str(path))


def test_no_static_equilibrium_message():
    with pytest.raises(ParameterError, match="no static equilibrium"):
        S.build_model(override(DEFAULT, {"finger": {"E_Pa": 1e6, "contact_stiffness_Nm_per_rad": 0.0}}).params)
    # with the contact stops (docs/model.md §2.10) the same soft finger rests on them instead
    m = S.build_model(override(DEFAULT, {"finger": {"E_Pa": 1e6}}).params)
    theta = S.equilibrium_theta(1.0, m)
    assert np.all(theta > m.finger.contact_angle_rad) and np.all(theta < m.finger.contact_angle_rad + np.radians(10))


# ------------------------------------------------------------------ 7. one time limit
@pytest.mark.parametrize("dt_s", [0.01, 0.02, 0.05])
def test_time_limit_is_max_episode_s_for_any_dt(dt_s):
    env = gym.make(ENV, dt_s=dt_s, max_episode_s=1.0, n_cycles=1)
    env.reset(seed=0)
    n = 0
    while True:
        n += 1
        _, _, te, tr, _ = env.step(np.array([-1.0], dtype=np.float32))
        if te or tr:
            break
    assert tr and n == round(1.0 / dt_s)


# ------------------------------------------------------------------ 8, 9. CLI: one line, exit 2, no file left
@pytest.mark.parametrize("argv", [
    ["simulate", "--current", "1e200", "--on-time", "1", "--duration", "1", "--out", "o.csv"],
    ["simulate", "--current", "1e6", "--on-time", "1", "--duration", "1", "--out", "o.csv"],
    ["simulate", "--current", "2", "--on-time", "1", "--duration", "1", "--out", "o.csv", "--plot", "/proc/p.png"],
    ["evaluate", "--seed", "-5", "--controller", "onoff"],
    ["evaluate", "--tune", "--json", "/proc/t.json"],
    ["evaluate", "--controller", "onoff", "--json", "ej.json", "--plots", "/proc/pl"],
    ["bench", "speed", "--markdown", "/proc/s.md"],
    ["bench", "stability", "--out", "/proc/st", "--quick"],
    ["bench", "speed", "--steps", "abc"],
    ["coil-design", "--force-austenite", "10", "--force-martensite", "2", "--stroke", "1e300", "--wire-diameter",
     "0.391", "--coil-diameter", "1.961"],
], ids=lambda a: " ".join(a[:2]) + " " + a[-1])
def test_cli_failures_are_one_line_and_leave_nothing(tmp_path, argv, capsys, monkeypatch):
    """In this process (``cli.main``, what ``sma-grip`` and ``python -m sma_grip_env`` call;
    tests/test_cli.py runs both entry points as subprocesses): an exception escaping main
    would fail the test, so "no traceback" is "main returned"."""
    from sma_grip_env.cli import main

    monkeypatch.chdir(tmp_path)
    try:
        code = main(argv)
    except SystemExit as e:      # argparse's own errors
        code = e.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("sma-grip: error:"), err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []   # nothing written, nothing half-written


@pytest.mark.slow
def test_simulate_writes_nothing_under_a_file_size_limit(tmp_path):
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000)); "
            "from sma_grip_env.cli import main; sys.exit(main(sys.argv[1:]))")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", code, "simulate", "--current", "2", "--on-time", "1", "--duration", "5",
                        "--dt", "0.001", "--out", "big.csv"], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_outputs_commit_all_or_nothing(tmp_path):
    from sma_grip_env.outputs import Outputs

    with pytest.raises(RuntimeError):
        with Outputs() as o:
            o.write_text(tmp_path / "a" / "x.txt", "x")
            (o.staging_dir(tmp_path / "b") / "y.txt").write_text("y")
            raise RuntimeError("the command failed")
    assert list(tmp_path.iterdir()) == []
    with Outputs() as o:
        o.write_text(tmp_path / "a" / "x.txt", "x")
        (o.staging_dir(tmp_path / "b") / "y.txt").write_text("y")
    assert (tmp_path / "a" / "x.txt").read_text() == "x" and (tmp_path / "b" / "y.txt").read_text() == "y"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a", "b", "x.txt", "y.txt"]


# ------------------------------------------------------------------ 10. actions
@pytest.mark.parametrize("action", ["-1", np.array([1 + 2j]), 1 + 0j, [True], None, np.array(["0.5"])],
                         ids=["str", "complex-array", "complex", "bool", "None", "str-array"])
def test_non_real_actions_raise(action):
    env = gym.make(ENV)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="real"):
        env.step(action)
    venv = SMAGripVectorEnv(num_envs=1)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="real"):
        venv.step(action)


def test_complex_actions_in_the_vector_env_raise():
    venv = SMAGripVectorEnv(num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="real"):
        venv.step(np.array([0.5 + 0.5j, 0.0]))


# ------------------------------------------------------------------ the limit tables and the docs
BLOCKS = [(FingerParams, L.FINGER), (CoilParams, L.COIL), (ThermalParams, L.THERMAL), (KineticsParams, L.KINETICS),
          (ForceParams, L.FORCE), (TaskConfig, L.TASK), (RewardWeights, L.REWARD), (Randomization, L.RANDOMIZATION)]


@pytest.mark.parametrize("cls, table", BLOCKS, ids=[c.__name__ for c, _ in BLOCKS])
def test_every_field_has_a_limit_with_a_reason(cls, table):
    names = {f.name for f in dataclasses.fields(cls)} - {"reward", "randomization"}
    assert names == set(table), f"fields without a limit: {names - set(table)}; stale: {set(table) - names}"
    for name, lim in table.items():
        assert lim.why, name
    assert L.TABLES[cls.__name__][1] is table


@pytest.mark.parametrize("preset", [THESIS, DEFAULT], ids=["thesis", "default"])
def test_presets_and_defaults_inside_their_limits(preset):
    for block, table in (("finger", L.FINGER), ("coil", L.COIL), ("thermal", L.THERMAL), ("kinetics", L.KINETICS),
                         ("force", L.FORCE)):
        obj = getattr(preset.params, block)
        for name, lim in table.items():
            coerce(f"{block}.{name}", getattr(obj, name), lim)
    for cls, table in BLOCKS[5:]:
        obj = cls()
        for name, lim in table.items():
            coerce(name, getattr(obj, name), lim)


def test_scene_choices_are_the_scenes():
    assert L.TASK["scene"].choices == tuple(S.SCENES)


def test_limit_refuses_bools_strings_nan_and_accepts_numpy():
    lim = Limit(0.0, 1.0, "x", lo_open=True)
    for bad in (True, np.bool_(False), "0.5", None, [0.5], float("nan"), float("inf"), 0.0, 1.5):
        with pytest.raises(ParameterError, match="key"):
            coerce("key", bad, lim)
    assert coerce("key", np.float32(0.5), lim) == 0.5 and type(coerce("key", np.float32(0.5), lim)) is float
    assert coerce("key", math.inf, Limit(0.0, 1.0, "rigid", inf_ok=True)) == math.inf


def test_docs_limits_table_matches_the_code():
    text = (ROOT / "docs" / "model.md").read_text()
    start = text.index("<!-- limits:begin -->")
    end = text.index("<!-- limits:end -->")
    assert text[start:end].split("\n", 1)[1].strip() == L.markdown_table().strip(), (
        "docs/model.md Limits table is stale: regenerate with "
        "python -c 'from sma_grip_env.params.limits import markdown_table; print(markdown_table())'")
