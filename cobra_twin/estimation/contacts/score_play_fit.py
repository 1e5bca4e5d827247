"""How near the contact constraint's link angles and gaps come to the truth (scoring only).

Reads the family's true link angles (``score_family.true_link_angles``) and true stance: an
evaluation module. :func:`play_fit_errors` compares, on one member with gear play, the
torque-sign model (the detector's link angles, the still start's play operator included) and
the contact constraint's angles (``play_fit.fit_play`` from the loaded links of the detector's
own first force fit, at each gap scatter) against the truth, after the still start's hand-over:
the RMS link-angle error low-passed as the detector conditions its motion (all joints, and the
pitch joints, the ones that move the links' heights, over the gait and within 0.3 s of the
true onsets of the two links a joint joins), and the RMS error of the kinematic gaps
(``isolate.link_gaps``, what the decoder reads) against the gaps of the true angles, over the
gait and over the 0.3 s before each link's true onsets, with their mean there (the bias).

Measured (``benchmarks/play_angles.py --play-fit``, branch playfit from main f727e74; imu
motion; angles deg, gaps mm; ``fit_s``: the contact constraint at a gap scatter of ``s`` m)::

    member (play deg)        model         angle all/near  pitch all/near  gap all  pre-onset  bias
    rigid_nominal (6)        torque-sign   2.35 / 2.15     1.84 / 1.61     15.0     17.9       +10.2
                             fit_0.005     2.29 / 2.07     1.67 / 1.38      5.6      6.1        +3.4
                             fit_0.01      2.30 / 2.08     1.71 / 1.40      5.9      5.5        +3.1
    rigid_soft_light (6)     torque-sign   2.36 / 2.21     1.80 / 1.63     15.3     16.4        +7.8
                             fit_0.005     2.31 / 2.13     1.67 / 1.36      5.2      5.9        +3.7
                             fit_0.01      2.32 / 2.13     1.68 / 1.35      5.6      5.6        +3.5
    rigid_heavy_play_g2 (9)  torque-sign   2.51 / 2.54     2.02 / 2.22     16.3     16.1        +8.3
                             fit_0.005     2.37 / 2.29     1.79 / 1.84      6.9      6.9        +2.0
                             fit_0.01      2.41 / 2.35     1.87 / 1.91      7.7      7.6        +2.4
    rigid_g2_mu08 (1.5)      torque-sign   1.09 / 1.18     1.02 / 1.10     10.2     10.6        +6.0
                             fit_0.005     1.09 / 1.17     1.03 / 1.10      8.2      8.7        +4.6
                             fit_0.01      1.09 / 1.18     1.02 / 1.10      8.8      9.2        +5.0
    ripples (6)              torque-sign   2.30 / 2.19     1.80 / 1.79     16.1     16.0        +6.8
                             fit_0.005     2.27 / 2.13     1.70 / 1.61      6.9      6.6        +2.0
                             fit_0.01      2.27 / 2.14     1.71 / 1.66      7.2      6.7        +1.8
    sand_nominal (6)         torque-sign   2.33 / 2.21     1.71 / 1.52     15.5     11.8        +5.2
                             fit_0.005     2.33 / 2.21     1.69 / 1.46      7.5      5.8        +3.1
                             fit_0.01      2.32 / 2.17     1.66 / 1.35      7.9      5.9        +3.0
    sand_soft_round (6)      torque-sign   2.05 / 1.91     1.58 / 1.53     17.7     17.8        +9.9
                             fit_0.005     2.01 / 1.87     1.50 / 1.48      5.4      6.6        +3.9
                             fit_0.01      2.01 / 1.83     1.49 / 1.39      6.3      7.6        +4.4
    sand_firm_light (6)      torque-sign   2.32 / 2.15     1.72 / 1.55     16.3     16.1        +7.4
                             fit_0.005     2.30 / 2.09     1.67 / 1.35      6.1      6.0        +3.9
                             fit_0.01      2.29 / 2.08     1.66 / 1.32      6.5      5.6        +3.6
    sand_g2_play (9)         torque-sign   2.30 / 2.17     1.79 / 1.60     17.6     19.3        +9.6
                             fit_0.005     2.18 / 2.09     1.54 / 1.44      9.3      8.1        +1.9
                             fit_0.01      2.21 / 2.10     1.60 / 1.41      9.5      8.5        +2.2
    sand_heavy (1)           torque-sign   0.84 / 0.65     0.93 / 0.57      7.5      6.0        +4.3
                             fit_0.005     0.85 / 0.66     0.94 / 0.59      6.0      5.3        +3.7
                             fit_0.01      0.84 / 0.66     0.93 / 0.58      6.7      5.6        +4.0

(``rigid_stiff_round`` has no play.) The angles come little nearer (0.0-0.14 deg over all
joints; the yaw joints, which do not move the heights, hardly at all), the gaps 2-3 times
nearer on every member with 6-9 deg of play. In a scratch script of the same session (not
kept), the load-gated operator (removed, see ``still``; 1 and 2 take-ups), 0.1-0.5 deg nearer in
angle, put the gaps further from the truth's (RMS 16-29 mm against the torque-sign model's
15-18): likely why its angle gain did not carry to the onsets; and the true link angles left
the loaded links' lowest points 4.5 mm apart in height per sample (``rigid_nominal``; 10 mm
from the torque-sign model): the scatter the constraint allows (``score_family.PLAY_FITS``).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.compliance import loaded_links
from cobra_twin.estimation.contacts.detect import ResidualDetector, make_detector
from cobra_twin.estimation.contacts.inputs import condition_motion
from cobra_twin.estimation.contacts.isolate import candidate_points, link_gaps
from cobra_twin.estimation.contacts.play_fit import fit_play
from cobra_twin.estimation.contacts.residual import MotionInput, prepare
from cobra_twin.estimation.contacts.score_family import MAIN, FamilyLog, read_member, true_link_angles
from cobra_twin.estimation.contacts.score_play import NEAR_ONSET_S, near_onsets
from cobra_twin.estimation.contacts.score_stance import StanceRule, edges, true_stance
from cobra_twin.estimation.contacts.still import PLAY_BLEND_PERIODS
from cobra_twin.ingest import open_trial

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: the gap scatters (m) measured
GAP_SIGMAS_M = (0.003, 0.005, 0.01)
#: the window after a true onset still counted as before it (s): the decoder's own lag
AFTER_ONSET_S = 0.05


def before_onsets(t_s: FloatArray, onsets: list[FloatArray], near_s: float) -> BoolArray:
    """(N, L) samples from ``near_s`` before to :data:`AFTER_ONSET_S` after an onset of each link."""
    out = np.zeros((len(t_s), len(onsets)), dtype=bool)
    for k, times in enumerate(onsets):
        for t_on in times:
            out[:, k] |= (t_s >= t_on - near_s) & (t_s <= t_on + AFTER_ONSET_S)
    return out


def _gaps(detector: ResidualDetector, motion: MotionInput, q_rad: FloatArray) -> FloatArray:
    conditioned = condition_motion(replace(motion, q_rad=q_rad), detector.motion_cutoff_hz)
    prep = prepare(detector.model, conditioned)
    return link_gaps(candidate_points(detector.model, prep, detector.isolation), detector.isolation.fit_ground_plane)


def _rms(err: FloatArray, sel: BoolArray, scale: float) -> float:
    return scale * float(np.sqrt(np.mean(err[sel] ** 2))) if sel.any() else float("nan")


def _row(detector: ResidualDetector, motion: MotionInput, q_rad: FloatArray, truth: FloatArray,
         truth_gaps: FloatArray, sel: dict[str, BoolArray]) -> dict[str, float]:
    low = condition_motion(replace(motion, q_rad=q_rad), detector.motion_cutoff_hz).q_rad - truth
    gap = _gaps(detector, motion, q_rad) - truth_gaps
    deg, mm = math.degrees(1.0), 1000.0
    pre = sel["pre_onset"]
    return {"rms_deg": _rms(low, sel["after"], deg), "near_onset_rms_deg": _rms(low, sel["near"], deg),
            "pitch_rms_deg": _rms(low, sel["after"] & sel["pitch"], deg),
            "pitch_near_onset_rms_deg": _rms(low, sel["near"] & sel["pitch"], deg),
            "gap_rms_mm": _rms(gap, sel["after_links"], mm), "gap_pre_onset_rms_mm": _rms(gap, pre, mm),
            "gap_pre_onset_bias_mm": mm * float(gap[pre].mean()) if pre.any() else float("nan")}


def play_fit_errors(member: FamilyLog, gap_sigmas_m: tuple[float, ...] = GAP_SIGMAS_M,
                    near_s: float = NEAR_ONSET_S) -> dict[str, Any]:
    """Angle and gap errors (see module doc) of the torque-sign model and of the contact
    constraint at each of ``gap_sigmas_m`` on one member (no ``models`` without play)."""
    run = read_member(member)
    play = float(run.params.get("backlash_rad") or 0.0)
    detector = make_detector(MAIN, run.model, **run.params)
    if not isinstance(detector, ResidualDetector):  # pragma: no cover - MAIN is a residual detector
        raise ContactError(f"{MAIN} is not a residual detector")
    motion = run.motion
    if not play:
        return {"member": member.name, "play_deg": 0.0, "models": {}}
    truth = true_link_angles(open_trial(member.path), motion.t_s, motion.q_rad.shape[1])
    corrected = detector._link_angles(motion)
    weight = run.mass_kg * GRAVITY_MPS2
    loaded = loaded_links(detector.fit(motion).forces.fn_n, weight)
    onsets = edges(true_stance(run.truth, motion.t_s, weight, StanceRule()), motion.t_s, True)
    after = motion.t_s >= detector._still(motion).hold_s + PLAY_BLEND_PERIODS * run.period_s
    pitch = np.zeros(motion.q_rad.shape, dtype=bool)
    pitch[:, np.abs(run.model.axis_link[1:, 1]) > 0.5] = True  # joints about the link's y axis
    joints = after[:, None] & np.ones(motion.q_rad.shape, dtype=bool)
    sel = {"after": joints, "near": joints & near_onsets(motion.t_s, onsets, motion.q_rad.shape[1], near_s),
           "pitch": pitch, "after_links": after[:, None] & np.ones(loaded.shape, dtype=bool),
           "pre_onset": after[:, None] & before_onsets(motion.t_s, onsets, near_s)}
    truth_gaps = _gaps(detector, motion, truth)
    models = {"torque_sign": _row(detector, motion, corrected.q_rad, truth, truth_gaps, sel)}
    for s in gap_sigmas_m:
        fitted = fit_play(run.model, corrected, motion.q_rad, loaded, play, detector.isolation,
                          detector.motion_cutoff_hz, s)
        models[f"fit_{s:g}"] = _row(detector, motion, fitted.q_link_rad, truth, truth_gaps, sel)
    return {"member": member.name, "play_deg": math.degrees(play), "models": models}
