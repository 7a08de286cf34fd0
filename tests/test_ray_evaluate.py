"""``sma-grip evaluate --ray`` (sma_grip_env.distributed): the metrics JSON is byte-identical
to the serial run's, optimal plans are made once per cluster, failed tasks are retried and
reported by seed, and a checkpoint resumes only the missing episodes.

One local Ray (``num_cpus=2``) serves the module and is shut down at its end."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")
import ray.cloudpickle  # noqa: E402

from sma_grip_env import distributed as dist  # noqa: E402
from sma_grip_env import evaluation as ev  # noqa: E402
from sma_grip_env.cli import main  # noqa: E402
from sma_grip_env.controllers import make_controller  # noqa: E402
from sma_grip_env.controllers.registry import THERMOSTAT_TUNED  # noqa: E402
from sma_grip_env.controllers.thermostat import ThermostatController  # noqa: E402

pytestmark = pytest.mark.xdist_group("ray")   # one local Ray at a time (scripts/test.sh runs -n 2)

ONE_CYCLE = ["--n-cycles", "1", "--no-progress"]


@pytest.fixture(scope="module")
def local_ray():
    dist.init_ray(num_cpus=2)   # ray.init(num_cpus=2, ...), workers at our niceness
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])   # the test controllers below, in the workers
    yield ray
    ray.shutdown()


def _json(runs) -> str:
    return json.dumps(ev._json_clean({n: ev.summarize(r) for n, r in runs.items()}), indent=2)


@pytest.mark.slow
def test_cli_json_identical_to_serial(local_ray, tmp_path, capsys):
    """Two baselines, randomized episodes (each its own parameters), one task per episode."""
    args = ["evaluate", "--controller", "thermostat-tuned,pwm-tuned", "--episodes", "4", "--seed", "7", "--randomize",
            *ONE_CYCLE]
    assert main([*args, "--json", str(tmp_path / "serial.json")]) == 0
    assert main([*args, "--json", str(tmp_path / "ray.json"), "--ray"]) == 0
    out = capsys.readouterr().out
    serial, on_ray = (tmp_path / "serial.json").read_bytes(), (tmp_path / "ray.json").read_bytes()
    assert serial == on_ray
    data = json.loads(on_ray)
    assert data["thermostat-tuned"]["episodes"] == 4 and data["pwm-tuned"]["randomize"] is True
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ray.json", "serial.json"]   # the checkpoint is removed
    assert out.count("wrote") == 2


def test_chunks():
    """Task sizes: one episode for optimal, ~2 tasks per CPU for the baselines, the serial
    batches for anything else (a subclass too)."""
    seeds = list(range(10))

    class Sub(ThermostatController):
        pass

    assert dist.chunks(make_controller("optimal"), seeds, batch=4, cpus=2) == [[s] for s in seeds]
    assert dist.chunks(make_controller("pwm"), seeds, batch=4, cpus=2) == [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9]]
    assert dist.chunks(make_controller("pwm"), seeds, batch=4, cpus=2, episodes_per_task=5) == [seeds[:5], seeds[5:]]
    assert dist.chunks(Sub(**THERMOSTAT_TUNED), seeds, batch=4, cpus=2, episodes_per_task=1) == [
        [0, 1, 2, 3], [4, 5, 6, 7], [8, 9]]


@pytest.mark.slow
def test_ppo_identical_to_serial(local_ray):
    """A PPO policy (batch-dependent rounding) runs the serial run's batches as tasks."""
    ppo = lambda: make_controller("ppo", policy="runs/ppo-default-rand")  # noqa: E731
    # the policy's interface (action_repeat, markov_observation, release_interlock), as sma-grip evaluate runs it
    kw = {**ev.env_kwargs_for("default", True, 1, max_episode_s=8.0), **ppo().interface_kwargs()}
    serial = {"ppo": ev.run_episodes(ppo(), episodes=3, seed=1, env_kwargs=kw, batch=2, name="ppo")}
    stats: dict = {}
    on_ray = dist.evaluate({"ppo": ppo()}, episodes=3, seed=1, env_kwargs=kw, batch=2, stats=stats)
    assert stats["tasks"] == 2
    assert _json(on_ray) == _json(serial)


@pytest.mark.slow   # two plans of the optimal planner (~15 s each), serial and on Ray
def test_optimal_plan_made_once(local_ray):
    """Without randomization every episode is the same: two tasks, one plan made (the other
    task gets it from the store, or from its worker's own cache if it ran second there)."""
    kw = ev.env_kwargs_for("default", False, 1)
    stats: dict = {}
    on_ray = dist.evaluate({"optimal": make_controller("optimal")}, episodes=2, seed=0, env_kwargs=kw, stats=stats)
    assert stats["tasks"] == 2 and stats["computed"] == 1 and stats["served"] <= 1 and stats["pending"] == 0
    serial = {"optimal": ev.run_episodes(make_controller("optimal"), episodes=2, seed=0, env_kwargs=kw,
                                         name="optimal")}
    assert _json(on_ray) == _json(serial)
    assert json.loads(_json(on_ray))["optimal"]["cycle_time_bound_s_mean"] is not None


