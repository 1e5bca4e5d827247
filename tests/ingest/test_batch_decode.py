"""Column-wise decoding (cobra_twin.ingest.batch) gives exactly the per-message tables."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cobra_twin.ingest import batch, ingest
from cobra_twin.ingest.opener import _read, _type_hints
from cobra_twin.ingest.topic_map import TopicMap

from .checks import assert_same_read


def test_column_wise_tables_equal_the_per_message_ones(rigid_trial: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    hints = _type_hints(TopicMap.default())
    monkeypatch.setattr(ingest, "BLOCK", 1000)  # several blocks per topic
    decoded: set[str] = set()
    decode = batch.decode_block

    def noted(msgtype: str, *args: Any) -> Any:
        decoded.add(msgtype)
        return decode(msgtype, *args)

    monkeypatch.setattr(batch, "decode_block", noted)
    new = _read(rigid_trial, hints)
    assert decoded >= {"sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/Imu", "sensor_msgs/msg/JointState"}
    monkeypatch.setattr(batch, "batchable", lambda msgtype: False)
    old = _read(rigid_trial, hints)
    assert_same_read(new, old, losses=True)


def test_a_message_off_the_layout_is_decoded_on_its_own() -> None:
    from cobra_twin.ingest.decode import _pose_stamped
    from cobra_twin.ingest.typestores import default_store, make_decoder

    store = default_store("ros2_humble")
    cls = store.types["geometry_msgs/msg/PoseStamped"]
    hdr, time_, pose = (store.types[n] for n in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time",
                                                 "geometry_msgs/msg/Pose"))
    point, quat = store.types["geometry_msgs/msg/Point"], store.types["geometry_msgs/msg/Quaternion"]

    def raw(k: int, frame: str) -> bytes:
        m = cls(hdr(time_(k, 5), frame), pose(point(float(k), 2.0, 3.0), quat(0.0, 0.0, 0.0, 1.0)))
        return bytes(store.serialize_cdr(m, "geometry_msgs/msg/PoseStamped"))

    dec, _ = make_decoder("geometry_msgs/msg/PoseStamped", "cdr", "", "", "ros2_humble")
    first = raw(0, "world")
    layout = batch.layout_of(dec.store, dec.typename, first)  # type: ignore[attr-defined]
    assert layout is not None
    same = b"".join(raw(k, "world") for k in range(3))
    cols = batch.decode_block("geometry_msgs/msg/PoseStamped", layout, first, same, 3)
    assert cols is not None
    np.testing.assert_array_equal(cols["x_m"], [0.0, 1.0, 2.0])
    assert cols["t_ns"].tolist() == [_pose_stamped(dec(raw(k, "world")))[0]["t_ns"] for k in range(3)]
    other = raw(1, "wxyzx")  # same length, another frame id: off the layout
    assert len(other) == len(first)
    assert batch.decode_block("geometry_msgs/msg/PoseStamped", layout, first, first + other, 2) is None
