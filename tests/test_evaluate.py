"""The evaluation (sma_grip_env.evaluation) and ``sma-grip evaluate``: schema, errors, PPO loading."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sma_grip_env import evaluation as ev
from sma_grip_env.cli import COMMANDS, main
from sma_grip_env.controllers import make_controller
from sma_grip_env.controllers.ppo import PolicyNotFound, PPOController, find_policy_files

FAST = ["--episodes", "2", "--n-cycles", "1", "--no-progress"]


def assert_user_error(code: int, err: str) -> None:
    assert code == 2
    lines = err.strip("\n").splitlines()
    assert len(lines) == 1 and lines[0].startswith("sma-grip: error: "), err
    assert "Traceback" not in err


def check_schema(s: dict) -> None:
    for key in ev.SUMMARY_KEYS:
        assert key in s, key
    for key in ("episodes", "cycles", "overheat_episodes"):
        assert isinstance(s[key], int) and s[key] >= 0
    for key in ev.SUMMARY_KEYS:
        if key not in ("episodes", "cycles", "overheat_episodes"):
            assert s[key] is None or isinstance(s[key], float), key
    assert 0.0 <= s["success_rate"] <= 1.0


def test_evaluate_is_registered():
    assert "evaluate" in COMMANDS


def test_list(capsys):
    assert main(["evaluate", "--list"]) == 0
    out = capsys.readouterr().out
    for name in ("thesis-1.7A-3s", "onoff-tuned", "pwm-tuned", "thermostat-tuned", "optimal", "ppo"):
        assert name in out


@pytest.mark.slow
def test_json_schema_and_table(tmp_path, capsys):
    path = tmp_path / "out" / "summary.json"
    path.parent.mkdir()
    code = main(["evaluate", "--controller", "thermostat,optimal", *FAST, "--seed", "4", "--json", str(path)])
    out = capsys.readouterr().out
    assert code == 0
    data = json.loads(path.read_text())
    assert list(data) == ["thermostat", "optimal"]
    for name, s in data.items():
        check_schema(s)
        assert s["episodes"] == 2 and s["cycles"] == 2 and s["seed"] == 4 and s["n_cycles"] == 1
        assert s["success_rate"] == 1.0 and s["overheat_episodes"] == 0
        assert s["cycle_time_s_mean"] > s["close_latency_s_mean"] > 0
        assert s["energy_J_per_cycle_mean"] > 0 and s["grip_force_N_mean"] > 0
        assert name in out
    assert data["optimal"]["cycle_time_s_mean"] <= data["thermostat"]["cycle_time_s_mean"]
    assert data["optimal"]["cycle_time_bound_s_mean"] == pytest.approx(data["optimal"]["cycle_time_s_mean"])
    assert "vs optimal" in out and "lower bound" in out


def test_schema_with_no_completed_cycle():
    """A controller that never closes the finger: means are NaN in Python, null in JSON."""
    from sma_grip_env.controllers import OnOffController

    run = ev.run_episodes(OnOffController(current_A=0.0, on_time_s=0.0), episodes=1,
                          env_kwargs=ev.env_kwargs_for("thesis", max_episode_s=1.0))
    s = ev.summarize(run)
    assert s["cycles"] == 0 and math.isnan(s["cycle_time_s_mean"]) and s["success_rate"] == 0.0
    assert s["incomplete_episodes"] == 1
    cleaned = ev._json_clean({"x": s})["x"]
    check_schema(cleaned)
    assert cleaned["cycle_time_s_mean"] is None
    json.dumps(cleaned, allow_nan=False)


def test_same_episodes_for_every_controller():
    kw = ev.env_kwargs_for("default", randomize=True, n_cycles=1)
    a = ev.run_episodes(make_controller("thermostat"), episodes=3, seed=7, env_kwargs=kw, batch=2)
    b = ev.run_episodes(make_controller("thermostat"), episodes=3, seed=7, env_kwargs=kw, batch=3)
    assert [ep.seed for ep in a.episodes] == [7, 8, 9]
    assert [ep.cycles for ep in a.episodes] == [ep.cycles for ep in b.episodes]
    assert len({round(ep.cycles[0]["cycle_time_s"], 6) for ep in a.episodes}) > 1  # randomized: they differ


@pytest.mark.slow
def test_plots_and_traces(tmp_path, capsys):
    code = main(["evaluate", "--controller", "pwm,thermostat", *FAST, "--plots", str(tmp_path / "cmp")])
    assert code == 0
    for f in ("traces.png", "temperature.png", "austenite_fraction.png", "tendon_force.png", "joint_angles.png",
              "current.png", "trace_pwm.csv", "trace_thermostat.csv"):
        assert (tmp_path / "cmp" / f).stat().st_size > 0, f
    header = (tmp_path / "cmp" / "trace_pwm.csv").read_text().splitlines()[0]
    assert header.split(",") == list(ev.TRACE_COLUMNS)


@pytest.mark.parametrize("argv,needle", [
    (["--controller", "nope"], "unknown controller"),
    (["--controller", "onoff,nope"], "unknown controller"),
    (["--controller", "onoff", "--episodes", "0"], "--episodes"),
    (["--controller", "onoff", "--episodes", "-3"], "--episodes"),
    (["--controller", "onoff", "--episodes", "two"], "--episodes"),
    (["--controller", "ppo"], "--policy"),
    (["--controller", "ppo", "--policy", "/no/such/policy.zip"], "does not exist"),
    (["--controller", "onoff", "--policy", "x.zip"], "--policy"),
    (["--controller", "onoff", "--preset", "nope"], "unknown preset"),
    (["--episodes", "2"], "--controller"),
    (["--controller", "onoff,onoff"], "twice"),
])
def test_user_errors_exit_2(argv, needle, capsys):
    code = main(["evaluate", *argv])
    err = capsys.readouterr().err
    assert_user_error(code, err)
    assert needle in err


def test_policy_file_that_is_not_a_model(tmp_path, capsys):
    bad = tmp_path / "model.zip"
    bad.write_text("not a zip")
    assert_user_error(main(["evaluate", "--controller", "ppo", "--policy", str(bad), *FAST]), capsys.readouterr().err)
    empty = tmp_path / "run"
    empty.mkdir()
    code = main(["evaluate", "--controller", "ppo", "--policy", str(empty), *FAST])
    err = capsys.readouterr().err
    assert_user_error(code, err)
    assert "no model" in err


# --------------------------------------------------------------------------- PPO loader

@pytest.fixture(scope="module")
def tiny_ppo_run(tmp_path_factory) -> Path:
    """A freshly trained (one update, untrained in effect) PPO + VecNormalize in a run folder."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from sma_grip_env.envs.sb3 import SB3VecEnv

    run = tmp_path_factory.mktemp("ppo_run")
    venv = VecNormalize(SB3VecEnv(num_envs=2, preset="thesis", n_cycles=1, max_episode_s=2.0))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu",
                policy_kwargs={"net_arch": [8]})
    model.learn(total_timesteps=32)
    model.save(run / "model.zip")
    venv.save(str(run / "vecnormalize.pkl"))
    (run / "config.yaml").write_text("env_kwargs:\n  preset: thesis\n  n_cycles: 1\n  dt_s: 0.02\n")
    return run


