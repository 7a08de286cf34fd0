"""Every code block of docs/ecosystem.md, and the README blocks marked
``<!-- tested by tests/test_docs.py -->``, runs as shown: each in a fresh interpreter (python)
or shell (bash, with the venv's ``python`` first on PATH), from a copy of the repository's
layout (``configs/`` and ``runs/`` linked, so outputs such as ``logs/`` land in a temporary
folder). Issue 18: "each client works from a fresh clone as the page shows"."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MARK = "<!-- tested by tests/test_docs.py -->"
FENCE = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)
SLOW = {"ecosystem.md", "README.md: The shipped policy"}   # snippets of 5-12 s each (the zoo's, SB3, TorchRL, RecordVideo)


def blocks(path: Path, marked_only: bool) -> list[tuple[str, str, str]]:
    """(section heading, language, code) of the python/bash blocks of a markdown file."""
    text = path.read_text()
    out = []
    for m in FENCE.finditer(text):
        lang, code = m.group(1), m.group(2)
        if lang not in ("python", "bash"):
            continue
        before = text[:m.start()]
        if marked_only and not before.rstrip().endswith(MARK):
            continue
        heads = re.findall(r"^#+ (.+)$", before, re.M)
        out.append((heads[-1] if heads else path.name, lang, code))
    return out


CASES = [(f"{p.name}: {head} #{i}", lang, code)
         for p, marked in ((ROOT / "docs" / "ecosystem.md", False), (ROOT / "README.md", True))
         for i, (head, lang, code) in enumerate(blocks(p, marked))]


def test_the_pages_have_the_promised_snippets():
    heads = {c[0].split(": ", 1)[1].rsplit(" #", 1)[0] for c in CASES}
    assert {"Stable-Baselines3", "rl-baselines3-zoo", "TorchRL", "Safe RL (Safety-Gymnasium's step convention)",
            "Gymnasium wrappers and RecordVideo", "The shipped policy with raw Stable-Baselines3"} <= heads
    assert len(CASES) >= 7


def _run(lang: str, code: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.pop("MPLBACKEND", None)
    cmd = [sys.executable, "-c", code] if lang == "python" else ["bash", "-euo", "pipefail", "-c", code]
    return subprocess.run(cmd, cwd=str(cwd), env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("name,lang,code", [
    pytest.param(*c, marks=[pytest.mark.slow] if any(s in c[0] for s in SLOW) else [], id=c[0]) for c in CASES])
def test_snippet_runs_as_shown(name, lang, code, tmp_path):
    for d in ("configs", "runs"):
        (tmp_path / d).symlink_to(ROOT / d, target_is_directory=True)
    proc = _run(lang, code, tmp_path)
    assert proc.returncode == 0, f"{name}\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    assert proc.stdout.strip(), "a snippet prints what it shows"
    if "RecordVideo" in name:
        assert (tmp_path / "videos" / "smagrip-episode-0.mp4").stat().st_size > 1000
    if "raw Stable-Baselines3" in name:
        assert proc.stdout.strip().splitlines()[-1] == "-54.91"   # the shipped policy scores as documented
    if "rl-baselines3-zoo" in name:
        check_zoo_run(tmp_path / "logs" / "ppo" / "SMAGrip-v0_1")


def check_zoo_run(run: Path) -> None:
    """The agent that ``rl_zoo3.train -conf configs/zoo/ppo.yml`` saved carries the file's
    hyperparameters as the zoo interpreted them (configs/ppo-scratch.yaml, which the file is
    generated from), and the env kwargs with the shaping for its gamma."""
    import torch.nn as nn
    import yaml
    from stable_baselines3 import PPO

    model = PPO.load(run / "SMAGrip-v0.zip", device="cpu")
    src = yaml.safe_load((ROOT / "configs" / "ppo-scratch.yaml").read_text())["SMAGrip-v0"]
    assert model.gamma == src["gamma"] and model.gae_lambda == src["gae_lambda"] and model.n_steps == src["n_steps"]
    assert model.n_envs == src["n_envs"] and model.batch_size == src["batch_size"]
    assert model.lr_schedule(1.0) == src["learning_rate"] and model.lr_schedule(0.0) == 0.0   # "lin_<lr>"
    assert model.use_sde and model.sde_sample_freq == src["algo_kwargs"]["sde_sample_freq"]
    assert model.policy.net_arch == src["policy_kwargs"]["net_arch"] and model.policy.activation_fn is nn.Tanh
    assert (run / "SMAGrip-v0" / "vecnormalize.pkl").is_file()
    saved = yaml.unsafe_load((run / "SMAGrip-v0" / "config.yml").read_text())
    assert dict(saved)["env_kwargs"]["reward"]["shaping_gamma"] == src["gamma"]
    assert dict(saved)["env_kwargs"]["action_repeat"] == src["env_kwargs"]["action_repeat"] == 5
