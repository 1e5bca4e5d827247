"""Column-wise decoding of a block of CDR messages that share one byte layout.

A topic's messages mostly differ only in their numbers: the same joint names, frame ids and
array lengths in every message put every number at the same byte offset. For such a block,
the layout of the first message (walked from the type's definition, and checked against
rosbags' own decoding of it) gives each numeric field's offset, the block's bytes are one
(N, L) array, and each field is one strided view of it: no message object is built.

A block whose messages do not all have the first one's length and non-numeric bytes
(strings, lengths, padding) is not decoded here (:func:`decode_block` returns None) and the
caller decodes it message by message, as before. The tables built here have the columns,
order and dtypes of the per-message row functions of :mod:`cobra_twin.ingest.decode` (a
test holds the two paths to each other).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from cobra_twin.ingest.decode import _joint_columns, _link_columns, normalize_type

Columns = dict[str, Any]

_PRIMS: dict[str, tuple[str, int]] = {
    "bool": ("u1", 1), "byte": ("u1", 1), "char": ("u1", 1), "int8": ("i1", 1), "uint8": ("u1", 1),
    "int16": ("<i2", 2), "uint16": ("<u2", 2), "int32": ("<i4", 4), "uint32": ("<u4", 4),
    "float32": ("<f4", 4), "int64": ("<i8", 8), "uint64": ("<u8", 8), "float64": ("<f8", 8),
}


class Leaf(NamedTuple):
    """A numeric field of the layout: byte offset, dtype, element count (None: a scalar)."""

    offset: int
    dtype: str
    count: int | None  # type: ignore[assignment]  # shadows tuple.count, as TopicInfo does


class Layout(NamedTuple):
    """Where a message's numbers are (``leaves``) and its strings (``strings``), by field path."""

    size: int
    leaves: dict[str, Leaf]
    strings: dict[str, Any]  # path -> str, or list of str for a sequence of strings
    numeric: npt.NDArray[np.bool_]  # (size,) True on the bytes of a numeric field


class _Walker:
    """Walks one little-endian CDR message along its definition (rosbags ``Msgdef.fields``)."""

    def __init__(self, store: Any, raw: bytes) -> None:
        self.store, self.raw, self.pos = store, raw, 4
        self.leaves: dict[str, Leaf] = {}
        self.strings: dict[str, Any] = {}

    def _align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def _u32(self) -> int:
        self._align(4)
        (v,) = struct.unpack_from("<I", self.raw, self.pos)
        self.pos += 4
        return int(v)

    def _string(self) -> str:
        n = self._u32()
        s = self.raw[self.pos : self.pos + n]
        self.pos += n
        return s.rstrip(b"\x00").decode("utf-8")

    def message(self, typename: str, prefix: str) -> None:
        for name, desc in self.store.get_msgdef(typename).fields:
            self.field(f"{prefix}{name}", desc)

    def field(self, path: str, desc: Any) -> None:
        kind, detail = desc
        kind = int(kind)
        if kind == 2:  # NAME: a nested message
            self.message(detail, f"{path}.")
        elif kind == 1:  # BASE
            if detail[0] == "string":
                self.strings[path] = self._string()
            else:
                self._numbers(path, detail[0], None)
        elif kind in (3, 4):  # ARRAY (fixed length) / SEQUENCE
            sub, length = detail
            n = length if kind == 3 else self._u32()
            self._many(path, sub, n, fixed=kind == 3)
        else:
            raise ValueError(f"field {path}: node type {kind} not walked")

    def _many(self, path: str, sub: Any, n: int, fixed: bool) -> None:
        skind, sdetail = sub
        if int(skind) == 1 and sdetail[0] != "string":
            if n or fixed:
                self._numbers(path, sdetail[0], n)
            else:
                self.leaves[path] = Leaf(self.pos, _PRIMS[sdetail[0]][0], 0)
        elif int(skind) == 1:
            self.strings[path] = [self._string() for _ in range(n)]
        else:
            for k in range(n):
                self.field(f"{path}.{k}", sub)

    def _numbers(self, path: str, prim: str, count: int | None) -> None:
        dtype, size = _PRIMS[prim]
        self._align(size)
        self.leaves[path] = Leaf(self.pos, dtype, count)
        self.pos += size * (1 if count is None else count)


