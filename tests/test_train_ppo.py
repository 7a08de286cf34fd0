"""agents/train_ppo.py: config loading and validation, and a smoke training run through
the same script that writes the documented run folder."""

from __future__ import annotations

import csv
import importlib.util
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


def _load_script():
    spec = importlib.util.spec_from_file_location("train_ppo", ROOT / "agents" / "train_ppo.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["train_ppo"] = mod
    spec.loader.exec_module(mod)
    return mod


tp = _load_script()


def _write_config(tmp_path, name="ppo.yaml", **entry):
    """A one-entry (SMAGrip-v0) config file of the given keys; returns (its path, the entry)."""
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"SMAGrip-v0": entry}))
    return path, entry


@pytest.mark.parametrize("env_id", ["SMAGrip-v0", "SMAGripThesis-v0"])
def test_shipped_config_loads_with_floats(env_id):
    cfg = tp.load_config(str(ROOT / "configs" / "ppo.yaml"), env_id)
    assert isinstance(cfg.n_timesteps, float) and isinstance(cfg.learning_rate, float)  # !!float exponents
    assert cfg.n_envs >= 1 and 0 < cfg.gamma <= 1


@pytest.mark.parametrize("entry,needle", [
    ({"n_envs": 2, "n_timesteps": 10, "bogus": 1}, "unknown key"),
    ({"n_envs": 0, "n_timesteps": 10}, "positive"),
    ({"n_envs": 2, "n_timesteps": 10, "gamma": 1.5}, "gamma"),
    ({"n_envs": 2, "n_timesteps": 10, "policy_kwargs": {"activation_fn": "sigmoid"}}, "activation_fn"),
    ({"n_envs": 2, "n_timesteps": 10, "learning_rate_schedule": "cosine"}, "learning_rate_schedule"),
    ({"n_envs": 2, "n_timesteps": 10, "warm_start": {"controler": "optimal"}}, "warm_start"),
])
def test_bad_config_is_rejected(tmp_path, entry, needle):
    path, _ = _write_config(tmp_path, **entry)
    with pytest.raises(ValueError, match=needle):
        tp.load_config(str(path), "SMAGrip-v0")
    with pytest.raises(ValueError, match="no entry"):
        tp.load_config(str(path), "SMAGripThesis-v0")


def test_warm_start_from_the_config_and_command_line_overrides():
    cfg = tp.load_config(str(ROOT / "configs" / "ppo.yaml"), "SMAGrip-v0")
    a = tp.resolve_warm_start(tp.parse_args([]), cfg)
    assert (a.bc_from, a.bc_margin_s, a.freeze_normalization, a.value_warmup_steps) == ("optimal", 0.02, True, 100_000)
    b = tp.resolve_warm_start(tp.parse_args(["--bc-from", "thermostat-tuned", "--bc-epochs", "7"]), cfg)
    assert (b.bc_from, b.bc_epochs, b.bc_margin_s) == ("thermostat-tuned", 7, 0.02)
    assert tp.resolve_warm_start(tp.parse_args(["--bc-from", "none"]), cfg).bc_from == ""
    scratch = tp.load_config(str(ROOT / "configs" / "ppo-scratch.yaml"), "SMAGrip-v0")
    assert tp.resolve_warm_start(tp.parse_args([]), scratch).bc_from == ""


def test_smoke_training_writes_the_run_folder(tmp_path):
    path, entry = _write_config(tmp_path, "ppo.yaml", **{
        "n_envs": 4, "n_timesteps": 1024, "n_steps": 128, "batch_size": 256, "n_epochs": 1, "gamma": 0.99,
        "policy_kwargs": {"net_arch": [16], "activation_fn": "tanh", "log_std_init": -1.0},
        "env_kwargs": {"n_cycles": 1, "max_episode_s": 8.0}})
    rc = tp.main(["--config", str(path), "--runs-dir", str(tmp_path / "runs"), "--run-name", "smoke",
                  "--eval-every", "512", "--eval-episodes", "2", "--checkpoint-every", "512", "--no-progress"])
    assert rc == 0
    run = tmp_path / "runs" / "smoke"
    for f in ("model.zip", "vecnormalize.pkl", "config.yaml", "evaluations.csv", "progress.csv", "learning_curve.png"):
        assert (run / f).is_file() and (run / f).stat().st_size > 0, f
    assert list((run / "checkpoints").glob("ppo_*_steps.zip"))
    resolved = yaml.safe_load((run / "config.yaml").read_text())
    # the resolved config: arguments, hyperparameters, env kwargs (with the derived shaping
    # discount = the agent's gamma), the wall time
    assert resolved["hyperparameters"]["n_envs"] == 4 and resolved["total_timesteps"] == 1024
    assert resolved["env_kwargs"]["reward"] == {"shaping": 1.0, "shaping_thermal": 1.0, "shaping_gamma": 0.99}
    assert resolved["env_kwargs"]["n_cycles"] == 1 and resolved["wall_time_s"] > 0
    rows = list(csv.DictReader((run / "evaluations.csv").open()))
    assert [int(r["timesteps"]) for r in rows][:2] == [512, 1024]
    assert {"cycle_time_s_mean", "overheat_episodes", "success_rate"} <= set(rows[0])
    # the run folder is what `sma-grip evaluate --controller ppo --policy` loads
    from sma_grip_env import evaluation as ev
    from sma_grip_env.controllers.ppo import PPOController

    ctrl = PPOController(str(run))
    r = ev.run_episodes(ctrl, episodes=1, seed=0, env_kwargs=ev.env_kwargs_for("default", n_cycles=1, max_episode_s=4.0))
    assert len(r.episodes) == 1


