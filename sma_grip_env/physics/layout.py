"""Named parameter layouts: one field list per parameter block, everything else generated.

A parameter block is a ``NamedTuple`` class — the one place its fields are listed, with
units in the names (docs/model.md §5.7): :class:`~sma_grip_env.physics.thermal.ThermalK`,
:class:`~sma_grip_env.physics.thermal.KineticsK`, :class:`~sma_grip_env.physics.tendon.ForceK`,
:class:`~sma_grip_env.physics.finger.FingerModel`, :class:`~sma_grip_env.envs.task.TaskK` and
the kernel's :class:`~sma_grip_env.envs.kernel.StepK`. A field's annotation says how it is
stored in the kernel's float arrays:

* ``float`` / ``int`` / ``bool``: one float;
* an :class:`enum.IntEnum` subclass: a *mode* (Python sees the member, by name; the compiled
  code compares with the member, ``th.convection == Convection.churchill_chu``; one float
  holds its value);
* ``Annotated[np.ndarray, (3,)]`` / ``Annotated[np.ndarray, (3, 3)]``: that many floats,
  row-major (the compiled form is a tuple, of row tuples for a matrix);
* ``Annotated[np.ndarray, TAIL]``: a variable-length array, stored after every fixed field
  of the layout (the force law's martensite table);
* ``np.ndarray`` in a *per-set* block (thermal, kinetics): one float per parameter set.

From the classes, :class:`Flat` (the shared parameters: one float vector of several blocks)
and :class:`Columns` (the per-set parameters: a ``(fields, sets)`` matrix, one row per
field, so that every field is contiguous over the sets — the structure-of-arrays form a
kernel that vectorizes across envs reads, issue 16) generate the packing, the Python-level
unpacking (named, modes as members), the index of every field (:meth:`Flat.index`,
:meth:`Columns.row`) and compiled unpacking functions (numba): their source is generated
from the field list, compiled under the owner module's name and file, so numba caches them
like the hand-written ones (the package's cache folder is keyed by a hash of every source
file, :mod:`~sma_grip_env.physics._jit`, so an edited field list recompiles them).
"""

from __future__ import annotations

import enum
import math
import sys
import typing
from typing import Any, NamedTuple

import numpy as np

from numba.core import types
from numba.extending import intrinsic

from ._jit import njit

TAIL = "tail"
"""``Annotated[np.ndarray, TAIL]``: a variable-length array at the end of a :class:`Flat` layout."""


class Field(NamedTuple):
    """One field of a parameter block, as its annotation declares it."""

    name: str
    kind: str                   # "float", "int", "bool", "mode", "array", "tail"
    shape: tuple[int, ...] = ()
    mode: type | None = None    # the IntEnum of a mode field

    @property
    def size(self) -> int:
        return math.prod(self.shape) if self.kind == "array" else (0 if self.kind == "tail" else 1)


def fields_of(cls) -> tuple[Field, ...]:
    """The fields of a parameter-block NamedTuple class, in order, from its annotations."""
    hints = typing.get_type_hints(cls, include_extras=True)
    out = []
    for name in cls._fields:
        h = hints[name]
        if typing.get_origin(h) is typing.Annotated:
            meta = h.__metadata__[0]
            out.append(Field(name, "tail") if meta == TAIL else Field(name, "array", tuple(meta)))
        elif isinstance(h, type) and issubclass(h, enum.IntEnum):
            out.append(Field(name, "mode", mode=h))
        elif h is bool:
            out.append(Field(name, "bool"))
        elif h is int:
            out.append(Field(name, "int"))
        elif h is float or h is np.ndarray:
            out.append(Field(name, "float"))
        else:
            raise TypeError(f"{cls.__name__}.{name}: no layout for the annotation {h!r}")
    return tuple(out)


def _value_py(f: Field, x):
    """A stored float (or float array) as the field's Python value."""
    if f.kind == "bool":
        return bool(x != 0.0)
    if f.kind == "int":
        return int(x)
    if f.kind == "mode":
        return f.mode(int(x))
    return float(x)


@intrinsic
def _as_member(typingctx, value, cls):
    """``cls(value)`` in compiled code (numba cannot call an IntEnum class): the int typed as
    the enum's member type — the type numba gives a member passed in from Python. A block
    built in Python and the same block read by a compiled unpacker therefore have one numba
    type, and every function taking it compiles once (with an int for the mode instead, each
    one compiled twice: a cold compile of the env step took ~50 % longer)."""
    if not isinstance(cls, types.IntEnumClass) or not isinstance(value, types.Integer):
        return None
    member = types.IntEnumMember(cls.instance_class, cls.dtype)

    def codegen(context, builder, sig, args):
        return context.cast(builder, args[0], sig.args[0], cls.dtype)

    return member(value, cls), codegen