def layout_of(store: Any, typename: str, raw: bytes) -> Layout | None:
    """The layout of one little-endian CDR message; None when it cannot be walked."""
    if len(raw) < 4 or raw[1] != 1:
        return None
    w = _Walker(store, raw)
    try:
        w.message(typename, "")
    except (ValueError, KeyError, struct.error, UnicodeDecodeError, IndexError):
        return None
    if not 0 <= len(raw) - w.pos < 8:  # trailing padding only
        return None
    numeric = np.zeros(len(raw), dtype=bool)
    for leaf in w.leaves.values():
        numeric[leaf.offset : leaf.offset + np.dtype(leaf.dtype).itemsize * (1 if leaf.count is None else leaf.count)] = True
    return Layout(len(raw), w.leaves, w.strings, numeric)


class Block:
    """The numbers of N messages of one layout: ``block[path]`` is (N,) or (N, count)."""

    def __init__(self, layout: Layout, rows: npt.NDArray[np.uint8]) -> None:
        self.layout, self.rows = layout, rows
        self.n = rows.shape[0]

    def __getitem__(self, path: str) -> npt.NDArray[Any]:
        leaf = self.layout.leaves[path]
        dt = np.dtype(leaf.dtype)
        k = 1 if leaf.count is None else leaf.count
        raw = np.ascontiguousarray(self.rows[:, leaf.offset : leaf.offset + dt.itemsize * k])
        vals = raw.view(dt).reshape(self.n, k)
        out: npt.NDArray[Any] = vals[:, 0] if leaf.count is None else vals
        return out

    def string(self, path: str) -> Any:
        return self.layout.strings[path]

    def stamp_ns(self, prefix: str = "header.") -> npt.NDArray[np.int64]:
        sec = self[f"{prefix}stamp.sec"].astype(np.int64)
        return sec * 1_000_000_000 + self[f"{prefix}stamp.nanosec"].astype(np.int64)

    def f64(self, path: str) -> npt.NDArray[np.float64]:
        return self[path].astype(np.float64)


def same_layout(layout: Layout, rows: npt.NDArray[np.uint8], first: npt.NDArray[np.uint8]) -> bool:
    """True when every row has the first message's non-numeric bytes."""
    fixed = ~layout.numeric
    return bool(np.array_equal(rows[:, fixed], np.broadcast_to(first[fixed], (rows.shape[0], int(fixed.sum())))))


# --------------------------------------------------------------------------- tables per type


def _xyz(b: Block, path: str, names: tuple[str, str, str]) -> Columns:
    return {n: b.f64(f"{path}.{ax}") for n, ax in zip(names, "xyz", strict=True)}


def _diag(b: Block, path: str, pattern: str) -> Columns:
    cov = b.f64(path) if path in b.layout.leaves else np.zeros((b.n, 0))
    if cov.shape[1] != 9:
        cov = np.zeros((b.n, 9))
    return {pattern.format(ax): cov[:, 4 * k].copy() for k, ax in enumerate("xyz")}


def _imu(b: Block) -> Columns:
    cols: Columns = {"t_ns": b.stamp_ns()}
    cols.update(_xyz(b, "linear_acceleration", ("ax_mps2", "ay_mps2", "az_mps2")))
    cols.update(_xyz(b, "angular_velocity", ("wx_radps", "wy_radps", "wz_radps")))
    cols["frame_id"] = np.full(b.n, b.string("header.frame_id"), dtype=object)
    cols.update(_diag(b, "linear_acceleration_covariance", "var_a{}_m2ps4"))
    cols.update(_diag(b, "angular_velocity_covariance", "var_w{}_rad2ps2"))
    q = np.column_stack([b.f64(f"orientation.{c}") for c in "xyzw"])
    cov = b.f64("orientation_covariance")
    filled = ~((cov.shape[1] > 0) & (cov[:, 0] == -1.0)) if cov.shape[1] else np.ones(b.n, bool)
    filled &= (q != 0.0).any(axis=1)
    if filled.any():  # REP 145: columns where any message fills an orientation, NaN elsewhere
        for k, c in enumerate("xyzw"):
            cols[f"q{c}"] = np.where(filled, q[:, k], np.nan)
        for name, v in _diag(b, "orientation_covariance", "var_r{}_rad2").items():
            cols[name] = np.where(filled, v, np.nan)
    return cols


