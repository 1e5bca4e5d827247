"""Which link-samples a sand estimate gets wrong, measured with the truth (evaluation only).

Issue 12's worst held-out member, ``sand_soft_round`` (round shells on the softest sand of the
family, zeta 0.15), diagnosed with the truth: per link-sample after the still start, the true
normal force, the force fit's force, the kinematic gap, the true link's lowest shell point
against the undisturbed sand surface (z = 0 in the twin's sand, ``cobra_twin.sim.sand``; from
the true head pose and the true link angles) and the decoder's state, split by agreement with
the truth at 2 % of the weight (:func:`breakdown`). Reproduce with
``benchmarks/sand_light_touch.py sand_soft_round --choice /work/wt/leave_out_s9.json --mids 30 35 40
45 50 55 60 70 --ridges 20 30 --free`` (the member's held-out fold's constants, from the default
study's JSON; main 4ce7ab7); the other members' figures below by the same command with their names.

Findings (held-out fold constants: fixed mid-point 30 mm, since the stance depth search
finds no depth on this member; gap scale 9 mm, switch cost 20; play fit 10 mm):

- The duty error (0.144) is a DEFICIT of stance, not links held down through swings: the
  estimate counts 0.595 of the gait's link-samples in stance against 0.769 true at 2 %
  (0.80 at 1 %, 0.63 at 5 %). Of the 11424 link-samples scored (from 0.2 s after the still
  start), 2070 are true stance the estimate calls swing and only 78 the reverse.
- The missed stance is LIGHT TOUCH of a link on the sand surface while the weight sinks a few
  others deep: true force 3.3 / 4.3 / 6.0 % of the weight (quartiles), the true lowest point
  2.9 / 5.4 / 9.3 mm below the undisturbed surface, while the correctly found stance links
  are sunk 17 / 24 / 30 mm (true force 9.7 / 12.9 / 15.5 %). Their kinematic gap (height above the
  plane of the deepest links) is 28 / 32 / 37 mm, at and above the fixed 30 mm mid-point,
  and the force fit gives them 0.01 / 0.23 / 0.78 % of the weight: the fit's gap ridge
  (``IsolationConfig.gap_scale_m``, tenfold at 10 mm, 80-fold at 30 mm) holds their force
  down, so force and gap both say swing. The correct swings (true force 0 / 0 / 0.2 %) sit at
  a gap of 40 / 44 / 49 mm, 2-12 mm above the surface.
- The onset misses ("merged", "missed") are the same light touch, not links held down: of
  the 21 true swings under 0.5 s after the still start (:func:`short_swings`) the estimate
  holds 4 down (0.05-0.16 s long); it is in swing over the other 17, and for 14 of them in
  swing through the whole true (light-touch) stance before or after, so the swing and that
  stance merge into one estimated swing and the stance's onset is missed.
- Not the scoring threshold: against the 5 % truth the same estimate has duty error 0.030 and
  state F1 0.948; the member's stance between 2 % and 5 % of the weight is exactly this light
  touch, and 1 % vs 2 % differ by 0.03 of duty. The late onsets (+150..+960 ms per link) are
  the same light touch at the start of each stance: the truth's onset at 2 % is where the
  link meets the surface, 20-30 mm above the deepest links; the estimate switches when the
  gap drops under 30 mm and the fit hands the link load.
- The other sand members (their folds' constants, same command) lose far less light touch,
  because their loaded links sink less: missed stance 376 / 124 / 337 / 602 link-samples
  against 2070 here, the correctly found stance links sunk 11.7 / 1.7 / 11.2 / 8.4 mm
  (median) against 24.2 mm, estimated duty 0.638 / 0.560 / 0.597 / 0.494 against 0.631 /
  0.519 / 0.594 / 0.537 true (``sand_nominal``, ``sand_firm_light``, ``sand_g2_play``,
  ``sand_heavy``). The true heights carry an offset of a few mm (the twin's contact margin:
  ``sand_firm_light``'s missed stance reads +1.7 / +2.8 / +3.6 mm while carrying 5-10 %).
  The kinematic gap's distribution over the gait is nearly the same on every sand member
  (median 13-24 mm, 90th percentile 44-60 mm): it is set by the gait, not the sand, so it
  cannot tell the sinkage; the stance depth search (``depth``) reads it from the prior-free
  force fit on the other four members (24-58 mm) and not on this one.

Remedies measured on the member's fold force fit (truth only in scoring; figures at 2 %:
state F1 / onset F1 within 5 % of the period / duty error / first lift-off; HELD-OUT figures
of ``sand_soft_round``, looked at while diagnosing):

- fixed mid-point 30 / 35 / 40 / 45 / 50 mm: .894/.23/.144/+0, .912/.27/.109/+180,
  .937/.47/.060/+260, .950/.49/.008/+260, .951/.51/.033/+370 ms. The right mid-point for this
  member is about 45 mm, but the still start's first lift-off then goes 260 ms late (target
  100 ms); on the other sand members the best fixed
  mid-point is 20-40 mm, and the depth fraction the study chooses (0.6-0.7 of their found
  depths: 14-41 mm) already tracks it there.
- the force fit's gap ridge lengthened to 20 / 30 mm (the fold's fusion otherwise): here
  .920/.39/.107/+180 and .925/.42/.093/+170 ms (from .894/.23/.144/+0); on the other four sand
  members with their folds' constants the objective (``score_family.objective``) moves
  ``sand_nominal`` 2.379 -> 2.281 / 2.130, ``sand_firm_light`` 2.449 -> 2.362 / 2.258,
  ``sand_g2_play`` 2.479 -> 2.350 / 2.164, ``sand_heavy`` 2.417 -> 2.596 / 2.543: a fold
  without ``sand_soft_round`` would choose the shipped 10 mm, so a grid axis for it would
  not reach the held-out member. Not built.

- the depth search's top (the shell's diameter, 100 mm) taken as the depth where the search
  finds none: at the folds' depth fractions (0.6-0.7) that puts the mid-point at 60-70 mm,
  and fixed mid-points 55 / 60 / 70 mm give .916/.22/.137/+670, .903/.12/.174/+3770,
  .894/.00/.191/(no lift-off found) ms: the useful mid-point is narrow (40-50 mm). Not built.
- the force without the gap ridge (the depth search's prior-free fit, ``--free``): it gives the
  missed light touch 0 / 0.4 / 4.4 % of the weight (quartiles) and the true swings
  0 / 0.2 / 2.9 %: the joint torques alone do not place 2-4 N on the right link, so the
  ridge is not all that hides the light touch's force, and a stance read from the prior-free
  force would add about as many false stances as it finds (a diagnostic script, not kept:
  estimate OR prior-free force above 2 % moved state F1 on every 2nd sample .862 -> .873
  here and .944 -> .905, .941 -> .878, .939 -> .875 on ``sand_nominal``,
  ``sand_firm_light``, ``sand_heavy``). Not built.

- the sinkage from the IMU (a diagnostic script, not kept): the world height of the deepest
  links' plane, head height from the IMU's velocity integrated minus the head's height above
  its lowest shell point from the measured joints, band-passed 0.1-3 Hz, varies by 11-68 mm
  (SD) where the truth's varies by 1.4-4.1 mm (correlation 0.28-0.68): the integration and
  the joint angles behind the play swamp it, and the sinkage's variation is small beside its
  mean anyway.

The best fixed mid-point follows the deepest link's true sinkage (median, truth; the IMU check
and these sinkages by ``/work/wt/softround_diag/d8.py``, outside the repo): 45 mm
against 34 mm here, 30 against 20 (``sand_nominal``), 20 against 5 (``sand_firm_light``), 40
against 21 (``sand_g2_play``, gait 2), 20 against 14 (``sand_heavy``): the mid-point must sit
about a sinkage plus 10-20 mm above the deepest links, where the surface is. What would fix it is a per-trial measure of the loaded links' sinkage (the surface's height
above the deepest links) from what the log measures; the kinematic gap's distribution does
not carry it (above), and the force-gap relation was tried (``surface``: the support's
stiffness fitted from the force estimate, not kept) as were the depth search's other criteria
(``depth``, ``score_depth``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.isolate import IsolationConfig, candidate_points
from cobra_twin.estimation.contacts.residual import prepare
from cobra_twin.estimation.contacts.score_family import MemberRun, true_link_angles, truth_table
from cobra_twin.ingest import open_trial

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: the quartiles every class's figures are given at
QUARTILES = (25.0, 50.0, 75.0)
#: the classes of link-samples, (estimate, truth): stance True / swing False
CLASSES = {"missed stance": (False, True), "false stance": (True, False),
           "stance": (True, True), "swing": (False, False)}


class ClassFigures(NamedTuple):
    """One class of link-samples: how many, and the quartiles (:data:`QUARTILES`) of each figure."""

    n: int
    true_force_pct: tuple[float, ...]  # true normal force, % of the weight
    fit_force_pct: tuple[float, ...]  # the force fit's normal force, % of the weight
    gap_mm: tuple[float, ...]  # kinematic gap above the plane under the body, mm
    lowest_mm: tuple[float, ...]  # true lowest shell point, mm above the undisturbed surface


class Breakdown(NamedTuple):
    """The estimate's duty and its truth's, and the figures of each class of :data:`CLASSES`."""

    est_duty: float
    true_duty: float
    classes: dict[str, ClassFigures]


def breakdown(est: BoolArray, truth: BoolArray, true_fn_n: FloatArray, fit_fn_n: FloatArray, gap_m: FloatArray,
              lowest_m: FloatArray, weight_n: float, rows: BoolArray) -> Breakdown:
    """Split a trial's link-samples by estimate and truth and describe each class.

    Parameters
    ----------
    est, truth : (N, L) bool, stance per sample and link (the decoder's; the truth's at a weight fraction).
    true_fn_n, fit_fn_n : (N, L) N, the true and the fitted normal force.
    gap_m : (N, L) m, the kinematic gap; lowest_m : (N, L) m, the true lowest point above the surface.
    weight_n : the robot's weight, N; rows : (N,) bool, the samples scored (after the still start).
    """
    shapes = {a.shape for a in (est, truth, true_fn_n, fit_fn_n, gap_m, lowest_m)}
    if len(shapes) != 1 or rows.shape != est.shape[:1]:
        raise ContactError(f"breakdown: arrays of shapes {sorted(shapes)} and rows {rows.shape}; "
                           "give (N, L) arrays and (N,) rows")
    if not rows.any():
        raise ContactError("breakdown: no sample scored; give rows with at least one True")
    sel = np.broadcast_to(rows[:, None], est.shape)

    def quart(a: FloatArray, m: BoolArray, unit: float) -> tuple[float, ...]:
        return tuple(float(v) for v in np.percentile(a[m] * unit, QUARTILES)) if m.any() else (np.nan,) * 3

    classes = {}
    for name, (e, t) in CLASSES.items():
        m = sel & (est == e) & (truth == t)
        classes[name] = ClassFigures(int(m.sum()), quart(true_fn_n, m, 100.0 / weight_n),
                                     quart(fit_fn_n, m, 100.0 / weight_n), quart(gap_m, m, 1e3), quart(lowest_m, m, 1e3))
    return Breakdown(float(est[rows].mean()), float(truth[rows].mean()), classes)


class ShortSwings(NamedTuple):
    """The truth's short swings and what the estimate does over them (:func:`short_swings`)."""

    n: int  # true swings shorter than the limit, starting in the scored rows
    held_down: int  # of them, those the estimate calls stance over at least half of
    swing_through_stance: int  # of the others, those next to a true stance the estimate calls swing throughout
    held_lengths_s: tuple[float, ...]  # the held-down swings' lengths, s


