"""Damaged ROS 1 bags, each with an independent account of what is still readable.

The seed bag holds the same messages as the MCAP seed (``corpus.seed_messages``) in ROS 1
Noetic form, written by rosbags' rosbag1 writer with small chunks (none, bz2 or lz4).
:func:`reference_account_ros1` is a bag-format-2.0 record walker written here (it needs
neither the bag header's index position nor the index section at the end, so it reads
truncated and never-closed ``.bag.active`` files), with rosbags' Noetic store decoding
each message. It returns a ``corpus.Account`` so the same checks apply.
"""

from __future__ import annotations

import bz2
import struct
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_typestore

from . import corpus

MAGIC = b"#ROSBAG V2.0\n"
OP_MSG, OP_HEADER, OP_INDEX, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = 2, 3, 4, 5, 6, 7
_TYPES = {corpus.IMU_TOPIC: corpus.IMU_TYPE, corpus.AUX_TOPIC: corpus.IMU_TYPE,
          corpus.JOINT_TOPIC: corpus.JOINT_TYPE, corpus.LEFT_TOPIC: corpus.IMAGE_TYPE,
          corpus.RIGHT_TOPIC: corpus.IMAGE_TYPE}


def _store() -> Any:
    return get_typestore(Stores.ROS1_NOETIC)


def _ros1_message(store: Any, msgtype: str, msg: dict[str, Any]) -> Any:
    """Noetic message object of one seed message dict (Imu, JointState or Image)."""
    import numpy as np

    T = store.types
    h = msg["header"]
    header = T["std_msgs/msg/Header"](seq=0, stamp=T["builtin_interfaces/msg/Time"](
        sec=h["stamp"]["sec"], nanosec=h["stamp"]["nanosec"]), frame_id=h["frame_id"])
    if msgtype == corpus.IMU_TYPE:
        vec = T["geometry_msgs/msg/Vector3"]
        q = msg["orientation"]
        return T[msgtype](
            header=header, orientation=T["geometry_msgs/msg/Quaternion"](x=q["x"], y=q["y"], z=q["z"], w=q["w"]),
            orientation_covariance=np.array(msg["orientation_covariance"]),
            angular_velocity=vec(**msg["angular_velocity"]),
            angular_velocity_covariance=np.array(msg["angular_velocity_covariance"]),
            linear_acceleration=vec(**msg["linear_acceleration"]),
            linear_acceleration_covariance=np.array(msg["linear_acceleration_covariance"]))
    if msgtype == corpus.JOINT_TYPE:
        return T[msgtype](header=header, name=list(msg["name"]), position=np.array(msg["position"]),
                          velocity=np.array(msg["velocity"]), effort=np.array(msg["effort"]))
    return T[msgtype](header=header, height=msg["height"], width=msg["width"], encoding=msg["encoding"],
                      is_bigendian=msg["is_bigendian"], step=msg["step"],
                      data=np.frombuffer(msg["data"], dtype=np.uint8))


def write_seed_bag(path: Path, compression: str = "none", spec: corpus.SeedSpec = corpus.SeedSpec()) -> Path:
    """The seed messages as a ROS 1 bag with ~``spec.chunk_size``-byte chunks."""
    store = _store()
    writer = Writer(path)
    if compression != "none":
        writer.set_compression(Writer.CompressionFormat[compression.upper()])
    writer.chunk_threshold = spec.chunk_size
    with writer:
        conns = {t: writer.add_connection(t, _TYPES[t], typestore=store) for t in corpus.SEED_TOPICS}
        for topic, log_t, msg in corpus.seed_messages(spec):
            data = store.serialize_ros1(_ros1_message(store, _TYPES[topic], msg), _TYPES[topic])
            writer.write(conns[topic], log_t, bytes(data))
    return path


# --------------------------------------------------------------------------- reference reader


class _Rec(NamedTuple):
    start: int
    fields: dict[str, bytes]
    data: bytes


def _fields(raw: bytes) -> dict[str, bytes]:
    out, pos = {}, 0
    while pos + 4 <= len(raw):
        (n,) = struct.unpack_from("<I", raw, pos)
        item = raw[pos + 4:pos + 4 + n]
        if len(item) != n or b"=" not in item:
            raise ValueError("bad header field")
        key, value = item.split(b"=", 1)
        out[key.decode("ascii")] = value
        pos += 4 + n
    if pos != len(raw):
        raise ValueError("header overrun")
    return out