def test_find_policy_files(tiny_ppo_run, tmp_path):
    model, stats = find_policy_files(tiny_ppo_run)
    assert model.name == "model.zip" and stats.name == "vecnormalize.pkl"
    model, stats = find_policy_files(tiny_ppo_run / "model.zip")
    assert stats is not None
    with pytest.raises(PolicyNotFound):
        find_policy_files(tmp_path / "missing")
    # agents/train_ppo.py layout: best_model.zip goes with best_vecnormalize.pkl
    import shutil

    run = tmp_path / "train_run"
    run.mkdir()
    for f in ("model.zip", "best_model.zip"):
        shutil.copy(tiny_ppo_run / "model.zip", run / f)
    for f in ("vecnormalize.pkl", "best_vecnormalize.pkl"):
        shutil.copy(tiny_ppo_run / "vecnormalize.pkl", run / f)
    model, stats = find_policy_files(run)
    assert (model.name, stats.name) == ("best_model.zip", "best_vecnormalize.pkl")
    assert find_policy_files(run / "model.zip")[1].name == "vecnormalize.pkl"


def test_ppo_controller_runs_on_single_and_vector_env(tiny_ppo_run):
    from sma_grip_env.envs.grip_env import SMAGripEnv

    c = PPOController(tiny_ppo_run)
    assert c.normalizer is not None
    assert c.train_env_kwargs == {"preset": "thesis", "n_cycles": 1, "dt_s": 0.02}
    assert c.env_mismatch({"preset": "default", "n_cycles": 3}) == []
    assert any("dt_s" in d for d in c.env_mismatch({"preset": "thesis", "dt_s": 0.01}))
    env = SMAGripEnv(preset="thesis")
    c.reset(env)
    obs, _ = env.reset(seed=0)
    a = c.act(obs)
    assert a.shape == (1,) and a.dtype == np.float32 and -1 <= a[0] <= 1
    run = ev.run_episodes(c, episodes=2, seed=0, env_kwargs=ev.env_kwargs_for("thesis", n_cycles=1,
                                                                              max_episode_s=2.0))
    assert len(run.episodes) == 2 and all(ep.steps > 0 for ep in run.episodes)
    check_schema(ev._json_clean(ev.summarize(run)))


