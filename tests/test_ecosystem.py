"""The env in the ecosystem's own clients (issue 18; docs/ecosystem.md): rl-baselines3-zoo
with configs/zoo/ppo.yml, TorchRL's GymEnv / GymWrapper, and the Safety-Gymnasium step
convention. The clients are dev dependencies (pyproject's [ecosystem] extra)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import sma_grip_env  # noqa: F401  (registers the ids)
from sma_grip_env.params import ParameterError, UnknownParameterError

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "sma_grip_env:SMAGrip-v0"
SHORT = {"n_cycles": 1, "t_hold_s": 0.2, "max_episode_s": 1.0}   # 50-step episodes


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "agents" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


# ---------------------------------------------------------------- unknown kwargs are TypeErrors
def test_unknown_env_kwarg_is_a_type_error_with_pythons_wording():
    """TorchRL's GymEnv passes frameskip and drops it only on a TypeError whose message says
    "unexpected keyword argument 'frameskip'"; the error stays a ParameterError (ValueError)."""
    for make in (lambda **kw: gym.make(ENV_ID, **kw),
                 lambda **kw: gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", **kw)):
        with pytest.raises(TypeError, match="unexpected keyword argument 'frameskip'") as exc:
            make(frameskip=4)
        assert isinstance(exc.value, UnknownParameterError) and isinstance(exc.value, ParameterError)
        assert isinstance(exc.value, ValueError) and "unknown env argument" in str(exc.value)
    with pytest.raises(TypeError, match="unknown reward key"):
        gym.make(ENV_ID, reward={"bogus": 1.0})


# ---------------------------------------------------------------- TorchRL
def _torchrl_rollout_matches_gymnasium(td, env_kwargs, seed):
    """The observations TorchRL collected equal the plain env's under the same actions."""
    env = gym.make(ENV_ID, **env_kwargs)
    obs, _ = env.reset(seed=seed)
    np.testing.assert_array_equal(td["observation"][0].numpy(), obs)
    for k in range(td.shape[0]):
        obs, r, te, tr, info = env.step(td["action"][k].numpy())
        np.testing.assert_array_equal(td["next", "observation"][k].numpy(), obs)
        assert float(td["next", "reward"][k]) == pytest.approx(r, rel=1e-6, abs=1e-6)
        assert float(td["next", "cost"][k]) == info["cost"]
        assert bool(td["next", "terminated"][k]) == te and bool(td["next", "truncated"][k]) == tr


@pytest.mark.slow
def test_torchrl_gymenv_by_id_passes_check_env_specs_and_reads_cost():
    import torch
    from torchrl.data import Unbounded
    from torchrl.envs import GymEnv
    from torchrl.envs.libs.gym import default_info_dict_reader
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(ENV_ID, **SHORT)                 # TorchRL's frameskip is dropped on our TypeError
    env.set_info_dict_reader(default_info_dict_reader(["cost"], spec=[Unbounded(shape=(), dtype=torch.float64)]))
    check_env_specs(env)
    env.set_seed(3)
    torch.manual_seed(0)
    td = env.rollout(60, break_when_any_done=True)   # the 50-step episode ends (truncated)
    assert td.shape == (50,) and bool(td["next", "truncated"][-1])
    _torchrl_rollout_matches_gymnasium(td, SHORT, seed=3)


@pytest.mark.slow
def test_torchrl_gymenv_num_envs_and_gymwrapper_of_the_native_vector_env():
    """GymEnv(id, num_envs=4) (TorchRL's AsyncVectorEnv of our single env) and GymWrapper of
    our native vector env: check_env_specs, and rollouts across an autoreset; on the native
    env TorchRL reads the finished episodes' last observations from info["final_obs"]
    (SAME_STEP autoreset, ``autoreset_mode``)."""
    import torch
    from torchrl.envs import GymEnv, GymWrapper
    from torchrl.envs.utils import check_env_specs

    torch.manual_seed(0)
    async_env = GymEnv(ENV_ID, num_envs=4, **SHORT)
    try:
        assert async_env.batch_size == (4,)
        check_env_specs(async_env)
        td = async_env.rollout(70, break_when_any_done=False)
        assert td.shape == (4, 70) and bool(td["next", "done"].any())
        assert np.isfinite(td["next", "observation"].numpy()).all()
    finally:
        async_env.close()

    native = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", **SHORT)
    env = GymWrapper(native)
    assert env.batch_size == (4,)
    check_env_specs(env)
    env.set_seed(0)
    td = env.rollout(70, break_when_any_done=False)
    assert td.shape == (4, 70)
    done = td["next", "done"].squeeze(-1)
    assert bool(done[:, 49].all()) and not bool(done[:, :49].any())      # 1 s episodes of 20 ms steps
    # replayed on the native env: TorchRL's "next" observation at the end is the finished
    # episode's last one (info["final_obs"]), the following root observation the new episode's first
    ref = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", **SHORT)
    obs, _ = ref.reset(seed=0)
    np.testing.assert_array_equal(td["observation"][:, 0].numpy(), obs)
    for k in range(70):
        obs, r, te, tr, info = ref.step(td["action"][:, k].numpy())
        last = np.where((te | tr)[:, None], np.stack(info["final_obs"]) if "final_obs" in info else obs, obs)
        np.testing.assert_array_equal(td["next", "observation"][:, k].numpy(), last, err_msg=str(k))
        if k + 1 < 70:
            np.testing.assert_array_equal(td["observation"][:, k + 1].numpy(), obs, err_msg=str(k))
        np.testing.assert_allclose(td["next", "reward"][:, k, 0].numpy(), r, rtol=1e-6, atol=1e-6)


