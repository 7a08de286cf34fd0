"""Train stable-baselines3 PPO on the vectorized SMAGrip environment (CleanRL-style, one file).

    .venv/bin/python agents/train_ppo.py --env-id SMAGrip-v0 --seed 0
    .venv/bin/python agents/train_ppo.py --env-id SMAGrip-v0 --randomize --total-timesteps 200000

Writes ``runs/<run_name>/``: ``model.zip`` (last), ``best_model.zip`` (best periodic
evaluation: fewest overheated episodes, then shortest mean cycle time),
``vecnormalize.pkl`` (observation/reward normalization statistics), ``config.yaml``
(the resolved config: arguments + hyperparameters + env kwargs), ``evaluations.csv``,
``progress.csv`` (SB3 logger) and ``learning_curve.png``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Args:
    """Command-line arguments (``--flag-name`` for each field)."""

    env_id: str = "SMAGrip-v0"
    """registered env id (without the ``sma_grip_env:`` prefix); also the key in the config file"""
    config: str = str(ROOT / "configs" / "ppo.yaml")
    """YAML file of hyperparameters keyed by env id"""
    seed: int = 0
    """seed of the policy initialisation and the training envs"""
    total_timesteps: int = 0
    """override the config's n_timesteps (0 = use the config)"""
    randomize: bool = False
    """domain randomization on in training (and in the periodic evaluation)"""
    run_name: str = ""
    """folder name under runs_dir (default: ppo-<env>-s<seed>[-rand])"""
    runs_dir: str = str(ROOT / "runs")
    """where run folders are written"""
    eval_every: int = 50_000
    """timesteps between evaluations"""
    eval_episodes: int = 16
    """episodes per evaluation (run in parallel, fixed seeds)"""
    checkpoint_every: int = 250_000
    """timesteps between checkpoints"""
    reselect_episodes: int = 0
    """> 0: after training, re-evaluate the ``reselect_top`` best periodic evaluations' models and
    the last one on this many episodes (seeds 20000+seed..., disjoint from the periodic evaluation's
    10000+seed... and from a report's 0...) and keep the best of them as best_model: a 100 % on a
    small periodic set is often luck (docs/ppo.md, "Randomized")"""
    reselect_top: int = 8
    """how many of the periodic evaluation's best models the re-selection re-evaluates"""
    tensorboard: bool = False
    """also log to tensorboard (needs the tensorboard package)"""
    progress: bool = True
    """show a progress bar"""
    torch_threads: int = 1
    """torch CPU threads (1 is fastest for small MLPs on 2 cores)"""
    bc_from: str = ""
    """warm start: behaviour-clone this controller (e.g. "optimal") before PPO ("" = the config's
    ``warm_start``, if any; "none" = PPO from scratch). The other bc/warm-up flags below override
    the config's ``warm_start`` values when given"""
    bc_margin_s: float = 0.0
    """warm start from "optimal" only: lengthen its full-current pulse by this much (s), so that the
    clone's timing errors do not leave it short of the knife-edge optimum"""
    bc_episodes: int = 16
    """warm start: demonstration episodes (run in parallel, seeds 20000 + seed ...)"""
    bc_epochs: int = 300
    """warm start: passes of the actor-mean regression over the demonstrations"""
    value_warmup_steps: int = 100_000
    """warm start: PPO timesteps with the actor frozen, so the critic learns the cloned policy's values first"""
    freeze_normalization: bool = False
    """warm start: keep the observation normalization at the demonstrations' statistics during PPO
    (a running normalization shifts the cloned policy's inputs as its behaviour changes); rewards then
    pass unscaled"""


ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU"}
ALGOS = {"PPO": "stable_baselines3", "SAC": "stable_baselines3", "TD3": "stable_baselines3", "TQC": "sb3_contrib"}


def algo_class(name: str):
    import importlib

    return getattr(importlib.import_module(ALGOS[name]), name)
# config warm_start key -> Args field
WARM_START_FLAGS = {"controller": "bc_from", "margin_s": "bc_margin_s", "episodes": "bc_episodes",
                    "epochs": "bc_epochs", "value_warmup_steps": "value_warmup_steps",
                    "freeze_normalization": "freeze_normalization"}


