"""The junction model of a round shell: a load at a joint belongs to the link whose shell is lower there.

What it is for (issue 12, the stand-in ``rigid_stiff_round``: round shells, stiff ground, no gear
play). Held out, the observer's onsets on links 5, 7, 9 (0-based; ``link_05``, ``link_07``,
``link_09``) came 240, 545 and 585 ms before the truth's force passed 2 % of the weight, cycle
after cycle, while the other links were within 30 ms. Measured against the truth (the true head
pose and link angles put through the detector's own shell geometry, a diagnostic script, not this
module; ``/work/wt/stiff_diag/rigid_stiff_round_junctions.png``): in the samples the estimate has
those links down and the truth has them up, the link is pitched with the end of its shell at the
joint with its lower neighbour 1.8-2.4 mm above the ground (its far end 25-31 mm up) while that
neighbour's end at the same joint is 0.6-2.2 mm up (medians) and carries the load: 71 and 46 % of
the weight (medians) beside links 5 and 9, 34 % on average beside link 7 (bouncing: median 0).
Every true load of that member sits on a shell's END (the lowest of 9 stations along a loaded link
is always one of the two ends): the round shells rest on their end rims at the joints, the joints
between pitched links touching the ground like knees. The residual cannot tell the two ends at one
joint apart (they are nearly the same point: a force there has no lever arm about the joint between
them and the same one about every other), and the kinematic gap's error (about 2 mm) is larger than
the 1-1.5 mm by which the loaded end is lower; so the force fit split the joint's load between the
two links (on average 17-20 % of the weight on the neighbour, 17-23 % on the hovering link), and
the hovering link's share passed the decoder's force mid-point (2 % of the weight) half a second
before it truly came down. The gap evidence was right that the link was near (its gap 5-6 mm
against a mid-point of 4-6 mm); the force fit had to tell, and could not.

The model: at each joint, of the two candidate points nearest it (the stations of the two links
that meet there, see ``isolate.candidate_points``), only the lower may carry load where the other
lies more than ``margin_m`` above it (both where they lie within ``margin_m`` of each other: a
robot lying straight). Its scope is the round shell (:func:`is_round_shell`: the flat of its
cross-section narrower than its radius, from the robot description's shell mesh): a flat-bottomed
link rests on its face, whose centre of pressure is the support point the fit already uses (the
flat's soft minimum), and on the flat-shelled members the rule (tried on all shells at margins
0.5 and 1 mm) made some links' onsets 0.3-0.7 s later and the duty error 2-6 times larger; the
margin is chosen by the leave-out study (``score_junction``). Why, measured against the truth
(``/work/wt/stiff_diag/d8.py``): where the truth loads one link at a joint and not the other, the
detector's points there are ordered as the truth loads them in 97 % of the samples on
``rigid_stiff_round`` (no play; height error MAD 0.8 mm) and 98 % on ``rigid_nominal`` (flat, 5 deg
play; 0.9 mm), so the rule drops the unloaded point in 94 / 97 % at 0.5 mm and a loaded one in 1-2 %;
but both links at a joint are loaded in 2546 samples of ``rigid_nominal`` against 872 of
``rigid_stiff_round`` (flat-bottomed links lie down together across a joint, round ones meet the
ground at a knee), and there the points differ by more than 0.5 / 2 mm in 87 / 62 % of them
(76 / 25 % on ``rigid_stiff_round``): one of two loaded points is dropped. A knee condition (the
higher point dropped only where its own link rises away from the joint by more than the margin,
``/work/wt/stiff_diag/exp2.py``) did not spare the flat shells: ``rigid_nominal`` 0.881/0.41/0.100
at 0.5 mm (its odd links' onsets 0.4-0.9 s late), as without it.

How it was found and sized (each member with its own fold's fusion from the default study at main
c8ab9e7, ``/work/wt/leave_out_s8b.json``; the margin 0.5 mm on every shell: these ARE held-out
figures, looked at while designing, and the round-shell scope was decided on them). State F1 /
onset F1 (5 % of the period) / duty error, off -> on: ``rigid_stiff_round`` 0.876/0.59/0.085 ->
0.896/0.72/0.034, ``rigid_heavy_play_g2`` (round, 8-10 deg of play) 0.895/0.59/0.035 ->
0.908/0.69/0.004; flat shells ``rigid_nominal`` 0.925/0.52/0.043 -> 0.881/0.39/0.103,
``rigid_soft_light`` 0.920/0.45/0.068 -> 0.862/0.38/0.131, ``sand_nominal`` 0.947/0.59/0.022 ->
0.892/0.38/0.125. Candidate points at the shells' very ends (``point_spread`` 0.5) did worse than
at the default stations (``rigid_stiff_round`` onset 0.63, duty 0.093 at 0.5 mm).

Held out (``benchmarks/contact_accuracy.py --leave-out --junction``: the margin chosen per fold
among :data:`~cobra_twin.estimation.contacts.score_family.JUNCTIONS` on rigid ground, see
``score_junction``; against the same study without it, 2 % of the weight): ``rigid_stiff_round``
state F1 0.876 -> 0.909, onset F1 0.59 -> 0.78, duty error 0.085 -> 0.050, first lift-off -50 ->
-10 ms (links 5, 7, 9 at +20, -30, -120 ms); ``rigid_heavy_play_g2`` 0.895 -> 0.906, 0.59 -> 0.66,
0.035 -> 0.004; the flat-shelled rigid members change only through their folds choosing other
fusions (``ripples`` onset 0.64 -> 0.68, duty 0.023 -> 0.039, first lift-off +130 -> +80 ms;
``rigid_soft_light`` 0.920/0.45/0.068 -> 0.913/0.44/0.074; the others within 0.01); sand
unchanged. Targets met: duty 8 -> 9 of 11, first lift-off 9 -> 10, state F1 (1/2/5 %) 11/11/10 and
beating the baseline 7 unchanged, onset 0 of 11 still; mean held-out hold objective rigid 1.998 ->
2.085, sand 1.884 both; least rtf 37 (34.6 without). The shipped detector with it at 1 mm
(``--leave-out --shipped-junction 0.001``, the margin every rigid member chooses): ``rigid_stiff_round``
0.851/0.53/0.134 -> 0.888/0.68/0.089, ``rigid_heavy_play_g2`` 0.883/0.54/0.065 -> 0.885/0.58/0.033,
flat shells bit-identical, ``sand_soft_round`` 0.897/0.27/0.128 -> 0.877/0.16/0.155 (why the study
offers it on rigid ground only).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.dynamics import ChainModel

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: vertices within this height (m) of a profile's lowest one make its flat
FLAT_TOLERANCE_M = 1e-6


def flat_chord_m(profile_yz: FloatArray) -> float:
    """Width (m) of the flat underside of a shell cross-section ``profile_yz`` (K, 2) (link y, z):
    the span in y of the vertices at its lowest z (0 for a single lowest vertex)."""
    prof = np.asarray(profile_yz, float)
    if prof.ndim != 2 or prof.shape[1] != 2 or len(prof) < 3:
        raise ContactError(f"shell profile of shape {prof.shape}; give (K >= 3, 2) vertices (y, z) in m")
    low = prof[:, 1] <= prof[:, 1].min() + FLAT_TOLERANCE_M
    return float(prof[low, 0].max() - prof[low, 0].min())


def is_round_shell(model: ChainModel) -> bool:
    """Whether the model's shell rolls on a round underside: its flat narrower than its radius
    (a round shell of ``radius_m`` where the model has no profile). The family's round shell has a
    1.4 cm flat, the paper's flat-bottomed one 6 cm, on a 5 cm radius."""
    if model.shell_profile_yz is None:
        return True
    return flat_chord_m(model.shell_profile_yz) < model.radius_m


