"""Smoke test of the speed benchmark (the numbers themselves are recorded by running it,
never asserted in a test: see docs/benchmarks.md)."""

from __future__ import annotations

import pytest

from sma_grip_env.bench import speed


@pytest.mark.slow
def test_speed_rows_and_table(monkeypatch):
    monkeypatch.setattr(speed, "THREADED_MIN_ENVS", 4)
    monkeypatch.setattr(speed, "usable_cpus", lambda: 2)
    monkeypatch.setattr(speed.numba, "get_num_threads", lambda: 2)
    rows = speed.run(steps=30, vector_steps=2, scenes=("fast",), vector_sizes=(4,), rounds=3)
    names = [r.name for r in rows]
    assert names[:3] == ["Pendulum-v1", "SMAGrip-v0 scene=fast",
                         "SMAGrip-v0 scene=full, no compliance/contact/stress shift"]  # what the new terms cost
    assert names[3] == "SMAGrip-v0 randomized reset (resets/s)"
    assert names[4] == "SMAGrip-v0 vector scene=full threads=1"
    assert names[5] == "SMAGrip-v0 vector scene=full threads=2"  # the threaded step
    assert all(r.env_steps_per_s > 0 and r.peer_env_steps_per_s > 0 for r in rows)
    assert all(r.ratio_min <= r.ratio <= r.ratio_max for r in rows)
    assert [r.peer for r in rows] == ["CartPole-v1"] * 3 + ["SMAGrip-v0 nominal reset (resets/s)"] + \
        ["CartPole-v1 vector"] * 2
    table = speed.markdown(rows)
    assert table.count("\n") == len(rows) + 1 and "ratio (median of rounds)" in table


def test_paired_ratio_is_the_median_of_per_round_ratios():
    class Seq:  # a timer that returns given rates in turn
        def __init__(self, rates):
            self.rates = iter(rates)

        def rate(self):
            return next(self.rates)

    # the peer slows down 2x in round 2; the subject with it: per-round ratio stays 0.5
    rows = speed._paired(Seq([100.0, 50.0, 100.0]), "peer", [("x", 1, Seq([50.0, 25.0, 50.0]))], rounds=3)
    assert rows[0].ratio == rows[0].ratio_min == rows[0].ratio_max == 0.5
    assert rows[0].env_steps_per_s == 50.0 and rows[0].peer_env_steps_per_s == 100.0


def test_speed_cli_rejects_bad_counts(capsys):
    from sma_grip_env.cli import main

    for bad, flag in ((["--steps", "0"], "--steps"), (["--rounds", "0"], "--rounds"), (["--steps", "abc"], "--steps")):
        assert main(["bench", "speed", *bad]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and flag in err and err.startswith("sma-grip: error:"), err


def _run_script(name, *args):
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, str(root / "scripts" / name), *args], capture_output=True, text=True,
                         timeout=600, cwd=root)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout)


@pytest.mark.slow
def test_flop_count_replays_the_compiled_kernel():
    """scripts/count_flops.py counts on a Python run of the kernel's code: that run must give
    the compiled kernel's state bit for bit, or the count would be of other code; and the
    count must see the physics (docs/benchmarks.md: ~5,300 flops per env-step, default)."""
    out = _run_script("count_flops.py", "--samples", "3", "--envs", "2")
    assert out["python_vs_compiled_max_rel_diff"] == 0.0
    assert 3_000 < out["flops_per_env_step"]["mean"] < 20_000
    fns = out["mean_flops_by_function"]
    assert fns["physics.dynamics.finger_w_solve_t"] > 0 and fns["physics.coil.two_state_force_1"] > 0
    assert out["mean_transcendental"]["math.cos"] > 0


@pytest.mark.slow
def test_lane_lu_gives_the_scalar_numbers():
    """scripts/bench_lanes.py: the across-envs LU factor and solves equal the kernel's scalar
    routines bit for bit on systems that pivot differently in every lane."""
    assert _run_script("bench_lanes.py", "--envs", "64", "--rounds", "1")["bit_identical"] is True


@pytest.mark.slow
def test_vector_cosine_probe_is_within_two_ulp_of_libm():
    """scripts/bench_vector_cos.py (docs/benchmarks.md, the transcendental floor): the
    branch-free Cephes cosine stays within 2 ulp of glibc's cos on the finger's angles and
    beyond, and is bit-identical on most arguments (the numbers docs/benchmarks.md reports)."""
    out = _run_script("bench_vector_cos.py", "--n", "200000", "--rounds", "1")
    for rng in ("finger angles [-3.2, 3.2]", "[-100, 100]"):
        assert out[rng]["max_ulp"] <= 2.0 and out[rng]["share_bit_identical"] > 0.5, out[rng]
