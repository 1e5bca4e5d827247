"""Is the stance-onset error a per-link gap bias the trial's own loaded samples show? (issue 12;
reads contact truth and the true link angles: scoring only). Measured: no.

The idea tested. The onset offsets repeat cycle after cycle per link (``score_offsets``) and
mostly go with the true link angles (``--joint-truth``), so the kinematic gap the encoders give
behind the gear play might carry a bias per link: in a periodic gait each link is loaded at the
same phase, pose and joint torques each cycle. If so, a link carrying a clear share of the
weight (``compliance.loaded_links``: 8 % of it) should show that bias in its gap (on rigid
ground it lies on the plane, gap 0; on sand at the stance depth), and the per-link statistic,
taken out of the link's gap before the fusion decodes, would remove it. This module measures
each step of that argument against the truth (:func:`diagnose_member`):

1. the measured-angle gap at the TRUE onsets per link (:func:`at_onsets`: median over the
   link's onsets and the spread about it, MAD), and the same from the true link angles;
2. truth-free per-link statistics of it (:data:`ESTIMATES`: the median gap over the samples
   the force fit loads, :func:`loaded_gap`; the median gap at the fit's own force
   up-crossings, :func:`crossing_gap`) and, as oracles, the same over TRUE stance, and over
   its first :data:`EARLY_STANCE_S`; how well each tracks step 1 across a member's links
   (:func:`tracking`: correlation, SD of the residual against the SD of the target);
3. the gap's error (measured less true-angle gap) about the true onsets (:data:`PROFILE_LAGS_S`);
4. the shipped detector deciding with a per-link constant taken out of every gap
   (:func:`offset_scores`): the truth-free loaded statistic (its deviation from the links'
   median), and the truth's own per-link error at the onsets (an oracle upper bound).

Measured (``benchmarks/link_bias.py``, branch linkbias from main f727e74, imu motion, the
shipped detector's force fit, onsets from 1 s after the still start; mm; the diagnosis is made
on the truth of every member, no constant is chosen from it)::

    member               gap@onset SD  MAD  | loaded r / res | cross 2% r / res | true stance r | early r / res
    rigid_nominal         22.0          0-2 | -0.64 / 24.6   | +0.56 / 18.4     | -0.55         | +0.59 / 17.9
    rigid_soft_light      18.2          0-1 | -0.63 / 20.6   | +0.11 / 18.9     | -0.52         | +0.74 / 12.7
    rigid_stiff_round      4.4         0-16 | +0.07 /  9.6   | +0.37 /  7.8     | +0.08         | +0.12 /  9.6
    rigid_heavy_play_g2   18.7         0-14 | -0.58 / 21.1   | +0.40 / 17.7     | -0.46         | +0.70 / 13.4
    rigid_g2_mu08         12.5          0-5 | -0.17 / 13.7   | -0.16 / 18.7     | -0.09         | +0.50 / 11.3
    ripples               10.5         0-17 | -0.32 / 13.7   | +0.11 / 11.7     | -0.24         | +0.84 /  6.0
    sand_nominal           5.3          0-8 | -0.35 /  7.4   | -0.11 /  9.6     | +0.18         | +0.28 / 10.0
    sand_soft_round        8.9         0-31 | -0.30 / 11.0   | +0.09 / 11.0     | -0.09         | +0.47 /  8.5
    sand_firm_light       16.6          0-2 | -0.58 / 19.6   | -0.06 / 18.4     | -0.49         | +0.73 / 13.6
    sand_g2_play          20.0         0-11 | -0.06 / 21.4   | +0.49 / 18.8     | -0.21         | +0.81 / 11.8
    sand_heavy             5.8          0-2 | -0.12 /  7.3   | -0.30 / 10.9     | -0.17         | +0.70 /  4.2

(``gap@onset SD``: across the member's links, of each link's median gap at its true onsets;
``MAD``: the range over links of its spread about that median; ``r / res``: correlation with it
across links and the SD of the residual, to be read against the first column.)

Step 1 holds: the gap at the onset repeats per link (MAD 0-2 mm on most links) and differs
across links by 10-22 mm SD on the members with play (2-10 mm from the true angles). Step 2
fails: the loaded links' gap is small on nearly every link (median over the family's links
3.7 mm, 90th percentile 10.6, against per-member medians of the onset gap of 4-39 mm) and
ANTI-correlated with the onset gap (r -0.64..+0.07, a residual no smaller than the target's SD),
and so is the gap over the TRUE stance (r -0.55..+0.18): not the force fit's selection (76-100 % of its loaded link-samples are
in true stance, 95 % on ``rigid_nominal``) but the gait's own. The gap at the fit's force
up-crossings tracks on no threshold across the members (r -0.20..+0.75 at 1 % of the weight,
-0.31..+0.86 at 8 %). Only the first 150 ms of the TRUE stance tracks (r +0.12..+0.84), and that
window needs the true onset. Step 3 says why: on ``rigid_nominal`` the gap's error about the true
onsets is on average 16.7 mm (|per-link median|) at the onset, 4.6 at +0.25 s and 1.7 at +0.5 s
into the stance, 8.1 at -0.25 s and 13.7 at -1 s in the swing (``sand_g2_play`` 17.3 at the
onset, 4.8 / 6.9 after, 9.7 / 12.5 before): the error at the touch-down is the touch-down's,
where the joints' torques change side and the torque-sign model's angle error is largest
(``play_gap``: 2.4-2.8 deg RMS within 0.3 s of the onsets, 1.5-1.9 elsewhere), not an offset of
the link's gap over the gait. Step 4 (the shipped detector, state F1 / onset F1
within 5 % of the period / duty error at 2 % of the weight, NOT held out; none -> loaded
deviation -> the truth's per-link error at the onsets): ``rigid_nominal`` .939/.69/.010 ->
.932/.61/.007 -> .881/.49/.121, ``rigid_soft_light`` .939/.70/.008 -> .940/.64/.015 ->
.893/.63/.083, ``rigid_stiff_round`` .851/.53/.134 -> .832/.49/.152 -> .854/.53/.125,
``rigid_heavy_play_g2`` .883/.54/.065 -> .879/.55/.075 -> .866/.53/.098, ``rigid_g2_mu08``
.913/.61/.041 -> .911/.60/.039 -> .895/.65/.081, ``ripples`` .881/.56/.088 -> .872/.55/.105 ->
.862/.47/.115, ``sand_nominal`` .955/.71/.001 -> .955/.71/.001 -> .950/.54/.018,
``sand_soft_round`` .897/.27/.128 -> .903/.32/.121 -> .913/.31/.064, ``sand_firm_light``
.951/.67/.027 -> .946/.51/.025 -> .882/.46/.138, ``sand_g2_play`` .953/.85/.004 -> .950/.81/.006
-> .904/.58/.107, ``sand_heavy`` .962/.75/.020 -> .959/.82/.018 -> .967/.98/.001. Even the
truth's own per-link onset error, taken out as a constant, lowers onset F1 on 8 of the 11 (by
up to 0.27) and raises the duty error on 8 (the constant that brings a link down at its
touch-down brings it down through the late swing too: early onsets, long stances); the
truth-free one moves onset F1 by -0.16..+0.07 (down on 7) and raises the duty error on 5.
With each member's detector as its leave-out fold chose it (``--choices-from`` the baseline
``--leave-out`` JSON of main f727e74; the ``none`` column then reproduces that run's held-out
figures exactly), none -> loaded deviation -> truth's error: ``rigid_nominal`` .925/.52/.043 ->
.910/.51/.050 -> .888/.56/.082, ``rigid_soft_light`` .920/.45/.068 -> .906/.46/.074 ->
.889/.57/.030, ``rigid_stiff_round`` .876/.59/.085 -> .878/.57/.093 -> .850/.56/.065,
``rigid_heavy_play_g2`` .895/.59/.035 -> .885/.58/.059 -> .882/.55/.072, ``rigid_g2_mu08``
.933/.74/.034 -> .919/.70/.039 -> .914/.79/.016, ``ripples`` .888/.64/.023 -> .881/.65/.049 ->
.854/.49/.035, ``sand_nominal`` .947/.59/.022 -> .943/.58/.016 -> .946/.62/.011,
``sand_soft_round`` .885/.21/.149 -> .885/.26/.156 -> .904/.42/.109, ``sand_firm_light``
.949/.67/.016 -> .941/.53/.011 -> .878/.41/.136, ``sand_g2_play`` .951/.73/.008 -> .942/.68/.003 ->
.908/.62/.103, ``sand_heavy`` .955/.79/.035 -> .954/.82/.029 -> .966/1.00/.017: the truth-free
offset lowers onset F1 on 7 of the 11 and state F1 on 10, and adds two duty misses
(``rigid_nominal``, ``rigid_heavy_play_g2``); even the oracle raises onset F1 on only 6 (down on
5), lowers state F1 on 9, adds four duty misses and brings one member to 0.8 (``sand_heavy``). So
the per-link gap bias was not built into the detector (no ``link_bias`` module, no detector
field, no study option: the truth-free offset loses on the shipped and on the folds' detectors
alike, and even the truth's own offset brings one member to 0.8 at the cost of state F1 and duty
on most): what the onsets need is the link angle at the touch-down, a model of
the play over time (``play_fit``), not a constant per link.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.estimation.contacts.compliance import LOADED_WEIGHT_FRACTION
from cobra_twin.estimation.contacts.detect import ForceFit
from cobra_twin.estimation.contacts.score_family import (
    MAIN,
    SKIP_S,
    FamilyLog,
    MemberRun,
    blend_for,
    detect,
    force_fit,
    fusion_for,
    play_fraction_for,
    read_member,
)
from cobra_twin.estimation.contacts.score_stance import StanceRule, edges, score_stance, true_stance

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: onsets and samples are read from this long after the still start's end (s): the gait's first
#: second still carries the still start's hold and its play operator's hand-over
FROM_AFTER_STILL_S = 1.0
#: the oracle window of early stance: this long from each true onset (s)
EARLY_STANCE_S = 0.15
#: the force up-crossings :func:`crossing_gap` is read at, as shares of the robot's weight
CROSSING_FRACTIONS = (0.01, 0.02, 0.04, 0.08)
#: lags (s) about the true onsets at which the gap's error is profiled
PROFILE_LAGS_S = (-1.0, -0.5, -0.25, -0.1, 0.0, 0.1, 0.25, 0.5, 1.0)
#: the per-link statistics tracked against the gap at the true onsets: truth-free first, then oracles
ESTIMATES = ("loaded", *(f"crossing_{round(100 * f)}pct" for f in CROSSING_FRACTIONS), "true_stance",
             "early_true_stance")


@dataclass(frozen=True)
class LinkStat:
    """A per-link statistic over events: ``median`` (L,), the median absolute deviation about
    it ``spread`` (L,) (both in the values' unit, NaN where a link has no event) and ``n`` (L,)
    events per link."""

    median: FloatArray
    spread: FloatArray
    n: NDArray[np.int64]


@dataclass(frozen=True)
class Tracking:
    """How well a per-link estimate (L,) tracks a per-link target (L,) across links: Pearson
    ``r``, the target's SD ``target_sd`` and the SD of target less estimate ``residual_sd``
    (the values' unit; a common level does not count: the fusion's mid-point has one), over
    ``n_links`` links where both are finite."""

    r: float
    target_sd: float
    residual_sd: float
    n_links: int


def at_onsets(values: FloatArray, t_s: FloatArray, onsets: list[FloatArray], lag_s: float = 0.0) -> LinkStat:
    """Per link, ``values`` (N, L) at the sample nearest after each of its ``onsets`` (L arrays,
    s) plus ``lag_s``: median, spread (MAD) and count (see :class:`LinkStat`)."""
    med, mad, n = [], [], []
    for link, times in enumerate(onsets):
        v = values[np.clip(np.searchsorted(t_s, times + lag_s), 0, len(t_s) - 1), link]
        m = float(np.median(v)) if v.size else float("nan")
        med.append(m)
        mad.append(float(np.median(np.abs(v - m))) if v.size else float("nan"))
        n.append(v.size)
    return LinkStat(np.array(med), np.array(mad), np.array(n, dtype=np.int64))


def masked_median(values: FloatArray, mask: BoolArray) -> FloatArray:
    """Per link (L,) the median of ``values`` (N, L) over the samples ``mask`` (N, L) marks; NaN
    where it marks none."""
    return np.array([float(np.median(values[mask[:, k], k])) if mask[:, k].any() else float("nan")
                     for k in range(values.shape[1])])


def loaded_gap(gap_m: FloatArray, fn_n: FloatArray, weight_n: float, t_s: FloatArray, from_s: float,
               fraction: float = LOADED_WEIGHT_FRACTION) -> FloatArray:
    """Truth-free: per link (L,) the median gap (m) over the samples from ``from_s`` whose
    estimated normal force ``fn_n`` (N, L) is at least ``fraction`` of the weight (N)."""
    return masked_median(gap_m, (fn_n >= fraction * weight_n) & (t_s >= from_s)[:, None])


def up_crossings(x: FloatArray, level: float) -> BoolArray:
    """(N, L) the first sample of each rise of ``x`` (N, L) to or above ``level``."""
    out = np.zeros(x.shape, dtype=bool)
    out[1:] = (x[1:] >= level) & (x[:-1] < level)
    return out


def crossing_gap(gap_m: FloatArray, fn_n: FloatArray, weight_n: float, t_s: FloatArray, from_s: float,
                 fraction: float) -> FloatArray:
    """Truth-free: per link (L,) the median gap (m) at the samples from ``from_s`` where the
    estimated normal force (N, L) rises through ``fraction`` of the weight (N)."""
    return masked_median(gap_m, up_crossings(fn_n, fraction * weight_n) & (t_s >= from_s)[:, None])


def tracking(estimate: FloatArray, target: FloatArray) -> Tracking:
    """How well ``estimate`` (L,) tracks ``target`` (L,) (see :class:`Tracking`)."""
    ok = np.isfinite(estimate) & np.isfinite(target)
    e, g = estimate[ok], target[ok]
    if ok.sum() < 3 or np.std(e) == 0 or np.std(g) == 0:
        r = float("nan")
    else:
        r = float(np.corrcoef(e, g)[0, 1])
    nan = float("nan")
    return Tracking(r, float(np.std(g)) if g.size else nan, float(np.std(g - e)) if g.size else nan, int(ok.sum()))


def early_stance(t_s: FloatArray, onsets: list[FloatArray], length_s: float = EARLY_STANCE_S) -> BoolArray:
    """(N, L) the samples from each of a link's onsets ``t_on`` (s) to before ``t_on + length_s``."""
    out = np.zeros((len(t_s), len(onsets)), dtype=bool)
    for link, times in enumerate(onsets):
        for t_on in times:
            out[:, link] |= (t_s >= t_on) & (t_s < t_on + length_s)
    return out


def estimates(fit: ForceFit, weight_n: float, from_s: float, true: BoolArray,
              onsets: list[FloatArray]) -> dict[str, FloatArray]:
    """Every statistic of :data:`ESTIMATES` (L,) m of a fit's gaps; ``true`` (N, L) the true
    stance and ``onsets`` its onsets (L arrays, s, from ``from_s``), read by the oracles only."""
    gap, fn, t = fit.forces.gap_m, fit.forces.fn_n, fit.motion.t_s
    after = (t >= from_s)[:, None]
    out = {"loaded": loaded_gap(gap, fn, weight_n, t, from_s)}
    for f in CROSSING_FRACTIONS:
        out[f"crossing_{round(100 * f)}pct"] = crossing_gap(gap, fn, weight_n, t, from_s, f)
    out["true_stance"] = masked_median(gap, true & after)
    out["early_true_stance"] = masked_median(gap, early_stance(t, onsets) & after)
    return out


def with_gap_offset(fit: ForceFit, offset_m: FloatArray) -> ForceFit:
    """``fit`` with the per-link constant ``offset_m`` (L,) m taken out of every gap (N, L)."""
    return replace(fit, forces=replace(fit.forces, gap_m=fit.forces.gap_m - np.asarray(offset_m, float)[None, :]))


def member_fit(run: MemberRun, choice: dict[str, Any] | None = None) -> ForceFit:
    """The member's force fit as its detector makes it: the shipped one (``choice`` None), or
    that of a leave-out fold's ``choice`` (JSON-shaped, kind of ground -> ``{"chosen": ...}``:
    its still-start hold and play hand-over)."""
    return force_fit(run, play_fraction_for(choice or {}, run), blend_for(choice or {}, run))


def offset_scores(run: MemberRun, fit: ForceFit, offset_m: FloatArray,
                  choice: dict[str, Any] | None = None) -> dict[str, float]:
    """The member's detector (shipped, or as a fold's ``choice`` made it, see :func:`member_fit`)
    deciding from its ``fit`` with the per-link constant ``offset_m`` (L,) taken out of every
    gap (:func:`with_gap_offset`): state F1, onset F1 within 5 % of the period and duty error,
    stance at 2 % of the weight."""
    c = choice or {}
    est, _ = detect(run, MAIN, fusion_for(c, run), play_fraction_for(c, run), with_gap_offset(fit, offset_m),
                    blend_for(c, run))
    s = next(x for x in score_stance(est.state, est.t_s, run.truth, run.mass_kg, run.period_s, t_from_s=SKIP_S)
             if x.weight_fraction == 0.02)
    return {"state_f1": s.state_f1, "onset_f1_5pct": s.onset_f1["5pct"], "duty_error": s.duty_error}


@dataclass(frozen=True)
class LinkBiasDiagnosis:
    """One member's diagnosis (see module doc): the gap (m) at its true onsets from the measured
    and from the true link angles, the error (their difference), every statistic of
    :data:`ESTIMATES` and its :class:`Tracking` of the measured gap at the onsets, the error's
    profile about the onsets (per lag of :data:`PROFILE_LAGS_S`: the mean over links of the
    |per-link median| and their SD, m), and the detector's figures with per-link offsets taken
    out (:func:`offset_scores`: ``none``, ``loaded_deviation``, ``truth_onset_error``), and the
    share of the link-samples :func:`loaded_gap` reads that are in true stance."""

    member: str
    onset_gap: LinkStat
    onset_gap_true_angles: LinkStat
    onset_error: LinkStat
    estimates: dict[str, FloatArray]
    tracking: dict[str, Tracking]
    error_profile: dict[float, tuple[float, float]]
    offsets: dict[str, dict[str, float]]
    loaded_in_true_stance: float

    def to_dict(self) -> dict[str, Any]:
        def stat(s: LinkStat) -> dict[str, list[float]]:
            return {"median_m": s.median.tolist(), "spread_m": s.spread.tolist(), "n": s.n.tolist()}

        return {"member": self.member, "onset_gap": stat(self.onset_gap),
                "onset_gap_true_angles": stat(self.onset_gap_true_angles), "onset_error": stat(self.onset_error),
                "estimates_m": {k: v.tolist() for k, v in self.estimates.items()},
                "tracking": {k: vars(v) for k, v in self.tracking.items()},
                "error_profile_m": {f"{lag:+g}": {"mean_abs": a, "sd": b}
                                    for lag, (a, b) in self.error_profile.items()},
                "offsets": self.offsets, "loaded_in_true_stance": self.loaded_in_true_stance}


def diagnose_member(member: FamilyLog, choice: dict[str, Any] | None = None) -> LinkBiasDiagnosis:
    """The diagnosis of one member of the family (see module doc): its shipped detector's force
    fit on the measured and on the true link angles, or with ``choice`` that of its leave-out
    fold's detector (:func:`member_fit`)."""
    run, run_true = read_member(member), read_member(member, joint_truth=True)
    fit, fit_true = member_fit(run, choice), member_fit(run_true, choice)
    t, weight = fit.motion.t_s, run.mass_kg * GRAVITY_MPS2
    from_s = member.still_s + FROM_AFTER_STILL_S
    true = true_stance(run.truth, t, weight, StanceRule(weight_fraction=0.02))
    onsets = [o[o >= from_s] for o in edges(true, t, True)]
    gap, error = fit.forces.gap_m, fit.forces.gap_m - fit_true.forces.gap_m
    onset_gap, onset_error = at_onsets(gap, t, onsets), at_onsets(error, t, onsets)
    ests = estimates(fit, weight, from_s, true, onsets)
    profile = {}
    for lag in PROFILE_LAGS_S:
        m = at_onsets(error, t, onsets, lag).median
        m = m[np.isfinite(m)]
        profile[lag] = (float(np.mean(np.abs(m))), float(np.std(m)))
    loaded = ests["loaded"]
    loaded_mask = (fit.forces.fn_n >= LOADED_WEIGHT_FRACTION * weight) & (t >= from_s)[:, None]
    share = float(true[loaded_mask].mean()) if loaded_mask.any() else float("nan")
    offsets = {"none": np.zeros(len(onsets)),
               "loaded_deviation": np.nan_to_num(loaded - np.nanmedian(loaded)),
               "truth_onset_error": np.nan_to_num(onset_error.median)}
    return LinkBiasDiagnosis(member.name, onset_gap, at_onsets(fit_true.forces.gap_m, t, onsets), onset_error, ests,
                             {k: tracking(v, onset_gap.median) for k, v in ests.items()}, profile,
                             {k: offset_scores(run, fit, v, choice) for k, v in offsets.items()}, share)


def diagnosis_line(d: LinkBiasDiagnosis) -> str:
    """One stderr line of a member's diagnosis (mm)."""
    spread = d.onset_gap.spread[np.isfinite(d.onset_gap.spread)]
    track = " ".join(f"{k} r {v.r:+.2f} res {1000 * v.residual_sd:.1f}" for k, v in d.tracking.items())
    offs = " ".join(f"{k} {v['state_f1']:.3f}/{v['onset_f1_5pct']:.2f}/{v['duty_error']:.3f}"
                    for k, v in d.offsets.items())
    at0 = d.error_profile.get(0.0, (float("nan"), float("nan")))
    return (f"{d.member:20s} gap at true onsets: across-link SD {1000 * np.nanstd(d.onset_gap.median):.1f} mm "
            f"(true angles {1000 * np.nanstd(d.onset_gap_true_angles.median):.1f}), spread per link (MAD) median "
            f"{1000 * float(np.median(spread)) if spread.size else float('nan'):.1f} max "
            f"{1000 * float(np.max(spread)) if spread.size else float('nan'):.1f} mm | {track} | error at onset "
            f"|m| {1000 * at0[0]:.1f} mm | loaded in true stance {d.loaded_in_true_stance:.2f} | "
            f"state/onset/duty {offs}")
