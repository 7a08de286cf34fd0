"""agents/sweep.py: the search-space file, a two-trial Tune sweep of train_ppo.train on a
local Ray (``num_cpus=2``) with the documented run folders and summary, and its resume."""

from __future__ import annotations

import csv
import importlib.util
import sys
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.xdist_group("ray")   # one local Ray at a time (scripts/test.sh runs -n 2)

ray = pytest.importorskip("ray")
pytest.importorskip("ray.tune")

ROOT = Path(__file__).resolve().parents[1]


def _load(name):
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "agents" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


sw = _load("sweep")

TINY = {"SMAGrip-v0": {
    "n_envs": 4, "n_timesteps": 1024, "n_steps": 128, "batch_size": 256, "n_epochs": 1, "gamma": 0.99,
    "policy_kwargs": {"net_arch": [16], "activation_fn": "tanh", "log_std_init": -1.0},
    "env_kwargs": {"n_cycles": 1, "max_episode_s": 8.0}}}


def test_shipped_space_loads():
    space = sw.load_space(ROOT / "configs" / "sweep.yaml")
    assert space.env_id == "SMAGrip-v0" and space.base_config.is_file()
    grid = [len(v["grid"]) for spec in [space.space] for v in spec.values() if "grid" in v]
    n = space.num_samples
    for g in grid:
        n *= g
    assert n >= 6                                       # issue 17: a sweep of at least six trials


@pytest.mark.parametrize("entry, needle", [
    ({"space": {"lr": {"grid": [1]}}}, "must start with args., hp. or env."),
    ({"space": {"hp.bogus": {"grid": [1]}}}, "'bogus' is not a hyperparameter"),
    ({"space": {"args.bogus": {"grid": [1]}}}, "'bogus' is not a train_ppo.Args field"),
    ({"space": {"hp.gamma": {"normal": [0, 1]}}}, "needs one of grid"),
    ({"args": {"nope": 1}}, "args.nope is not a train_ppo.Args field"),
    ({"scheduler": {"pbt": {}}}, "scheduler must be"),
    ({"typo": 1}, "unknown key"),
])
def test_bad_space_is_rejected(tmp_path, entry, needle):
    path = tmp_path / "space.yaml"
    path.write_text(yaml.safe_dump(entry))
    with pytest.raises(ValueError, match=needle):
        sw.load_space(path)


def test_trial_setup_sets_each_kind(tmp_path):
    base = tmp_path / "ppo.yaml"
    base.write_text(yaml.safe_dump(TINY))
    path = tmp_path / "space.yaml"
    path.write_text(yaml.safe_dump({"base_config": str(base), "args": {"eval_every": 512}}))
    space = sw.load_space(path)
    args = sw.trial_setup(space, {"args.seed": 3, "hp.learning_rate": 1e-3, "hp.policy_kwargs.log_std_init": -2.0,
                                  "env.n_cycles": 2}, tmp_path / "runs" / "t1")
    assert (args.seed, args.eval_every, args.run_name, Path(args.runs_dir)) == (3, 512, "t1", tmp_path / "runs")
    entry = yaml.safe_load(Path(args.config).read_text())["SMAGrip-v0"]
    assert entry["learning_rate"] == 1e-3 and entry["policy_kwargs"]["log_std_init"] == -2.0
    assert entry["env_kwargs"] == {"n_cycles": 2, "max_episode_s": 8.0} and entry["n_envs"] == 4


def test_objective_penalizes_overheating_and_failure():
    ok = {"cycle_time_s_mean": 21.0, "overheat_episodes": 0, "episodes": 4, "success_rate": 1.0}
    assert sw.objective_s(ok, 120.0) == 21.0
    assert sw.objective_s({**ok, "overheat_episodes": 1}, 120.0) == 21.0 + 250.0
    assert sw.objective_s({**ok, "cycle_time_s_mean": None, "success_rate": 0.0}, 120.0) == 120.0 + 1000.0


@pytest.mark.slow
def test_two_trial_sweep_then_resume(tmp_path):
    base = tmp_path / "ppo.yaml"
    base.write_text(yaml.safe_dump(TINY))
    space = tmp_path / "space.yaml"
    space.write_text(yaml.safe_dump({
        "name": "tiny", "base_config": str(base),
        "args": {"eval_every": 1024, "eval_episodes": 2, "checkpoint_every": 100000},
        "space": {"args.seed": {"grid": [0, 1]}}, "scheduler": {"fifo": {}}}))
    args = sw.Args(space=str(space), runs_dir=str(tmp_path / "runs"))
    from sma_grip_env.distributed import init_ray

    init_ray(num_cpus=2)   # ray.init(num_cpus=2, ...), workers at our niceness
    try:
        rows = sw.sweep(args)
        assert len(rows) == 2 and {r["status"] for r in rows} == {"finished"}
        assert sorted(r["config"] for r in rows) == ["args.seed=0", "args.seed=1"]
        sweep_dir = tmp_path / "runs" / "tiny"
        for r in rows:
            run = tmp_path / "runs" / r["run_dir"]
            for f in ("model.zip", "config.yaml", "evaluations.csv", "progress.csv", "hyperparameters.yaml"):
                assert (run / f).is_file(), (run, f)
            evals = list(csv.DictReader((run / "evaluations.csv").open()))
            assert r["timesteps"] == int(evals[-1]["timesteps"]) == 1024
            assert r["episodes"] == 2 and 0.0 <= r["success_rate"] <= 1.0
        table = list(csv.DictReader((sweep_dir / "summary.csv").open()))
        assert [t["trial"] for t in table] == [r["trial"] for r in rows]
        assert (sweep_dir / "summary.md").read_text().count("\n") == 4
        resumed = sw.sweep(sw.Args(space=str(space), runs_dir=str(tmp_path / "runs"), resume=True))
        assert resumed == rows                              # finished trials are kept, none re-run
    finally:
        ray.shutdown()