def _records(buf: bytes, pos: int) -> tuple[list[_Rec], int, bool]:
    """Complete records from ``pos``; the offset where reading stopped; truncated flag."""
    out: list[_Rec] = []
    n = len(buf)
    while pos < n:
        if pos + 4 > n:
            return out, pos, True
        (hlen,) = struct.unpack_from("<I", buf, pos)
        if pos + 8 + hlen > n:
            return out, pos, True
        (dlen,) = struct.unpack_from("<I", buf, pos + 4 + hlen)
        end = pos + 8 + hlen + dlen
        if end > n:
            return out, pos, True
        out.append(_Rec(pos, _fields(buf[pos + 4:pos + 4 + hlen]), buf[pos + 8 + hlen:end]))
        pos = end
    return out, pos, False


def _op(rec: _Rec) -> int:
    return rec.fields["op"][0]


def _u32(v: bytes) -> int:
    return struct.unpack("<I", v)[0]


def _time(v: bytes) -> int:
    sec, nsec = struct.unpack("<II", v)
    return sec * 1_000_000_000 + nsec


def _decompress(fields: dict[str, bytes], data: bytes, partial: bool = False) -> bytes:
    kind = fields["compression"].decode()
    if kind == "none":
        out = data
    elif kind == "bz2":
        out = bz2.BZ2Decompressor().decompress(data) if partial else bz2.decompress(data)
    elif kind == "lz4":
        import lz4.frame

        out = lz4.frame.LZ4FrameDecompressor().decompress(data) if partial else lz4.frame.decompress(data)
    else:
        raise ValueError(f"unknown compression {kind}")
    if not partial and len(out) != _u32(fields["size"]):
        raise ValueError("chunk size mismatch")
    return out


def _header_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def reference_account_ros1(buf: bytes, unreadable: frozenset[int] = frozenset()) -> corpus.Account:
    """Read ``buf`` (ROS 1 bag bytes) as carefully as possible; see ``corpus.Account``.

    ``unreadable``: starts of top-level records to treat as unreadable (their header is
    damaged in the file under test, ``buf`` being the bag before that damage); a chunk
    among them loses its messages, counted by the index records that follow it.
    """
    conns: dict[int, tuple[str, str]] = {}
    messages: list[tuple[int, int, bytes]] = []  # conn, log_t, data
    lost: list[tuple[int, int]] = []
    truncated = True
    if buf[:len(MAGIC)] == MAGIC:
        recs, stop, truncated = _records(buf, len(MAGIC))
        bad_chunk = False
        for rec in recs:
            op = _op(rec)
            if rec.start in unreadable:
                bad_chunk = op == OP_CHUNK
                continue
            if op == OP_CHUNK:
                try:
                    inner, _, inner_trunc = _records(_decompress(rec.fields, rec.data), 0)
                    if inner_trunc:
                        raise ValueError("chunk records overrun")
                    got_conns, got_msgs = dict(conns), []
                    _take(inner, got_conns, got_msgs)
                except Exception:  # noqa: BLE001 - any failure: the chunk is unreadable
                    bad_chunk = True
                    continue
                bad_chunk = False
                conns.update(got_conns)
                messages.extend(got_msgs)
            elif op == OP_INDEX:
                if bad_chunk:
                    conn = _u32(rec.fields["conn"])
                    lost.extend((conn, _time(rec.data[i:i + 8])) for i in range(0, len(rec.data), 12))
            else:
                bad_chunk = False
                try:
                    _take([rec], conns, messages)
                except Exception:  # noqa: BLE001 - a malformed top-level record is skipped
                    pass
        if truncated:
            try:
                got_conns, got_msgs = dict(conns), []
                _take(_salvage(buf, stop), got_conns, got_msgs)
                conns.update(got_conns)
                messages.extend(got_msgs)
            except Exception:  # noqa: BLE001 - a damaged prefix gives nothing
                pass
        head = recs[0].fields if recs and _op(recs[0]) == OP_HEADER else {}
        index_pos = struct.unpack("<Q", head["index_pos"])[0] if "index_pos" in head else 0
        truncated = truncated or index_pos == 0 or index_pos > len(buf)
    return _account(conns, messages, lost, truncated)


def _salvage(buf: bytes, pos: int) -> list[_Rec]:
    """Complete records inside a truncated last chunk (a decompressible prefix)."""
    try:
        (hlen,) = struct.unpack_from("<I", buf, pos)
        fields = _fields(buf[pos + 4:pos + 4 + hlen])
        if fields.get("op", b"\x00")[0] != OP_CHUNK:
            return []
        data = buf[pos + 8 + hlen:]
        inner, _, _ = _records(_decompress(fields, data, partial=True), 0)
        return inner
    except Exception:  # noqa: BLE001 - nothing salvageable
        return []


