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
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from cobra_twin.estimation.contacts.inputs import TAKE_UP_NM
from cobra_twin.estimation.contacts.isolate import IsolationConfig, shell_points, link_gaps
from cobra_twin.estimation.contacts.residual import MotionInput, Prepared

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
    doc), on the prepared (corrected, conditioned) motion ``prep``, block by block; zeros
    without play. The gaps' derivatives are taken every :data:`DIFF_STRIDE` samples and
    interpolated between (the posture moves at the gait's pace), the torques' uncertainty at
    every sample."""
    n, L = prep.n_samples, prep.model.n_links
    if not backlash_rad:
        return np.zeros((n, L))
    u = angle_uncertainty(prep.motion.tau_nm, backlash_rad, take_up_nm)
    var = np.zeros((n, L))
    for rows in prep.blocks():
        idx = np.arange(rows.start, rows.stop)
        at = np.unique(np.r_[idx[::DIFF_STRIDE], idx[-1]])
        dg = gap_derivatives(Prepared(motion_at(prep.motion, at), prep.model), isolation)  # (m, L, J)
        t, t_at = prep.motion.t_s[idx], prep.motion.t_s[at]
        for k in range(dg.shape[2]):
            d = np.stack([np.interp(t, t_at, dg[:, link, k]) for link in range(L)], axis=1)
            var[idx] += (d * u[idx, k:k + 1]) ** 2
    out: FloatArray = np.sqrt(var)
    return out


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


def motion_at(motion: MotionInput, idx: NDArray[np.int64]) -> MotionInput:
    """The samples ``idx`` (sorted) of a motion."""
    m = motion
    return MotionInput(m.t_s[idx], m.q_rad[idx], m.dq_radps[idx], m.tau_nm[idx], m.R_world_head[idx],
                       m.w_world_radps[idx], m.v_world_mps[idx], None if m.a_world_mps2 is None else m.a_world_mps2[idx])


def _gaps(prep: Prepared, isolation: IsolationConfig) -> FloatArray:
    return link_gaps(shell_points(prep.model, prep.state, isolation), isolation.fit_ground_plane)
