"""Arrays and objects moved out of memory into one temporary file, read back exactly.

Three stages hold data only a later step reads, and spill it to disk until then: the twin's
recorded run view (:mod:`cobra_twin.sim.run_view`), a log's tables set aside until a late
reader (:mod:`cobra_twin.ingest.aside`) and the smoother's tape
(:mod:`cobra_twin.estimation.smoother`). This module owns the mechanics they share:

- :class:`Spool`: one anonymous temporary file (closed, and so gone, by :meth:`Spool.close`
  or, for a spool dropped unread, by its finalizer), arrays appended at its end as their raw
  bytes (:meth:`Spool.write`: a :class:`Piece` says where they lie, their shape, dtype and
  memory order) and read back bit for bit in that order (:meth:`Spool.read`), whole or a
  range of rows (:meth:`Spool.read_into`); pickled objects beside them (:meth:`Spool.dump`,
  :meth:`Spool.load`). Where asked (``in_memory_fallback``), a spool whose file cannot be
  made holds what is written in memory instead: the same values come back, only the memory
  is not saved.
- :class:`Rows`: the rows of one array of a fixed row shape and dtype, appended a block at a
  time, read back as one C-ordered array, whole or rows ``a:b``.
- :class:`RowSpool`: named :class:`Rows` on one spool, appended a block of every array at a
  time.
"""

from __future__ import annotations

import pickle
import tempfile
import weakref
from collections.abc import Mapping
from io import BufferedRandom
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray


class Piece(NamedTuple):
    """One array written to a :class:`Spool`: ``at`` its byte offset in the file (in memory: its
    index among the held values), its ``shape`` and ``dtype``, and whether its bytes are in
    Fortran order (``fortran``: it reads back F-ordered; else C-ordered)."""

    at: int
    shape: tuple[int, ...]
    dtype: np.dtype[Any]
    fortran: bool


def _bytes_of(a: NDArray[Any]) -> NDArray[np.uint8]:
    """The bytes of a C-contiguous array as a (nbytes,) uint8 view of it."""
    return a.reshape(-1).view(np.uint8)


def _close(file: BufferedRandom | None) -> None:
    if file is not None:
        file.close()


class Spool:
    """One temporary file of arrays and pickled objects, appended and read back exactly.

    Parameters
    ----------
    prefix : the temporary file's name prefix (``cobra-twin-...-``).
    in_memory_fallback : where no temporary file can be made, hold what is written in memory
        (:attr:`on_disk` False) instead of raising the ``OSError``.
    """

    def __init__(self, prefix: str, *, in_memory_fallback: bool = False) -> None:
        self._held: list[Any] | None = None
        try:
            self._file: BufferedRandom | None = tempfile.TemporaryFile(prefix=prefix)
        except OSError:
            if not in_memory_fallback:
                raise
            self._file, self._held = None, []
        # a spool never read back (its owner dropped, e.g. when a stage raised) closes its file
        self._closer = weakref.finalize(self, _close, self._file)

    @property
    def on_disk(self) -> bool:
        """Whether the spool's values are in its temporary file (False: held in memory)."""
        return self._file is not None

    @property
    def closed(self) -> bool:
        """Whether the spool was closed (its file gone, nothing more can be read or written)."""
        return not self._closer.alive

    def write(self, a: ArrayLike) -> Piece:
        """Append the array ``a``: its bytes in its own order (Fortran order for an F- and not
        C-contiguous array, else C order, an array in neither copied to C order first)."""
        arr = np.asarray(a)
        fortran = bool(arr.flags.f_contiguous and not arr.flags.c_contiguous)
        data = _bytes_of(arr.T if fortran else np.ascontiguousarray(arr))
        return Piece(self._put(data, copy=True), arr.shape, arr.dtype, fortran)

    def read(self, piece: Piece) -> NDArray[Any]:
        """The array of ``piece``, a new array of its shape, dtype and memory order, bit for bit."""
        out: NDArray[Any] = np.empty(piece.shape, piece.dtype, order="F" if piece.fortran else "C")
        self._get(piece.at, 0, _bytes_of(out.T if piece.fortran else out))
        return out

    def read_into(self, piece: Piece, out: NDArray[Any], first_row: int = 0) -> None:
        """Fill the C-contiguous ``out`` (k, *row shape) with the rows ``first_row:first_row + k``
        of the C-ordered array of ``piece`` (of ``out``'s dtype and row shape).

        Raises
        ------
        ValueError
            ``piece`` is F-ordered, of another dtype or row shape, or has fewer rows.
        """
        if piece.fortran or piece.dtype != out.dtype or piece.shape[1:] != out.shape[1:] \
                or not out.flags.c_contiguous:
            raise ValueError(f"rows of a {piece.shape} {piece.dtype} piece cannot fill a {out.shape} "
                             f"{out.dtype} array: rows are read into a C-ordered array of the same row shape")
        if not 0 <= first_row <= first_row + len(out) <= piece.shape[0]:
            raise ValueError(f"rows {first_row}:{first_row + len(out)} are outside the piece's {piece.shape[0]} rows")
        row_bytes = out.itemsize * int(np.prod(out.shape[1:], dtype=np.int64))
        self._get(piece.at, first_row * row_bytes, _bytes_of(out))

    def dump(self, obj: Any) -> int:
        """Append ``obj`` pickled (held as it is, in memory); returns its key for :meth:`load`."""
        if self._file is None:
            return self._put(obj, copy=False)
        f = self._live_file()
        f.seek(0, 2)
        at = f.tell()
        pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)
        return at

    def load(self, at: int) -> Any:
        """The object appended by :meth:`dump` under the key ``at``."""
        if self._file is None:
            return self._live_held()[at]
        f = self._live_file()
        f.seek(at)
        return pickle.load(f)

    def close(self) -> None:
        """Drop everything written (the file closed and gone); the spool can no longer be used."""
        self._closer()
        self._held = None

    def _live_file(self) -> BufferedRandom:
        if self._file is None or self.closed:
            raise ValueError("this spool was closed")
        return self._file

    def _live_held(self) -> list[Any]:
        if self._held is None:
            raise ValueError("this spool was closed")
        return self._held

    def _put(self, value: Any, *, copy: bool) -> int:
        if self._file is None:
            held = self._live_held()
            held.append(value.copy() if copy else value)
            return len(held) - 1
        f = self._live_file()
        f.seek(0, 2)
        at = f.tell()
        f.write(value)
        return at

    def _get(self, at: int, skip: int, out: NDArray[np.uint8]) -> None:
        """Fill ``out`` with the bytes ``skip:skip + len(out)`` of the array at ``at``."""
        if self._file is None:
            out[:] = self._live_held()[at][skip:skip + len(out)]
            return
        f = self._live_file()
        f.seek(at + skip)
        got = f.readinto(out.data)
        if got != len(out):
            raise OSError(f"the spool's temporary file gave {got} of the {len(out)} bytes written")


