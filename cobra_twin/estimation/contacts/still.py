"""The still start: a straight robot at rest has every link down.

A field trial begins with the robot lying still before the gait starts. Its joints then
hold their angles within the encoder's noise; the detector finds that span from the joint
angles alone (no commands, no truth) and, where the robot lies straight, holds every link
in contact through it, so that each link's first lift-off is the one the gait makes.

The span ends at the first sample where any joint leaves its resting angle by more than
``k_sigma`` times the angles' own white-noise level (MAD of first differences over the
first ``probe_s``), or by ``min_move_rad`` when the encoders are quieter than that.

The encoders read the servo shafts, and a shaft turns through its gear play before the link
behind it moves: the links stay down after the span ends until some joint has left its
resting angle by ``play_fraction`` of the play the robot description gives (``hold_s``;
the span's end where the play is zero). ``play_fraction`` 1 is the leave-out study's
choice on its training members (``rigid_nominal``: first lift-off -50 ms at 0, +20 ms at
1, +200 ms at 1.5; ``sand_nominal`` the same at 0 to 1.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: share of the gear play a shaft turns before the links move (see module doc)
PLAY_FRACTION = 1.0


@dataclass(frozen=True)
class StillStart:
    """A still start found in a trial: ``end_s`` (s, on the motion's clock; 0 = none),
    ``straight`` (every joint within ``straight_rad`` of 0), the threshold used (rad), and
    ``hold_s`` (s): until when the links stay down (see module doc; ``end_s`` without play)."""

    end_s: float
    straight: bool
    threshold_rad: float
    hold_s: float = 0.0

    @property
    def found(self) -> bool:
        return self.end_s > 0.0


def find_still_start(t_s: FloatArray, q_rad: FloatArray, probe_s: float = 0.5, k_sigma: float = 8.0,
                     min_move_rad: float = math.radians(0.5), straight_rad: float = math.radians(5.0),
                     min_still_s: float = 0.5, play_rad: float | None = None,
                     play_fraction: float = PLAY_FRACTION) -> StillStart:
    """The still start of joint angles ``q_rad`` (N, J) at ``t_s`` (N,) (see module doc);
    ``play_rad``: the servos' gear play (rad; None or 0: none).

    Returns ``end_s`` 0 when the log does not begin still for at least ``min_still_s``.
    """
    probe = t_s - t_s[0] <= probe_s
    if probe.sum() < 5:
        return StillStart(0.0, False, float("nan"))
    rest = np.median(q_rad[probe], axis=0)
    sigma = 1.4826 * np.median(np.abs(np.diff(q_rad[probe], axis=0)), axis=0) / math.sqrt(2.0)
    thr = np.maximum(k_sigma * sigma, min_move_rad)
    moved = np.flatnonzero((np.abs(q_rad - rest) > thr).any(axis=1))
    end = float(t_s[moved[0]]) if moved.size else float(t_s[-1])
    if end - t_s[0] < min_still_s:
        return StillStart(0.0, False, float(thr.max()))
    hold = play_taken_up_s(t_s, q_rad, rest, thr, end, play_fraction * (play_rad or 0.0))
    return StillStart(end, bool(np.all(np.abs(rest) <= straight_rad)), float(thr.max()), hold)


def play_taken_up_s(t_s: FloatArray, q_rad: FloatArray, rest_rad: FloatArray, threshold_rad: FloatArray,
                    end_s: float, play_rad: float) -> float:
    """First time (s) from ``end_s`` at which a joint of ``q_rad`` (N, J) has left its resting
    angle ``rest_rad`` (J,) by more than ``play_rad`` (and by more than ``threshold_rad`` (J,));
    ``end_s`` if none does, or without play."""
    if not play_rad > 0:
        return end_s
    after = t_s >= end_s
    moved = np.flatnonzero(after & (np.abs(q_rad - rest_rad) > np.maximum(threshold_rad, play_rad)).any(axis=1))
    return float(t_s[moved[0]]) if moved.size else end_s