def _take(recs: list[_Rec], conns: dict[int, tuple[str, str]], messages: list[tuple[int, int, bytes]]) -> None:
    for rec in recs:
        op = _op(rec)
        if op == OP_CONNECTION:
            info = _fields(rec.data)
            msgtype = info["type"].decode()
            pkg, name = msgtype.split("/")
            conns.setdefault(_u32(rec.fields["conn"]), (rec.fields["topic"].decode(), f"{pkg}/msg/{name}"))
        elif op == OP_MSG:
            messages.append((_u32(rec.fields["conn"]), _time(rec.fields["time"]), rec.data))


def _account(conns: dict[int, tuple[str, str]], messages: list[tuple[int, int, bytes]],
             lost: list[tuple[int, int]], truncated: bool) -> corpus.Account:
    store = _store()
    readable: dict[str, dict[int, corpus.Readable]] = {t: {} for t, _ in conns.values()}
    unreadable: dict[str, list[int]] = {}
    reasons: dict[str, set[str]] = {}
    for conn, log_t in lost:
        topic = conns[conn][0] if conn in conns else f"<connection {conn}>"
        unreadable.setdefault(topic, []).append(log_t)
        reasons.setdefault(topic, set()).add("chunk decompression failure")
    for conn, log_t, data in messages:
        if conn not in conns:
            unreadable.setdefault(f"<connection {conn}>", []).append(log_t)
            continue
        topic, msgtype = conns[conn]
        try:
            msg = store.deserialize_ros1(data, msgtype)
        except Exception:  # noqa: BLE001
            unreadable.setdefault(topic, []).append(log_t)
            reasons.setdefault(topic, set()).add("ros1 decode failure")
            continue
        readable[topic][log_t] = corpus.Readable(topic, log_t, _header_ns(msg), corpus._values(msgtype, msg))
    return corpus.Account(
        readable=MappingProxyType({t: MappingProxyType(v) for t, v in readable.items()}),
        unreadable=MappingProxyType({t: tuple(sorted(v)) for t, v in unreadable.items()}),
        reasons=MappingProxyType({t: tuple(sorted(v)) for t, v in reasons.items()}),
        truncated=truncated,
        msgtypes=MappingProxyType({t: m for t, m in conns.values()}),
        chunks=(),
    )


# --------------------------------------------------------------------------- damage


class ChunkData(NamedTuple):
    """Offsets of one chunk record's (compressed) data."""

    record_start: int
    data_start: int
    data_end: int


def chunk_data_spans(buf: bytes) -> tuple[ChunkData, ...]:
    recs, _, _ = _records(buf, len(MAGIC))
    out = []
    for r in recs:
        if _op(r) == OP_CHUNK:
            data_start = r.start + 8 + len(_raw_header(buf, r.start))
            out.append(ChunkData(r.start, data_start, data_start + len(r.data)))
    return tuple(out)


def _raw_header(buf: bytes, pos: int) -> bytes:
    (hlen,) = struct.unpack_from("<I", buf, pos)
    return buf[pos + 4:pos + 4 + hlen]


def record_boundaries_ros1(buf: bytes) -> tuple[int, ...]:
    recs, _, _ = _records(buf, len(MAGIC))
    return tuple(r.start for r in recs) + (len(buf),)


def truncate(buf: bytes, offset: int) -> corpus.Damaged:
    data = buf[:offset]
    return corpus.Damaged(f"ros1 truncate@{offset}", data, reference_account_ros1(data))


def unindexed(buf: bytes) -> corpus.Damaged:
    """A bag whose recorder died before closing it (``.bag.active``): header index fields
    zero, no connection/chunk-info records at the end; every chunk and its index intact."""
    head = _fields(_raw_header(buf, len(MAGIC)))
    index_pos = struct.unpack("<Q", head["index_pos"])[0]
    out = bytearray(buf[:index_pos])
    for key, size in (("index_pos", 8), ("conn_count", 4), ("chunk_count", 4)):
        at = out.find(key.encode() + b"=", len(MAGIC), len(MAGIC) + 4096)
        out[at + len(key) + 1:at + len(key) + 1 + size] = bytes(size)
    data = bytes(out)
    return corpus.Damaged("ros1 unindexed", data, reference_account_ros1(data))


