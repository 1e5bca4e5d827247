"""A packed tape window reads back as the ops it was made of: values, order, layouts."""

from __future__ import annotations

import pickle
from typing import NamedTuple

import numpy as np
import pytest

from cobra_twin.estimation import tape_window


class _A(NamedTuple):
    m: np.ndarray
    row: int


class _B(NamedTuple):
    v: np.ndarray
    g: np.ndarray | None


def _ops() -> list[tuple[object, ...]]:
    rng = np.random.default_rng(3)
    c = rng.normal(size=(4, 3, 3))  # C-ordered block
    f = rng.normal(size=(1, 3, 3)).copy().transpose(0, 2, 1)  # F-ordered, as a single step's dR
    strided = rng.normal(size=(3, 6))[:, ::2]  # in neither order: read back as a C-ordered copy
    return [_A(c, 0), _B(rng.normal(size=5), None), _A(f, -1), _B(strided, np.eye(3)), _A(c[1:3], 7)]


def test_window_reads_back_values_order_and_layouts() -> None:
    ops = _ops()
    back = tape_window.unpack(pickle.loads(pickle.dumps(tape_window.pack(ops, (_A, _B)))), (_A, _B))
    assert [type(o) for o in back] == [type(o) for o in ops]
    for got, want in zip(back, ops, strict=True):
        for g, w in zip(got, want, strict=True):
            if not isinstance(w, np.ndarray):
                assert g == w
                continue
            assert isinstance(g, np.ndarray) and g.dtype == w.dtype and g.shape == w.shape
            assert np.array_equal(g, w)
            assert g.flags.c_contiguous == (w.flags.c_contiguous or not w.flags.f_contiguous)
            assert g.flags.f_contiguous == w.flags.f_contiguous
    assert back[2].m[0].strides == ops[2].m[0].strides  # the F-ordered matrix as the sweep reads it
    assert back[3].v.flags.c_contiguous  # as pickle keeps an array in neither order


def test_window_refuses_mixed_fields() -> None:
    with pytest.raises(TypeError, match="several dtypes"):
        tape_window.pack([_A(np.zeros(2), 0), _A(np.zeros(2, np.float32), 1)], (_A,))
    with pytest.raises(TypeError, match="arrays and other values"):
        tape_window.pack([_B(np.zeros(2), np.eye(2)), _B(np.zeros(2), 3)], (_B,))  # type: ignore[arg-type]
