"""The Trial: one log, read once, as tables with int64 ns stamps and unit-suffixed columns."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from numpy.typing import DTypeLike, NDArray

from cobra_twin.errors import IngestError, MissingRoleError
from cobra_twin.ingest.aside import AsideTable, can_set_aside, stack_columns
from cobra_twin.ingest.calibration import Calibration
from cobra_twin.ingest.images import ImageIndex
from cobra_twin.ingest.validate import ValidationReport

#: the name every ground-truth role starts with (:data:`cobra_twin.ingest.topic_map.ROLES`)
TRUTH_ROLE_PREFIX = "groundtruth_"

_Q = re.compile(r"^q_(\d\d)_rad$")
_I = re.compile(r"^i_(\d\d)_a$")
#: the roles whose :meth:`Trial.table` renames or adds columns (not read by :meth:`Trial.stacked`)
_RENAMED_ROLES = frozenset({"joint_commands", "joint_states", "groundtruth_joint_states"})


class TopicInfo(NamedTuple):
    """One topic of the log: type, readable message count, first/last log time (ns).

    Log (receive) times, not header stamps: static transforms are stamped 0 and
    simulated logs stamp with sim time, so only log times compare across topics.
    """

    msgtype: str
    # the field shadows tuple.count (mypy: incompatible override); renaming it would break callers
    count: int  # type: ignore[assignment]
    t_first_ns: int | None
    t_last_ns: int | None


@dataclass(frozen=True)
class Trial:
    """One trial log as read by :func:`cobra_twin.ingest.open_trial`.

    Attributes
    ----------
    source : str
        Path of the file or folder read.
    format : str
        'mcap' | 'ros2' | 'ros1' | 'euroc'.
    metadata : Mapping[str, str]
        The ``cobra_trial`` record (or sidecar ``trial.yaml``); empty when there is none.
    topics : Mapping[str, TopicInfo]
    roles : Mapping[str, str]
        Role -> topic actually used.
    calibration : Calibration | None
    report : ValidationReport
    images : ImageIndex | None
    """

    source: str
    format: str
    metadata: Mapping[str, str]
    topics: Mapping[str, TopicInfo]
    roles: Mapping[str, str]
    calibration: Calibration | None
    report: ValidationReport
    images: ImageIndex | None
    _tables: dict[str, pd.DataFrame] = field(repr=False, default_factory=dict)
    _torque: Any = field(repr=False, default=None)
    # joint torques through the servo model, computed once per Trial (every stage asks for them)
    _derived: dict[str, pd.DataFrame] = field(repr=False, default_factory=dict, compare=False)
    # texts read from the log on demand (the robot description)
    _text: dict[str, str | None] = field(repr=False, default_factory=dict, compare=False)
    # tables set aside in temporary files until their next reader (see set_aside), by topic
    _aside: dict[str, AsideTable] = field(repr=False, default_factory=dict, compare=False)

    def topic_table(self, topic: str) -> pd.DataFrame:
        """Table of any topic of a supported type (a copy: the caller may change it; pandas'
        copy-on-write copies a column only when someone writes to it).

        Raises
        ------
        IngestError
            The topic is absent or its type has no table form.
        """
        self._take_back(topic)
        if topic not in self._tables:
            if topic in self.topics:
                raise IngestError(
                    f"topic {topic} ({self.topics[topic].msgtype}) has no table: type not "
                    f"supported or no message decoded"
                )
            raise IngestError(f"topic {topic} is not in {self.source}")
        return self._tables[topic].copy(deep=False)

    def table(self, role: str) -> pd.DataFrame:
        """Table of a role (see COMMON.md for columns).

        ``joint_commands`` columns are renamed ``qcmd_XX_rad``; ``joint_states`` gains
        ``tau_XX_nm`` through the servo model when it is available; the servo truth
        ``groundtruth_joint_states`` has its effort (a torque there) as ``tau_XX_nm``.

        Raises
        ------
        MissingRoleError
            No readable topic serves ``role``.
        """
        topic = self.roles.get(role)
        if topic is not None:
            self._take_back(topic)
        if topic is None or topic not in self._tables:
            why = "no topic serves it" if topic is None else f"topic {topic} has no readable data"
            raise MissingRoleError(f"role {role}: {why} in {self.source}")
        df = self._tables[topic].copy(deep=False)  # copy-on-write: the trial's table stays as read
        if role == "joint_commands":
            df = df.rename(columns={c: f"qcmd_{m.group(1)}_rad"
                                    for c in df.columns if (m := _Q.match(c))})
            return df.drop(columns=[c for c in df.columns if c.startswith(("dq_", "i_"))])
        if role == "groundtruth_joint_states":
            # the servo truth carries torque (N m) in JointState.effort, where a bus log has current
            return df.rename(columns={c: f"tau_{m.group(1)}_nm" for c in df.columns if (m := _I.match(c))})
        if role == "joint_states" and self._torque is not None:
            if role not in self._derived:  # only the torque columns: the rest is the table's
                full = self._torque(df, self._battery_voltage(df))
                self._derived[role] = full[[c for c in full.columns if c not in df.columns]]
                del full
            return pd.concat([df, self._derived[role]], axis=1)
        return df

    def without(self, roles: tuple[str, ...]) -> Trial:
        """This trial without the tables of ``roles``, to let a reader's memory go for data no
        later stage reads; its roles, topics and validation report are unchanged (what the
        log holds), but :meth:`table` of a dropped role raises :class:`MissingRoleError`."""
        drop = {self.roles[r] for r in roles if r in self.roles}
        if not drop & (set(self._tables) | set(self._aside)):
            return self
        # (a table set aside is shared with this trial: the one of them that reads it back has it)
        return replace(self, _tables={t: df for t, df in self._tables.items() if t not in drop},
                       _aside={t: a for t, a in self._aside.items() if t not in drop})

    @property
    def truth_roles(self) -> tuple[str, ...]:
        """The roles of this trial that carry ground truth (``groundtruth_*``: evaluation only)."""
        return tuple(r for r in self.roles if r.startswith(TRUTH_ROLE_PREFIX))

    def let_go(self, roles: tuple[str, ...]) -> None:
        """Drop the tables of ``roles`` from this trial itself, for its one owner (the analysis)
        once no later reader of it wants them: unlike :meth:`without`, every holder of this
        trial loses them (:meth:`table` of them then raises :class:`MissingRoleError`), and
        their memory goes as soon as the owner's own references to them do."""
        for role in roles:
            topic = self.roles.get(role)
            if topic is not None:
                self._tables.pop(topic, None)
                self._derived.pop(role, None)
                aside = self._aside.pop(topic, None)
                if aside is not None:
                    aside.close()

    def set_aside(self, roles: tuple[str, ...]) -> None:
        """Move the tables of ``roles`` out of memory into temporary files until :meth:`table`
        next asks for them (they are then read back, the same tables bit for bit, and kept
        again), for the trial's one owner whose next stages do not read them; a table that
        cannot be set aside exactly (:func:`~cobra_twin.ingest.aside.can_set_aside`) stays."""
        for role in roles:
            topic = self.roles.get(role)
            if topic is None or topic not in self._tables or not can_set_aside(self._tables[topic]):
                continue
            self._aside[topic] = AsideTable(self._tables.pop(topic))
            self._derived.pop(role, None)

    def column_names(self, role: str) -> tuple[str, ...]:
        """The columns of :meth:`table` of a role without reading a set-aside table back (only
        for roles :meth:`table` renames nothing of: not ``joint_commands``, ``joint_states`` or
        ``groundtruth_joint_states``).

        Raises
        ------
        MissingRoleError
            No readable topic serves ``role``.
        """
        topic = self._plain_topic(role)
        aside = self._aside.get(topic)
        return aside.columns if aside is not None else tuple(str(c) for c in self._tables[topic].columns)

    def stacked(self, role: str, names: Sequence[str], dtype: DTypeLike,
                rows: tuple[int, int] | None = None) -> NDArray[np.generic]:
        """The columns ``names`` of a role's table as one (N, K) array of ``dtype``, the values
        and the layout (Fortran order) of ``table(role)[names].to_numpy(dtype)``; a table set
        aside stays aside (its columns are read from its file one at a time), so no table or
        copy of it is held beside the array (see :meth:`column_names` for the roles).
        ``rows`` ``(a, b)``: only those rows (``[a:b]`` of the whole array).

        Raises
        ------
        MissingRoleError
            No readable topic serves ``role``.
        KeyError
            A name is not a column of the role's table.
        """
        topic = self._plain_topic(role)
        aside = self._aside.get(topic)
        if aside is not None:
            return aside.stacked(names, dtype, rows)
        df = self._tables[topic]
        part = slice(None) if rows is None else slice(*rows)
        return stack_columns(lambda name: df[name].to_numpy()[part], names, dtype)

    def _plain_topic(self, role: str) -> str:
        if role in _RENAMED_ROLES:
            raise IngestError(f"role {role}: its table() renames or adds columns, so its columns "
                              "cannot be read as they are stored; read it with table()")
        topic = self.roles.get(role)
        if topic is None or (topic not in self._tables and topic not in self._aside):
            why = "no topic serves it" if topic is None else f"topic {topic} has no readable data"
            raise MissingRoleError(f"role {role}: {why} in {self.source}")
        return topic

    def _take_back(self, topic: str) -> None:
        aside = self._aside.pop(topic, None)
        if aside is not None:
            self._tables[topic] = aside.take_back()

    def samples(self, role: str) -> pd.DataFrame:
        """:meth:`table` in time order, duplicate stamps dropped (the first kept): what a stage
        that interpolates or integrates over a role needs.

        Raises
        ------
        MissingRoleError
            No readable topic serves ``role``.
        """
        df = self.table(role)
        t = df["t_ns"].to_numpy()
        if len(t) < 2 or bool(np.all(t[1:] > t[:-1])):  # already in order, no stamp twice
            return df
        return df.sort_values("t_ns", kind="stable").drop_duplicates("t_ns")

    def robot_description(self) -> str | None:
        """The URDF on the ``robot_description`` role's topic (read once, on first call), or
        None when the log has none (see :mod:`cobra_twin.ingest.robot_description`)."""
        from cobra_twin.ingest.robot_description import ROLE, read_description

        if ROLE not in self._text:
            topic = self.roles.get(ROLE)
            self._text[ROLE] = None if topic is None else read_description(self.source, topic)
        return self._text[ROLE]

    def _battery_voltage(self, joints: pd.DataFrame) -> np.ndarray | None:
        topic = self.roles.get("battery")
        if topic is None or topic not in self._tables or not len(self._tables[topic]):
            return None
        bat = self._tables[topic].sort_values("t_ns")
        volts: np.ndarray = np.interp(joints["t_ns"].to_numpy(np.float64), bat["t_ns"].to_numpy(np.float64),
                                      bat["voltage_v"].to_numpy(np.float64))
        return volts