# ---------------------------------------------------------------- safe RL (Safety-Gymnasium's step)
def test_safety_gymnasium_step_convention_single_and_vector():
    from sma_grip_env.envs.safety import SafetyGymnasiumStep, SafetyGymnasiumVectorStep

    hot = {"n_cycles": 1, "max_episode_s": 4.0}   # full current: above T_max (Af + 30 K) after ~1.3 s
    plain, safe = gym.make(ENV_ID, **hot), SafetyGymnasiumStep(gym.make(ENV_ID, **hot))
    plain.reset(seed=1)
    obs, info = safe.reset(seed=1)
    costs = []
    for _ in range(150):
        a = plain.action_space.high
        want = plain.step(a)
        out = safe.step(a)
        assert len(out) == 6
        obs, reward, cost, terminated, truncated, info = out
        np.testing.assert_array_equal(obs, want[0])
        assert (reward, terminated, truncated) == want[1:4] and type(cost) is float and cost == info["cost"]
        costs.append(cost)
        if terminated or truncated:
            break
    assert set(costs) == {0.0, 1.0}          # below and then above T_max

    venv = SafetyGymnasiumVectorStep(gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", **hot))
    venv.reset(seed=1)
    seen = np.zeros(3)
    for _ in range(150):
        obs, reward, cost, terminated, truncated, info = venv.step(np.ones((3, 1), dtype=np.float32))
        assert cost.shape == (3,) and cost.dtype == np.float64
        np.testing.assert_array_equal(cost, info["cost"])
        seen += cost
    assert (seen > 0).all()


# ---------------------------------------------------------------- rl-baselines3-zoo
def test_zoo_file_is_generated_from_our_configs():
    """configs/zoo/ppo.yml is up to date with configs/ppo*.yaml (agents/make_zoo_config.py),
    and says the same as the configs train_ppo.py loads, read independently here."""
    mk = _load("make_zoo_config")
    assert (ROOT / "configs" / "zoo" / "ppo.yml").read_text() == mk.render(), "re-run agents/make_zoo_config.py"
    zoo = yaml.safe_load((ROOT / "configs" / "zoo" / "ppo.yml").read_text())
    assert set(zoo) == {"SMAGrip-v0", "SMAGripThesis-v0"}
    for env_id, src in mk.SOURCES.items():
        ours = yaml.safe_load((ROOT / src).read_text())[env_id]
        z = zoo[env_id]
        assert "warm_start" not in ours
        for k in ("n_envs", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range",
                  "ent_coef", "vf_coef", "max_grad_norm", "normalize", "policy"):
            assert z[k] == ours[k], (env_id, k)
        lin = ours.get("learning_rate_schedule") == "linear"
        assert z["learning_rate"] == (f"lin_{ours['learning_rate']}" if lin else ours["learning_rate"])
        assert float(z["n_timesteps"]) == float(ours["n_timesteps"])
        for k, v in ours.get("algo_kwargs", {}).items():
            assert z[k] == v, (env_id, k)
        pk = ours["policy_kwargs"]
        squash = ", squash_output=True" if pk.get("squash_output") else ""
        assert z["policy_kwargs"] == (f"dict(log_std_init={pk['log_std_init']!r}, net_arch={pk['net_arch']!r}{squash}, "
                                      f"activation_fn=nn.{ {'tanh': 'Tanh', 'relu': 'ReLU'}[pk['activation_fn']] })")
        assert z["env_kwargs"]["reward"] == {"shaping": 1.0, "shaping_thermal": 1.0, "shaping_gamma": ours["gamma"]}
        for k, v in ours["env_kwargs"].items():
            assert z["env_kwargs"][k] == v, (env_id, k)
        assert z["env_kwargs"]["preset"] == {"SMAGrip-v0": "default", "SMAGripThesis-v0": "thesis"}[env_id]
    # the shipped policy's entry is a warm start, which the zoo cannot do: refused, not dropped
    tp = sys.modules["train_ppo"]
    with pytest.raises(ValueError, match="warm_start"):
        tp.zoo_hyperparams("SMAGrip-v0", tp.load_config(str(ROOT / "configs" / "ppo.yaml"), "SMAGrip-v0"))


# rl_zoo3.train with configs/zoo/ppo.yml and rl_zoo3.enjoy on its result: the zoo snippet of
# docs/ecosystem.md, run as shown and its saved model checked by tests/test_docs.py
# (`check_zoo_run`: the file's hyperparameters as the zoo interpreted them, the env kwargs).
