"""How far each model of the gear play leaves the link angles from the truth (scoring only).

Reads the family's true link angles (``score_family.true_link_angles``) and true stance: an
evaluation module. :func:`angle_errors` gives, for the torque-sign model of
``inputs.backlash_corrected`` and the play operator over the whole trial (``still.play_operator``),
each also with the rotor's inertia taken out of the torque (:func:`gear_torque`), the RMS link-angle error over the gait
after the still start's play operator has handed over (``still.hold_s`` plus a quarter
period on), over all joints, and within ``near_s`` of the true stance onsets of the two links
a joint joins; raw and low-passed as the detector conditions its motion (3 Hz).

Measured (``benchmarks/play_angles.py``, branch playop from main d7a3225; imu motion; from the
still start's hold plus a quarter period; RMS deg over the gait / within 0.3 s of the true
onsets; ``gated_g``: the load-gated operator at ``g`` take-ups, ``g x 0.3`` N m, since removed
(its record is in ``still``; ``git checkout 6568676`` measures these columns again); ``+J``: with
the argued rotor inertia, :data:`ROTOR_INERTIA_ARGUED_KGM2`, taken out of the torque)::

    member (play, deg)      torque-sign  operator   gated_0.5  gated_1    gated_2    gated_4    gated_1+J
    rigid_nominal (6.0)     2.46/2.31    3.45/3.82  2.63/2.47  2.24/2.23  1.98/2.00  2.56/2.69  2.23/2.23
    rigid_soft_light (6.0)  2.47/2.36    3.43/3.99  2.63/2.49  2.21/2.29  2.09/2.24  2.72/3.15  2.20/2.27
    rigid_heavy_play_g2 (9) 2.81/2.87    5.19/5.48  3.05/3.08  2.81/2.90  2.52/2.57  3.19/3.14  2.79/2.88
    rigid_g2_mu08 (1.5)     1.06/1.13    1.53/1.55  1.05/1.11  1.02/1.08  1.08/1.14  1.18/1.22  1.02/1.08
    ripples (6.0)           2.41/2.34    3.55/3.70  2.53/2.51  2.28/2.22  2.06/2.18  2.60/2.65  2.28/2.22
    sand_nominal (6.0)      2.42/2.30    3.48/4.30  2.50/2.46  2.24/1.98  2.16/2.20  2.88/3.38  2.21/1.98
    sand_soft_round (6.0)   2.13/1.98    3.65/4.21  2.21/2.08  2.03/1.86  2.32/2.43  3.04/3.56  2.02/1.83
    sand_firm_light (6.0)   2.42/2.31    3.44/3.99  2.52/2.43  2.22/2.20  1.94/2.03  2.64/2.95  2.24/2.20
    sand_g2_play (9.0)      2.55/2.48    5.06/6.17  2.73/2.64  2.49/2.43  2.67/2.84  3.43/4.51  2.48/2.40
    sand_heavy (1.0)        0.83/0.64    1.18/1.10  0.81/0.63  0.82/0.63  0.88/0.68  1.00/0.93  0.82/0.62

(``rigid_stiff_round`` has no play.) The plain operator is the worst everywhere: the links are
loaded (gravity, the ground) and do not stay where the shafts leave them. The load-gated
operator at 1 take-up is at or below the torque-sign model on every member (by 0.0-0.3 deg
over the gait, up to 0.3 near the onsets); at 2 take-ups it is lower still on 5 of the 10
(0.3-0.5 deg on the rigid members with 6-9 deg of play) and higher on ``sand_soft_round`` and
``sand_g2_play``: the gate must be chosen, and the study does so on its training members. The
rotor's inertia changes nothing (<= 0.03 deg): at 100 Hz the shaft's acceleration times 7e-3
kg m^2 is hundredths of a N m. What is left (about 2 deg with 6-9 deg of play) is neither the
play's size per joint (the description gives the mean of 2-10 deg; with each joint's true play,
a diagnosis only, the torque-sign model is 2.45 on ``rigid_nominal``, the gated 2.22) nor the
housing's compliance (0.05 deg more): on ``rigid_nominal`` the torque's sign matches the side
the link sits on in 59 % of the samples with ``|tau|`` < 0.1 N m, 64 % at 0.1-0.3, 78 % at
0.3-0.6 and 100 % above 0.6 N m (the torque is the motor's, friction and the PID's shaft
acceleration inside, the friction taken out at the servo model's nominal values).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.inputs import backlash_corrected, condition_motion
from cobra_twin.estimation.contacts.residual import MotionInput
from cobra_twin.estimation.contacts.score_family import FamilyLog, read_member, true_link_angles
from cobra_twin.estimation.contacts.score_stance import StanceRule, edges, true_stance
from cobra_twin.estimation.contacts.still import PLAY_BLEND_PERIODS, find_still_start, play_operator
from cobra_twin.ingest import open_trial

FloatArray = NDArray[np.float64]

#: the reflected rotor inertia of the physical argument (kg m^2): a coreless rotor of ~1e-7
#: kg m^2 times the gear ratio 272.5 squared; the servo model does not carry one
ROTOR_INERTIA_ARGUED_KGM2 = 1.0e-7 * 272.5**2
#: half-width of the window about the true onsets, s
NEAR_ONSET_S = 0.3


def gear_torque(t_s: FloatArray, q_shaft_rad: FloatArray, tau_nm: FloatArray, rotor_inertia_kgm2: float) -> FloatArray:
    """The torque (N, J) N m crossing the gear: ``tau_nm`` less the rotor's inertia (at the
    output, kg m^2) times the shaft's acceleration (second central difference of the shaft
    angles at ``t_s`` (N,)). ``tau_nm`` is taken to have the gear friction out already (the log's
    torque is the motor current's less the servo model's gear friction at the shaft rate,
    ``ServoModel.torque_from_current``, at ingest; the servo model carries no rotor inertia)."""
    if rotor_inertia_kgm2 < 0:
        raise ContactError(f"rotor inertia {rotor_inertia_kgm2} kg m^2 must be >= 0")
    if rotor_inertia_kgm2 == 0 or len(t_s) < 3:
        return tau_nm
    acc = np.gradient(np.gradient(q_shaft_rad, t_s, axis=0), t_s, axis=0)
    out: FloatArray = tau_nm - rotor_inertia_kgm2 * acc
    return out


def candidate_angles(motion: MotionInput, play_rad: float, link0_rad: FloatArray) -> dict[str, FloatArray]:
    """Link angles (N, J) of every candidate model, by name, from the motion's shafts and torques."""
    tau_gear = gear_torque(motion.t_s, motion.q_rad, motion.tau_nm, ROTOR_INERTIA_ARGUED_KGM2)
    return {"torque_sign": backlash_corrected(motion, play_rad).q_rad,
            "operator": play_operator(motion.q_rad, play_rad, link0_rad),
            "torque_sign_inertia": backlash_corrected(replace(motion, tau_nm=tau_gear), play_rad).q_rad}


