"""A copy of a contract MCAP whose metadata, topic names and frame ids carry HTML and script.

Every string is built to do something visible if it were ever live in a page: set
``window.__cobra_pwned``, open an ``alert``, or load an image that does not exist. The copy
is made record by record with mcap's own reader and writer; the left camera_info messages
are decoded and re-encoded with rosbags so that a frame id carries markup too.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

SCRIPT = "<script>window.__cobra_pwned = 'script'; alert('pwned');</script>"
IMG = "<img src=x onerror=\"window.__cobra_pwned = 'img'\">"
CLOSE = "</td></table></script><b id=\"cobra-injected\">bold</b>"
#: the IMU's topic (found by its type, since the contract's name is gone), and the left
#: camera's frame id (absent from /tf_static, so the estimate notes it and assumes identity)
TOPIC = f"/camera/imu{SCRIPT}"
FRAME = f"camera_infra1_optical_frame{IMG}"
METADATA = {"notes": SCRIPT, "date": IMG, "operator": CLOSE, f"key{IMG}": "value"}
MARKERS = (SCRIPT, IMG, CLOSE, TOPIC, FRAME)


def _hostile_frame(store: Any, data: bytes, msgtype: str) -> bytes:
    """A message with a header, its ``frame_id`` replaced by :data:`FRAME`."""
    msg = store.deserialize_cdr(data, msgtype)
    msg = dataclasses.replace(msg, header=dataclasses.replace(msg.header, frame_id=FRAME))
    out: bytes = store.serialize_cdr(msg, msgtype)
    return out


def hostile_copy(src: Path, dst: Path, keep_s: float | None = None) -> Path:
    """``src`` (a contract MCAP) copied to ``dst`` with the hostile strings of this module;
    only its first ``keep_s`` seconds when given."""
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)

    with src.open("rb") as fin, dst.open("wb") as fout:
        reader = make_reader(fin)
        summary = reader.get_summary()
        if summary is None:
            raise ValueError(f"{src} has no summary section")
        writer = Writer(fout)
        writer.start(profile="ros2", library="cobra-twin tests (hostile copy)")
        schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channel_ids = {cid: writer.register_channel(TOPIC if c.topic == "/camera/imu" else c.topic,
                                                    c.message_encoding, schema_ids[c.schema_id], dict(c.metadata))
                       for cid, c in summary.channels.items()}
        stats = summary.statistics
        t_end = None if keep_s is None or stats is None else stats.message_start_time + int(keep_s * 1e9)
        for schema, channel, message in reader.iter_messages(log_time_order=False, ending_at=t_end):
            data = message.data
            if channel.topic == "/camera/infra1/camera_info" and schema is not None:
                data = _hostile_frame(store, data, schema.name)
            writer.add_message(channel_ids[channel.id], message.log_time, data, message.publish_time,
                               message.sequence)
        for record in reader.iter_metadata():
            meta = dict(record.metadata)
            if record.name == "cobra_trial":
                meta.update(METADATA)
                meta["trial_id"] = "hostile_<i>trial</i>"
            writer.add_metadata(record.name, meta)
        writer.finish()
    return dst
