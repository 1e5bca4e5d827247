"""Image index: stamps of the stereo frames, each frame decoded only when asked.

Image messages are never deserialised during ingest: their header stamp is read from
the first bytes (CDR and ROS 1 put it at the same offsets) and the message is fetched
again from the file by reference when :meth:`ImageIndex.left` / ``right`` is called.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import pandas as pd

from cobra_twin.errors import IngestError
from cobra_twin.ingest.readers.base import ImageFetcher

_DTYPES = {
    "mono8": (np.uint8, 1), "8UC1": (np.uint8, 1), "mono16": (np.uint16, 1),
    "16UC1": (np.uint16, 1), "rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3),
    "rgba8": (np.uint8, 4), "bgra8": (np.uint8, 4), "32FC1": (np.float32, 1),
}


_U32 = {True: struct.Struct("<I").unpack_from, False: struct.Struct(">I").unpack_from}


class _Buf:
    """CDR / ROS 1 field reader (CDR aligns to the field size, from byte 4). Blobs are views of
    the message (no copy): the pixels of a decoded frame are read from the message itself."""

    def __init__(self, raw: bytes | memoryview, cdr: bool) -> None:
        self.raw, self.cdr = memoryview(raw), cdr
        self._u32 = _U32[not cdr or raw[1] == 1]
        self.pos = 4 if cdr else 0

    def u32(self) -> int:
        pos = self.pos
        if self.cdr:
            pos += (4 - pos) % 4  # (-(pos - 4)) % 4: aligned from byte 4
        (v,) = self._u32(self.raw, pos)
        self.pos = pos + 4
        return int(v)

    def u8(self) -> int:
        v = self.raw[self.pos]
        self.pos += 1
        return int(v)

    def string(self) -> str:
        n = self.u32()
        s = bytes(self.raw[self.pos : self.pos + n])
        self.pos += n
        return s.rstrip(b"\x00").decode("utf-8", "replace")

    def blob(self) -> memoryview:
        n = self.u32()
        if self.pos + n > len(self.raw):
            raise IngestError(f"image data length {n} runs past the message ({len(self.raw)} bytes)")
        out = self.raw[self.pos : self.pos + n]
        self.pos += n
        return out


def header_stamp_ns(raw: bytes | memoryview, cdr: bool) -> int:
    """Header stamp of a CDR or ROS 1 message whose first field is ``std_msgs/Header``."""
    le = not cdr or raw[1] == 1
    off = 4  # CDR: after the encapsulation header; ROS 1: after the seq field
    sec, nsec = struct.unpack_from("<iI" if le else ">iI", raw, off)
    return int(sec) * 1_000_000_000 + int(nsec)


def decode_image(raw: bytes | memoryview, msgtype: str, encoding: str) -> npt.NDArray[Any]:
    """Pixels of a stored Image / CompressedImage message (``encoding`` 'cdr' | 'ros1' | 'file').

    Returns (H, W) for mono images, (H, W, C) otherwise; compressed PNG/JPEG through OpenCV.
    """
    if encoding == "file":
        return _imdecode(raw, "file")
    b = _Buf(raw, encoding == "cdr")
    if encoding == "ros1":
        b.u32()  # Header.seq
    b.u32(), b.u32()  # stamp
    b.string()  # frame_id
    if msgtype.endswith("CompressedImage"):
        fmt = b.string()
        return _imdecode(b.blob(), fmt)
    height, width = b.u32(), b.u32()
    enc = b.string()
    big = b.u8()
    step = b.u32()
    data = b.blob()
    if enc not in _DTYPES:
        raise IngestError(f"image encoding {enc!r} is not supported ({', '.join(_DTYPES)})")
    dtype, ch = _DTYPES[enc]
    itemsize = np.dtype(dtype).itemsize
    arr = np.frombuffer(data, dtype=np.dtype(dtype).newbyteorder(">" if big else "<"))
    rows = arr.reshape(height, step // itemsize)[:, : width * ch]
    img = rows.reshape(height, width, ch) if ch > 1 else rows.reshape(height, width)
    return np.ascontiguousarray(img)


def _imdecode(blob: bytes | memoryview, fmt: str) -> npt.NDArray[Any]:
    img = cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise IngestError(f"compressed image ({fmt or 'unknown format'}) could not be decoded")
    return np.asarray(img)


class ImageIndex:
    """Stereo frame index. ``t_ns`` (N,) int64 left stamps; ``left(i)``/``right(i)`` pixels.

    Frames are fetched from the log by reference on each call (nothing is held).
    ``refs`` tables: columns t_ns, log_t_ns, ref0, ref1, ref2 per topic.
    """

    def __init__(
        self,
        left: tuple[str, str, str, pd.DataFrame],
        right: tuple[str, str, str, pd.DataFrame] | None,
        fetcher_factory: Callable[[], ImageFetcher],
    ) -> None:
        self._left, self._right = left, right
        self._factory = fetcher_factory
        self._fetcher: ImageFetcher | None = None
        lt = left[3]["t_ns"].to_numpy(np.int64)
        self.t_ns: npt.NDArray[np.int64] = lt
        self._right_pos: dict[int, int] = {}
        self._refs: dict[str, list[tuple[int, int, int]]] = {}
        if right is not None:
            for k, t in enumerate(right[3]["t_ns"].to_numpy(np.int64)):
                self._right_pos.setdefault(int(t), k)

    def __len__(self) -> int:
        return len(self.t_ns)

    @property
    def left_topic(self) -> str:
        return self._left[0]

    @property
    def right_topic(self) -> str | None:
        return self._right[0] if self._right else None

    def _get(self, spec: tuple[str, str, str, pd.DataFrame], k: int) -> npt.NDArray[Any]:
        topic, msgtype, encoding, refs = spec
        if not 0 <= k < len(refs):
            raise IndexError(f"{topic}: frame {k} out of range (0..{len(refs) - 1})")
        if self._fetcher is None:
            self._fetcher = self._factory()
        ref = self._ref_rows(spec)[k]
        kind, raw = self._fetcher.fetch(topic, ref)
        return decode_image(raw, msgtype, "file" if kind == "file" else encoding)

    def _ref_rows(self, spec: tuple[str, str, str, pd.DataFrame]) -> list[tuple[int, int, int]]:
        """The (ref0, ref1, ref2) of every frame of a stream, read out of its table once."""
        rows = self._refs.get(spec[0])
        if rows is None:
            cols = spec[3][["ref0", "ref1", "ref2"]].to_numpy(np.int64)
            rows = self._refs[spec[0]] = [(int(a), int(b), int(c)) for a, b, c in cols]
        return rows

    def left(self, i: int) -> npt.NDArray[Any]:
        """Left frame ``i`` (pixels, (H, W) uint8 for mono8)."""
        return self._get(self._left, i)

    def right(self, i: int) -> npt.NDArray[Any]:
        """Right frame with the same stamp as left frame ``i``."""
        if self._right is None:
            raise IngestError("the log has no right image stream")
        t = int(self.t_ns[i])
        if t not in self._right_pos:
            raise IngestError(f"{self._right[0]}: no frame stamped {t} ns (left frame {i})")
        return self._get(self._right, self._right_pos[t])

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_fetcher"] = None  # open files stay behind; the copy reopens on first use
        return state

    def close(self) -> None:
        if self._fetcher is not None:
            self._fetcher.close()
            self._fetcher = None