def flip_chunk_bytes(buf: bytes, flips: list[tuple[int, int, int]]) -> corpus.Damaged:
    """XOR bytes inside chunk data (meaningful for bz2: its block CRC detects the damage)."""
    spans = chunk_data_spans(buf)
    out = bytearray(buf)
    for k, pos, mask in flips:
        span = spans[k % len(spans)]
        out[span.data_start + pos % (span.data_end - span.data_start)] ^= (mask & 0xFF) or 1
    data = bytes(out)
    return corpus.Damaged(f"ros1 flip{flips}", data, reference_account_ros1(data))


def damage_header(buf: bytes, op: int, k: int, how: str, *, indexed: bool = True) -> corpus.Damaged:
    """Damage the header of the ``k``-th top-level record of opcode ``op`` (``k`` < 0
    counts from the end).

    ``how``: ``"field"`` makes its first header field claim more bytes than the header
    holds; ``"hlen"`` makes its header length run past the end of the file; ``"op"``
    renames the ``op`` field (the record's extent stays readable); ``"dlen"`` adds 64 KiB
    to its data length. ``indexed=False`` first makes the bag unindexed (no index
    section, as :func:`unindexed`). The account is that of the bag before the damage with
    this one record unreadable.
    """
    base = buf if indexed else unindexed(buf).data
    rec = [r for r in _records(base, len(MAGIC))[0] if _op(r) == op][k]
    hlen = len(_raw_header(base, rec.start))
    out = bytearray(base)
    if how == "field":
        out[rec.start + 4:rec.start + 8] = struct.pack("<I", hlen)
    elif how == "hlen":
        out[rec.start + 4 - 1] ^= 0x40
    elif how == "op":
        at = out.index(b"op=", rec.start + 4, rec.start + 4 + hlen)
        out[at + 1] ^= 0x20  # "op=" -> "oP="
    elif how == "dlen":
        at = rec.start + 4 + hlen
        out[at:at + 4] = struct.pack("<I", len(rec.data) + 0x10000)
    else:
        raise ValueError(f"unknown header damage {how!r}")
    return corpus.Damaged(f"ros1 {how} damage in the header of op {op} record {k} at byte {rec.start}"
                          f"{'' if indexed else ', unindexed'}",
                          bytes(out), reference_account_ros1(base, frozenset({rec.start})))


def seed_bag_bytes(compression: str) -> bytes:
    import tempfile

    with tempfile.TemporaryDirectory(prefix="cobra-corpus-") as tmp:
        return write_seed_bag(Path(tmp) / "seed.bag", compression).read_bytes()


__all__ = ["chunk_data_spans", "damage_header", "flip_chunk_bytes", "record_boundaries_ros1",
           "reference_account_ros1", "seed_bag_bytes", "truncate", "unindexed", "write_seed_bag"]


def write_seed_mcap_other_encoding(path: Path, encoding: str, spec: corpus.SeedSpec = corpus.SeedSpec()) -> Path:
    """The seed's Imu and JointState messages in an MCAP with ``ros1`` (ros1msg schemas,
    Noetic wire form) or ``json`` (jsonschema, the message as a JSON object) channels."""
    import json

    from mcap.writer import CompressionType
    from mcap.writer import Writer as McapWriter

    store = _store()
    topics = (corpus.IMU_TOPIC, corpus.JOINT_TOPIC, corpus.AUX_TOPIC)
    with open(path, "wb") as fh:
        writer = McapWriter(fh, chunk_size=spec.chunk_size, compression=CompressionType.ZSTD)
        writer.start(profile="ros1" if encoding == "ros1" else "", library="cobra-twin tests corpus")
        schema_ids: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic in topics:
            msgtype = _TYPES[topic]
            if msgtype not in schema_ids:
                if encoding == "ros1":
                    text, _ = store.generate_msgdef(msgtype, ros_version=1)
                    schema_ids[msgtype] = writer.register_schema(msgtype.replace("/msg/", "/"), "ros1msg",
                                                                 text.encode())
                else:
                    schema_ids[msgtype] = writer.register_schema(msgtype, "jsonschema", b'{"type": "object"}')
            channels[topic] = writer.register_channel(topic, encoding, schema_ids[msgtype])
        for seq, (topic, log_t, msg) in enumerate(corpus.seed_messages(spec)):
            if topic not in channels:
                continue
            if encoding == "ros1":
                data = bytes(store.serialize_ros1(_ros1_message(store, _TYPES[topic], msg), _TYPES[topic]))
            else:
                data = json.dumps(msg).encode()
            writer.add_message(channels[topic], log_t, data, log_t, seq)
        writer.finish()
    return path
