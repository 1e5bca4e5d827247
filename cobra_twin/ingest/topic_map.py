"""Roles -> topics: the contract's defaults, a YAML override, and type-based fallback.

Where a role's topic is absent from the log and exactly one topic carries the role's
type, that topic is used and a note says so; where several do, ingest stops with
:class:`~cobra_twin.errors.AmbiguousTopicError` listing them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import yaml

from cobra_twin.contract import COMPRESSED_IMAGE, COMPRESSED_SUFFIX, GROUNDTRUTH_PREFIX, TOPICS
from cobra_twin.errors import AmbiguousTopicError, ConfigError

ROLES: tuple[str, ...] = (
    "imu", "left_image", "right_image", "left_camera_info", "right_camera_info",
    "joint_states", "joint_commands", "battery", "mocap", "odometry", "tf_static", "tf",
    "robot_description", "groundtruth_head_pose", "groundtruth_contacts", "groundtruth_com",
    "groundtruth_joint_states",
)

#: Role -> the contract's default topic (:data:`cobra_twin.contract.TOPICS`).
DEFAULT_TOPICS: Mapping[str, str] = MappingProxyType({r: TOPICS[r].topic for r in ROLES})

# image_transport may carry an image role in its compressed form
_ALSO_ACCEPTED: Mapping[str, frozenset[str]] = MappingProxyType({
    "left_image": frozenset({COMPRESSED_IMAGE}),
    "right_image": frozenset({COMPRESSED_IMAGE}),
})

#: Role -> the message types that can carry it: the contract's type, plus the compressed
#: image for the two image roles.
ROLE_TYPES: Mapping[str, frozenset[str]] = MappingProxyType({
    r: frozenset({TOPICS[r].msgtype}) | _ALSO_ACCEPTED.get(r, frozenset()) for r in ROLES
})

_IMAGE_ROLES = frozenset({"left_image", "right_image"})

# Roles that share a type with another role cannot be guessed from the type alone; nor
# can the robot description and the COM truth, whose generic types (String, PointStamped)
# any log may carry for something else.
_NO_TYPE_FALLBACK = frozenset({
    "left_image", "right_image", "left_camera_info", "right_camera_info", "joint_commands",
    "mocap", "groundtruth_head_pose", "tf_static", "tf", "robot_description",
    "groundtruth_com", "groundtruth_joint_states",
})


@dataclass(frozen=True)
class TopicMap:
    """Role -> topic. ``explicit`` roles came from the user and are never substituted."""

    topics: Mapping[str, str] = field(default_factory=lambda: dict(DEFAULT_TOPICS))
    explicit: frozenset[str] = frozenset()

    @classmethod
    def default(cls) -> TopicMap:
        """The field-log contract's default topics."""
        return cls(dict(DEFAULT_TOPICS), frozenset())

    @classmethod
    def from_dict(cls, mapping: Mapping[str, str]) -> TopicMap:
        """Defaults overridden by ``mapping`` (role -> topic); unknown roles are an error."""
        bad = sorted(set(mapping) - set(ROLES))
        if bad:
            raise ConfigError(f"topic map: unknown role(s) {bad}; known roles: {', '.join(ROLES)}")
        topics = dict(DEFAULT_TOPICS)
        for role, topic in mapping.items():
            if not isinstance(topic, str) or not topic:
                raise ConfigError(f"topic map: role {role!r} needs a topic name, got {topic!r}")
            topics[role] = topic
        return cls(topics, frozenset(mapping))

    @classmethod
    def from_yaml(cls, path: str | Path) -> TopicMap:
        """Read ``role: topic`` pairs (optionally under a top-level ``topics:`` key)."""
        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as err:
            raise ConfigError(f"topic map {path}: cannot read ({err})") from err
        if isinstance(data, dict) and isinstance(data.get("topics"), dict):
            data = data["topics"]
        if not isinstance(data, dict):
            raise ConfigError(f"topic map {path}: expected a mapping of role: topic")
        return cls.from_dict({str(k): v for k, v in data.items()})

    def resolve(self, topic_types: Mapping[str, str],
                required: tuple[str, ...] = ()) -> tuple[dict[str, str], list[str]]:
        """Roles present in a log (role -> topic) and notes on substitutions.

        ``topic_types``: topic -> normalised message type of every topic in the log.
        A role whose default topic is absent while several topics carry its type is left
        unassigned with a note listing them, unless it is in ``required``.

        Raises
        ------
        AmbiguousTopicError
            A required role's topic is absent and several topics carry its type.
        ConfigError
            The topic map names a topic of the wrong type for a role.
        """
        roles: dict[str, str] = {}
        notes: list[str] = []
        taken: set[str] = set()
        for role in ROLES:
            topic = self.topics.get(role, "")
            # image_transport's compressed form of an image topic serves the same role
            alts = [topic, f"{topic}{COMPRESSED_SUFFIX}"] if role in _IMAGE_ROLES else [topic]
            found = next((t for t in alts if t in topic_types), None)
            if found is not None and role in self.explicit and topic_types[found] not in ROLE_TYPES[role]:
                raise ConfigError(
                    f"topic map: role {role} is mapped to {found}, a {topic_types[found]}; {role} needs "
                    f"{' or '.join(sorted(ROLE_TYPES[role]))} (fix the topic map's '{role}:' line)")
            if found is not None:
                roles[role] = found
                taken.add(found)
                if found != topic:
                    notes.append(f"role {role}: using {found} (compressed form of {topic})")
        for role in ROLES:
            if role in roles or role in self.explicit or role in _NO_TYPE_FALLBACK:
                continue
            want = ROLE_TYPES[role]
            # a sensor role never falls back on a ground-truth topic (DESIGN.md: only
            # evaluation code reads /groundtruth/*)
            truth_ok = role.startswith("groundtruth_")
            cands = sorted(t for t, ty in topic_types.items() if ty in want and t not in taken
                           and (truth_ok or not t.startswith(GROUNDTRUTH_PREFIX)))
            if len(cands) == 1:
                roles[role] = cands[0]
                taken.add(cands[0])
                notes.append(
                    f"role {role}: default topic {self.topics.get(role)} absent; "
                    f"using {cands[0]}, the only {'/'.join(sorted(want))} topic"
                )
            elif len(cands) > 1:
                msg = (f"role {role}: default topic {self.topics.get(role)} absent and "
                       f"{len(cands)} topics carry {'/'.join(sorted(want))}: {', '.join(cands)}; "
                       f"name one in a topic map (--topic-map, '{role}: <topic>')")
                if role in required:
                    raise AmbiguousTopicError(msg)
                notes.append(msg)
        return roles, notes