def test_cli_ppo(tiny_ppo_run, tmp_path, capsys, monkeypatch):
    # the untrained policy never completes a cycle: cut the episodes short to keep this fast
    orig = ev.env_kwargs_for
    monkeypatch.setattr(ev, "env_kwargs_for", lambda *a, **k: {**orig(*a, **k), "max_episode_s": 2.0})
    path = tmp_path / "ppo.json"
    code = main(["evaluate", "--controller", "ppo", "--policy", str(tiny_ppo_run), "--preset", "thesis",
                 "--episodes", "1", "--n-cycles", "1", "--no-progress", "--json", str(path)])
    assert code == 0, capsys.readouterr().err
    check_schema(json.loads(path.read_text())["ppo"])


# --------------------------------------------------------------------------- tuning

def test_tuning_grid_picks_the_fastest_safe_setting():
    from sma_grip_env.controllers import tuning

    kw = ev.env_kwargs_for("thesis", n_cycles=1)
    pts = [{"current_A": 2.5, "on_time_s": t} for t in (0.5, 1.0, 1.2, 3.0)]
    rows = tuning.evaluate_grid("onoff", pts, episodes=20, seed=0, env_kwargs=kw)
    assert [r["settings"] for r in rows] == pts
    by_t = {r["settings"]["on_time_s"]: r for r in rows}
    assert by_t[0.5]["success_rate"] == 0.0          # too short: never closes
    assert by_t[3.0]["overheat_episodes"] == 1       # too long: overheats (one deterministic episode)
    best = tuning.pick_best(rows)
    assert best["settings"]["on_time_s"] in (1.0, 1.2)
    assert best["cycle_time_s_mean"] == min(r["cycle_time_s_mean"] for r in rows
                                            if r["success_rate"] == 1 and r["overheat_episodes"] == 0)


def test_cli_tune_with_small_grids(monkeypatch, capsys, tmp_path):
    from sma_grip_env.controllers import tuning

    small = {
        "onoff": (lambda task: [{"current_A": 2.5, "on_time_s": t} for t in (1.0, 1.2)],
                  lambda best, task: [best]),
        "pwm": (lambda task: [{"frequency_Hz": 10.0, "duty_close": 1.0, "duty_hold": d} for d in (0.3, 0.5)],
                lambda best, task: [best]),
        "thermostat": (lambda task: [{"close_offset_K": 5.0, "hold_offset_K": h, "band_K": 2.0} for h in (0.0, 2.0)],
                       lambda best, task: [best]),
    }
    monkeypatch.setattr(tuning, "KINDS", {k: (tuning.KINDS[k][0], *v) for k, v in small.items()})
    path = tmp_path / "tune.json"
    code = main(["evaluate", "--tune", "--preset", "thesis", "--n-cycles", "1", "--episodes", "3", "--no-progress",
                 "--json", str(path)])
    out = capsys.readouterr().out
    assert code == 0
    data = json.loads(path.read_text())
    assert set(data) == {"onoff", "pwm", "thermostat"}
    for kind, res in data.items():
        assert kind in out
        assert res["best"] is None or "settings" in res["best"]
