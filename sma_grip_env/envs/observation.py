"""Observation vector of the SMAGrip envs: one table defines index, name, unit and bounds.

:func:`observe_1` (compiled) writes one env's observation; the compiled env step
(:mod:`sma_grip_env.envs.kernel`) calls it, and :func:`observe` is its array wrapper.
"""

from __future__ import annotations

import numpy as np

from .. import system as S
from ..params import KELVIN_OFFSET
from ..physics import finger as fg
from ..physics._jit import njit
from . import task as tk

# (name, unit, low, high) — values are clipped into [low, high]
OBS_TABLE: tuple[tuple[str, str, float, float], ...] = (
    ("temperature_C", "degC", -50.0, 1000.0),
    ("austenite_fraction", "1", 0.0, 1.0),
    ("theta1_rad", "rad", -1.5, 3.5),
    ("theta2_rad", "rad", -1.5, 3.5),
    ("theta3_rad", "rad", -1.5, 3.5),
    ("tendon_force_N", "N", 0.0, 100.0),
    ("grip_command", "1", 0.0, 1.0),
    ("time_in_phase_s", "s", 0.0, 600.0),
    ("holding", "1", 0.0, 1.0),
    ("closure_progress", "1", -2.0, 3.0),
    ("theta1_dot_rad_s", "rad/s", -200.0, 200.0),
    ("theta2_dot_rad_s", "rad/s", -200.0, 200.0),
    ("theta3_dot_rad_s", "rad/s", -200.0, 200.0),
)
# appended with ``markov_observation=True``: with them the observation holds the whole state
# of the task (the flexures' Maxwell relaxation angles decide where a held finger creeps;
# the cycles and the time left decide the value of the remaining episode)
OBS_TABLE_MARKOV: tuple[tuple[str, str, float, float], ...] = OBS_TABLE + (
    ("theta1_relaxed_rad", "rad", -1.5, 3.5),
    ("theta2_relaxed_rad", "rad", -1.5, 3.5),
    ("theta3_relaxed_rad", "rad", -1.5, 3.5),
    ("cycles_left", "1", 0.0, 1000.0),
    ("time_left_s", "s", 0.0, 3600.0),
)
OBS_NAMES = tuple(r[0] for r in OBS_TABLE)
N_OBS = len(OBS_TABLE)
N_OBS_MARKOV = len(OBS_TABLE_MARKOV)
_LOW_ALL = np.array([r[2] for r in OBS_TABLE_MARKOV], dtype=np.float32)
_HIGH_ALL = np.array([r[3] for r in OBS_TABLE_MARKOV], dtype=np.float32)
OBS_LOW = _LOW_ALL[:N_OBS].copy()
OBS_HIGH = _HIGH_ALL[:N_OBS].copy()


def obs_table(markov: bool = False) -> tuple[tuple[str, str, float, float], ...]:
    """The observation's (name, unit, low, high) rows for an env's ``markov_observation``."""
    return OBS_TABLE_MARKOV if markov else OBS_TABLE


def obs_bounds(markov: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 arrays of the observation space."""
    n = N_OBS_MARKOV if markov else N_OBS
    return _LOW_ALL[:n].copy(), _HIGH_ALL[:n].copy()


OBS_NOTES = {"temperature_C": "wire", "grip_command": "1 grip, 0 release", "holding": "in the hold phase",
             "closure_progress": "0 cold equilibrium, 1 closed threshold",
             "theta1_relaxed_rad": "the flexures' Maxwell (dashpot) angles", "cycles_left": "n_cycles - completed",
             "time_left_s": "max_episode_s - elapsed"}


def observation_table_markdown(markov: bool = False) -> str:
    """The observation table of the env docstring and docs (generated from :data:`OBS_TABLE_MARKOV`)."""
    lines = ["| index | quantity | unit | min | max |", "|---|---|---|---|---|"]
    for i, (n, u, lo, hi) in enumerate(obs_table(markov)):
        q = f"{n} ({OBS_NOTES[n]})" if n in OBS_NOTES else n
        lines.append(f"| {i} | {q} | {u} | {lo:g} | {hi:g} |")
    return "\n".join(lines)


@njit
def _put(out, j, v):
    x = np.float32(v)
    if x < _LOW_ALL[j]:
        x = _LOW_ALL[j]
    elif x > _HIGH_ALL[j]:
        x = _HIGH_ALL[j]
    out[j] = x


@njit
def observe_markov_1(thv0, thv1, thv2, cycle, ep_steps, tkk, out):
    """The ``markov_observation`` entries (rows N_OBS... of :data:`OBS_TABLE_MARKOV`) into ``out``:
    the relaxation angles (joint coordinates), the cycles left and the episode time left
    (``ep_steps`` physics steps of ``dt_s`` taken)."""
    _put(out, N_OBS, thv0)
    _put(out, N_OBS + 1, thv1)
    _put(out, N_OBS + 2, thv2)
    _put(out, N_OBS + 3, tkk.n_cycles - cycle)
    _put(out, N_OBS + 4, max(tkk.max_episode_s - ep_steps * tkk.dt_s, 0.0))


@njit
def force_1(xi, q0, q1, q2, fm, fo):
    """The tendon force of a finger state (the compliant law of :func:`system.tendon_1`)."""
    return S.tendon_1(fg.excursion_1(q0, q1 - q0, q2 - q1, fm.r_m), xi, fo)[0]


@njit
def observe_1(T, xi, q0, q1, q2, v0, v1, v2, phase, t_phase, tkk, fm, F, out):
    """One env's observation (float32, clipped to the bounds) into ``out``; q, v are the
    absolute link angles and velocities after the step, phase and t_phase the book's, F the
    tendon force there (:func:`force_1`; the env step has it already: the compliant law is a
    solve, not done twice)."""
    th1 = q1 - q0
    th2 = q2 - q1
    ex = fg.excursion_1(q0, th1, th2, fm.r_m)
    _put(out, 0, T - KELVIN_OFFSET)
    _put(out, 1, xi)
    _put(out, 2, q0)
    _put(out, 3, th1)
    _put(out, 4, th2)
    _put(out, 5, F)
    _put(out, 6, 1.0 if tk.grip_command_1(phase) else 0.0)
    _put(out, 7, t_phase)
    _put(out, 8, 1.0 if phase == tk.HOLDING else 0.0)
    _put(out, 9, tk.progress_1(ex, tkk))
    _put(out, 10, v0)
    _put(out, 11, v1 - v0)
    _put(out, 12, v2 - v1)


@njit
def _observe_many(T, xi, q, qd, phase, t_phase, tkk, fm, fo, out):
    for e in range(T.shape[0]):
        observe_1(T[e], xi[e], q[e, 0], q[e, 1], q[e, 2], qd[e, 0], qd[e, 1], qd[e, 2], phase[e], t_phase[e],
                  tkk, fm, force_1(xi[e], q[e, 0], q[e, 1], q[e, 2], fm, fo), out[e])


def observe(state: S.State, book: tk.Book, task: tk.Task) -> np.ndarray:
    """Batched observation (B, n_obs) float32, clipped to the documented bounds."""
    B = int(np.size(state.T_K))
    out = np.empty((B, N_OBS), dtype=np.float32)
    f = tk._flat
    _observe_many(f(state.T_K), f(state.xi), f(state.q).reshape(B, 3), f(state.qd).reshape(B, 3),
                  f(book.phase, np.int64), f(book.t_phase), tk.task_k(task), task.model.finger, task.model.force, out)
    return out
