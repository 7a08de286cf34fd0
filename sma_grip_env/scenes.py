"""Scenes: what a simulation integrates, and how (docs/model.md §6).

A scene selects fidelity (finger dynamics or quasi-statics, which terms, the finger
integrator and its sub-step); :func:`sma_grip_env.system.build_model` compiles a preset's
parameters for one scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .integrators import METHODS
from .params.base import ParameterError


@dataclass(frozen=True)
class Scene:
    """What a simulation integrates, and how.

    Attributes:
        name: scene id.
        finger_dynamics: integrate M q'' + ... (True) or put the finger at static
            equilibrium after every control step (quasi-static; drops inertia and damping).
        coriolis: keep the velocity-product terms c(q, q').
        gravity: keep gravity g(q).
        latent_heat: keep the preset's latent heat (False forces it to zero).
        flexure_relaxation: keep the preset's standard-linear-solid flexure relaxation.
        integrator: finger integrator, one of ``ros2``, ``implicit_euler``, ``rk4``, ``euler``.
        substep_s: maximum sub-step length h.
    """

    name: str
    finger_dynamics: bool = True
    coriolis: bool = True
    gravity: bool = True
    latent_heat: bool = True
    flexure_relaxation: bool = True
    integrator: str = "ros2"
    substep_s: float = 5e-3

    def __post_init__(self) -> None:
        if self.integrator not in METHODS:
            raise ParameterError(f"Scene.integrator: must be one of {tuple(METHODS)}, got {self.integrator!r}")
        if not (self.substep_s > 0 and math.isfinite(self.substep_s)):
            raise ParameterError(f"Scene.substep_s: must be finite and > 0, got {self.substep_s!r}")


SCENES: dict[str, Scene] = {
    "full": Scene("full"),
    "fast": Scene("fast", coriolis=False, substep_s=10e-3),
    "quasistatic": Scene("quasistatic", finger_dynamics=False, substep_s=10e-3),
}
"""Built-in scenes. ``full``: everything the preset turns on, ROS2 at h <= 5 ms.
``fast``: drops the Coriolis/centripetal terms (tiny at finger speeds), h <= 10 ms.
``quasistatic``: no finger dynamics (inertia, damping) — errs by tens of degrees while
the finger closes (its slow mode has a time constant of ~0.1 s)."""


def get_scene(scene: str | Scene) -> Scene:
    if isinstance(scene, Scene):
        return scene
    if scene not in SCENES:
        raise ParameterError(f"unknown scene {scene!r} (known: {', '.join(SCENES)})")
    return SCENES[scene]