def test_reselection_keeps_the_best_candidate_on_fresh_episodes(tmp_path, monkeypatch):
    """--reselect-episodes: the top periodic candidates and the last model are re-evaluated on
    episodes of their own (seeds 20000+), the winner by the same key becomes best_model, and the
    candidates' folder is removed. The evaluations are scripted: periodically every model looks
    perfect (the later, the faster: 768 is the periodic choice); on the fresh episodes only the
    512-step model succeeds always."""
    calls = []

    def scripted(model, vecnorm, env_kwargs, n_episodes, seed, randomize):
        t = int(model.num_timesteps)
        calls.append((seed, t, n_episodes))
        fresh = seed >= 20_000
        ok = 1.0 if not fresh or t == 512 else 0.75
        return {"cycle_time_s_mean": 30.0 - t / 1000, "overheat_episodes": 0, "success_rate": ok,
                "cycles": 3 * n_episodes, "episodes": n_episodes}

    monkeypatch.setattr(tp, "evaluate_policy", scripted)
    path, entry = _write_config(tmp_path, "ppo.yaml", **{
        "n_envs": 2, "n_timesteps": 768, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "gamma": 0.99,
        "policy_kwargs": {"net_arch": [8], "activation_fn": "tanh", "log_std_init": -1.0},
        "env_kwargs": {"n_cycles": 1, "max_episode_s": 4.0}})
    res = tp.train(tp.parse_args(["--config", str(path), "--runs-dir", str(tmp_path), "--run-name", "r",
                                  "--randomize", "--eval-every", "256", "--eval-episodes", "2",
                                  "--reselect-episodes", "5", "--reselect-top", "2", "--no-progress"]))
    periodic = [t for seed, t, _ in calls if seed < 20_000]
    fresh = [(seed, t, n) for seed, t, n in calls if seed >= 20_000]
    assert periodic[:3] == [256, 512, 768]
    # the 2 fastest periodic candidates (the latest) and the last one, each once, on 5 fresh episodes
    assert sorted(t for _, t, _ in fresh) == [512, 768] and {(s, n) for s, _, n in fresh} == {(20_000, 5)}
    run = tmp_path / "r"
    assert not (run / "candidates").exists()
    rows = list(csv.DictReader((run / "reselection.csv").open()))
    assert sorted(int(r["timesteps"]) for r in rows) == [512, 768]
    win = 512
    assert res["best"]["timesteps"] == win and res["best"]["success_rate"] == 1.0
    from stable_baselines3 import PPO

    assert PPO.load(run / "best_model.zip", device="cpu").num_timesteps == win
    resolved = yaml.safe_load((run / "config.yaml").read_text())
    assert resolved["reselection"]["best"]["timesteps"] == win and resolved["reselection"]["seed"] == 20_000


@pytest.mark.slow
def test_sac_from_the_same_script(tmp_path):
    """algo: SAC in the config trains SAC with its own keys (algo_kwargs) and the same run folder,
    evaluation and env options; a PPO-only warm start is refused for it."""
    path, entry = _write_config(tmp_path, "sac.yaml", **{
        "algo": "SAC", "n_envs": 2, "n_timesteps": 400, "batch_size": 32, "gamma": 0.99,
        "policy_kwargs": {"net_arch": [16], "activation_fn": "relu"},
        "algo_kwargs": {"buffer_size": 1000, "learning_starts": 100, "train_freq": 1, "gradient_steps": 1},
        "env_kwargs": {"n_cycles": 1, "max_episode_s": 4.0, "action_repeat": 5, "release_interlock": True}})
    res = tp.train(tp.parse_args(["--config", str(path), "--runs-dir", str(tmp_path), "--eval-every", "200",
                                  "--eval-episodes", "2", "--no-progress"]))
    run = tmp_path / "sac-SMAGrip-s0"
    assert res["run_dir"] == str(run) and (run / "model.zip").is_file() and len(res["history"]) >= 2
    from stable_baselines3 import SAC

    model = SAC.load(run / "model.zip", device="cpu")
    assert model.batch_size == 32 and model.learning_starts == 100
    with pytest.raises(ValueError, match="warm_start"):
        tp.PPOConfig(**{**entry, "warm_start": {"controller": "optimal"}})
    with pytest.raises(ValueError, match="algo"):
        tp.PPOConfig(**{**entry, "algo": "DQN"})


