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

Through that take-up the links do not move, but a torque-sign model of the play (the link half
the play behind the shaft on the side the torque pushes, ``inputs.backlash_corrected``) moves
them with the shafts, the torques being small: on the stand-in family the kinematic gap then
rises by 1-2 cm on links that are still down and falls again as they lift, and on sand, where
the gap's mid-point is centimetres, the decoder held stance 0.1-0.3 s past the gait's first
lift-offs. From a straight still start the detector's force fit reads the link angles of the
play operator instead (:func:`play_operator_angles`, :func:`play_operator`: the links lie
straight until their shafts meet them), handed back to the torque-sign model after the hold.

A third model of the play over the whole gait was a study option and is removed: the load-gated
play operator (the operator while ``|tau|`` is at most a gate, the link on the loaded side
``q_shaft - (b / 2) sign(tau)`` once ``|tau|`` passes it; the detector's ``play_gate_take_ups``,
the study's gates None / 1 / 2 take-ups of ``inputs.TAKE_UP_NM``, each with its own force fits).
Its link angles were the nearest to the family's true ones (0.0-0.5 deg RMS below the torque-sign
model's 2.1-2.8 deg with 6-9 deg of play; this operator over the whole gait the furthest, 3.4-5.2),
but held out (branch playop from main d7a3225, leave-one-out) 9 of the 11 folds kept the
torque-sign model on their training members; the ``ripples`` and ``sand_firm_light`` folds chose
1 take-up (training hold objective 2.093 -> 2.119, 2.092 -> 2.233) and held out both fell:
``ripples`` state F1 at 2 % / onset F1 within 5 % of the period / lift-off F1 / duty error
.888/.64/.69/.023 -> .867/.50/.63/.010, ``sand_firm_light`` .949/.67/.62/.016 -> .774/.09/.04/.351
(first lift-off +60 -> +1360 ms). Targets met, of 11 (without -> with): state F1 at 1 / 2 / 5 %
11 / 11 / 10 -> 10 / 10 / 9, onset 0 -> 0, duty 8 -> 7, first lift-off 9 -> 8, beats the baseline
7 -> 7; mean held-out hold objective rigid 1.998 -> 1.966, sand 1.884 -> 1.297. The shipped
detector with the gate on (1 / 2 take-ups) was worse than without: mean hold objective rigid
1.909 -> 1.875 / 1.766, sand 2.028 -> 1.677 / 1.957; targets met 1 onset, 7 duty, 10 first
lift-off -> 0 / 1, 6 / 6, 7 / 9. The contact constraint's play fit (``play_fit``, shipped with
``play_fit_guard``) supersedes it. Removed in f29548c; reproduce with ``git checkout 6568676``
and ``benchmarks/contact_accuracy.py --leave-out --play-gate``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ContactError

FloatArray = NDArray[np.float64]

#: share of the gear play a shaft turns before the links move (see module doc)
PLAY_FRACTION = 1.0
#: periods of the gait over which the link angles of the play taken up (the play operator,
#: :func:`play_operator_angles`) hand over to the torque-sign model after the hold (see there).
#: The leave-out study chooses it per fold on the training members (``score_family.HAND_OVERS``:
#: None, 1/4, 1/3, 1/2, 1): the rigid folds chose None (no operator) 4 times and 1/4 twice, the
#: sand folds 1/4 three times, 1/2 and 1 once each; on all members rigid ground chose None and
#: sand 1/4. One constant serves both grounds, so it is 1/4: the choice of 5 of the 11 folds and
#: of all the sand members (no fold chose 1/3, first picked on every member's figures). Shipped
#: with None the detector misses the first lift-off on ``ripples`` (+130 ms; +80 at 1/4);
#: ``benchmarks/contact_accuracy.py --leave-out --shipped-blend-periods none`` scores that.
PLAY_BLEND_PERIODS = 0.25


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