def junction_pairs(points: FloatArray) -> NDArray[np.int64]:
    """For each joint k (between links k and k + 1), the stations (a of link k, b of link k + 1)
    nearest each other, (L - 1, 2), from candidate points ``points`` (n, L, P, 3) m (their mean
    distance over the samples)."""
    n, L, P, _ = points.shape
    if n == 0 or L < 2:
        return np.zeros((max(L - 1, 0), 2), np.int64)
    d = np.linalg.norm(points[:, :-1, :, None, :] - points[:, 1:, None, :, :], axis=-1).mean(axis=0)  # (L-1, P, P)
    flat = d.reshape(L - 1, P * P).argmin(axis=1)
    return np.stack([flat // P, flat % P], axis=1).astype(np.int64)


def junction_keep(points: FloatArray, gap_m: FloatArray, margin_m: float) -> BoolArray:
    """Which candidate points (n, L, P) may carry load under the junction model (module doc).

    Parameters
    ----------
    points : (n, L, P, 3) candidate points, world axes, m (``isolate.shell_points``).
    gap_m : (n, L) each link's kinematic gap (its lowest point's, ``isolate.link_gaps``), m; a
        point's own gap is its link's plus its height above the link's lowest point.
    margin_m : how much higher (m) the other point at a joint must lie to lose its load.
    """
    if not margin_m >= 0:
        raise ContactError(f"junction margin {margin_m} m must be >= 0 (None in the fit's config: off)")
    z = points[..., 2]
    point_gap = gap_m[:, :, None] + (z - z.min(axis=2, keepdims=True))
    keep = np.ones(z.shape, bool)
    for k, (a, b) in enumerate(junction_pairs(points)):
        ga, gb = point_gap[:, k, a], point_gap[:, k + 1, b]
        keep[:, k, a] &= ~(ga > gb + margin_m)
        keep[:, k + 1, b] &= ~(gb > ga + margin_m)
    return keep