def _mode_name(f: Field) -> str:
    """The global name under which generated source refers to a mode field's enum class."""
    return f"_M_{f.mode.__name__}"


def _expr(f: Field, at: str) -> str:
    """Source of the compiled read of a one-float field stored at ``at``."""
    if f.kind == "bool":
        return f"({at} != 0.0)"
    if f.kind == "int":
        return f"int({at})"
    if f.kind == "mode":
        return f"_as_member(int({at}), {_mode_name(f)})"
    return at


def _globals(blocks) -> dict[str, Any]:
    """The names generated source refers to: the block classes ``_B0, _B1, ...``, the mode
    enums and :func:`_as_member`."""
    names: dict[str, Any] = {f"_B{j}": b for j, b in enumerate(blocks)}
    for b in blocks:
        for f in fields_of(b):
            if f.kind == "mode":
                names[_mode_name(f)] = f.mode
    names["_as_member"] = _as_member
    return names


def _compile(name: str, src: str, owner: str, names: dict[str, Any], inline: bool = False):
    """Compile generated source under the owner module (its name and file: numba's cache
    locates and rebuilds the function there) and return the jitted function."""
    mod = sys.modules[owner]
    ns: dict[str, Any] = {"__name__": owner, **names}
    exec(compile(src, mod.__file__, "exec"), ns)  # noqa: S102 - generated from field lists only
    fn = ns[name]
    fn.__source__ = src  # for inspection (print(f.py_func.__source__))
    from ._jit import njit_inline

    return (njit_inline if inline else njit)(fn)


class Flat:
    """Several parameter blocks (NamedTuple classes) in one float vector, block after block;
    the tail array (at most one) after all of them."""

    def __init__(self, *blocks: type) -> None:
        self.blocks = blocks
        self.fields = {b: fields_of(b) for b in blocks}
        self._index: dict[tuple[type, str], int] = {}
        tails = []
        o = 0
        for b in blocks:
            for f in self.fields[b]:
                if f.kind == "tail":
                    tails.append((b, f.name))
                    continue
                self._index[(b, f.name)] = o
                o += f.size
        if len(tails) > 1:
            raise TypeError(f"at most one tail field per layout, got {tails}")
        self.size = o  # the fixed part; the tail follows
        self.tail = tails[0] if tails else None

    def index(self, block: type, name: str) -> int:
        """Offset of field ``name`` of ``block`` in the vector (the tail starts at :attr:`size`)."""
        if self.tail == (block, name):
            return self.size
        return self._index[(block, name)]

    def pack(self, *values: tuple) -> np.ndarray:
        """The vector of one value (instance) per block, in the layout's block order."""
        if len(values) != len(self.blocks):
            raise ValueError(f"expected {len(self.blocks)} blocks, got {len(values)}")
        out = np.empty(self.size)
        tail = np.empty(0)
        for b, v in zip(self.blocks, values):
            for f in self.fields[b]:
                x = getattr(v, f.name)
                if f.kind == "tail":
                    tail = np.asarray(x, dtype=float).reshape(-1)
                    continue
                o = self._index[(b, f.name)]
                out[o:o + f.size] = np.asarray(x, dtype=float).reshape(f.size)
        return np.ascontiguousarray(np.concatenate([out, tail]))

    def unpack(self, P: np.ndarray) -> tuple:
        """The blocks of a packed vector (Python values: floats, arrays of the field's shape,
        modes as their enum members)."""
        out = []
        for b in self.blocks:
            kw = {}
            for f in self.fields[b]:
                if f.kind == "tail":
                    kw[f.name] = np.array(P[self.size:])
                elif f.kind == "array":
                    o = self._index[(b, f.name)]
                    kw[f.name] = np.array(P[o:o + f.size]).reshape(f.shape)
                else:
                    kw[f.name] = _value_py(f, P[self._index[(b, f.name)]])
            out.append(b(**kw))
        return tuple(out)

    def compiled_unpack(self, name: str, owner: str):
        """A compiled ``name(P)`` returning the blocks' *tuple form* (arrays as tuples, 3x3
        matrices as row tuples, the tail as a view of ``P``): no arrays inside but the tail,
        so passing them through compiled calls costs no reference counting once the caller
        passes ``P`` borrowed (:func:`sma_grip_env.physics._jit.borrowed`; the kernels do). From
        Python it takes ``P`` itself: a view of a borrowed ``P`` must not outlive the call."""
        names = _globals(self.blocks)
        parts = []
        for j, b in enumerate(self.blocks):
            args = []
            for f in self.fields[b]:
                if f.kind == "tail":
                    args.append(f"P[{self.size}:]")
                    continue
                o = self._index[(b, f.name)]
                if f.kind != "array":
                    args.append(_expr(f, f"P[{o}]"))
                elif len(f.shape) == 1:
                    args.append("(" + "".join(f"P[{o + i}], " for i in range(f.shape[0])) + ")")
                else:
                    n, m = f.shape
                    rows = ["(" + "".join(f"P[{o + i * m + k}], " for k in range(m)) + ")" for i in range(n)]
                    args.append("(" + "".join(r + ", " for r in rows) + ")")
            parts.append(f"_B{j}(" + ", ".join(args) + ")")
        src = f"def {name}(P):\n    return (" + "".join(p + ", " for p in parts) + ")\n"
        return _compile(name, src, owner, names)