def resolve_warm_start(args: "Args", cfg: "PPOConfig") -> "Args":
    """Args with the config's warm_start values filled in where the command line kept the default."""
    defaults = Args()
    upd = {}
    for key, name in WARM_START_FLAGS.items():
        if key in cfg.warm_start and getattr(args, name) == getattr(defaults, name):
            upd[name] = type(getattr(defaults, name))(cfg.warm_start[key])
    out = dataclasses.replace(args, **upd)
    return dataclasses.replace(out, bc_from="") if out.bc_from == "none" else out


@dataclass(frozen=True)
class PPOConfig:
    """Validated hyperparameters of one env id (see configs/ppo.yaml)."""

    n_envs: int
    n_timesteps: float
    policy: str = "MlpPolicy"
    n_steps: int = 256
    batch_size: int = 1024
    n_epochs: int = 10
    gamma: float = 0.998
    gae_lambda: float = 0.95
    learning_rate: float = 3e-4
    learning_rate_schedule: str = "constant"   # or "linear" (decays to 0 over training)
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize: bool = True
    policy_kwargs: dict = field(default_factory=dict)
    env_kwargs: dict = field(default_factory=dict)
    warm_start: dict = field(default_factory=dict)   # defaults of the --bc-* flags (see Args)
    algo: str = "PPO"            # or SAC / TD3 (stable-baselines3), TQC (sb3-contrib)
    algo_kwargs: dict = field(default_factory=dict)  # further keyword arguments of the algorithm class

    def __post_init__(self) -> None:
        if self.n_envs < 1 or self.n_steps < 1 or self.batch_size < 1 or self.n_timesteps <= 0:
            raise ValueError("ppo config: n_envs, n_steps, batch_size and n_timesteps must be positive")
        if not 0 < self.gamma <= 1 or not 0 < self.gae_lambda <= 1:
            raise ValueError("ppo config: gamma and gae_lambda must be in (0, 1]")
        if self.learning_rate_schedule not in ("constant", "linear"):
            raise ValueError("ppo config: learning_rate_schedule must be 'constant' or 'linear'")
        bad = set(self.warm_start) - set(WARM_START_FLAGS)
        if bad:
            raise ValueError(f"ppo config: unknown warm_start key(s) {sorted(bad)} (known: {sorted(WARM_START_FLAGS)})")
        if self.algo not in ALGOS:
            raise ValueError(f"config: algo must be one of {sorted(ALGOS)}, got {self.algo!r}")
        if self.warm_start and self.algo != "PPO":
            raise ValueError("config: warm_start (behaviour cloning) is implemented for PPO only")
        unknown = set(self.policy_kwargs) - {"net_arch", "activation_fn", "log_std_init", "squash_output", "full_std"}
        if unknown:
            raise ValueError(f"ppo config: unknown policy_kwargs {sorted(unknown)}")
        act = self.policy_kwargs.get("activation_fn", "tanh")
        if act not in ACTIVATIONS:
            raise ValueError(f"ppo config: activation_fn must be one of {sorted(ACTIVATIONS)}, got {act!r}")

    def sb3_learning_rate(self):
        lr = self.learning_rate
        return lr if self.learning_rate_schedule == "constant" else (lambda progress_remaining: lr * progress_remaining)

    def sb3_policy_kwargs(self) -> dict[str, Any]:
        import torch.nn as nn

        kw = dict(self.policy_kwargs)
        kw["activation_fn"] = getattr(nn, ACTIVATIONS[kw.get("activation_fn", "tanh")])
        return kw


def load_config(path: str, env_id: str) -> PPOConfig:
    data = yaml.safe_load(Path(path).read_text())
    if env_id not in data:
        raise ValueError(f"{path}: no entry for env id {env_id!r} (has: {', '.join(data)})")
    entry = dict(data[env_id])
    names = {f.name for f in dataclasses.fields(PPOConfig)}
    unknown = set(entry) - names
    if unknown:
        raise ValueError(f"{path}[{env_id}]: unknown key(s) {sorted(unknown)}")
    return PPOConfig(**entry)


PRESET_OF = {"SMAGrip-v0": "default", "SMAGripThesis-v0": "thesis"}
# the reward shaping every run trains with (the env's default is no shaping: RewardWeights)
SHAPING = {"shaping": 1.0, "shaping_thermal": 1.0}