@pytest.mark.slow
def test_behaviour_cloning_warm_start_fits_the_controller(tmp_path):
    """--bc-from: the cloned actor reproduces the demonstrating controller's actions (small
    MSE in action space), the clone is evaluated at timestep 0, and the critic warm-up runs."""
    path, entry = _write_config(tmp_path, "ppo.yaml", **{
        "n_envs": 2, "n_timesteps": 512, "n_steps": 128, "batch_size": 128, "n_epochs": 1, "gamma": 0.999,
        "policy_kwargs": {"net_arch": [32, 32], "activation_fn": "tanh", "log_std_init": -2.0},
        "env_kwargs": {"n_cycles": 1, "max_episode_s": 8.0}})
    rc = tp.main(["--config", str(path), "--runs-dir", str(tmp_path), "--run-name", "bc", "--bc-from", "thermostat-tuned",
                  "--bc-episodes", "2", "--bc-epochs", "150", "--value-warmup-steps", "256", "--eval-every", "100000",
                  "--eval-episodes", "2", "--no-progress"])
    assert rc == 0
    resolved = yaml.safe_load((tmp_path / "bc" / "config.yaml").read_text())
    bc = resolved["behaviour_cloning"]
    # 2 episodes of 8 s at 20 ms; the relay acts at +-1, so an untrained actor (mean ~0) has MSE ~1
    assert bc["samples"] == 2 * 400 and bc["mse"] < 0.1
    rows = list(csv.DictReader((tmp_path / "bc" / "evaluations.csv").open()))
    assert int(rows[0]["timesteps"]) == 0


def test_shipped_policy_loads_and_completes_two_episodes():
    """runs/ppo-default (docs/ppo.md) on the default env: both episodes complete every cycle,
    hold the finger closed and never exceed T_max."""
    from sma_grip_env import evaluation as ev
    from sma_grip_env.controllers.ppo import PPOController

    ctrl = PPOController(ROOT / "runs" / "ppo-default")
    assert ctrl.model_path.name == "best_model.zip" and ctrl.stats_path.name == "best_vecnormalize.pkl"
    # trained from scratch with the learnable-task options (configs/ppo-scratch.yaml): evaluated with them
    assert ctrl.interface_kwargs() == {"action_repeat": 5, "markov_observation": True, "release_interlock": True}
    kw = {**ev.env_kwargs_for("default"), **ctrl.interface_kwargs()}
    assert ctrl.env_mismatch(kw) == []
    run = ev.run_episodes(ctrl, episodes=2, seed=0, env_kwargs=kw, record_trace=False)
    s = ev.summarize_episodes(run.episodes, run.task)
    assert s["episodes"] == 2 and s["cycles"] == 2 * 3
    assert s["overheat_episodes"] == 0 and s["success_rate"] == 1.0


def test_resolved_config_paths_are_repo_relative():
    assert tp.repo_relative(ROOT / "configs" / "ppo.yaml") == "configs/ppo.yaml"
    assert tp.repo_relative(str(ROOT / "runs")) == "runs"
    args = tp.parse_args([])
    assert (tp.repo_relative(args.config), tp.repo_relative(args.runs_dir)) == ("configs/ppo.yaml", "runs")


def _strings(node):
    if isinstance(node, dict):
        for v in node.values():
            yield from _strings(v)
    elif isinstance(node, list):
        for v in node:
            yield from _strings(v)
    elif isinstance(node, str):
        yield node


@pytest.mark.parametrize("run", ["ppo-default", "ppo-scratch", "ppo-default-rand", "ppo-bc"])
def test_shipped_configs_say_what_the_policy_was_trained_with(run):
    """runs/*/config.yaml: no absolute path of any machine, and the full reward of training
    (the env's default since issue 18 is no shaping): loading it reproduces the training env."""
    import gymnasium as gym

    from sma_grip_env.controllers.ppo import PPOController

    data = yaml.safe_load((ROOT / "runs" / run / "config.yaml").read_text())
    assert not [v for v in _strings(data) if v.startswith("/") or ":\\" in v]
    ctrl = PPOController(ROOT / "runs" / run)
    assert ctrl.train_env_kwargs["reward"] == {"shaping": 1.0, "shaping_thermal": 1.0, "shaping_gamma": 0.998}
    w = gym.make("sma_grip_env:SMAGrip-v0", **ctrl.train_env_kwargs).unwrapped.config.reward
    assert (w.shaping, w.shaping_thermal, w.shaping_gamma) == (1.0, 1.0, 0.998)