class Rows:
    """The rows of one array of row shape ``row_shape`` and ``dtype``, appended to ``spool`` a
    block at a time (:meth:`append`) and read back as one C-ordered array (:meth:`read`)."""

    def __init__(self, spool: Spool, row_shape: tuple[int, ...], dtype: np.dtype[Any]) -> None:
        self.spool, self.row_shape, self.dtype = spool, tuple(row_shape), np.dtype(dtype)
        self._pieces: list[Piece] = []
        self.n = 0  # rows appended

    def append(self, block: ArrayLike) -> None:
        """Append the rows of ``block`` (m, *row shape), cast to the dtype.

        Raises
        ------
        ValueError
            A row of ``block`` is not of the row shape.
        """
        a = np.ascontiguousarray(block, self.dtype)
        if a.ndim != 1 + len(self.row_shape) or a.shape[1:] != self.row_shape:
            raise ValueError(f"a block of shape {a.shape} is not rows of shape {self.row_shape}")
        self._pieces.append(self.spool.write(a))
        self.n += a.shape[0]

    def read(self, rows: tuple[int, int] | None = None) -> NDArray[Any]:
        """Every row appended, (n, *row shape), C-ordered, in one new array; ``rows`` ``(a, b)``:
        only the rows ``a:b`` (``0 <= a <= b <= n``), read from the pieces holding them.

        Raises
        ------
        ValueError
            ``rows`` are outside the rows appended.
        """
        a, b = (0, self.n) if rows is None else rows
        if not 0 <= a <= b <= self.n:
            raise ValueError(f"rows {a}:{b} are outside the {self.n} rows spooled")
        out: NDArray[Any] = np.empty((b - a, *self.row_shape), self.dtype)
        start = 0  # the first row of the piece
        for piece in self._pieces:
            stop = start + piece.shape[0]
            lo, hi = max(a, start), min(b, stop)
            if lo < hi:
                self.spool.read_into(piece, out[lo - a:hi - a], lo - start)
            start = stop
        return out


class RowSpool:
    """Arrays of fixed row shapes, appended a block of rows of each at a time to one temporary
    file and read back whole once (:meth:`read`): the bytes written are the bytes read, so
    the arrays come back bit for bit, C-contiguous, of the dtypes given.

    Parameters
    ----------
    rows : per array name, its row shape and dtype.
    prefix : the temporary file's name prefix.
    """

    def __init__(self, rows: Mapping[str, tuple[tuple[int, ...], np.dtype[Any]]],
                 prefix: str = "cobra-twin-spool-") -> None:
        self.spool = Spool(prefix)
        self._arrays = {name: Rows(self.spool, shape, dtype) for name, (shape, dtype) in rows.items()}
        self.n = 0  # rows of each array

    def append(self, block: Mapping[str, ArrayLike]) -> None:
        """Append ``block`` (every array of the spool, the same number of rows each)."""
        arrays = {name: np.asarray(a) for name, a in block.items()}
        n = {a.shape[0] if a.ndim else -1 for a in arrays.values()}
        if len(n) != 1 or set(arrays) != set(self._arrays):
            raise ValueError(f"a spool block needs rows of each of {sorted(self._arrays)}, the same number each")
        for name, a in arrays.items():
            self._arrays[name].append(a)
        self.n += n.pop()

    def read(self) -> dict[str, NDArray[Any]]:
        """Every array appended, (N, *row shape), in one piece each; the spool is closed."""
        try:
            return {name: rows.read() for name, rows in self._arrays.items()}
        finally:
            self.close()

    def close(self) -> None:
        """Drop the arrays (the file closed and gone)."""
        self.spool.close()