def resolve_env_kwargs(env_id: str, cfg: PPOConfig, randomize: bool = False) -> dict[str, Any]:
    """The env kwargs a run trains with, all explicit (config.yaml ``env_kwargs``): the env id's
    preset, the config's ``env_kwargs``, and the potential-based shaping on with
    ``shaping_gamma`` = the agent's gamma (policy-invariant only with the agent's discount,
    Ng et al. 1999) unless the config's ``env_kwargs.reward`` says otherwise."""
    kw = {"preset": PRESET_OF[env_id], **cfg.env_kwargs}
    kw["reward"] = {**SHAPING, "shaping_gamma": cfg.gamma, **dict(kw.get("reward") or {})}
    if randomize:
        kw["randomization"] = True
    return kw


# rl_zoo3's PPO keys that PPOConfig shares with it (same names, same meaning)
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda",
            "clip_range", "ent_coef", "vf_coef", "max_grad_norm", "normalize")


def zoo_hyperparams(env_id: str, cfg: PPOConfig) -> dict[str, Any]:
    """``cfg`` in rl-baselines3-zoo's own format (its hyperparams/ppo.yml entries): the same
    PPO settings, ``policy_kwargs`` as the Python string the zoo evaluates, a linear schedule
    as ``"lin_<lr>"``, and the env kwargs this script trains with (:func:`resolve_env_kwargs`).
    The zoo's VecNormalize takes the same gamma (it passes ``gamma`` on, as this script does).
    A ``warm_start`` has no zoo equivalent (the zoo cannot behaviour-clone): such an entry is
    rejected, not silently trained from scratch."""
    if cfg.warm_start:
        raise ValueError(f"{env_id}: warm_start (behaviour cloning) has no rl_zoo3 equivalent; "
                         "convert a from-scratch entry (e.g. configs/ppo-scratch.yaml)")
    if cfg.algo != "PPO":
        raise ValueError(f"{env_id}: configs/zoo/ppo.yml holds PPO entries, not {cfg.algo}")
    out: dict[str, Any] = {k: getattr(cfg, k) for k in ZOO_KEYS}
    out.update(cfg.algo_kwargs)   # e.g. use_sde, sde_sample_freq: the zoo passes them to PPO as they are
    out["learning_rate"] = cfg.learning_rate if cfg.learning_rate_schedule == "constant" else f"lin_{cfg.learning_rate}"
    kw = dict(cfg.policy_kwargs)
    parts = [f"activation_fn=nn.{ACTIVATIONS[kw.pop('activation_fn', 'tanh')]}"]
    parts = [f"{k}={kw[k]!r}" for k in sorted(kw)] + parts
    out["policy_kwargs"] = f"dict({', '.join(parts)})"
    out["env_kwargs"] = resolve_env_kwargs(env_id, cfg)
    return out


def repo_relative(path: str | Path) -> str:
    """``path`` relative to the repository when it lies inside it (resolved configs are shipped
    in runs/ and must not hold this machine's absolute paths), else as given."""
    p = Path(path).resolve()
    try:
        return p.relative_to(ROOT).as_posix()
    except ValueError:
        return str(path)


def parse_dataclass(cls, description: str, argv=None):
    """``cls`` (a dataclass of defaults) from the command line: ``--flag-name`` per field,
    ``--x / --no-x`` for bools (the one-file scripts' parser; agents/sweep.py uses it too)."""
    p = argparse.ArgumentParser(description=description)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default)
        else:
            p.add_argument(flag, type=type(f.default), default=f.default)
    return cls(**vars(p.parse_args(argv)))


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, __doc__.splitlines()[0], argv)


def evaluate_policy(model, vecnorm, env_kwargs: dict, n_episodes: int, seed: int, randomize: bool) -> dict[str, Any]:
    """The deterministic policy over ``n_episodes`` episodes (seeds ``seed``...; one vector env),
    summarized by :func:`sma_grip_env.evaluation.summarize_episodes` — the numbers and the notion
    of success of ``sma-grip evaluate``."""
    from sma_grip_env import evaluation as ev
    from sma_grip_env.controllers.ppo import PolicyController

    kw = dict(env_kwargs) if randomize else {**env_kwargs, "randomization": False}
    run = ev.run_episodes(PolicyController(model, vecnorm), episodes=n_episodes, seed=seed, env_kwargs=kw,
                          batch=None, record_trace=False)
    s = ev.summarize_episodes(run.episodes, run.task)
    return {"cycle_time_s_mean": s["cycle_time_s_mean"], "overheat_episodes": s["overheat_episodes"],
            "success_rate": s["success_rate"], "cycles": s["cycles"], "episodes": s["episodes"]}


