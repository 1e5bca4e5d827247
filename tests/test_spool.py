"""The spool (cobra_twin.spool): arrays and objects through one temporary file, back bit for bit."""

from __future__ import annotations

import gc
import tempfile
import warnings

import numpy as np
import pytest

from cobra_twin.spool import Rows, RowSpool, Spool

DTYPES = (np.float64, np.float32, np.float16, np.int64, np.int8, np.uint16, np.uint8, np.complex128, bool)


def _array(rng: np.random.Generator, dtype: type, shape: tuple[int, ...]) -> np.ndarray:
    """Random bytes as an array of ``dtype`` (NaN payloads, signed zeros and all), bool as 0/1."""
    if dtype is bool:
        return rng.random(shape) > 0.5
    n = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
    return rng.integers(0, 256, n, dtype=np.uint8).view(dtype).reshape(shape)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and np.ascontiguousarray(a).tobytes() == \
        np.ascontiguousarray(b).tobytes()


@pytest.fixture(params=[False, True], ids=["file", "memory"])
def spool(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Spool:
    """A spool on its temporary file, and one held in memory where no temporary file can be made."""
    if request.param:
        def refuse(*args: object, **kw: object) -> None:
            raise OSError("no temporary file here")

        monkeypatch.setattr(tempfile, "TemporaryFile", refuse)
        s = Spool("cobra-twin-test-", in_memory_fallback=True)
        assert not s.on_disk
        return s
    s = Spool("cobra-twin-test-")
    assert s.on_disk
    return s


@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: np.dtype(d).name)
def test_c_and_f_ordered_arrays_come_back_bit_for_bit_in_their_layout(spool: Spool, dtype: type) -> None:
    rng = np.random.default_rng(1)
    c = _array(rng, dtype, (5, 4, 3))
    f = np.asfortranarray(_array(rng, dtype, (6, 7)))
    neither = _array(rng, dtype, (8, 6))[::2, 1::2]
    arrays = [c, f, neither, _array(rng, dtype, ()), _array(rng, dtype, (0, 3)), f.T]
    kept = [a.copy(order="K") for a in arrays]
    pieces = [spool.write(a) for a in arrays]
    c[:] = c[::-1]  # the spool holds what was written, not the caller's buffer
    backs = [spool.read(piece) for piece in pieces]
    for want, back in zip(kept, backs, strict=True):
        assert _same_bits(back, want)
    assert backs[1].flags.f_contiguous and not backs[1].flags.c_contiguous  # F-ordered as written
    assert all(backs[k].flags.c_contiguous for k in (0, 2, 3, 4, 5))  # neither order: C-ordered
    assert [p.fortran for p in pieces] == [False, True, False, False, False, False]


def test_rows_read_whole_or_by_range_across_their_pieces(spool: Spool) -> None:
    rng = np.random.default_rng(2)
    rows = Rows(spool, (2, 3), np.dtype(np.float32))
    on = Rows(spool, (), np.dtype(bool))
    blocks = [_array(rng, np.float32, (n, 2, 3)) for n in (7, 1, 0, 30, 4)]
    flags = [_array(rng, bool, (n,)) for n in (7, 1, 0, 30, 4)]
    for x, b in zip(blocks, flags, strict=True):
        rows.append(np.asfortranarray(x))  # appended in any layout, read back C-ordered
        on.append(b)
    whole, whole_on = np.concatenate(blocks), np.concatenate(flags)
    assert rows.n == on.n == 42
    got = rows.read()
    assert got.flags.c_contiguous and _same_bits(got, whole) and _same_bits(on.read(), whole_on)
    for a, b in ((0, 42), (3, 9), (7, 8), (8, 8), (6, 40), (41, 42), (0, 0), (42, 42)):
        part = rows.read((a, b))
        assert part.flags.c_contiguous and _same_bits(part, whole[a:b]), (a, b)
        assert _same_bits(on.read((a, b)), whole_on[a:b]), (a, b)
    for bad in ((5, 43), (-1, 3), (9, 8)):
        with pytest.raises(ValueError):
            rows.read(bad)
    with pytest.raises(ValueError):
        rows.append(np.zeros((3, 3, 2), np.float32))  # another row shape


def test_rows_are_read_only_from_a_c_ordered_piece_of_their_row_shape(spool: Spool) -> None:
    f_piece = spool.write(np.asfortranarray(np.ones((4, 3))))
    c_piece = spool.write(np.ones((4, 3)))
    with pytest.raises(ValueError):
        spool.read_into(f_piece, np.empty((2, 3)))
    with pytest.raises(ValueError):
        spool.read_into(c_piece, np.empty((2, 3), np.float32))
    with pytest.raises(ValueError):
        spool.read_into(c_piece, np.empty((2, 3)), first_row=3)
    out = np.empty((2, 3))
    spool.read_into(c_piece, out, first_row=2)
    assert np.array_equal(out, np.ones((2, 3)))


def test_objects_dumped_beside_arrays_load_back(spool: Spool) -> None:
    a = spool.write(np.arange(5))
    keys = [spool.dump({"k": k, "x": np.arange(k, dtype=np.int16)}) for k in range(3)]
    b = spool.write(np.arange(3.0))
    for k in reversed(range(3)):
        obj = spool.load(keys[k])
        assert obj["k"] == k and _same_bits(obj["x"], np.arange(k, dtype=np.int16))
    assert _same_bits(spool.read(a), np.arange(5)) and _same_bits(spool.read(b), np.arange(3.0))
    spool.close()
    assert spool.closed
    for use in (lambda: spool.write(np.zeros(2)), lambda: spool.read(a), lambda: spool.load(keys[0])):
        with pytest.raises(ValueError):
            use()


def test_no_temporary_file_raises_unless_memory_is_allowed(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kw: object) -> None:
        raise OSError("no temporary file here")

    monkeypatch.setattr(tempfile, "TemporaryFile", refuse)
    with pytest.raises(OSError):
        Spool("cobra-twin-test-")
    with pytest.raises(OSError):
        RowSpool({"x": ((2,), np.dtype(np.float64))})


def test_a_spool_dropped_unread_closes_its_file() -> None:
    """A spool (or a row spool) never read back, its owner dropped, leaves no open file behind."""
    spool = Spool("cobra-twin-test-")
    spool.write(np.arange(10))
    rows = RowSpool({"x": ((3,), np.dtype(np.float64)), "on": ((), np.dtype(bool))})
    rows.append({"x": np.ones((2, 3)), "on": np.array([True, False])})
    files = [spool._file, rows.spool._file]
    with warnings.catch_warnings():
        warnings.simplefilter("error", ResourceWarning)
        del spool, rows
        gc.collect()
    assert all(f is not None and f.closed for f in files)


def test_a_row_spool_is_read_back_once_and_closed() -> None:
    rows = RowSpool({"x": ((3,), np.dtype(np.float64)), "on": ((), np.dtype(bool))})
    empty = rows.read()
    assert empty["x"].shape == (0, 3) and empty["on"].dtype == bool and rows.spool.closed
