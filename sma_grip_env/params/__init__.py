"""Physical parameters: frozen dataclasses per subsystem, presets with provenance."""

from .base import ParameterError, Source, UnknownParameterError
from .finger import FingerParams
from .presets import DEFAULT, PRESETS, THESIS, UNCALIBRATED, ModelParams, Preset, load_preset, override
from .sma import KELVIN_OFFSET, CoilParams, ForceParams, KineticsParams, ThermalParams

__all__ = [
    "ParameterError", "UnknownParameterError", "Source", "FingerParams", "CoilParams", "ThermalParams", "KineticsParams",
    "ForceParams", "ModelParams", "Preset", "PRESETS", "THESIS", "DEFAULT", "UNCALIBRATED", "load_preset", "override",
    "KELVIN_OFFSET",
]