def near_onsets(t_s: FloatArray, onsets: list[FloatArray], n_joints: int, near_s: float) -> NDArray[np.bool_]:
    """(N, J) samples within ``near_s`` of an onset of link k or k + 1 (joint k joins them)."""
    out = np.zeros((len(t_s), n_joints), dtype=bool)
    for k in range(n_joints):
        for t_on in np.concatenate([onsets[k], onsets[k + 1]]):
            out[:, k] |= np.abs(t_s - t_on) <= near_s
    return out


def _rms_deg(err: FloatArray, sel: NDArray[np.bool_]) -> float:
    return math.degrees(float(np.sqrt(np.mean(err[sel] ** 2)))) if sel.any() else float("nan")


def angle_errors(member: FamilyLog, near_s: float = NEAR_ONSET_S) -> dict[str, Any]:
    """RMS link-angle errors (deg) of every candidate on one member (see module doc)."""
    run = read_member(member)
    play = run.params.get("backlash_rad") or 0.0
    motion = run.motion
    truth_q = true_link_angles(open_trial(member.path), motion.t_s, motion.q_rad.shape[1])
    still = find_still_start(motion.t_s, motion.q_rad, play_rad=play)
    link0 = np.zeros(motion.q_rad.shape[1]) if still.found and still.straight else motion.q_rad[0]
    t_from = still.hold_s + PLAY_BLEND_PERIODS * run.period_s
    after = (motion.t_s >= t_from)[:, None] & np.ones(motion.q_rad.shape, dtype=bool)
    stance = true_stance(run.truth, motion.t_s, run.mass_kg * GRAVITY_MPS2, StanceRule())
    near = after & near_onsets(motion.t_s, edges(stance, motion.t_s, True), motion.q_rad.shape[1], near_s)
    rows: dict[str, Any] = {}
    for name, q in (candidate_angles(motion, play, link0).items() if play > 0 else []):
        low = condition_motion(replace(motion, q_rad=q)).q_rad
        rows[name] = {"rms_deg": _rms_deg(q - truth_q, after), "near_onset_rms_deg": _rms_deg(q - truth_q, near),
                      "lowpass_rms_deg": _rms_deg(low - truth_q, after),
                      "lowpass_near_onset_rms_deg": _rms_deg(low - truth_q, near)}
    return {"member": member.name, "play_deg": math.degrees(play), "from_s": t_from, "models": rows}
