"""Named controllers (``sma-grip evaluate --controller NAME``).

The ``*-tuned`` settings below come from the parameter search in
:mod:`sma_grip_env.controllers.tuning` (re-run it with ``sma-grip evaluate --tune``):
a grid, then a finer grid around the best point, run on the evaluation episodes (default
env: preset ``default``, 3 cycles, no randomization — its episodes are deterministic, so
every seed gives the same episode), picking the fastest mean cycle time among the
settings with zero overheating and 100 % success.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .base import Controller
from .openloop import OnOffController, PWMController
from .optimal import OptimalController
from .thermostat import ThermostatController

# --- tuned settings ------------------------------------------------------------------------------
# Found with `sma-grip evaluate --tune --episodes 20 --seed 0` (preset default = calibrated,
# scene full, dt 20 ms, I_max 2.5 A, 3 cycles, t_hold 1 s, no randomization; grids in
# tuning.py and docs/controllers.md), re-run on the refitted default of the fidelity pass
# (tendon compliance, contact, stress-shifted transformation; the coil cools slowly).
# on/off: no setting of the 928 tried (0.75-2.5 A, 0.5-12 s) completes the three cycles
# within the search's 90 s episodes without overheating: an on-time that closes the cold
# first cycle overheats the warm later ones, and a lower current closes so slowly (~34 s
# cycles) that three take ~102 s. The setting below (the first-pass default's winner) does
# complete them in the env's 120 s episodes (34.13 s per cycle, docs/controllers.md).
ONOFF_TUNED = {"current_A": 1.25, "on_time_s": 4.97}
# PWM: 267 settings; no current while holding (the hysteretic flexures hold the finger).
PWM_TUNED = {"frequency_Hz": 25.0, "duty_close": 0.3, "duty_hold": 0.0}
# thermostat: 1226 settings; closing set point Af + 1 K with a 0.5 K band; the hold set
# point is never reached during the 1 s hold (every hold offset from Ms - 20 K to Ms - 8 K
# gives the same 22.00 s cycle: no hold current).
THERMOSTAT_TUNED = {"close_offset_K": 1.0, "hold_offset_K": -20.0, "band_K": 0.5}


@dataclass(frozen=True)
class ControllerSpec:
    name: str
    description: str
    factory: Callable[..., Controller]
    needs_policy: bool = False


def _ppo(policy=None):
    from .ppo import PPOController

    if policy is None:
        raise ValueError("controller 'ppo' needs --policy PATH (a model .zip or a run folder)")
    return PPOController(policy)


CONTROLLERS: dict[str, ControllerSpec] = {s.name: s for s in (
    ControllerSpec("thesis-1.7A-3s", "open loop, 1.7 A for 3 s from the grip command (thesis section 5.3)",
                   lambda: OnOffController(current_A=1.7, on_time_s=3.0)),
    ControllerSpec("onoff", "open loop, I_max for 2 s from the grip command (untuned)",
                   lambda: OnOffController(current_A=None, on_time_s=2.0)),
    ControllerSpec("onoff-tuned", f"open loop, tuned: {ONOFF_TUNED}", lambda: OnOffController(**ONOFF_TUNED)),
    ControllerSpec("pwm", "PWM of I_max at 10 Hz, duty 1.0 closing / 0.3 holding (untuned)",
                   lambda: PWMController(frequency_Hz=10.0, duty_close=1.0, duty_hold=0.3)),
    ControllerSpec("pwm-tuned", f"PWM, tuned: {PWM_TUNED}", lambda: PWMController(**PWM_TUNED)),
    ControllerSpec("thermostat", "relay on temperature: Af + 5 K closing, Ms + 2 K holding, band 2 K (untuned)",
                   lambda: ThermostatController(close_offset_K=5.0, hold_offset_K=2.0, band_K=2.0)),
    ControllerSpec("thermostat-tuned", f"relay on temperature, tuned: {THERMOSTAT_TUNED}",
                   lambda: ThermostatController(**THERMOSTAT_TUNED)),
    ControllerSpec("optimal", "model-based time-optimal schedule per cycle (the yardstick)",
                   lambda: OptimalController()),
    ControllerSpec("ppo", "a trained stable-baselines3 PPO policy (--policy PATH)", _ppo, needs_policy=True),
)}


def controller_names(with_policy: bool = False) -> list[str]:
    """Every controller that can run (``ppo`` only when a policy is given)."""
    return [n for n, s in CONTROLLERS.items() if with_policy or not s.needs_policy]


def make_controller(name: str, policy=None) -> Controller:
    spec = CONTROLLERS.get(name)
    if spec is None:
        raise ValueError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)}; or 'all')")
    ctrl = spec.factory(policy) if spec.needs_policy else spec.factory()
    ctrl.name = name
    return ctrl