def test_plan_store_claims():
    """The store's protocol on its own (no Ray): claim, wait, put; release hands over."""
    async def scenario():
        store = dist.PlanStore(wait_s=5.0)
        assert await store.claim("a") is None             # the first caller makes it
        waiter = asyncio.ensure_future(store.claim("a"))  # a second caller waits ...
        await asyncio.sleep(0.01)
        assert not waiter.done()
        await store.put("a", "plan-a")
        assert await waiter == "plan-a"                    # ... and gets the plan
        assert await store.claim("b") is None
        other = asyncio.ensure_future(store.claim("b"))
        await asyncio.sleep(0.01)
        await store.release("b")                           # the maker failed:
        assert await other is None                         # the waiter makes it
        quiet = dist.PlanStore(wait_s=0.05)
        assert await quiet.claim("c") is None
        assert await quiet.claim("c") is None              # the maker went quiet: taken over
        return await store.stats()

    assert asyncio.run(scenario()) == {"computed": 1, "served": 1, "pending": 1}


class FlakyThermostat(ThermostatController):
    """Fails on the episode whose (randomized) parameters are ``bad`` while ``marker`` exists;
    logs every attempt at that episode to ``attempts``."""

    def __init__(self, bad, marker: str, attempts: str) -> None:
        super().__init__(**THERMOSTAT_TUNED)
        self.bad, self.marker, self.attempts = bad, marker, attempts

    def _current(self, obs, phase, start):
        if start.any() and self.handle.task_for(0).preset.params == self.bad:
            with open(self.attempts, "a") as fh:
                fh.write("x")
            if Path(self.marker).exists():
                raise RuntimeError("boom")
        return super()._current(obs, phase, start)


@pytest.mark.slow
def test_failure_reported_by_seed_then_resumed(local_ray, tmp_path):
    from sma_grip_env.envs.vector_env import SMAGripVectorEnv

    kw = ev.env_kwargs_for("default", True, 1)
    venv = SMAGripVectorEnv(num_envs=1, **kw)
    venv.reset(seed=12)
    bad = venv.presets[0].params                      # episode seed 12 (of 11, 12, 13)
    venv.close()
    marker, attempts, ckpt = tmp_path / "fail", tmp_path / "attempts", tmp_path / "ckpt.json"
    marker.touch()
    ctrl = FlakyThermostat(bad, str(marker), str(attempts))
    with pytest.raises(dist.EvaluationFailed, match=r"1 episode\(s\) failed after 1 retries \(flaky seeds 12: "
                                                   r"RuntimeError: boom\)"):
        dist.evaluate({"flaky": ctrl}, episodes=3, seed=11, env_kwargs=kw, batch=1, checkpoint=ckpt, max_retries=1)
    assert attempts.read_text() == "xx"               # the first try and one retry
    saved = json.loads(ckpt.read_text())
    assert sorted(saved["episodes"]["flaky"]) == ["11", "13"]

    marker.unlink()
    stats: dict = {}
    on_ray = dist.evaluate({"flaky": ctrl}, episodes=3, seed=11, env_kwargs=kw, batch=1, checkpoint=ckpt, stats=stats)
    assert stats["tasks"] == 1                        # only the missing episode ran
    serial = {"flaky": ev.run_episodes(ctrl, episodes=3, seed=11, env_kwargs=kw, batch=1, name="flaky")}
    assert _json(on_ray) == _json(serial)
    with pytest.raises(ValueError, match="belongs to another evaluation .*seeds"):
        dist.evaluate({"flaky": ctrl}, episodes=3, seed=12, env_kwargs=kw, batch=1, checkpoint=ckpt)


@pytest.mark.parametrize("extra, message", [
    (["--ray", "nowhere"], "--ray: expected no value"),
    (["--checkpoint", "c.json"], "--checkpoint needs --ray"),
    (["--episodes-per-task", "2"], "--episodes-per-task needs --ray"),
])
def test_cli_errors(extra, message, capsys):
    code = main(["evaluate", "--controller", "pwm", "--episodes", "1", *ONE_CYCLE, *extra])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err and "Traceback" not in err


@pytest.mark.slow
def test_core_does_not_import_ray():
    """Issue 17: the env, the evaluation and the CLI's serial path run without Ray."""
    import subprocess

    code = ("import sys, gymnasium as gym, sma_grip_env\n"
            "from sma_grip_env import evaluation, cli\n"
            "e = gym.make('sma_grip_env:SMAGrip-v0'); e.reset(seed=0); e.step(e.action_space.sample())\n"
            "print(sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]"