def _joint_state(b: Block) -> Columns:
    """Ingest's JointState columns (``i_XX_a`` effort for COBRA joints: the Trial renames by role)."""
    names = [str(n) for n in b.string("name")]
    cols: Columns = {"t_ns": b.stamp_ns()}
    for i, field in enumerate(("position", "velocity", "effort")):
        vals = b.f64(field)
        for j, name in enumerate(names[: vals.shape[1]]):
            cols[_joint_columns(name)[i]] = vals[:, j]
    return cols


def _pose_stamped(b: Block) -> Columns:
    cols: Columns = {"t_ns": b.stamp_ns()}
    cols.update(_xyz(b, "pose.position", ("x_m", "y_m", "z_m")))
    cols.update({f"q{c}": b.f64(f"pose.orientation.{c}") for c in "xyzw"})
    return cols


def _point_stamped(b: Block) -> Columns:
    return {"t_ns": b.stamp_ns(), **_xyz(b, "point", ("x_m", "y_m", "z_m"))}


def _battery(b: Block) -> Columns:
    return {"t_ns": b.stamp_ns(), "voltage_v": b.f64("voltage"), "current_a": b.f64("current"),
            "percentage": b.f64("percentage")}


def _contacts(b: Block) -> Columns:
    names = [_link_columns(str(n)) for n in b.string("link_names")]
    contact = b["in_contact"].astype(bool)
    forces = b.f64("normal_force")
    cols: Columns = {"t_ns": b.stamp_ns()}
    for k, (c_col, f_col) in enumerate(names):
        cols[c_col] = contact[:, k].copy() if k < contact.shape[1] else np.zeros(b.n, bool)
        if k < forces.shape[1]:
            cols[f_col] = forces[:, k]
    return cols


def _camera_info(b: Block) -> Columns:
    """The CameraInfo row of :func:`cobra_twin.ingest.decode.row_function` column-wise: decoded
    one by one, its 2 x 30 Python objects per message (1800 messages per camera on a 2-minute
    log) were freed at the read's end into the interpreter's object arenas, which other
    survivors kept resident (5.7 MB of them on that log, growing with it)."""
    cols: Columns = {"t_ns": b.stamp_ns(), "frame_id": np.full(b.n, b.string("header.frame_id"), dtype=object),
                     "width": b["width"].astype(np.int64), "height": b["height"].astype(np.int64)}
    for name in ("k", "p"):
        vals = b.f64(name)
        cols.update({f"{name}_{i}": vals[:, i] for i in range(vals.shape[1])})
    return cols


TABLES: dict[str, Callable[[Block], Columns]] = {
    "sensor_msgs/msg/Imu": _imu,
    "sensor_msgs/msg/JointState": _joint_state,
    "geometry_msgs/msg/PoseStamped": _pose_stamped,
    "geometry_msgs/msg/PointStamped": _point_stamped,
    "sensor_msgs/msg/BatteryState": _battery,
    "cobra_msgs/msg/LinkContacts": _contacts,
    "sensor_msgs/msg/CameraInfo": _camera_info,
}


def batchable(msgtype: str) -> bool:
    return normalize_type(msgtype) in TABLES


def decode_block(msgtype: str, layout: Layout, first: bytes, buf: bytes | bytearray, n: int) -> Columns | None:
    """Columns of ``n`` messages of ``layout.size`` bytes each, concatenated in ``buf``; None
    when any differs from ``first`` outside its numbers (decode those one by one)."""
    if len(buf) != n * layout.size:
        return None
    rows = np.frombuffer(buf, dtype=np.uint8).reshape(n, layout.size)
    if not same_layout(layout, rows, np.frombuffer(first, dtype=np.uint8)):
        return None
    return TABLES[normalize_type(msgtype)](Block(layout, rows))
