"""One window of the smoother's tape as a few flat arrays, for its temporary file.

:class:`~cobra_twin.estimation.smoother.SmootherTape` spills its ops (NamedTuples of small
arrays: a 16 MB window of a 200 Hz log with VO at 15 Hz holds ~6300 ops and ~26000 arrays) to a
file and reads them back newest first. Pickled op by op, every array cost its own reduce and
rebuild: 0.26-0.30 s of CPU per window dumped and loaded, about 1.2 s of a 300 s trial's filter.
Here each field of each kind of op is one column: its arrays joined into one flat array (each
stored as its data lies in memory), their shapes and layouts in lists, so the pickled window
is a few large arrays and lists of ints (0.09-0.15 s per window).

Read back, each array is a view of its column's flat array with the values and the memory
layout it had: a C-ordered array as C-ordered, an F-ordered one (a single step's attitude
increment, the transpose of a C-ordered block) as F-ordered, an array in neither order as a
C-ordered copy, as pickle keeps them; the layout decides the summation order of the sweep's
products, so the smoothed states are the same bits whether the tape spilled or not.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

#: one field of one kind of op: ("py", values) for plain values (ints, None), or
#: ("np", present (None: every op has an array), transposed flags, stored shapes, flat data)
_Column = tuple[Any, ...]


class Window(NamedTuple):
    """A packed window: ``kinds`` the index (into the op classes) of each op in order, and per
    op class the number of its ops and its columns."""

    kinds: list[int]
    columns: list[tuple[int, list[_Column]]]


def pack(ops: Sequence[tuple[Any, ...]], classes: Sequence[type]) -> Window:
    """``ops`` (instances of the NamedTuple ``classes``) as a :class:`Window`."""
    index = {cls: k for k, cls in enumerate(classes)}
    kinds = [index[type(op)] for op in ops]
    columns = []
    for cls in classes:
        same = [op for op in ops if type(op) is cls]
        fields = [_pack_column([op[j] for op in same]) for j in range(len(cls._fields))]  # type: ignore[attr-defined]
        columns.append((len(same), fields))
    return Window(kinds, columns)


def _pack_column(values: list[Any]) -> _Column:
    arrays = [v for v in values if isinstance(v, np.ndarray)]
    if not arrays:
        return ("py", values)
    if any(v is not None and not isinstance(v, np.ndarray) for v in values):
        raise TypeError("a tape field holds arrays and other values")
    if len({v.dtype for v in arrays}) > 1:
        raise TypeError("a tape field holds arrays of several dtypes")
    present = None if len(arrays) == len(values) else [v is not None for v in values]
    flags = [v.flags for v in arrays]
    # an F-ordered array is stored as its (C-ordered) transpose; anything else as C-ordered data
    transposed = [f.f_contiguous and not f.c_contiguous for f in flags]
    stored = [v.T if t else v for v, t in zip(arrays, transposed, strict=True)]
    flat = np.concatenate([v.reshape(-1) for v in stored])
    return ("np", present, transposed, [v.shape for v in stored], flat)


def unpack(window: Window, classes: Sequence[type]) -> list[Any]:
    """The ops of a packed window, in their order (arrays as views of the window's columns)."""
    by_kind: list[list[Any]] = []
    for cls, (n, fields) in zip(classes, window.columns, strict=True):
        cols = [_unpack_column(f) for f in fields]
        by_kind.append([cls._make(vals) for vals in zip(*cols, strict=True)] if cols else [])  # type: ignore[attr-defined]
        if len(by_kind[-1]) != n:
            raise ValueError(f"tape window: {len(by_kind[-1])} ops of {cls.__name__} read back, {n} written")
    taken = [iter(ops) for ops in by_kind]
    return [next(taken[k]) for k in window.kinds]


def _unpack_column(column: _Column) -> list[Any]:
    if column[0] == "py":
        values: list[Any] = column[1]
        return values
    _, present, transposed, shapes, flat = column
    arrays, at = [], 0
    for shape, t in zip(shapes, transposed, strict=True):
        size = 1
        for s in shape:
            size *= s
        v = flat[at : at + size].reshape(shape)
        arrays.append(v.T if t else v)
        at += size
    if present is None:
        return arrays
    taken = iter(arrays)
    return [next(taken) if p else None for p in present]
