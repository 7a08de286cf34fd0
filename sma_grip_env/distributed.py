"""Evaluation on Ray: the episodes (and controllers) of ``sma-grip evaluate`` as Ray tasks
(``sma-grip evaluate ... --ray [ADDRESS]``; docs/scaling.md).

:func:`evaluate` runs what :func:`sma_grip_env.evaluation.run_episodes` runs, split into
Ray tasks, and returns the same :class:`~sma_grip_env.evaluation.EvalRun` per controller,
so the summaries and the metrics JSON are identical to the serial run's, byte for byte
(tests/test_ray_evaluate.py):

* **Tasks.** A task runs a chunk of consecutive episodes of one controller in one vector
  env with ``run_episodes``. Episode ``j`` keeps its seed (``seed + j``) whatever chunk it
  is in, and the per-episode numbers of the built-in baselines and of the optimal
  planner do not depend on which episodes share a vector env (tested), so their chunks
  are small (:func:`batch_invariant`; default one episode per task for ``optimal``,
  about two tasks per CPU for the cheap baselines). For every other controller, e.g. a
  PPO policy (its network is evaluated on the whole batch, and BLAS rounds differently
  for another batch size), a task is exactly one of the serial run's ``batch``-sized
  vector envs, so the numbers are the same by construction.
* **Cluster.** ``address=None`` starts an embedded local Ray sized to the machine
  (``ray.init()``) and shuts it down at the end; ``"auto"`` or ``"ray://host:port"``
  joins a running cluster (every node needs this package installed); a Ray that is
  already initialized in the process is used as it is and left running.
* **Plans.** The optimal planner's plans are shared between tasks through a Ray actor
  (:class:`PlanStore`, handed to :attr:`OptimalController.plan_store`): a plan is made
  once per (parameter set, task, start state) on the whole cluster; a task that needs a
  plan another task is making waits for it (and takes over if that task fails). Without
  randomization every episode is the same, so the planning happens once per cycle.
* **Failures.** A task that raises or whose worker dies is retried ``max_retries``
  times; then its episodes are reported by seed (:class:`EvaluationFailed`), after
  every other task has finished and been saved.
* **Resume.** With ``checkpoint``, every finished episode is written to that JSON file as
  it arrives (atomically: a temporary file renamed into place); an interrupted or failed
  run started again with the same arguments runs only the missing episodes. A checkpoint
  of another run (other controllers, settings, env options or seeds) is refused.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import math
import re
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from . import evaluation as ev
from .outputs import Outputs

DEFAULT_RETRIES = 2
PLAN_WAIT_S = 600.0        # a task waits this long for a plan another task is making, then makes it itself
TASKS_PER_CPU = 2          # cheap controllers: about this many tasks per CPU of the cluster
CHECKPOINT_VERSION = 1
_ADDRESS = re.compile(r"^(auto|ray://[^\s:/]+:\d+|[^\s:/]+:\d+)$")


class EvaluationFailed(RuntimeError):
    """Some episodes failed after their retries (the message names their seeds)."""


def check_address(address: str | None) -> str | None:
    """``None``/``"local"``: an embedded local Ray (returns None); ``"auto"``,
    ``"ray://host:port"`` or ``"host:port"``: a cluster. Anything else: ValueError."""
    if address is None or address == "local":
        return None
    if not _ADDRESS.match(address):
        raise ValueError(f"--ray: expected no value (a local Ray), 'auto' or ray://HOST:PORT, got {address!r}")
    return address


def require_ray() -> None:
    """ValueError (one line for the CLI) when Ray is not installed."""
    try:
        import ray  # noqa: F401
    except ImportError:
        raise ValueError("--ray needs Ray: pip install -c constraints.txt -e '.[ray]'") from None


def init_ray(address: str | None = None, num_cpus: int | None = None) -> None:
    """``ray.init`` for our commands: a local Ray (``address`` None; ``num_cpus`` None = every
    CPU) or the cluster at ``address``. A local Ray's workers run at the caller's niceness
    (``RAY_worker_niceness=0``, as Ray sets for job drivers; Ray's default adds 15), so that
    ``nice -n 10 ... --ray`` competes for the CPUs like the serial ``nice -n 10 ...``."""
    import os

    import ray

    if address is not None:
        ray.init(address=address, log_to_driver=False)
        return
    before = os.environ.get("RAY_worker_niceness")
    os.environ.setdefault("RAY_worker_niceness", "0")
    try:
        ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    finally:
        if before is None:
            os.environ.pop("RAY_worker_niceness", None)


@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[Any]:
    """The ``ray`` module, initialized: the running Ray if there is one (left running),
    else :func:`init_ray`, shut down at the end."""
    import ray

    if ray.is_initialized():
        yield ray
        return
    init_ray(address, num_cpus)
    try:
        yield ray
    finally:
        ray.shutdown()


# ------------------------------------------------------------------ the shared plan cache
class PlanStore:
    """Plans by key for every task of an evaluation (run as a Ray actor: ``ray.remote(PlanStore)``).

    :meth:`claim` returns the plan if it is known; else, if no task is making it, marks
    the key as being made and returns None (the caller makes it and calls :meth:`put`,
    or :meth:`release` if it fails); else waits until it is put or released (a release or
    ``wait_s`` without news: the waiter makes it itself)."""

    def __init__(self, wait_s: float = PLAN_WAIT_S) -> None:
        self.wait_s = float(wait_s)
        self.plans: dict[Any, Any] = {}
        self.pending: dict[Any, asyncio.Event] = {}
        self.served = 0
        self.computed = 0

    async def claim(self, key: Any) -> Any:
        while True:
            if key in self.plans:
                self.served += 1
                return self.plans[key]
            event = self.pending.get(key)
            if event is None:
                self.pending[key] = asyncio.Event()
                return None
            try:
                await asyncio.wait_for(event.wait(), self.wait_s)
            except asyncio.TimeoutError:
                if self.pending.get(key) is event:   # the maker went quiet: the caller takes over
                    self.pending[key] = asyncio.Event()
                    return None

    async def put(self, key: Any, plan: Any) -> None:
        self.plans[key] = plan
        self.computed += 1
        self._wake(key)

    async def release(self, key: Any) -> None:
        self._wake(key)

    def _wake(self, key: Any) -> None:
        event = self.pending.pop(key, None)
        if event is not None:
            event.set()

    async def stats(self) -> dict[str, int]:
        return {"computed": self.computed, "served": self.served, "pending": len(self.pending)}


class _StoreClient:
    """What a task hands to :attr:`OptimalController.plan_store` (blocking calls on the actor)."""

    def __init__(self, actor: Any) -> None:
        self.actor = actor
        self.claimed: set[Any] = set()

    def get(self, key: Any) -> Any:
        import ray

        plan = ray.get(self.actor.claim.remote(key))
        if plan is None:
            self.claimed.add(key)
        return plan

    def put(self, key: Any, plan: Any) -> None:
        import ray

        ray.get(self.actor.put.remote(key, plan))
        self.claimed.discard(key)

    def release_all(self) -> None:
        for key in self.claimed:
            self.actor.release.remote(key)
        self.claimed.clear()


# ------------------------------------------------------------------ tasks
def batch_invariant() -> tuple[type, ...]:
    """Controllers whose per-episode numbers do not depend on the other episodes of their
    vector env (exact types: a subclass is not assumed to be)."""
    from .controllers.openloop import OnOffController, PWMController
    from .controllers.optimal import OptimalController
    from .controllers.thermostat import ThermostatController

    return (OnOffController, PWMController, ThermostatController, OptimalController)


def chunks(controller: Any, seeds: Sequence[int], *, batch: int, cpus: int,
           episodes_per_task: int | None = None) -> list[list[int]]:
    """The episodes (seeds) of each task of ``controller`` (see the module docstring)."""
    seeds = [int(s) for s in seeds]
    if type(controller) not in batch_invariant():
        size = int(batch)
    elif episodes_per_task is not None:
        size = int(episodes_per_task)
    elif type(controller).__name__ == "OptimalController":
        size = 1
    else:
        size = max(1, math.ceil(len(seeds) / (TASKS_PER_CPU * max(int(cpus), 1))))
    if size < 1:
        raise ValueError(f"episodes_per_task must be >= 1, got {size}")
    return [seeds[i:i + size] for i in range(0, len(seeds), size)]


def _run_task(controller: Any, seeds: list[int], env_kwargs: dict[str, Any], record_trace: bool,
              store: Any) -> tuple[list[ev.EpisodeResult], dict[str, np.ndarray] | None]:
    client = None
    if store is not None and hasattr(controller, "plan_store"):
        client = controller.plan_store = _StoreClient(store)
    try:
        run = ev.run_episodes(controller, episodes=len(seeds), seeds=seeds, env_kwargs=env_kwargs, batch=None,
                              record_trace=record_trace)
    finally:
        if client is not None:
            client.release_all()
    return run.episodes, run.trace


def _register_serializers(ray: Any) -> None:
    """A PPO controller travels as its policy path and algorithm (its VecNormalize
    statistics do not pickle once loaded); each task loads the policy again."""
    from .controllers.ppo import PPOController

    ray.util.register_serializer(PPOController, serializer=_ppo_recipe, deserializer=_ppo_load)


def _ppo_recipe(ctrl: Any) -> tuple[str, str]:
    from .controllers.ppo import REPO_ROOT

    path = Path(ctrl.path)
    if not path.exists() and not path.is_absolute():   # found from the repository root (PPOController)
        path = REPO_ROOT / path
    return str(path.resolve()), type(ctrl.model).__name__


def _ppo_load(recipe: tuple[str, str]) -> Any:
    from .controllers.ppo import PPOController

    return PPOController(recipe[0], algo=recipe[1])


# ------------------------------------------------------------------ checkpoint
def _episode_to_json(ep: ev.EpisodeResult) -> dict[str, Any]:
    return dataclasses.asdict(ep)


def _episode_from_json(d: dict[str, Any]) -> ev.EpisodeResult:
    return ev.EpisodeResult(**d)


class Checkpoint:
    """Finished episodes of one evaluation, rewritten atomically as they arrive.

    JSON (floats as Python writes them, so they read back bit for bit; ``Infinity`` and
    ``NaN`` included): ``{"version", "run": fingerprint, "episodes": {controller: {seed:
    episode}}, "trace": {controller: columns}}``."""

    def __init__(self, path: str | Path, fingerprint: dict[str, Any]) -> None:
        self.path = Path(path)
        self.fingerprint = json.loads(json.dumps(fingerprint))
        self.episodes: dict[str, dict[int, ev.EpisodeResult]] = {n: {} for n in fingerprint["controllers"]}
        self.traces: dict[str, dict[str, np.ndarray]] = {}
        if self.path.exists():
            self._load()

    def _load(self) -> None:
        try:
            data = json.loads(self.path.read_text())
            run, eps = data["run"], data["episodes"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"checkpoint {str(self.path)!r} is not readable ({exc}); remove it to start over") from None
        if data.get("version") != CHECKPOINT_VERSION or run != self.fingerprint:
            diff = sorted(k for k in set(run) | set(self.fingerprint) if run.get(k) != self.fingerprint.get(k))
            raise ValueError(f"checkpoint {str(self.path)!r} belongs to another evaluation (differs in: "
                             f"{', '.join(diff) or 'version'}); remove it or name another checkpoint")
        for name, by_seed in eps.items():
            self.episodes[name] = {int(s): _episode_from_json(d) for s, d in by_seed.items()}
        for name, cols in data.get("trace", {}).items():
            self.traces[name] = {k: np.asarray(v, dtype=float) for k, v in cols.items()}

    def done(self, name: str) -> set[int]:
        return set(self.episodes.get(name, {}))

    def add(self, name: str, episodes: Sequence[ev.EpisodeResult], trace: dict[str, np.ndarray] | None) -> None:
        for ep in episodes:
            self.episodes[name][ep.seed] = ep
        if trace is not None:
            self.traces[name] = trace
        data = {"version": CHECKPOINT_VERSION, "run": self.fingerprint,
                "episodes": {n: {str(s): _episode_to_json(e) for s, e in sorted(by.items())}
                             for n, by in self.episodes.items()},
                "trace": {n: {k: np.asarray(v).tolist() for k, v in t.items()} for n, t in self.traces.items()}}
        with Outputs() as out:
            out.write_text(self.path, json.dumps(data) + "\n")

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def _env_of(controllers: Mapping[str, Any], env_kwargs: dict[str, Any] | None,
            env_kwargs_of: Mapping[str, dict[str, Any]] | None) -> dict[str, dict[str, Any]]:
    """Env options per controller: ``env_kwargs_of[name]`` where given, else ``env_kwargs``."""
    of = dict(env_kwargs_of or {})
    unknown = sorted(set(of) - set(controllers))
    if unknown:
        raise ValueError(f"env_kwargs_of: no controller named {', '.join(map(repr, unknown))}")
    return {n: dict(of[n] if n in of else (env_kwargs or {})) for n in controllers}


def fingerprint(controllers: Mapping[str, Any], seeds: Sequence[int], env_of: dict[str, dict[str, Any]],
                batch: int) -> dict[str, Any]:
    """What the checkpoint of an evaluation must match to be resumed."""
    describe = {n: (c.describe() if hasattr(c, "describe") else str(c)) for n, c in controllers.items()}
    plain = lambda v: v if isinstance(v, (bool, int, float, str)) or v is None else repr(v)  # noqa: E731
    return {"controllers": describe, "seeds": [int(s) for s in seeds],
            "env_kwargs": {n: {k: plain(v) for k, v in sorted(kw.items())} for n, kw in env_of.items()},
            "batch": int(batch)}


# ------------------------------------------------------------------ the driver
def evaluate(controllers: Mapping[str, Any], *, episodes: int, seed: int = 0, seeds: Sequence[int] | None = None,
             env_kwargs: dict[str, Any] | None = None, env_kwargs_of: Mapping[str, dict[str, Any]] | None = None,
             batch: int = ev.DEFAULT_BATCH,
             episodes_per_task: int | None = None, record_trace: bool = True, progress: Any = None,
             checkpoint: str | Path | None = None, max_retries: int = DEFAULT_RETRIES, address: str | None = None,
             num_cpus: int | None = None, stats: dict[str, Any] | None = None) -> dict[str, ev.EvalRun]:
    """Evaluate every controller on the same episodes with Ray (see the module docstring);
    returns ``{name: EvalRun}`` as ``run_episodes`` makes them (``extra`` without the
    ``plans`` objects). ``env_kwargs_of``: env options of some controllers by name, instead of
    ``env_kwargs`` (e.g. a policy's own ``action_repeat``). ``progress`` (``update(n)``) counts finished episodes of all
    controllers; ``stats`` (a dict) receives the tasks' count and the plan store's counts."""
    if not (isinstance(episodes, (int, np.integer)) and not isinstance(episodes, bool) and episodes >= 1):
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    seeds = [seed + j for j in range(episodes)] if seeds is None else [int(v) for v in seeds]
    if len(seeds) != episodes:
        raise ValueError(f"need {episodes} seeds, got {len(seeds)}")
    if not controllers:
        raise ValueError("no controller to evaluate")
    if episodes_per_task is not None and int(episodes_per_task) < 1:
        raise ValueError(f"episodes_per_task must be >= 1, got {episodes_per_task!r}")
    address = check_address(address)
    env_of = _env_of(controllers, env_kwargs, env_kwargs_of)
    ckpt = Checkpoint(checkpoint, fingerprint(controllers, seeds, env_of, batch)) if checkpoint else None
    from .envs.vector_env import SMAGripVectorEnv

    base_task = {}
    for name, kw in env_of.items():   # the nominal tasks (and bad env options fail here, before Ray starts)
        probe = SMAGripVectorEnv(num_envs=1, **kw)
        base_task[name] = probe.base_task
        probe.close()
    done = {n: (ckpt.done(n) if ckpt else set()) for n in controllers}
    results: dict[str, dict[int, ev.EpisodeResult]] = {n: (dict(ckpt.episodes[n]) if ckpt else {}) for n in controllers}
    traces: dict[str, Any] = {n: (ckpt.traces.get(n) if ckpt else None) for n in controllers}
    if progress is not None and any(done.values()):
        progress.update(sum(len(d) for d in done.values()))
    failed: list[tuple[str, list[int], str]] = []

    with ray_session(address, num_cpus) as ray:
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        _register_serializers(ray)
        task_fn = ray.remote(num_cpus=1, max_retries=int(max_retries), retry_exceptions=True)(_run_task)
        store = None
        if any(hasattr(c, "plan_store") for c in controllers.values()):
            store = ray.remote(PlanStore).options(max_concurrency=1000).remote()
        pending: dict[Any, tuple[str, list[int]]] = {}
        for name, ctrl in controllers.items():
            ref = ray.put(ctrl)
            want_trace = record_trace and traces[name] is None
            for chunk in chunks(ctrl, seeds, batch=batch, cpus=cpus, episodes_per_task=episodes_per_task):
                if set(chunk) <= done[name]:
                    continue
                first = want_trace and chunk[0] == seeds[0]
                pending[task_fn.remote(ref, chunk, env_of[name], first, store)] = (name, chunk)
        if stats is not None:
            stats["tasks"] = len(pending)
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                name, chunk = pending.pop(ready[0])
                try:
                    eps, trace = ray.get(ready[0])
                except Exception as exc:  # noqa: BLE001 - a task error or a dead worker: reported by seed below
                    failed.append((name, chunk, _cause(exc)))
                    continue
                for e in eps:
                    results[name][e.seed] = e
                if trace is not None:
                    traces[name] = trace
                if ckpt is not None:
                    ckpt.add(name, eps, trace)
                if progress is not None:
                    progress.update(len(eps))
            if store is not None and stats is not None:
                stats.update(ray.get(store.stats.remote()))
        finally:   # also on an interrupt: the finished episodes are in the checkpoint
            for ref in pending:
                ray.cancel(ref, force=True)
            if store is not None:
                ray.kill(store)
    if failed:
        parts = [f"{name} seeds {', '.join(map(str, chunk))}: {msg}" for name, chunk, msg in failed]
        n = sum(len(c) for _, c, _ in failed)
        raise EvaluationFailed(f"{n} episode(s) failed after {max_retries} retries ({'; '.join(parts)})"
                               + (f"; the finished episodes are in {ckpt.path}, run again to resume" if ckpt else ""))

    runs = {}
    for name, ctrl in controllers.items():
        eps = [results[name][s] for s in seeds]
        run = ev.EvalRun(name=name, controller=ctrl, episodes=eps, task=base_task[name], env_kwargs=env_of[name],
                         seed=seeds[0], trace=traces[name] if record_trace else None)
        run.extra.update(ev.plan_extra(eps))
        runs[name] = run
    return runs


def _cause(exc: BaseException) -> str:
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BaseException):
        exc = cause
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:300]}"
