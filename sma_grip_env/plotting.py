"""Plotting helpers shared by the CLI's ``simulate --plot`` and the evaluation's traces.

matplotlib is an optional dependency (the ``plot`` extra): it is imported inside the
functions, never at module import. Figures are drawn off-screen on the Agg canvas (no
display, no pyplot global state).
"""

from __future__ import annotations

from typing import Any

from .params import KELVIN_OFFSET

TRANSFORMATION_STYLES = {"As": ("tab:orange", "--"), "Af": ("tab:red", "--"), "Ms": ("tab:blue", ":"),
                         "Mf": ("tab:cyan", ":")}
"""Line colour and style of each transformation temperature on a temperature panel."""


def agg_figure(figsize: tuple[float, float]) -> Any:
    """A matplotlib Figure (constrained layout) attached to an off-screen Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def transformation_marks_C(kinetics) -> dict[float, list[str]]:
    """The transformation temperatures As, Af, Ms, Mf of a KineticsParams in °C, equal values
    merged (the ``thesis`` preset has Ms = Af and Mf = As): {value_C: [names]}."""
    marks: dict[float, list[str]] = {}
    for name in ("As", "Af", "Ms", "Mf"):
        marks.setdefault(round(getattr(kinetics, f"{name}_K") - KELVIN_OFFSET, 6), []).append(name)
    return marks


def mark_transformation_temperatures(ax, kinetics) -> None:
    """Horizontal lines at As/Af/Ms/Mf (°C) on a temperature panel, labelled for its legend."""
    for value, names in sorted(transformation_marks_C(kinetics).items()):
        color, ls = TRANSFORMATION_STYLES[names[0]]
        ax.axhline(value, color=color, ls=ls, lw=1, label=f"{' = '.join(names)} = {value:g} °C")
