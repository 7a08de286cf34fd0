"""A trained stable-baselines3 policy behind the controller interface.

``PPOController(path)`` loads a policy saved with ``model.save(...)`` and, when present,
the ``VecNormalize`` statistics saved with ``vec_normalize.save(...)``. ``path`` is

* a run folder of ``agents/train_ppo.py`` (or any folder): the model is the first of
  ``best_model.zip``, ``model.zip``, ``final_model.zip``, or the only ``*.zip`` (searched
  in the folder, then in ``best/`` and ``models/``); or
* a ``.zip`` model file.

A relative ``path`` that does not exist from the working directory is looked up from the
repository root too, so the shipped ``runs/ppo-default`` is found from anywhere (e.g.
inside a Ray Tune trial, whose working directory is the trial's folder).

The statistics that belong to model ``<name>_model.zip`` / ``<name>.zip`` are
``<name>_vecnormalize.pkl`` (``best_model.zip`` -> ``best_vecnormalize.pkl``, as the
training script writes them), else ``vecnormalize.pkl`` / ``vec_normalize.pkl``, else the
only ``*.pkl``, beside the model or in the run folder. A ``config.yaml`` in the run folder
(the training script's resolved config) is read for its ``env_kwargs``
(:attr:`PPOController.train_env_kwargs`), so a caller can warn when the evaluation env
differs from the training env.

Observations are normalized with the saved statistics (no updates) and the policy acts
deterministically; SB3 clips its actions into the action space [-1, 1].
The algorithm is PPO unless ``algo`` names another SB3 class (e.g. ``"SAC"``).
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np

from ..envs.observation import N_OBS_MARKOV
from .base import N_OBS, Controller

MODEL_NAMES = ("best_model.zip", "model.zip", "final_model.zip")
REPO_ROOT = Path(__file__).resolve().parents[2]   # the checkout (editable install) holding runs/
STATS_NAMES = ("vecnormalize.pkl", "vec_normalize.pkl")
INTERFACE_KEYS = ("action_repeat", "markov_observation")   # see PPOController.interface_kwargs


class PolicyNotFound(ValueError):
    """No usable model file at the given path."""


def find_policy_files(path: str | Path) -> tuple[Path, Path | None]:
    """(model.zip, VecNormalize stats or None) for a zip file or a run folder (see module doc).
    Raises :class:`PolicyNotFound` (a ValueError: the CLI reports it on one line, exit 2)."""
    p = Path(path)
    if not p.exists() and not p.is_absolute() and (REPO_ROOT / p).exists():
        p = REPO_ROOT / p
    if not p.exists():
        raise PolicyNotFound(f"policy {str(path)!r} does not exist")
    if p.is_file():
        if p.suffix.lower() != ".zip":
            raise PolicyNotFound(f"policy {str(p)!r} is not a .zip model file or a run folder")
        model = p
        folders = [p.parent]
    else:
        model = None
        folders = [p, p / "best", p / "models"]
        for d in folders:
            for n in MODEL_NAMES:
                if (d / n).is_file():
                    model = d / n
                    break
            if model is None and d.is_dir():
                zips = sorted(d.glob("*.zip"))
                if len(zips) == 1:
                    model = zips[0]
            if model is not None:
                break
        if model is None:
            raise PolicyNotFound(f"no model .zip found in run folder {str(p)!r} "
                                 f"(looked for {', '.join(MODEL_NAMES)} or a single *.zip)")
        folders = [model.parent, p]
    stem = model.stem
    own = [f"{stem[:-len('_model')]}_vecnormalize.pkl"] if stem.endswith("_model") else []
    own.append(f"{stem}_vecnormalize.pkl")
    stats = None
    for cand in [model.parent / n for n in own] + [d / n for d in folders for n in STATS_NAMES]:
        if cand.is_file():
            stats = cand
            break
    if stats is None:
        for d in folders:
            pkls = sorted(d.glob("*.pkl")) if d.is_dir() else []
            if len(pkls) == 1:
                stats = pkls[0]
                break
    return model, stats


class PolicyController(Controller):
    """Deterministic actions of an SB3 model in memory (``model.predict``), the observations
    normalized with ``normalizer`` (a ``VecNormalize``, or None). The training script
    evaluates its policy through this and :func:`sma_grip_env.evaluation.run_episodes`."""

    name = "policy"

    def __init__(self, model: Any, normalizer: Any = None) -> None:
        super().__init__()
        self.model = model
        self.normalizer = normalizer
        shape = getattr(model.observation_space, "shape", None)
        if shape not in ((N_OBS,), (N_OBS_MARKOV,)):
            raise ValueError(f"the policy expects observations of shape {shape}, the env gives ({N_OBS},) "
                             f"(or ({N_OBS_MARKOV},) with markov_observation)")
        self.n_obs = int(shape[0])

    def act(self, obs) -> np.ndarray:
        if self.handle is None:
            raise RuntimeError(f"{self.name}: call reset(env) before act(obs)")
        o = np.asarray(obs, dtype=np.float32)
        single = o.ndim == 1
        o = o.reshape(-1, o.shape[-1])
        if o.shape[1] != self.n_obs:
            raise ValueError(f"{self.name}: the policy takes {self.n_obs} observation values, got {o.shape[1]} "
                             f"(markov_observation must match the training env's)")
        if o.shape[0] != self.n_envs:
            raise ValueError(f"{self.name}: expected {self.n_envs} observations, got {o.shape[0]}")
        if self.normalizer is not None:
            o = self.normalizer.normalize_obs(o)
        action, _ = self.model.predict(o, deterministic=True)
        a = np.clip(np.asarray(action, dtype=np.float32).reshape(self.n_envs, 1), -1.0, 1.0)
        return a[0] if single else a


class PPOController(PolicyController):
    """Deterministic actions of a saved SB3 policy (see the module docstring)."""

    name = "ppo"

    def __init__(self, path: str | Path, algo: str = "PPO", device: str = "cpu") -> None:
        Controller.__init__(self)
        import stable_baselines3 as sb3

        self.path = Path(path)
        self.model_path, self.stats_path = find_policy_files(path)
        klass = getattr(sb3, algo, None)
        if klass is None:
            raise ValueError(f"unknown stable-baselines3 algorithm {algo!r}")
        try:
            self.model = klass.load(str(self.model_path), device=device)
        except Exception as exc:  # noqa: BLE001 - corrupt or foreign file: one-line user error
            raise ValueError(f"cannot load {algo} model {str(self.model_path)!r}: {exc}") from None
        shape = getattr(self.model.observation_space, "shape", None)
        if shape not in ((N_OBS,), (N_OBS_MARKOV,)):
            raise ValueError(f"policy {str(self.model_path)!r} expects observations of shape {shape}, "
                             f"the env gives ({N_OBS},) (or ({N_OBS_MARKOV},) with markov_observation)")
        self.n_obs = int(shape[0])
        self.normalizer = None
        if self.stats_path is not None:
            try:
                with open(self.stats_path, "rb") as fh:
                    self.normalizer = pickle.load(fh)
            except Exception as exc:  # noqa: BLE001
                raise ValueError(f"cannot load VecNormalize statistics {str(self.stats_path)!r}: {exc}") from None
            if not hasattr(self.normalizer, "normalize_obs"):
                raise ValueError(f"{str(self.stats_path)!r} does not hold VecNormalize statistics")

        self.train_env_kwargs: dict[str, Any] | None = None
        cfg = (self.path if self.path.is_dir() else self.model_path.parent) / "config.yaml"
        if cfg.is_file():
            try:
                import yaml

                data = yaml.safe_load(cfg.read_text())
                kw = data.get("env_kwargs") if isinstance(data, dict) else None
                self.train_env_kwargs = dict(kw) if isinstance(kw, dict) else None
            except Exception:  # noqa: BLE001 - an unreadable config only loses the warning
                self.train_env_kwargs = None

    def interface_kwargs(self) -> dict[str, Any]:
        """The env arguments that define the policy's interface, from the training config:
        ``action_repeat`` (its decision interval) and ``markov_observation`` (its input
        width). ``sma-grip evaluate`` evaluates the policy with them."""
        kw = self.train_env_kwargs or {}
        out = {k: kw[k] for k in INTERFACE_KEYS if k in kw}
        if "markov_observation" not in out and self.n_obs == N_OBS_MARKOV:
            out["markov_observation"] = True
        return out

    def env_mismatch(self, env_kwargs: dict[str, Any]) -> list[str]:
        """Task settings (not the preset, randomization, cycle count or reward) in which the
        evaluation env differs from the training env's config.yaml."""
        if not self.train_env_kwargs:
            return []
        from ..envs.task import TaskConfig

        ignore = {"preset", "randomization", "n_cycles", "reward", "max_episode_s"}
        a = TaskConfig.from_kwargs(**{k: v for k, v in self.train_env_kwargs.items() if k != "max_episode_steps"})
        b = TaskConfig.from_kwargs(**env_kwargs)
        return [f"{f}: trained {getattr(a, f)!r}, evaluated {getattr(b, f)!r}" for f in a.__dataclass_fields__
                if f not in ignore and getattr(a, f) != getattr(b, f)]

    def settings(self) -> dict[str, Any]:
        return {"model": str(self.model_path), "vecnormalize": str(self.stats_path) if self.stats_path else None}
