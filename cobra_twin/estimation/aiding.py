"""Where an estimate is aided: the poses that some position or velocity measurement bounds.

An IMU-driven filter runs on past its last aiding measurement (a camera that stopped, a log
whose IMU outlives every other sensor) and through long gaps between them; what it outputs
there is dead reckoning, whose error grows with the cube of the time. This module finds
those stretches from the filter's own accepted updates, so that the output can stop at the
last aiding measurement or mark them, with a note that says from when.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

F64 = NDArray[np.float64]
Span = tuple[float, float]

#: Filter updates that bound the drift of position (an orientation does not).
AIDING_KINDS = ("abs_pose", "body_velocity", "contact_kinematics", "relative_pose")


@dataclass(frozen=True)
class Aiding:
    """Aided poses of one estimate.

    Attributes
    ----------
    aided : (N,) bool, per output pose: some aiding measurement bounds it.
    unaided : stretches of dead reckoning (t_start_s, t_end_s), on the output's clock; the last
        one runs to the end of the output when the aiding stopped before the IMU did.
    last_aiding_s : stamp of the last aiding measurement (None: there was none).
    last_kind : its kind (``relative_pose`` for VO, ``body_velocity`` for odometry, ...).
    """

    aided: NDArray[np.bool_]
    unaided: tuple[Span, ...]
    last_aiding_s: float | None
    last_kind: str | None

    @property
    def any_aided(self) -> bool:
        return bool(self.aided.any())


def aiding_spans(updates: pd.DataFrame, relative_from: dict[float, float]) -> list[Span]:
    """Accepted aiding updates as spans: an instant for most, ``[t_from, t]`` for a relative pose.

    ``updates``: the filter's table (``t_s``, ``kind``, ``accepted``); ``relative_from`` maps a
    relative measurement's stamp to its ``t_from_s``.
    """
    ok = updates[updates["accepted"].astype(bool) & updates["kind"].isin(AIDING_KINDS)]
    out: list[Span] = []
    for t, kind in zip(ok["t_s"].to_numpy(np.float64), ok["kind"], strict=True):
        t0 = relative_from.get(float(t), float(t)) if kind == "relative_pose" else float(t)
        out.append((min(t0, float(t)), float(t)))
    return out


def find_unaided(t_s: F64, spans: Iterable[Span], max_unaided_s: float) -> list[Span]:
    """Stretches of ``[t_s[0], t_s[-1]]`` that no span comes within ``max_unaided_s`` of.

    A gap between aiding spans longer than ``max_unaided_s`` is dead reckoning from its start
    to its end; so are the head before the first span and the tail after the last one, when
    longer than the bound.
    """
    if len(t_s) == 0:
        return []
    start, end = float(t_s[0]), float(t_s[-1])
    out: list[Span] = []
    cursor = start
    for a, b in sorted(spans):
        if a - cursor > max_unaided_s:
            out.append((cursor, a))
        cursor = max(cursor, b)
    if end - cursor > max_unaided_s:
        out.append((cursor, end))
    return out


def assess_aiding(t_s: F64, updates: pd.DataFrame, relative_from: dict[float, float],
                  max_unaided_s: float) -> Aiding:
    """The :class:`Aiding` of filter output stamped ``t_s`` (s, the filter's clock)."""
    spans = aiding_spans(updates, relative_from)
    unaided = find_unaided(t_s, spans, max_unaided_s)
    aided = np.ones(len(t_s), dtype=bool)
    end = float(t_s[-1]) if len(t_s) else 0.0
    for a, b in unaided:
        # the pose at a measurement's stamp is aided (updated there); the first pose is not
        # aided by anything, it is the initial condition
        lo = t_s >= a if a <= t_s[0] else t_s > a
        hi = t_s <= b if b >= end else t_s < b
        aided &= ~(lo & hi)
    ok = updates[updates["accepted"].astype(bool) & updates["kind"].isin(AIDING_KINDS)]
    if not len(ok):
        return Aiding(aided, tuple(unaided), None, None)
    i = int(np.argmax(ok["t_s"].to_numpy(np.float64)))
    return Aiding(aided, tuple(unaided), float(ok["t_s"].iloc[i]), str(ok["kind"].iloc[i]))


_SENSOR_OF_KIND = {"relative_pose": "VO", "body_velocity": "odometry", "contact_kinematics": "contacts",
                   "abs_pose": "mocap"}


def aiding_notes(a: Aiding, t_end_s: float, t0_s: float = 0.0) -> list[str]:
    """What a reader needs to know: where the output is dead reckoning, from when (s since ``t0_s``)."""
    if a.last_aiding_s is None:
        return ["no aiding measurement was accepted: every pose is IMU dead reckoning"]
    out = []
    for s0, s1 in a.unaided:
        if s1 >= t_end_s and s0 >= a.last_aiding_s:
            out.append(f"dead reckoning from t={s0 - t0_s:.2f} s to the end (t={t_end_s - t0_s:.2f} s, "
                       f"{t_end_s - s0:.1f} s): the last aiding measurement "
                       f"({_SENSOR_OF_KIND.get(a.last_kind or '', a.last_kind)}) was at t={s0 - t0_s:.2f} s")
        else:
            out.append(f"dead reckoning for {s1 - s0:.2f} s from t={s0 - t0_s:.2f} s (no aiding measurement)")
    return out
