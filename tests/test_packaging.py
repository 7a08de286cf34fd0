"""Packaging: the env core needs only numpy, scipy, numba, gymnasium (and PyYAML for preset
files); training (torch, SB3, tqdm) and plotting (matplotlib) are extras that `[dev]`
installs (issue 15, item 5)."""

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OPTIONAL = ("torch", "stable_baselines3", "matplotlib", "tqdm")


def _names(reqs):
    return {r.split(";")[0].split("[")[0].split(">")[0].split("<")[0].split("=")[0].strip().lower() for r in reqs}


def test_core_dependencies_and_extras():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert _names(project["dependencies"]) == {"numpy", "scipy", "gymnasium", "numba", "pyyaml"}
    extras = project["optional-dependencies"]
    assert _names(extras["train"]) == {"stable-baselines3", "torch", "tqdm"}
    assert _names(extras["plot"]) == {"matplotlib"}
    dev = " ".join(extras["dev"])
    for extra in ("train", "plot", "ecosystem"):
        assert extra in dev.split("sma-grip-env[")[1].split("]")[0].split(","), extra


# Run in a fresh interpreter in which importing any optional package fails, as in a venv
# without the extras: the env is made, reset and stepped, and nothing optional was loaded.
_SCRIPT = f"""
import importlib.abc, sys
BLOCKED = {OPTIONAL!r}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}} (blocked)")
        return None
sys.meta_path.insert(0, Block())
import gymnasium as gym
import sma_grip_env
env = gym.make("SMAGrip-v0")
obs, info = env.reset(seed=0)
for _ in range(3):
    obs, r, term, trunc, info = env.step(env.action_space.sample())
assert obs.shape == env.observation_space.shape and type(r) is float, (obs.shape, type(r))
loaded = sorted({{m.split(".")[0] for m in sys.modules}} & set(BLOCKED))
assert not loaded, loaded
print("ok")
"""


@pytest.mark.slow
def test_env_works_without_the_extras():
    out = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"


_MINIMAL = """
import importlib.util
import gymnasium as gym
import sma_grip_env
present = [m for m in OPTIONAL if importlib.util.find_spec(m) is not None]
assert not present, present
env = gym.make("SMAGrip-v0")
obs, info = env.reset(seed=0)
obs, r, term, trunc, info = env.step(env.action_space.sample())
assert obs.shape == env.observation_space.shape and type(r) is float
print("ok")
"""


@pytest.mark.slow
def test_env_installs_and_runs_in_a_minimal_venv(tmp_path):
    """A second venv with the project alone (``pip install -e .``: no extras): the extras are
    really absent there, and the env is made and stepped. Uses the uv that scripts/setup.sh
    installs (its download cache is warm after set-up, so this takes seconds)."""
    uv = shutil.which("uv", path=str(Path(sys.executable).parent))
    if uv is None:
        pytest.skip("uv is not in the test venv (scripts/setup.sh installs it unless SMA_INSTALLER=pip)")
    venv = tmp_path / "minimal"
    env = {k: v for k, v in os.environ.items() if k != "VIRTUAL_ENV"}
    subprocess.run([uv, "venv", "-q", "-p", sys.executable, str(venv)], check=True, env=env, timeout=120)
    py = str(venv / "bin" / "python")
    inst = subprocess.run([uv, "pip", "install", "-q", "-p", py, "--index-strategy", "unsafe-best-match",
                           "-c", str(ROOT / "constraints.txt"), "-e", str(ROOT)],
                          capture_output=True, text=True, env=env, timeout=600)
    assert inst.returncode == 0, inst.stderr[-2000:]
    out = subprocess.run([py, "-c", f"OPTIONAL = {OPTIONAL!r}\n" + _MINIMAL], capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"


def test_ci_runs_the_slow_tests_too():
    """``pytest -m "not slow"`` is the inner loop (issue 15 item 6); CI (``.ci/run`` ->
    ``scripts/test.sh``) runs the whole suite, the tests marked slow included, and the
    marker is registered (an unregistered one would only warn)."""
    ci = (ROOT / ".ci" / "run").read_text()
    assert "scripts/test.sh" in ci and "-m" not in ci.split("scripts/test.sh", 1)[1].split("\n", 1)[0]
    test_sh = (ROOT / "scripts" / "test.sh").read_text()
    run = [ln for ln in test_sh.splitlines() if "-m pytest" in ln]
    assert len(run) == 1 and run[0].rstrip().endswith('"$@"') and "not slow" not in test_sh and " -m " not in \
        run[0].split("-m pytest", 1)[1]
    markers = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]["markers"]
    assert any(m.startswith("slow:") for m in markers)