def play_operator(q_shaft_rad: FloatArray, play_rad: float, link0_rad: FloatArray | None = None) -> FloatArray:
    """Link angles (N, J) rad of the play (backlash) operator from shaft angles ``q_shaft_rad`` (N, J).

    ``link = clip(link_prev, q_shaft - b/2, q_shaft + b/2)`` with ``b`` = ``play_rad``, from
    ``link0_rad`` (J,) (None: the first shaft angles, the play centred): the link stays where
    it lies until its shaft meets it from one side and then is dragged; exact for a link that
    does not move unless driven (no load, no inertia), as at a straight still start.
    """
    if q_shaft_rad.ndim != 2:
        raise ContactError(f"shaft angles have shape {q_shaft_rad.shape}; give (N, J)")
    if not 0 <= play_rad < np.radians(20.0):
        raise ContactError(f"play {np.degrees(play_rad):.1f} deg is outside [0, 20) deg")
    half = 0.5 * play_rad
    link = (q_shaft_rad[0] if link0_rad is None else np.asarray(link0_rad, float)).copy()
    out = np.empty_like(q_shaft_rad)
    lo, hi = q_shaft_rad - half, q_shaft_rad + half
    for i in range(len(q_shaft_rad)):
        link = np.minimum(np.maximum(link, lo[i]), hi[i])
        out[i] = link
    return out


def play_operator_angles(t_s: FloatArray, q_shaft_rad: FloatArray, q_loaded_rad: FloatArray, still: StillStart,
                         play_rad: float, blend_s: float) -> FloatArray:
    """Link angles (N, J) rad through a straight still start's gear play taken up.

    A straight robot at rest lies with its links straight (0 rad) whatever its shafts read
    inside the play. From there each link stays where it lies until its shaft, turning, meets
    it from one side of the play, and then follows the shaft half the play (``play_rad`` / 2)
    behind (the play, or backlash, operator: ``link = clip(link, shaft - b/2, shaft + b/2)``).
    This is exact while the shaft drives the link, up to the shaft's first reversal; after
    that the load decides on which side of the play the link sits, which ``q_loaded_rad``
    (N, J) (the torque-sign model of ``inputs.backlash_corrected``) follows. The operator's
    angles are used through ``still.hold_s``, then blended linearly into ``q_loaded_rad``
    over ``blend_s`` s. ``q_loaded_rad`` unchanged without a found, straight still start or play.

    Measured against the family's true link angles (``score_family.true_link_angles``; 3 s
    from the still start's end, the members with play): in the play take-up (still end to
    hold) the operator's RMS error is 0.6-0.8 deg against 1.7-2.7 deg for the torque-sign
    model (1.6 against 2.0 on the ripples); over the 3 s the error is least for blends of
    1.0-2.0 s on gait 1 (0.3 Hz), 1.0 s on gait 2, and flat where the play is 1-1.5 deg. The
    detector blends over :data:`PLAY_BLEND_PERIODS` of the trial's own period.
    """
    if not (still.found and still.straight and play_rad > 0):
        return q_loaded_rad
    stop = int(np.searchsorted(t_s, still.hold_s + max(blend_s, 0.0), side="right"))
    driven = play_operator(q_shaft_rad[:stop], play_rad, np.zeros(q_shaft_rad.shape[1]))
    w = hand_over_share(t_s[:stop], still, blend_s)[:, None]
    out = q_loaded_rad.copy()
    out[:stop] = (1.0 - w) * driven + w * q_loaded_rad[:stop]
    return out


def hand_over_share(t_s: FloatArray, still: StillStart, blend_s: float) -> FloatArray:
    """The share (N,) of ``q_loaded_rad`` (the torque-sign model) in :func:`play_operator_angles`
    at ``t_s`` (N,) s: 0 through ``still.hold_s``, rising linearly to 1 over ``blend_s`` s (at
    once where ``blend_s`` is 0); the play operator's share is the rest."""
    w: FloatArray = np.clip((t_s - still.hold_s) / blend_s, 0.0, 1.0) if blend_s > 0 \
        else (t_s > still.hold_s).astype(float)
    return w
