"""A message type with no fields (empty ros2msg / ros1msg definition) decodes to an empty
message in every container, instead of being reported as undecodable (issue 11)."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from cobra_twin.ingest import open_trial
from cobra_twin.ingest.readers.definitions import channel_decoder
from cobra_twin.ingest.typestores import DecoderUnavailable, make_decoder

TYPE = "cobra_msgs/msg/Heartbeat"  # in no distro's store
TOPIC = "/heartbeat"
T0 = 1_767_225_600_000_000_000
CDR_EMPTY = b"\x00\x01\x00\x00\x00"  # encapsulation header + rosidl's placeholder byte


def _mcap(path: Path, payloads: list[bytes], msgtype: str = TYPE) -> Path:
    with open(path, "wb") as f:
        w = McapWriter(f)
        w.start(profile="ros2")
        sid = w.register_schema(msgtype, "ros2msg", b"")
        cid = w.register_channel(TOPIC, "cdr", sid)
        for k, data in enumerate(payloads):
            w.add_message(cid, log_time=T0 + k * 100_000_000, data=data, publish_time=T0)
        w.finish()
    return path


def test_the_type_stores_alone_refuse_it() -> None:
    """Why the readers need the fallback: empty text reads as 'no definition embedded'."""
    with pytest.raises(DecoderUnavailable, match="no definition embedded"):
        make_decoder(TYPE, "cdr", "ros2msg", "", "ros2_humble")


def test_mcap_empty_definition_decodes(tmp_path: Path) -> None:
    # header only, with the placeholder, and padded to 8 bytes: all three occur in the wild
    trial = open_trial(_mcap(tmp_path / "hb.mcap", [CDR_EMPTY, b"\x00\x01\x00\x00", CDR_EMPTY + b"\0\0\0",
                                                    CDR_EMPTY]))
    info = trial.topics[TOPIC]
    assert (info.msgtype, info.count) == (TYPE, 4)
    assert (info.t_first_ns, info.t_last_ns) == (T0, T0 + 300_000_000)
    assert trial.report.losses == ()
    assert any(TYPE in n and "no fields" in n for n in trial.report.notes)


def test_payload_with_content_under_an_empty_definition_is_a_loss(tmp_path: Path) -> None:
    """12 bytes cannot be a message without fields: the definition was missing, not empty."""
    trial = open_trial(_mcap(tmp_path / "hb.mcap", [CDR_EMPTY, CDR_EMPTY + b"\x07" * 7, CDR_EMPTY]))
    assert trial.topics[TOPIC].count == 2
    (loss,) = trial.report.losses
    assert (loss.topic, loss.count, loss.t_first_ns) == (TOPIC, 1, T0 + 100_000_000)
    assert "decode failed" in loss.reason


def test_known_type_with_empty_text_keeps_its_fields(tmp_path: Path) -> None:
    """Early rosbag2 MCAP files record empty text for every type: a type the distro store
    knows is decoded with that store's fields, not as an empty message."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    msg = store.types["std_msgs/msg/String"](data="hello")
    data = bytes(store.serialize_cdr(msg, "std_msgs/msg/String"))
    decode, notes = channel_decoder("std_msgs/msg/String", "cdr", "ros2msg", "", "ros2_humble",
                                    defined=True)
    assert getattr(decode(data), "data") == "hello"
    trial = open_trial(_mcap(tmp_path / "s.mcap", [data, data], "std_msgs/msg/String"))
    assert (trial.topics[TOPIC].count, trial.report.losses) == (2, ())
    assert not any("no fields" in n for n in trial.report.notes)


def test_no_definition_at_all_still_fails(tmp_path: Path) -> None:
    """Without a recorded definition ('unknown' encoding, or no schema) nothing is guessed."""
    for enc, defined in (("unknown", True), ("", False)):
        with pytest.raises(DecoderUnavailable):
            channel_decoder(TYPE, "cdr", enc, "", "ros2_humble", defined=defined)


def _store(stores: Stores) -> Typestore:
    store = get_typestore(stores)
    store.register({TYPE: ([], [])})
    return store


def test_ros2_sqlite3_bag_empty_definition_decodes(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with Ros2Writer(bag, version=Ros2Writer.VERSION_LATEST, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection(TOPIC, TYPE, typestore=_store(Stores.ROS2_HUMBLE))
        for k in range(3):
            w.write(conn, T0 + k * 100_000_000, CDR_EMPTY)
    trial = open_trial(bag)
    assert (trial.format, trial.topics[TOPIC].count, trial.report.losses) == ("ros2", 3, ())


def test_ros1_bag_empty_definition_decodes(tmp_path: Path) -> None:
    path = tmp_path / "hb.bag"
    with Ros1Writer(path) as w:
        conn = w.add_connection(TOPIC, TYPE, typestore=_store(Stores.ROS1_NOETIC))
        for k in range(5):
            w.write(conn, T0 + k * 100_000_000, b"")
    trial = open_trial(path)
    assert (trial.format, trial.topics[TOPIC].count, trial.report.losses) == ("ros1", 5, ())
    assert trial.topics[TOPIC].t_last_ns == T0 + 400_000_000