class Columns:
    """Per-set parameter blocks as a ``(fields, sets)`` float matrix: one row per field
    (block after block), contiguous over the parameter sets (structure of arrays)."""

    def __init__(self, *blocks: type) -> None:
        self.blocks = blocks
        self.fields = {b: fields_of(b) for b in blocks}
        self._row: dict[tuple[type, str], int] = {}
        r = 0
        for b in blocks:
            for f in self.fields[b]:
                if f.kind not in ("float", "mode"):
                    raise TypeError(f"{b.__name__}.{f.name}: a per-set field is a float or a mode")
                self._row[(b, f.name)] = r
                r += 1
        self.n_rows = r
        self._kinds = [f.kind for b in blocks for f in self.fields[b]]

    def row(self, block: type, name: str) -> int:
        """Row of field ``name`` of ``block`` in the matrix."""
        return self._row[(block, name)]

    def pack(self, *values: tuple) -> np.ndarray:
        """``(n_rows, n_sets)``: one value per block, each with its float fields arrays over
        the sets (modes one member for all sets)."""
        rows = []  # in row order: block after block, field after field
        for b, v in zip(self.blocks, values):
            for f in self.fields[b]:
                x = getattr(v, f.name)
                rows.append(x if f.kind == "float" else float(x))
        n = np.size(next(r for r, f in zip(rows, self._kinds) if f == "float"))
        out = np.empty((self.n_rows, n))
        for r, x in enumerate(rows):
            out[r] = x
        return out

    def unpack(self, Pe: np.ndarray) -> tuple:
        """The blocks of a packed matrix: float fields as row views (arrays over the sets),
        modes as members (one for every set)."""
        out = []
        for b in self.blocks:
            kw = {}
            for f in self.fields[b]:
                row = Pe[self._row[(b, f.name)]]
                if f.kind == "mode":
                    if not np.all(row == row[0]):
                        raise ValueError(f"{b.__name__}.{f.name}: one mode for every parameter set")
                    kw[f.name] = _value_py(f, row[0])
                else:
                    kw[f.name] = row
            out.append(b(**kw))
        return tuple(out)

    def compiled_set(self, name: str, owner: str):
        """A compiled ``name(Pe, e)``: parameter set ``e`` as blocks of 1-tuples (indexed
        with 0, like the per-set arrays) and modes as members — no arrays inside, nothing to
        reference-count in the physics calls (the scalar kernel's form)."""
        return self._compile(name, "Pe, e", owner, "Pe[{r}, e]", lambda r: f"(Pe[{r}, e],)", True)

    def compiled_rows(self, name: str, owner: str):
        """A compiled ``name(Pe)``: the blocks with every float field a row of ``Pe``
        (a view contiguous over the sets) and modes as members (of set 0) — the form a kernel that
        runs the sets as SIMD lanes reads (``th.R_ohm[e]`` over ``e``)."""
        return self._compile(name, "Pe", owner, "Pe[{r}, 0]", lambda r: f"Pe[{r}]", False)

    def _compile(self, name, params, owner, mode_at, float_read, inline):
        """Generate and compile ``name(params)`` returning the blocks, each field read from its
        row ``r`` by ``float_read(r)`` (source text), a mode as its enum member from the float
        at ``mode_at.format(r=r)``."""
        names = _globals(self.blocks)
        parts = []
        for j, b in enumerate(self.blocks):
            args = [_expr(f, mode_at.format(r=self._row[(b, f.name)])) if f.kind == "mode"
                    else float_read(self._row[(b, f.name)]) for f in self.fields[b]]
            parts.append(f"_B{j}(" + ", ".join(args) + ")")
        src = f"def {name}({params}):\n    return (" + "".join(p + ", " for p in parts) + ")\n"
        return _compile(name, src, owner, names, inline=inline)


__all__ = ["TAIL", "Field", "fields_of", "Flat", "Columns", "njit"]
