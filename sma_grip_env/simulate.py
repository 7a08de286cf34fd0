"""Run the model under a piecewise-constant current profile (library form of ``sma-grip simulate``)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import system as S
from .params import KELVIN_OFFSET, ParameterError, Preset, load_preset
from .params.base import coerce
from .params.limits import CURRENT_LIMIT_A, CURRENT_WHY, TASK
from .reference import simulate_reference

COLUMNS = ("time_s", "current_A", "temperature_C", "austenite_fraction", "theta1_deg", "theta2_deg",
           "theta3_deg", "tendon_force_N", "tendon_excursion_mm", "tip_x_mm", "tip_y_mm")
MAX_ROWS = 1e7  # rows of one run (a 1e7-row CSV is ~1 GB)


@dataclass(frozen=True)
class CurrentProfile:
    """Piecewise-constant current: ``currents_A[k]`` from ``times_s[k]`` until the next time."""

    times_s: tuple[float, ...]
    currents_A: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.times_s) != len(self.currents_A) or not self.times_s:
            raise ParameterError("current profile: needs matching, non-empty time and current columns")
        for v in (*self.times_s, *self.currents_A):
            if not math.isfinite(v):
                raise ParameterError(f"current profile: non-finite value {v!r}")
        if any(b <= a for a, b in zip(self.times_s, self.times_s[1:])):
            raise ParameterError("current profile: time_s must be strictly increasing")
        if self.times_s[0] != 0.0:
            raise ParameterError("current profile: the first time_s must be 0")
        if any(c < 0 for c in self.currents_A):
            raise ParameterError("current profile: current_A must be >= 0")
        if any(c > CURRENT_LIMIT_A for c in self.currents_A):
            raise ParameterError(f"current profile: current_A must be at most {CURRENT_LIMIT_A:g} A ({CURRENT_WHY}), "
                                 f"got {max(self.currents_A)!r}")

    @classmethod
    def pulse(cls, current_A: float, on_time_s: float) -> "CurrentProfile":
        if not (math.isfinite(current_A) and current_A >= 0):
            raise ParameterError(f"current must be finite and >= 0, got {current_A}")
        if not (math.isfinite(on_time_s) and on_time_s >= 0):
            raise ParameterError(f"on-time must be finite and >= 0, got {on_time_s}")
        if on_time_s == 0:
            return cls((0.0,), (0.0,))
        return cls((0.0, float(on_time_s)), (float(current_A), 0.0))

    @classmethod
    def from_csv(cls, path: str | Path) -> "CurrentProfile":
        try:
            with open(path, newline="") as fh:
                rows = list(csv.DictReader(fh))
        except OSError as exc:
            raise ParameterError(f"cannot read profile {str(path)!r}: {exc.strerror}") from None
        if not rows or not {"time_s", "current_A"} <= set(rows[0]):
            raise ParameterError(f"profile {str(path)!r}: needs columns time_s,current_A")
        try:
            t = tuple(float(r["time_s"]) for r in rows)
            i = tuple(float(r["current_A"]) for r in rows)
        except (TypeError, ValueError):
            raise ParameterError(f"profile {str(path)!r}: non-numeric value") from None
        return cls(t, i)

    def at(self, t_s) -> np.ndarray:
        """Current at time(s) t (right-continuous)."""
        k = np.searchsorted(np.asarray(self.times_s), t_s, side="right") - 1
        return np.asarray(self.currents_A)[np.clip(k, 0, None)]

    def segments(self, t_end: float) -> list[tuple[float, float, float]]:
        edges = [t for t in self.times_s if t < t_end] + [t_end]
        return [(a, b, float(self.at(a))) for a, b in zip(edges, edges[1:])]


@dataclass(frozen=True)
class SimulationResult:
    columns: dict[str, np.ndarray]

    def write_csv(self, path: str | Path) -> None:
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for row in zip(*(self.columns[c] for c in COLUMNS)):
                w.writerow([f"{v:.9g}" for v in row])


def _row(state: S.State, current: float, t: float, model: S.Model) -> list[float]:
    o = S.observe(state, model, tip=True)
    th = np.degrees(o["theta_rad"])
    return [t, current, float(state.T_K) - KELVIN_OFFSET, float(state.xi), th[0], th[1], th[2],
            float(o["force_N"]), float(o["excursion_m"]) * 1e3, float(o["tip"][0]) * 1e3, float(o["tip"][1]) * 1e3]


def simulate(preset: str | Preset = "thesis", profile: CurrentProfile | None = None, duration_s: float = 10.0,
             dt_s: float = 0.01, scene: str | S.Scene = "full", reference: bool = False) -> SimulationResult:
    """Simulate from the preset's initial state (at rest, static equilibrium, ambient).

    One row per ``dt_s`` from t = 0 inclusive. In fixed-step mode the current over
    [t_k, t_k + dt) is the profile's value at t_k; the reference mode (solve_ivp,
    LSODA, rtol 1e-9) follows the profile's switch times exactly.
    """
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ParameterError(f"dt must be finite and > 0, got {dt_s}")
    coerce("dt_s", dt_s, TASK["dt_s"])
    if not (math.isfinite(duration_s) and duration_s >= 0):
        raise ParameterError(f"duration must be finite and >= 0, got {duration_s}")
    if duration_s / dt_s > MAX_ROWS:
        raise ParameterError(f"duration / dt: at most {MAX_ROWS:.0e} rows, got {duration_s / dt_s:.3g}")
    pre = load_preset(preset)
    profile = profile or CurrentProfile.pulse(0.0, 0.0)
    model = S.build_model(pre.params, scene)
    n = int(math.floor(duration_s / dt_s + 1e-9))
    times = np.arange(n + 1) * dt_s
    state = S.initial_state(model)
    if reference:
        ref_model = S.build_model(pre.params, "full") if not model.scene.finger_dynamics else model
        states = simulate_reference(state, profile.segments(times[-1] if n else 0.0), times, ref_model)
        rows = [_row(s, float(profile.at(t)), t, ref_model) for s, t in zip(states, times)]
    else:
        rows = []
        for k, t in enumerate(times):
            i = float(profile.at(t))
            rows.append(_row(state, i, t, model))
            if k < n:
                state = S.step(state, i, dt_s, model)
                S.check_finite(state)
    arr = np.array(rows, dtype=float).reshape(-1, len(COLUMNS))
    return SimulationResult({c: arr[:, j] for j, c in enumerate(COLUMNS)})
