"""The log's robot description: the latched ``/robot_description`` URDF (contract v1.1).

Optional in a log. Where a log carries it, every model-based stage builds its body model
from it (:func:`robot_model`) instead of the built-in COBRA spec, and says which it used.
The URDF is read from the log itself, the first message on the role's topic (a latched
topic is published once, at the start, so the read stops there); mesh files it names are
looked for beside the log.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cobra_twin.errors import CobraTwinError
from cobra_twin.ingest.readers import detect_format, open_source
from cobra_twin.model.spec import COBRA, CobraSpec
from cobra_twin.model.urdf_read import RobotModel, built_in, spec_from_urdf

ROLE = "robot_description"


def read_description(source: str | Path, topic: str) -> str | None:
    """The text of the first decodable message on ``topic`` of the log at ``source`` (its
    ``data`` field, std_msgs/String), or None when there is none."""
    _fmt, target = detect_format(Path(source))
    src = open_source(target)
    try:
        ids = {cid for cid, ch in src.channels.items() if ch.topic == topic and ch.decode is not None}
        if not ids:
            return None
        for m in src.messages():
            if m.channel_id in ids:
                try:
                    data = src.channels[m.channel_id].decode(m.data)  # type: ignore[misc]
                except Exception:  # noqa: BLE001 - a garbled latched message: try the next one
                    continue
                text = getattr(data, "data", None)
                return str(text) if text else None
        return None
    finally:
        src.close()


def robot_model(trial: Any, fallback: CobraSpec = COBRA) -> RobotModel:
    """The body model of a trial: from its robot description where the log has a readable
    one, else ``fallback``, with the reason in ``notes``.

    A description that cannot be parsed into a robot falls back too (and says why): a
    stage must still run on a log whose URDF is of another robot or broken.
    """
    topic = getattr(trial, "roles", {}).get(ROLE)
    if topic is None:
        return built_in("the log has no /robot_description; built-in COBRA spec used", fallback)
    text = trial.robot_description() if hasattr(trial, "robot_description") else None
    if not text:
        return built_in(f"{topic} holds no readable URDF; built-in COBRA spec used", fallback)
    base = Path(trial.source)
    try:
        return spec_from_urdf(text, base.parent if base.is_file() else base, fallback)
    except CobraTwinError as err:
        return built_in(f"{topic} is unusable ({err}); built-in COBRA spec used", fallback)
