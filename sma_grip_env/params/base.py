"""Parameter machinery shared by every subsystem: units, provenance and validation.

Every physical parameter is a field of a frozen dataclass. The unit is part of the field
name (``H_m``, ``h_W_m2K``, ``As_K``) and each field's ``metadata`` carries a one-line
description. Where a value comes from (thesis table, data sheet, assumption, fit) is a
property of a *preset*, not of the field, so provenance lives in :class:`Source` records
held by :class:`sma_grip_env.params.presets.Preset`.

Derived quantities are ``@property`` methods of the dataclasses, never stored fields.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

Status = Literal["thesis", "data sheet", "derived", "assumed", "fitted", "literature"]
STATUSES: tuple[str, ...] = ("thesis", "data sheet", "derived", "assumed", "fitted", "literature")


class ParameterError(ValueError):
    """A parameter set is invalid (unknown key, wrong type, non-physical value)."""


class UnknownParameterError(ParameterError, TypeError):
    """An unknown keyword argument (env argument or nested key): a TypeError too, as an
    unexpected keyword argument is in Python and Gymnasium (clients such as TorchRL's
    ``GymEnv`` retry without optional arguments like ``frameskip`` on a TypeError)."""


@dataclass(frozen=True)
class Source:
    """Where a parameter value comes from.

    Attributes:
        ref: human-readable reference, e.g. ``"thesis Table 4.2"``.
        status: one of ``thesis``, ``data sheet``, ``derived``, ``assumed``, ``fitted``,
            ``literature``.
        note: optional remark (e.g. the fitting range of a fitted value).
    """

    ref: str
    status: Status
    note: str = ""

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ParameterError(f"unknown provenance status {self.status!r}")


def param(doc: str, **kw: Any) -> Any:
    """A dataclass field with a description in its metadata."""
    return field(metadata={"doc": doc}, **kw)


def _finite(name: str, value: Any) -> None:
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ParameterError(f"{name}: expected a number, got {v!r}")
        if not math.isfinite(v):
            raise ParameterError(f"{name}: must be finite, got {v!r}")


def check_positive(obj: Any, *names: str) -> None:
    """Raise :class:`ParameterError` naming the first field that is not finite and > 0."""
    for n in names:
        v = getattr(obj, n)
        _finite(f"{type(obj).__name__}.{n}", v)
        vs = v if isinstance(v, tuple) else (v,)
        if any(x <= 0 for x in vs):
            raise ParameterError(f"{type(obj).__name__}.{n}: must be > 0, got {v!r}")


def check_nonnegative(obj: Any, *names: str) -> None:
    """Raise :class:`ParameterError` naming the first field that is not finite and >= 0."""
    for n in names:
        v = getattr(obj, n)
        _finite(f"{type(obj).__name__}.{n}", v)
        vs = v if isinstance(v, tuple) else (v,)
        if any(x < 0 for x in vs):
            raise ParameterError(f"{type(obj).__name__}.{n}: must be >= 0, got {v!r}")


def check_choice(obj: Any, name: str, choices: tuple[str, ...]) -> None:
    v = getattr(obj, name)
    if v not in choices:
        raise ParameterError(f"{type(obj).__name__}.{name}: must be one of {choices}, got {v!r}")


def check_triple(obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        if not (isinstance(v, tuple) and len(v) == 3):
            raise ParameterError(f"{type(obj).__name__}.{n}: must be a sequence of 3 numbers, got {v!r}")


def replace_checked(obj: Any, overrides: dict[str, Any], prefix: str = "") -> Any:
    """Return ``dataclasses.replace(obj, **overrides)`` after checking the keys.

    Unknown keys raise :class:`ParameterError` naming the key; lists become tuples.
    Nested dataclass fields accept nested dicts.
    """
    names = {f.name: f for f in dataclasses.fields(obj)}
    kwargs: dict[str, Any] = {}
    for key, value in overrides.items():
        full = f"{prefix}{key}"
        if key not in names:
            raise ParameterError(f"unknown parameter {full!r} (known: {', '.join(sorted(names))})")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ParameterError(f"{full}: expected a mapping of sub-parameters")
            kwargs[key] = replace_checked(current, value, prefix=f"{full}.")
            continue
        if isinstance(value, list):
            value = tuple(value)
        if isinstance(current, tuple) and not isinstance(value, tuple):
            raise ParameterError(f"{full}: expected a sequence of {len(current)} numbers, got {value!r}")
        if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, tuple):
            value = tuple(float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value)
        kwargs[key] = value
    try:
        return dataclasses.replace(obj, **kwargs)
    except ParameterError as exc:
        raise ParameterError(f"{prefix}{exc}") from None
