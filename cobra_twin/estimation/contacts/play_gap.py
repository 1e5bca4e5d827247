"""How far the gear play leaves each link's kinematic gap uncertain (issue 12, stance onsets).

The encoders read the servo shafts; the torque-sign model (``inputs.backlash_corrected``)
puts each link half the play behind its shaft on the side the joint's torque pushes,
``q_link = q_shaft - (b / 2) tanh(tau / take_up)``. Where the torque is well past the
take-up the side is known; where it is small (a torque reversal, a link touching down or
lifting) the link may sit anywhere in the play. Measured on the stand-in family's members
with play (against their true link angles, 3 s after the still start on): the model's RMS
error is 1.6-2.3 deg where ``|tanh(tau / take_up)| > 0.9`` and 2.6-4.1 deg where it is
below 0.6; around the true stance onsets (+-0.3 s) 2.4-2.8 deg against 1.5-1.9 elsewhere;
with the true link angles in place of the measured ones (``--joint-truth``), onset F1 within
5 % of the period rises on the members with play (``rigid_nominal`` 0.52 -> 0.78,
``rigid_soft_light`` 0.45 -> 0.87, ``sand_nominal`` 0.59 -> 0.81) and not on those without
(``rigid_stiff_round`` 0.59 -> 0.58): at a touchdown the gap shows the link centimetres above
the ground while it already carries load, and the decoder's onset waits for the gap.

:func:`gap_play_sigma` gives each link's gap a standard deviation from that: per joint the
angle's uncertainty ``u = (b / 2) (1 - |tanh(tau / take_up)|)`` (none where the play is
taken up, half the play where the torque is zero), carried to the gaps through their
derivative with respect to each joint angle (a forward difference of
``isolate.link_gaps``, plane fit included), ``sigma_l = sqrt(sum_k (d gap_l / d q_k)^2 u_k^2)``.
The gap fusion (``events.GapFusion.play_sigma``) then weighs the gap's evidence by
``gap_scale / sqrt(gap_scale^2 + sigma^2)``: where the play leaves a gap uncertain, the force
decides. Every number is the robot description's play, the torque-sign model's own take-up
and the trial's own torques; nothing is fitted.

Measured (``benchmarks/contact_accuracy.py --leave-out``, leave-one-out, the grid offering
``play_sigma`` off and on beside every other constant; main f3748c5 without it -> with it):
every one of the 11 folds chose it on its training members; the mean held-out objective rose
from 1.998 to 2.065 (rigid) and 1.884 to 1.955 (sand). Held out, at 2 % of the weight (state F1
/ onset F1 within 5 % of the period / lift-off F1 / duty error): ``rigid_nominal``
.925/.52/.67/.043 -> .931/.61/.80/.040, ``rigid_soft_light`` .920/.45/.71/.068 -> .928/.52/.71/.057,
``rigid_heavy_play_g2`` .895/.59/.59/.035 -> .921/.62/.72/.024, ``sand_nominal``
.947/.59/.58/.022 -> .951/.69/.62/.009, ``sand_g2_play`` .951/.73/.54/.008 -> .951/.79/.54/.005;
worse on ``rigid_g2_mu08`` (.933/.74/.82/.034 -> .908/.65/.81/.063, 0-3 deg of play: its fold's
other constants moved), ``ripples`` (.888/.64/.69/.023 -> .904/.61/.78/.049), ``sand_firm_light``
(.949/.67/.62/.016 -> .948/.60/.70/.041) and ``sand_soft_round`` (.885/.21/.19/.149 ->
.846/.15/.20/.211); unchanged where there is no play to speak of (``rigid_stiff_round``,
``sand_heavy``). No member reaches onset F1 0.8. The folds pair it with a sharper gap scale
(1.2 mm on rigid ground against 2.4 mm): the gap trusted where the play is taken up, the force
where it is not; the shipped constants (``events.GAP_FUSION``) with ``play_sigma`` alone move
the family's figures by at most +-0.03 in onset F1 and raise three rigid duty errors. Cost:
the derivatives take 11 gap evaluations every 4th sample (held-out CPU rtf rigid 50-57x ->
34-47x, sand 33-37x -> 24-27x, on the shared machine).

The leave-out study offers it only with ``--play-sigma`` (``score_study.leave_out_study(...,
play_sigma=True)``): ``analyze`` does not ship it, and held out it trades the state F1 target
on ``sand_soft_round`` (0.846 at 2 %, under 0.85) and one more duty miss (``rigid_g2_mu08``)
for onset and lift-off gains elsewhere (targets met, of 11: state F1 at 2 % 11 -> 10, duty
8 -> 7, first lift-off 9 -> 10, onset 0 -> 0), so the default study keeps scoring the detector
family ``analyze`` ships from. The figures above are that flag's.

Tried and not kept (commit cbb5ec7, reverted): the gap's evidence also read at the gap less one
sigma (the least gap the play leaves likely; the grid offering it on and off with
``play_sigma``). No rigid fold chose it; four of the five sand folds did, and held out the sand
objective fell (mean 1.955 -> 1.930): onset F1 ``sand_firm_light`` .60 -> .67, ``sand_heavy``
.79 -> .81, ``sand_g2_play`` .79 -> .77, but duty error ``sand_g2_play`` .005 -> .053,
``sand_firm_light`` .041 -> .054 and its first lift-off +50 -> +110 ms.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from cobra_twin.estimation.contacts.inputs import TAKE_UP_NM
from cobra_twin.estimation.contacts.isolate import IsolationConfig, shell_points, link_gaps
from cobra_twin.estimation.contacts.residual import TERMS_BLOCK, Prepared, motion_rows

FloatArray = NDArray[np.float64]

#: the joint-angle step of the gaps' forward difference (rad): 1 deg, small against the
#: 2-10 deg plays of the family, large against the angles' rounding
DIFF_STEP_RAD = np.radians(1.0)
#: samples between two evaluations of the gaps' derivatives (interpolated between): 40 ms, a
#: tenth of a gait period at 2.5 Hz, against the family's 0.3 Hz
DIFF_STRIDE = 4


def angle_uncertainty(tau_nm: FloatArray, backlash_rad: float, take_up_nm: float = TAKE_UP_NM) -> FloatArray:
    """Per joint (N, J) the torque-sign model's angle uncertainty (rad): half the play where
    the torque is zero, none where it is well past ``take_up_nm``."""
    out: FloatArray = 0.5 * backlash_rad * (1.0 - np.abs(np.tanh(tau_nm / take_up_nm)))
    return out


def gap_play_sigma(prep: Prepared, isolation: IsolationConfig, backlash_rad: float | None,
                   take_up_nm: float = TAKE_UP_NM) -> FloatArray:
    """Standard deviation (N, L) m of each link's kinematic gap from the gear play (see module
    doc), on the prepared (corrected, conditioned) motion ``prep``; zeros without play. The
    gaps' derivatives are taken every :data:`DIFF_STRIDE` samples (and at the last), a block of
    them at a time, and interpolated between (the posture moves at the gait's pace), the
    torques' uncertainty at every sample."""
    n, L = prep.n_samples, prep.model.n_links
    if not backlash_rad:
        return np.zeros((n, L))
    u = angle_uncertainty(prep.motion.tau_nm, backlash_rad, take_up_nm)
    at = np.unique(np.r_[np.arange(0, n, DIFF_STRIDE), n - 1])
    if len(at) < 3:  # a motion piece needs 3 samples: a very short motion is taken whole
        at = np.arange(n)
    dg = np.concatenate([gap_derivatives(Prepared(motion_rows(prep.motion, part), prep.model), isolation)
                         for part in _chunks(at)])  # (len(at), L, J)
    t_at = prep.motion.t_s[at]
    var = np.zeros((n, L))
    for rows in prep.blocks():
        t = prep.motion.t_s[rows]
        for k in range(dg.shape[2]):
            d = np.stack([np.interp(t, t_at, dg[:, link, k]) for link in range(L)], axis=1)
            var[rows] += (d * u[rows, k:k + 1]) ** 2
    out: FloatArray = np.sqrt(var)
    return out


def _chunks(idx: NDArray[np.int64]) -> list[NDArray[np.int64]]:
    """``idx`` in pieces of :data:`~.residual.TERMS_BLOCK`, none shorter than the 3 samples a
    motion needs (a short tail joins the piece before it)."""
    parts = [idx[a:a + TERMS_BLOCK] for a in range(0, len(idx), TERMS_BLOCK)]
    if len(parts) > 1 and len(parts[-1]) < 3:
        parts[-2:] = [np.concatenate(parts[-2:])]
    return parts


def gap_derivatives(prep: Prepared, isolation: IsolationConfig) -> FloatArray:
    """Forward differences (N, L, J) m/rad of the links' kinematic gaps by each joint angle."""
    g0 = _gaps(prep, isolation)
    n_joints = prep.motion.q_rad.shape[1]
    out = np.empty((g0.shape[0], g0.shape[1], n_joints))
    for k in range(n_joints):
        q = prep.motion.q_rad.copy()
        q[:, k] += DIFF_STEP_RAD
        out[:, :, k] = (_gaps(Prepared(replace(prep.motion, q_rad=q), prep.model), isolation) - g0) / DIFF_STEP_RAD
    return out


def _gaps(prep: Prepared, isolation: IsolationConfig) -> FloatArray:
    return link_gaps(shell_points(prep.model, prep.state, isolation), isolation.fit_ground_plane)
