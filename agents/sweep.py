"""Ray Tune sweep of agents/train_ppo.py: every point of a search space is a training run.

    .venv/bin/python agents/sweep.py --space configs/sweep.yaml
    .venv/bin/python agents/sweep.py --space configs/sweep.yaml --resume   # after an interruption

The search space (a YAML file under configs/, see configs/sweep.yaml) names the base
hyperparameter file, the fixed ``train_ppo.Args`` of every trial and the swept values of
``args.*`` (e.g. the seed, ``randomize``), ``hp.*`` (a key of the hyperparameter entry,
``hp.policy_kwargs.log_std_init`` for a nested one) and ``env.*`` (an env option of the
config's ``env_kwargs``), each as ``{grid: [...]}``, ``{choice: [...]}``, ``{uniform: [lo,
hi]}``, ``{loguniform: [lo, hi]}`` or ``{randint: [lo, hi]}`` (Tune's search-space API).

Each trial runs ``train_ppo.train(args, report)``: ``report`` passes every periodic
evaluation to Tune, whose scheduler (ASHA by default: ``scheduler`` in the YAML) stops the
worst trials early on ``objective_s`` (minimized): the mean cycle time of the evaluation
plus ``PENALTY_S`` per overheated episode fraction and per missing success fraction, so
a fast policy that overheats or drops the finger never ranks first (no completed cycle:
the env's episode length). Each trial's run folder is the layout of train_ppo.py
(``runs/<sweep>/<trial>/``: model.zip, best_model.zip, config.yaml, evaluations.csv, ...);
Tune's own state is in ``runs/<sweep>/tune/``. At the end ``runs/<sweep>/summary.csv`` and
``summary.md`` list trial × config × best evaluation (train_ppo's choice: fewest overheats,
then highest success, then shortest cycle) × overheats × success × timesteps × run folder.

``--resume`` continues an interrupted sweep with ``Tuner.restore``: finished trials are
kept, unfinished ones start again (train_ppo has no mid-run checkpoint to resume from).
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
PENALTY_S = 1000.0
SPACE_KINDS = ("grid", "choice", "uniform", "loguniform", "randint")
PREFIXES = ("args", "hp", "env")
SUMMARY_COLUMNS = ("trial", "config", "best_cycle_time_s", "overheat_episodes", "episodes", "success_rate",
                   "best_timesteps", "timesteps", "objective_s", "status", "run_dir")


def _load_train_ppo():
    if "train_ppo" in sys.modules:
        return sys.modules["train_ppo"]
    spec = importlib.util.spec_from_file_location("train_ppo", ROOT / "agents" / "train_ppo.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["train_ppo"] = mod
    spec.loader.exec_module(mod)
    return mod


@dataclass
class Args:
    """Command-line arguments (``--flag-name`` for each field)."""

    space: str = str(ROOT / "configs" / "sweep.yaml")
    """the search space (YAML, see the module docstring)"""
    name: str = ""
    """sweep folder under runs_dir (default: the space's ``name``)"""
    runs_dir: str = str(ROOT / "runs")
    """where the sweep folder is written"""
    num_samples: int = 0
    """samples of the space (grid points are repeated this often; 0 = the space's ``num_samples``)"""
    total_timesteps: int = 0
    """override every trial's timesteps (0 = the space's ``args.total_timesteps`` or the config's)"""
    max_concurrent: int = 0
    """trials at once (0 = as many as the cluster's CPUs allow at cpus_per_trial)"""
    cpus_per_trial: float = 1.0
    """CPUs reserved per trial"""
    address: str = ""
    """Ray cluster to join ("" = a local Ray sized to the machine; "auto"; "ray://host:port")"""
    resume: bool = False
    """continue the sweep in runs_dir/name with Tuner.restore"""


# ------------------------------------------------------------------ the search space
@dataclass(frozen=True)
class Space:
    name: str
    env_id: str
    base_config: Path
    args: dict[str, Any]
    space: dict[str, dict[str, Any]]
    num_samples: int
    metric: str
    scheduler: dict[str, Any]


def load_space(path: str | Path) -> Space:
    """Read and check a search-space YAML (ValueError naming the key)."""
    path = Path(path)
    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping")
    known = {"name", "env_id", "base_config", "args", "space", "num_samples", "scheduler"}
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {sorted(unknown)} (known: {sorted(known)})")
    tp = _load_train_ppo()
    arg_names = {f.name for f in dataclasses.fields(tp.Args)}
    fixed = dict(data.get("args") or {})
    for k in fixed:
        if k not in arg_names:
            raise ValueError(f"{path}: args.{k} is not a train_ppo.Args field")
    space = dict(data.get("space") or {})
    hp_names = {f.name for f in dataclasses.fields(tp.PPOConfig)}
    for key, spec in space.items():
        prefix, _, rest = key.partition(".")
        if prefix not in PREFIXES or not rest:
            raise ValueError(f"{path}: space key {key!r} must start with args., hp. or env.")
        if prefix == "args" and rest not in arg_names:
            raise ValueError(f"{path}: space key {key!r}: {rest!r} is not a train_ppo.Args field")
        if prefix == "hp" and rest.split(".")[0] not in hp_names:
            raise ValueError(f"{path}: space key {key!r}: {rest.split('.')[0]!r} is not a hyperparameter")
        if not (isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in SPACE_KINDS):
            raise ValueError(f"{path}: space key {key!r} needs one of {', '.join(SPACE_KINDS)}, got {spec!r}")
        values = next(iter(spec.values()))
        if not isinstance(values, list) or not values:
            raise ValueError(f"{path}: space key {key!r}: expected a list of values")
    base = Path(data.get("base_config", "configs/ppo-scratch.yaml"))
    base = base if base.is_absolute() else ROOT / base
    env_id = str(data.get("env_id", "SMAGrip-v0"))
    tp.load_config(str(base), env_id)   # a bad base config fails here, before Ray starts
    sched = dict(data.get("scheduler") or {"asha": {}})
    if len(sched) != 1 or next(iter(sched)) not in ("asha", "fifo"):
        raise ValueError(f"{path}: scheduler must be {{asha: {{...}}}} or {{fifo: {{}}}}, got {sched!r}")
    return Space(name=str(data.get("name", path.stem)), env_id=env_id, base_config=base, args=fixed, space=space,
                 num_samples=int(data.get("num_samples", 1)), metric="objective_s", scheduler=sched)


def param_space(space: Space) -> dict[str, Any]:
    """Tune's param_space: one entry per swept key (flat, dotted names)."""
    from ray import tune

    make = {"grid": tune.grid_search, "choice": tune.choice, "uniform": lambda v: tune.uniform(*v),
            "loguniform": lambda v: tune.loguniform(*v), "randint": lambda v: tune.randint(*v)}
    return {key: make[kind](values) for key, spec in space.space.items() for kind, values in spec.items()}


def trial_setup(space: Space, config: dict[str, Any], run_dir: Path, total_timesteps: int = 0):
    """(train_ppo.Args, hyperparameter file) of one trial: the base config with the ``hp.*``
    and ``env.*`` values written to ``run_dir/hyperparameters.yaml``, the ``args.*`` values set."""
    tp = _load_train_ppo()
    data = yaml.safe_load(space.base_config.read_text())
    entry = dict(data[space.env_id])
    fixed = dict(space.args)
    for key, value in config.items():
        prefix, _, rest = key.partition(".")
        if prefix == "args":
            fixed[rest] = value
        else:
            target = entry if prefix == "hp" else entry.setdefault("env_kwargs", {})
            *parents, leaf = rest.split(".")
            for p in parents:
                target = target.setdefault(p, {})
            target[leaf] = value.item() if hasattr(value, "item") else value
    if total_timesteps:
        fixed["total_timesteps"] = int(total_timesteps)
    run_dir.mkdir(parents=True, exist_ok=True)
    hp_file = run_dir / "hyperparameters.yaml"
    hp_file.write_text(yaml.safe_dump({space.env_id: entry}, sort_keys=False))
    args = tp.Args(**{**fixed, "env_id": space.env_id, "config": str(hp_file), "runs_dir": str(run_dir.parent),
                      "run_name": run_dir.name, "progress": False})
    tp.load_config(str(hp_file), space.env_id)   # the trial's hyperparameters are valid
    return args


def objective_s(row: dict[str, Any], max_episode_s: float) -> float:
    """The scheduler's metric (module docstring): cycle time + penalties, seconds."""
    ct = row.get("cycle_time_s_mean")
    ct = max_episode_s if ct is None or not math.isfinite(float(ct)) else float(ct)
    eps = max(int(row.get("episodes") or 1), 1)
    return ct + PENALTY_S * (int(row.get("overheat_episodes", 0)) / eps + (1.0 - float(row.get("success_rate", 0.0))))


def _trainable(config: dict[str, Any], space: Space, sweep_dir: str, total_timesteps: int, max_episode_s: float):
    from ray import tune

    tp = _load_train_ppo()
    trial = tune.get_context().get_trial_id()
    args = trial_setup(space, config, Path(sweep_dir) / trial, total_timesteps)

    def report(row: dict[str, Any]) -> None:
        tune.report({**row, "objective_s": objective_s(row, max_episode_s)})

    tp.train(args, report=report)


# ------------------------------------------------------------------ the summary
def best_row(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """train_ppo's choice among evaluation rows: fewest overheats, highest success, shortest
    cycle (among the rows that completed a cycle; without any, the same order over all)."""
    def key(r):
        ct = r.get("cycle_time_s_mean")
        return (r["overheat_episodes"], -r["success_rate"], ct if ct is not None and math.isfinite(ct) else math.inf)

    done = [r for r in rows if (r.get("cycles") or 0) > 0] or rows
    return min(done, key=key) if done else None


def summarize(results, sweep_dir: Path, total: int) -> list[dict[str, Any]]:
    """One row per trial (SUMMARY_COLUMNS), best objective first."""
    out = []
    for res in results:
        df = res.metrics_dataframe
        rows = [] if df is None or df.empty else df.to_dict("records")
        rows = [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()} for r in rows
                if "timesteps" in r and r.get("timesteps") == r.get("timesteps")]
        best = best_row(rows)
        trial = Path(res.path).name if res.path else ""
        trial_id = res.metrics.get("trial_id", trial) if res.metrics else trial
        out.append({
            "trial": trial_id,
            "config": " ".join(f"{k}={_fmt(v)}" for k, v in sorted((res.config or {}).items())),
            "best_cycle_time_s": best["cycle_time_s_mean"] if best else None,
            "overheat_episodes": best["overheat_episodes"] if best else None,
            "episodes": best["episodes"] if best else None,
            "success_rate": best["success_rate"] if best else None,
            "best_timesteps": best["timesteps"] if best else None,
            "timesteps": rows[-1]["timesteps"] if rows else 0,
            "objective_s": min((r["objective_s"] for r in rows), default=None),
            "status": ("error" if res.error else "not run" if not rows
                       else "finished" if rows[-1]["timesteps"] >= total else "stopped early"),
            "run_dir": str((sweep_dir / str(trial_id)).relative_to(sweep_dir.parent)),
        })
    out.sort(key=lambda r: (math.inf if r["objective_s"] is None else r["objective_s"], r["trial"]))
    return out


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def write_summary(rows: list[dict[str, Any]], sweep_dir: Path) -> None:
    from sma_grip_env.outputs import Outputs

    with Outputs() as out:
        with open(out.path(sweep_dir / "summary.csv"), "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS)
            w.writeheader()
            w.writerows(rows)
        head = "| " + " | ".join(SUMMARY_COLUMNS) + " |\n|" + "|".join("---" for _ in SUMMARY_COLUMNS) + "|\n"
        body = "".join("| " + " | ".join("—" if r[c] is None else _fmt(r[c]) for c in SUMMARY_COLUMNS) + " |\n"
                       for r in rows)
        out.write_text(sweep_dir / "summary.md", head + body)


# ------------------------------------------------------------------ the sweep
def sweep(args: Args) -> list[dict[str, Any]]:
    """Run (or resume) the sweep; returns the summary rows (also written as summary.csv/.md)."""
    import ray
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler, FIFOScheduler

    space = load_space(args.space)
    name = args.name or space.name
    sweep_dir = Path(args.runs_dir).resolve() / name
    storage = sweep_dir / "tune"
    tp = _load_train_ppo()
    cfg = tp.load_config(str(space.base_config), space.env_id)
    from sma_grip_env.envs.task import TaskConfig

    max_episode_s = float(TaskConfig.from_kwargs(**dict(cfg.env_kwargs)).max_episode_s)
    total = int(args.total_timesteps or space.args.get("total_timesteps") or cfg.n_timesteps)
    started = False
    if not ray.is_initialized():
        from sma_grip_env.distributed import check_address, init_ray

        init_ray(check_address(args.address or None))
        started = True
    try:
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])   # the trainable, also when imported by path
        trainable = tune.with_parameters(_trainable, space=space, sweep_dir=str(sweep_dir),
                                         total_timesteps=int(args.total_timesteps), max_episode_s=max_episode_s)
        trainable = tune.with_resources(trainable, {"cpu": args.cpus_per_trial})
        if args.resume:
            if not tune.Tuner.can_restore(str(storage / name)):
                raise ValueError(f"--resume: no sweep to restore in {storage / name}")
            tuner = tune.Tuner.restore(str(storage / name), trainable, resume_errored=True)
        else:
            kind, opts = next(iter(space.scheduler.items()))
            opts = dict(opts or {})
            scheduler = (ASHAScheduler(time_attr="timesteps", max_t=total, **opts) if kind == "asha"
                         else FIFOScheduler())
            tuner = tune.Tuner(
                trainable, param_space=param_space(space),
                tune_config=tune.TuneConfig(metric=space.metric, mode="min", scheduler=scheduler,
                                            num_samples=int(args.num_samples or space.num_samples),
                                            max_concurrent_trials=args.max_concurrent or None),
                run_config=tune.RunConfig(name=name, storage_path=str(storage), verbose=1))
        results = tuner.fit()
        rows = summarize(results, sweep_dir, total)
    finally:
        if started:
            ray.shutdown()
    write_summary(rows, sweep_dir)
    return rows


def parse_args(argv=None) -> Args:
    return _load_train_ppo().parse_dataclass(Args, __doc__.splitlines()[0], argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    rows = sweep(args)
    sweep_dir = Path(args.runs_dir) / (args.name or load_space(args.space).name)
    print(f"{len(rows)} trials -> {sweep_dir}/summary.md")
    for r in rows:
        print(f"{r['trial']}: best cycle {_fmt(r['best_cycle_time_s'])} s, overheats {r['overheat_episodes']}, "
              f"success {_fmt(r['success_rate'])}, {r['status']} ({r['config']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
