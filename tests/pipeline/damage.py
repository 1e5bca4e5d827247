"""Damaged copies of a whole trial's MCAP log, for the degraded-input tests of the pipeline.

Two kinds of damage, as field logs suffer them:

- a log written whole but missing data: :func:`rewrite` copies every record through the
  mcap library's stream reader and :class:`mcap.writer.Writer`, keeping only the messages
  a predicate keeps (a topic gone, cameras that stopped, a stretch of IMU samples lost);
- a file damaged on disk: :func:`zero_bytes` and :func:`truncate` edit the raw bytes, no
  mcap library involved, so the reader meets them as it would a bad disk or a cut copy.

Every function writes ``dst`` and returns it; ``src`` is never touched.
"""

from __future__ import annotations

from collections.abc import Callable, Container
from pathlib import Path

from mcap import records as rec
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

#: The fixture's stereo topics (image_transport's compressed form of the contract's names).
IMAGE_TOPICS = ("/camera/infra1/image_rect_raw", "/camera/infra2/image_rect_raw")
IMU_TOPIC = "/camera/imu"
MOCAP_TOPIC = "/mocap/pose"

#: ``keep(topic, log_time_ns)``: whether a message survives the copy.
Keep = Callable[[str, int], bool]


def rewrite(src: Path, dst: Path, keep: Keep) -> Path:
    """Copy ``src`` to ``dst`` record by record, dropping the messages ``keep`` rejects.

    Schemas, channels (with their metadata), metadata records (the trial description)
    and attachments are copied as they are; a channel is written even when all its
    messages are dropped, as a recorder does for a topic that never published.
    """
    with src.open("rb") as fin, dst.open("wb") as fout:
        reader = StreamReader(fin, validate_crcs=True)
        writer: Writer | None = None
        schema_ids: dict[int, int] = {0: 0}
        channels: dict[int, tuple[int, str]] = {}  # source id -> (written id, topic)
        for record in reader.records:
            if isinstance(record, rec.Header):
                writer = Writer(fout)
                writer.start(profile=record.profile, library=record.library)
                continue
            if writer is None:
                continue
            if isinstance(record, rec.Schema) and record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, rec.Channel) and record.id not in channels:
                cid = writer.register_channel(record.topic, record.message_encoding,
                                              schema_ids[record.schema_id], dict(record.metadata))
                channels[record.id] = (cid, record.topic)
            elif isinstance(record, rec.Message):
                cid, topic = channels[record.channel_id]
                if keep(topic, record.log_time):
                    writer.add_message(cid, record.log_time, record.data, record.publish_time, record.sequence)
            elif isinstance(record, rec.Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, rec.Attachment):
                writer.add_attachment(record.log_time, record.create_time, record.name,
                                      record.media_type, record.data)
            elif isinstance(record, rec.DataEnd):
                break  # the summary section repeats what was read; the writer writes its own
        if writer is None:
            raise ValueError(f"{src}: no MCAP header record")
        writer.finish()
    return dst


def message_span_ns(path: Path) -> tuple[int, int]:
    """Log times (ns) of the first and last message, from the file's statistics record."""
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        raise ValueError(f"{path}: no statistics record in the summary")
    return summary.statistics.message_start_time, summary.statistics.message_end_time


def topic_counts(path: Path) -> dict[str, int]:
    """Messages per topic, counted from the file's statistics record."""
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        raise ValueError(f"{path}: no statistics record in the summary")
    counts = summary.statistics.channel_message_counts
    return {c.topic: counts.get(cid, 0) for cid, c in summary.channels.items()}


def _is_image(topic: str) -> bool:
    return any(topic == t or topic.startswith(f"{t}/") for t in IMAGE_TOPICS)


def without_topics(src: Path, dst: Path, drop: Callable[[str], bool]) -> Path:
    """Every message of the topics ``drop`` names removed."""
    return rewrite(src, dst, lambda topic, _t: not drop(topic))


def without_cameras(src: Path, dst: Path) -> Path:
    """(a) No stereo images at all (camera_info stays, as when the image nodes crashed)."""
    return without_topics(src, dst, _is_image)


def without_mocap(src: Path, dst: Path) -> Path:
    """(f) No motion capture: the headline must come from the robot's own estimate."""
    return without_topics(src, dst, lambda topic: topic == MOCAP_TOPIC)


def cameras_stop_at(src: Path, dst: Path, t_stop_ns: int, *, also_drop: Container[str] = ()) -> Path:
    """(b) Image messages logged after ``t_stop_ns`` removed (and every message of ``also_drop``)."""
    return rewrite(src, dst, lambda topic, t: topic not in also_drop and not (_is_image(topic) and t > t_stop_ns))


def imu_gap(src: Path, dst: Path, t_from_ns: int, t_to_ns: int, *, also_drop: Container[str] = ()) -> Path:
    """(e) IMU messages logged in ``[t_from_ns, t_to_ns]`` removed (and every message of ``also_drop``)."""
    return rewrite(src, dst, lambda topic, t: topic not in also_drop
                   and not (topic == IMU_TOPIC and t_from_ns <= t <= t_to_ns))


def zero_bytes(src: Path, dst: Path, *, at_fraction: float = 0.5, length: int = 64 * 1024) -> Path:
    """(c) ``length`` bytes from ``at_fraction`` of the file overwritten with zeros."""
    data = bytearray(src.read_bytes())
    start = int(len(data) * at_fraction)
    if not 0 < start < start + length < len(data):
        raise ValueError(f"{src}: cannot zero {length} bytes at {at_fraction:.0%} of {len(data)} bytes")
    data[start:start + length] = bytes(length)
    dst.write_bytes(bytes(data))
    return dst


def truncate(src: Path, dst: Path, *, fraction: float = 0.6) -> Path:
    """(d) The file cut at ``fraction`` of its size, as an interrupted copy leaves it."""
    data = src.read_bytes()
    dst.write_bytes(data[:int(len(data) * fraction)])
    return dst