def selection_key(r: dict[str, Any]) -> tuple:
    """Order of the checkpoint choice: fewest overheated episodes, then most successes, then the
    shortest mean cycle."""
    return (r["overheat_episodes"], -r["success_rate"],
            r["cycle_time_s_mean"] if r["cycles"] > 0 else math.inf)   # (no cycle: a NaN mean)


def reselect(candidates, cfg, env_kwargs: dict, args: Args, out: Path) -> dict[str, Any]:
    """Re-evaluate the ``args.reselect_top`` best candidates (by their periodic evaluation) and
    the last one on ``args.reselect_episodes`` fresh episodes; the winner becomes best_model.
    Writes reselection.csv; removes the candidates' folder."""
    import pickle
    import shutil

    cls = algo_class(cfg.algo)
    latest = {c[2]: c for c in candidates}            # one per folder (the last evaluation of a timestep)
    chosen = sorted(latest.values(), key=lambda c: c[0])[: args.reselect_top]
    if candidates[-1][2] not in {c[2] for c in chosen}:
        chosen.append(candidates[-1])
    rows = []
    for _, periodic, cand in chosen:
        model = cls.load(cand / "model.zip", device="cpu")
        vn = None
        if cfg.normalize:
            with open(cand / "vecnormalize.pkl", "rb") as fh:
                vn = pickle.load(fh)
        r = evaluate_policy(model, vn, env_kwargs, args.reselect_episodes, 20_000 + args.seed, args.randomize)
        rows.append({"timesteps": periodic["timesteps"], **r, "periodic_success_rate": periodic["success_rate"],
                     "periodic_cycle_time_s_mean": periodic["cycle_time_s_mean"], "path": cand})
    win = min((r for r in rows if r["cycles"] > 0), key=selection_key, default=None)
    if win is not None:
        shutil.copyfile(win["path"] / "model.zip", out / "best_model.zip")
        if cfg.normalize:
            shutil.copyfile(win["path"] / "vecnormalize.pkl", out / "best_vecnormalize.pkl")
    with open(out / "reselection.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[k for k in rows[0] if k != "path"])
        w.writeheader()
        w.writerows({k: v for k, v in r.items() if k != "path"} for r in rows)
    shutil.rmtree(out / "candidates", ignore_errors=True)
    return None if win is None else {k: v for k, v in win.items() if k != "path"}


def behaviour_clone(model, vecnorm, controller: str, env_kwargs: dict, n_episodes: int, epochs: int, seed: int,
                    randomize: bool, margin_s: float = 0.0) -> dict[str, float]:
    """Fit the actor's mean to a controller's actions on its own trajectories (MSE in action
    space), after updating the observation normalization with the visited observations."""
    import torch

    from sma_grip_env.controllers import make_controller
    from sma_grip_env.envs.vector_env import SMAGripVectorEnv

    venv = SMAGripVectorEnv(num_envs=n_episodes, **env_kwargs)
    obs, _ = venv.reset(seed=seed, options={"randomize": randomize})
    if controller == "optimal":
        from sma_grip_env.controllers.optimal import OptimalController

        ctrl = OptimalController(t_on_margin_s=margin_s).reset(venv, n_episodes)
    else:
        ctrl = make_controller(controller).reset(venv, n_episodes)
    done = np.zeros(n_episodes, dtype=bool)
    O, A = [], []
    while not done.all():
        a = np.asarray(ctrl.act(obs), dtype=np.float32).reshape(n_episodes, 1)
        O.append(obs[~done].copy())
        A.append(a[~done])
        obs, _, term, trunc, _ = venv.step(a)
        done |= term | trunc
    O, A = np.concatenate(O), np.clip(np.concatenate(A), -1.0, 1.0)
    if vecnorm is not None:
        vecnorm.obs_rms.update(O)
        O = vecnorm.normalize_obs(O)
    X, Y = torch.as_tensor(O, dtype=torch.float32), torch.as_tensor(A, dtype=torch.float32)
    policy = model.policy
    params = [p for n, p in policy.named_parameters() if not n.startswith(("value_net", "mlp_extractor.value_net"))
              and n != "log_std"]
    opt = torch.optim.Adam(params, lr=1e-3)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        for idx in torch.randperm(X.shape[0], generator=gen).split(4096):
            mean = policy.get_distribution(X[idx]).distribution.mean
            loss = torch.mean((mean - Y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        mse = float(torch.mean((policy.get_distribution(X).distribution.mean - Y) ** 2))
    return {"samples": int(X.shape[0]), "mse": mse}


def set_actor_trainable(model, trainable: bool) -> None:
    for n, p in model.policy.named_parameters():
        if not n.startswith(("value_net", "mlp_extractor.value_net")):
            p.requires_grad_(trainable)


def train(args: Args, report: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Train one run (``args``); the library entry point behind :func:`main` (and the Ray Tune
    trainable of ``agents/sweep.py``). ``report`` is called with every periodic evaluation row
    (timesteps, wall_s, cycle_time_s_mean, overheat_episodes, success_rate, cycles, episodes).
    Returns ``{"run_dir", "best", "last", "history", "wall_time_s"}`` (best: the selected
    checkpoint's evaluation row, or None if no evaluation completed an episode)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    from sma_grip_env.envs.sb3 import SB3VecEnv

    torch.set_num_threads(args.torch_threads)
    cfg = load_config(args.config, args.env_id)
    args = resolve_warm_start(args, cfg)
    total = int(args.total_timesteps or cfg.n_timesteps)
    env_kwargs = resolve_env_kwargs(args.env_id, cfg, args.randomize)
    name = args.run_name or f"{cfg.algo.lower()}-{args.env_id.split('-')[0]}-s{args.seed}{'-rand' if args.randomize else ''}"
    out = Path(args.runs_dir) / name
    out.mkdir(parents=True, exist_ok=True)
    args_out = {**dataclasses.asdict(args), "config": repo_relative(args.config), "runs_dir": repo_relative(args.runs_dir)}
    resolved = {"args": args_out, "env_id": args.env_id, "env_kwargs": env_kwargs,
                "hyperparameters": dataclasses.asdict(cfg), "total_timesteps": total}
    (out / "config.yaml").write_text(yaml.safe_dump(resolved, sort_keys=False))

    env = SB3VecEnv(num_envs=cfg.n_envs, **env_kwargs)
    env.seed(args.seed)
    if cfg.normalize:
        env = VecNormalize(env, gamma=cfg.gamma, norm_reward=cfg.algo == "PPO")
    if cfg.algo == "PPO":
        model = PPO(cfg.policy, env, n_steps=cfg.n_steps, batch_size=cfg.batch_size, n_epochs=cfg.n_epochs,
                    gamma=cfg.gamma, gae_lambda=cfg.gae_lambda, learning_rate=cfg.sb3_learning_rate(),
                    clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, vf_coef=cfg.vf_coef,
                    max_grad_norm=cfg.max_grad_norm, policy_kwargs=cfg.sb3_policy_kwargs(), seed=args.seed,
                    device="cpu", verbose=0, **cfg.algo_kwargs)
    else:   # an off-policy algorithm (SAC, TD3; TQC from sb3-contrib): its own keys in algo_kwargs
        model = algo_class(cfg.algo)(cfg.policy, env, gamma=cfg.gamma, learning_rate=cfg.sb3_learning_rate(),
                                     batch_size=cfg.batch_size, policy_kwargs=cfg.sb3_policy_kwargs(),
                                     seed=args.seed, device="cpu", verbose=0, **cfg.algo_kwargs)
    model.set_logger(configure(str(out), ["csv"] + (["tensorboard"] if args.tensorboard else [])))

    history: list[dict[str, float]] = []
    t_start = time.time()

    class PeriodicEval(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next_eval = args.eval_every
            self.best: tuple[int, float] | None = None
            self.candidates: list[tuple[tuple, dict, Path]] = []

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += args.eval_every
                self.evaluate()
            return True

        def evaluate(self) -> None:
            vn = env if cfg.normalize else None
            r = evaluate_policy(self.model, vn, env_kwargs, args.eval_episodes, 10_000 + args.seed,
                                args.randomize)
            r = {"timesteps": self.num_timesteps, "wall_s": round(time.time() - t_start, 1), **r}
            history.append(r)
            key = selection_key(r)
            if r["cycles"] > 0 and (self.best is None or key < self.best[0]):
                self.best = (key, r)
                self.model.save(out / "best_model.zip")
                if cfg.normalize:
                    env.save(str(out / "best_vecnormalize.pkl"))
            if args.reselect_episodes > 0:   # a candidate of the final re-selection
                cand = out / "candidates" / f"t{self.num_timesteps}"
                cand.mkdir(parents=True, exist_ok=True)
                self.model.save(cand / "model.zip")
                if cfg.normalize:
                    env.save(str(cand / "vecnormalize.pkl"))
                self.candidates.append((key, r, cand))
            with open(out / "evaluations.csv", "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(history[0]))
                w.writeheader()
                w.writerows(history)
            if report is not None:
                report(dict(r))

    evaluator = PeriodicEval()
    callbacks = CallbackList([evaluator, CheckpointCallback(max(args.checkpoint_every // cfg.n_envs, 1),
                                                            str(out / "checkpoints"), name_prefix=cfg.algo.lower(),
                                                            save_vecnormalize=cfg.normalize)])
    if args.bc_from:
        evaluator.init_callback(model)
        bc = behaviour_clone(model, env if cfg.normalize else None, args.bc_from, env_kwargs, args.bc_episodes,
                             args.bc_epochs, 20_000 + args.seed, args.randomize, args.bc_margin_s)
        resolved["behaviour_cloning"] = {**bc, "seconds": round(time.time() - t_start, 1)}
        print(f"behaviour cloning of {args.bc_from}: {bc}")
        evaluator.evaluate()                       # the cloned policy, at timestep 0
        if cfg.normalize and args.freeze_normalization:
            env.training = False
        warm = min(args.value_warmup_steps, total)
        if warm > 0:
            set_actor_trainable(model, False)
            model.learn(warm, callback=callbacks, progress_bar=args.progress)
            set_actor_trainable(model, True)
        if total > warm:
            model.learn(total - warm, callback=callbacks, progress_bar=args.progress, reset_num_timesteps=False)
    else:
        model.learn(total, callback=callbacks, progress_bar=args.progress)
    evaluator.evaluate()
    model.save(out / "model.zip")
    if cfg.normalize:
        env.save(str(out / "vecnormalize.pkl"))
    train_s = time.time() - t_start
    resolved["wall_time_s"] = round(train_s, 1)
    (out / "config.yaml").write_text(yaml.safe_dump(resolved, sort_keys=False))
    plot_learning_curve(history, out / "learning_curve.png")
    best = evaluator.best[1] if evaluator.best else None
    if args.reselect_episodes > 0 and evaluator.candidates:
        best = reselect(evaluator.candidates, cfg, env_kwargs, args, out) or best   # (none completed a cycle)
        resolved["reselection"] = {"episodes": args.reselect_episodes, "seed": 20_000 + args.seed,
                                   "candidates": args.reselect_top, "best": best}
        (out / "config.yaml").write_text(yaml.safe_dump(resolved, sort_keys=False))
    return {"run_dir": str(out), "best": best, "last": history[-1] if history else None, "history": history,
            "wall_time_s": round(train_s, 1), "total_timesteps": total}


def main(argv=None) -> int:
    res = train(parse_args(argv))
    print(f"trained {res['total_timesteps']} steps in {res['wall_time_s']:.0f} s -> {res['run_dir']}")
    print("best evaluation:", res["best"])
    print("last evaluation:", res["last"])
    return 0


def plot_learning_curve(history: list[dict[str, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not history:
        return
    t = [h["timesteps"] for h in history]
    fig, ax = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    ax[0].plot(t, [h["cycle_time_s_mean"] for h in history], "o-")
    ax[0].set_ylabel("mean cycle time (s)")
    ax[1].plot(t, [h["overheat_episodes"] / max(1, h.get("episodes", 1)) for h in history], "o-", color="C3")
    ax[1].set_ylabel("overheated episodes")
    ax[1].set_xlabel("timesteps")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
