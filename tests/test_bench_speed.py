"""Smoke test of the speed benchmark (the numbers themselves are recorded by running it,
never asserted in a test: see docs/benchmarks.md)."""

from __future__ import annotations

import pytest

from sma_grip_env.bench import speed


def test_speed_rows_and_table(monkeypatch):
    monkeypatch.setattr(speed, "PARALLEL_MIN_ENVS", 4)
    monkeypatch.setattr(speed, "usable_cpus", lambda: 2)
    rows = speed.run(steps=30, vector_steps=2, scenes=("fast",), vector_sizes=(4,), repeats=2)
    names = [r.name for r in rows]
    assert names[:2] == ["Pendulum-v1", "SMAGrip-v0 scene=fast"]
    assert names[2] == "SMAGrip-v0 vector scene=full threads=1"
    assert names[3].startswith("SMAGrip-v0 vector scene=full threads=")  # the threaded step
    assert all(r.env_steps_per_s > 0 and r.ratio == r.env_steps_per_s / r.peer_env_steps_per_s for r in rows)
    assert [r.peer for r in rows] == ["CartPole-v1"] * 2 + ["CartPole-v1 vector"] * 2
    table = speed.markdown(rows)
    assert table.count("\n") == len(rows) + 1 and "| ratio |" in table


def test_speed_cli_rejects_bad_counts():
    for bad in (["--steps", "0"], ["--repeats", "0"]):
        with pytest.raises(ValueError, match="repeats"):
            speed.main(bad)