def short_swings(est: BoolArray, truth: BoolArray, t_s: FloatArray, rows: BoolArray,
                 max_s: float = 0.5) -> ShortSwings:
    """Whether the estimate holds a link down through the truth's short swings or sits in swing
    across them and a neighbouring true stance (both make a "merged" or "missed" onset).

    ``est``, ``truth`` : (N, L) bool stance (the truth cleaned by the scoring rule); ``t_s`` : (N,) s;
    ``rows`` : (N,) bool, the samples a swing may start in; ``max_s`` : the longest swing counted, s.
    """
    n = held = through = 0
    lengths = []
    for j in range(est.shape[1]):
        for a, b in _runs(~truth[:, j]):
            if not rows[a] or b >= len(t_s) or t_s[b] - t_s[a] >= max_s or a == 0:
                continue
            n += 1
            if est[a:b, j].mean() >= 0.5:
                held += 1
                lengths.append(float(t_s[b] - t_s[a]))
                continue
            before = [r for r in _runs(truth[:, j]) if r[1] == a]
            after = [r for r in _runs(truth[:, j]) if r[0] == b]
            if any(not est[p:q, j].any() for p, q in before + after):
                through += 1
    return ShortSwings(n, held, through, tuple(lengths))


def _runs(x: BoolArray) -> list[tuple[int, int]]:
    # the [start, end) index ranges where x is True
    d = np.diff(np.concatenate([[0], x.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def true_lowest_m(run: MemberRun, isolation: IsolationConfig | None = None) -> FloatArray:
    """Each link's lowest shell point (N, L), m above z = 0 (the twin's undisturbed sand surface), at
    the detector's stamps (``run.motion.t_s``, s since the first ``joint_states`` stamp), from the
    log's true head pose and true link angles and the member's body model (its shell)."""
    t_s = run.motion.t_s
    trial = open_trial(run.member.path)
    hp, th = truth_table(trial, "groundtruth_head_pose", "the true heights need one")
    z = np.interp(t_s, th, hp["z_m"].to_numpy())
    idx = np.clip(np.searchsorted(th, t_s), 0, len(th) - 1)
    rot = Rotation.from_quat(hp[["qx", "qy", "qz", "qw"]].to_numpy()[idx]).as_matrix()
    motion = replace(run.motion, q_rad=true_link_angles(trial, t_s, run.model.n_joints), R_world_head=rot)
    pts = candidate_points(run.model, prepare(run.model, motion), isolation or IsolationConfig())
    out: FloatArray = pts[..., 2].min(axis=2) + z[:, None]
    return out


def figures_json(b: Breakdown) -> dict[str, Any]:
    """A :class:`Breakdown` as JSON-able figures."""
    return {"est_duty": b.est_duty, "true_duty": b.true_duty,
            "classes": {k: c._asdict() for k, c in b.classes.items()}}


def breakdown_lines(b: Breakdown) -> list[str]:
    """A :class:`Breakdown` as printable lines (quartiles)."""
    lines = [f"duty: estimate {b.est_duty:.3f}, truth {b.true_duty:.3f}"]
    for name, c in b.classes.items():
        lines.append(f"{name:14s} n {c.n:6d} | true force %W {_q(c.true_force_pct)} | fitted %W {_q(c.fit_force_pct)}"
                     f" | gap mm {_q(c.gap_mm)} | true lowest point mm {_q(c.lowest_mm)}")
    return lines


def _q(v: tuple[float, ...]) -> str:
    return " / ".join(f"{x:.1f}" for x in v)
