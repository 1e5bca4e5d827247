"""Link angles behind the gear play over the whole gait (issue 12, stance onsets).

The encoders read the servo shafts; each link sits somewhere within half the play ``b / 2``
of its shaft. Three models of where, each from the shaft angles, the joint torques and the
robot description's play only:

- the torque-sign model (``inputs.backlash_corrected``, the detector's default):
  ``q_link = q_shaft - (b / 2) tanh(tau / take_up)``; memoryless, so wherever the torque is
  small it puts the link mid-play, whatever side it last sat on;
- the play (backlash) operator (:func:`play_operator`):
  ``link = clip(link_prev, q_shaft - b / 2, q_shaft + b / 2)``: the link stays where it lies
  until its shaft meets it from one side and then is dragged; exact for a link that does
  not move unless driven (no load, no inertia), as at a straight still start;
- the load-gated operator (:func:`load_gated_angles`): the operator while ``|tau|`` is at most
  ``gate_nm``, and the link on the loaded side (``q_shaft - (b / 2) sign(tau)``) once
  ``|tau|`` passes it: the torque-sign model with memory instead of going to mid-play at zero
  torque (a joint whose torque passes the gate has the play taken up on the side it pushes;
  when the torque falls back the link keeps that place until the shaft, turning, meets it).

The torque in the log is the motor current's torque less the servo model's gear friction at
the shaft rate (``ServoModel.torque_from_current``, at ingest): what remains beside the torque
crossing the gear is the shaft's (rotor's) inertia times its acceleration, which the servo
model does not carry (:func:`gear_torque` takes it from a caller). Measured against the
family's true link angles in ``score_play`` (the module doc there has the table): the
load-gated operator is the nearest of the three (0.0-0.5 deg RMS below the torque-sign
model's 2.1-2.8 deg with 6-9 deg of play), the plain operator the furthest (3.4-5.2), and the
rotor's inertia changes nothing.

The detector offers the load-gated operator (``ResidualDetector.play_gate_take_ups``, off by
default) and the leave-out study offers its gates (``score_family.PLAY_GATES``: None, 1, 2
take-ups, each with its own force fits) behind ``benchmarks/contact_accuracy.py --leave-out
--play-gate``. Measured there (branch playop from main d7a3225, leave-one-out): 9 of the 11
folds kept the torque-sign model on their training members; the ``ripples`` fold and the
``sand_firm_light`` fold chose 1 take-up (training hold objective 2.093 -> 2.119, 2.092 ->
2.233), and held out both fell: ``ripples`` state F1 at 2 % / onset F1 within 5 % of the
period / lift-off F1 / duty error .888/.64/.69/.023 -> .867/.50/.63/.010, ``sand_firm_light``
.949/.67/.62/.016 -> .774/.09/.04/.351 (first lift-off +60 -> +1360 ms; the fold also moved its
sand constants to the stance depth's full mid-point and switch cost 20). Targets met, of 11
(without -> with): state F1 at 1 / 2 / 5 % 11 / 11 / 10 -> 10 / 10 / 9, onset 0 -> 0, duty 8 -> 7,
first lift-off 9 -> 8, beats the baseline 7 -> 7; the other nine members' figures are unchanged;
mean held-out hold objective rigid 1.998 -> 1.966, sand 1.884 -> 1.297. The shipped detector
(``events.GAP_FUSION``) with the gate on (``--shipped-play-gate 1`` / ``2``) is worse than
without on the family as a whole: mean hold objective rigid 1.909 -> 1.875 / 1.766, sand
2.028 -> 1.677 / 1.957; onset F1 within 5 % of the period up on 1 / 3 of the 11 members and down
on 8 / 7 (``sand_nominal`` .71 -> .51 / .65, ``sand_firm_light`` .67 -> .31 / .75, ``sand_soft_round``
.27 -> .34 / .21); targets met 1 onset, 7 duty, 10 first lift-off -> 0 / 1, 6 / 6, 7 / 9.

So link angles 0.2-0.5 deg nearer the truth do not carry to the onsets: the oracle's gain
(true angles, ``--joint-truth``) needs the whole 2 deg that is left, most of it where the
joint's torque is under 0.6 N m and its sign says little about the side of the play the link
sits on (``score_play``); a model that only remembers the last side (the link a fixed half-play
from its shaft on the side of the last torque past the gate) is further still from the truth
(at or above the torque-sign model on 10, 10 and 8 of the 10 members with play at 0.5, 1 and 2
take-ups; ``rigid_nominal`` 2.72 / 2.57 / 2.50 deg against 2.46; measured in a scratch script,
not kept). ``analyze`` does not ship the option.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ContactError

FloatArray = NDArray[np.float64]


def _check(q_shaft_rad: FloatArray, tau_nm: FloatArray | None, play_rad: float) -> None:
    if q_shaft_rad.ndim != 2:
        raise ContactError(f"shaft angles have shape {q_shaft_rad.shape}; give (N, J)")
    if tau_nm is not None and tau_nm.shape != q_shaft_rad.shape:
        raise ContactError(f"torques {tau_nm.shape} and shaft angles {q_shaft_rad.shape} differ in shape")
    if not 0 <= play_rad < np.radians(20.0):
        raise ContactError(f"play {np.degrees(play_rad):.1f} deg is outside [0, 20) deg")


def play_operator(q_shaft_rad: FloatArray, play_rad: float, link0_rad: FloatArray | None = None) -> FloatArray:
    """Link angles (N, J) rad of the play operator from shaft angles ``q_shaft_rad`` (N, J).

    ``link = clip(link_prev, q_shaft - b/2, q_shaft + b/2)`` with ``b`` = ``play_rad``, from
    ``link0_rad`` (J,) (None: the first shaft angles, the play centred).
    """
    return load_gated_angles(q_shaft_rad, None, play_rad, np.inf, link0_rad)


def load_gated_angles(q_shaft_rad: FloatArray, tau_nm: FloatArray | None, play_rad: float, gate_nm: float,
                      link0_rad: FloatArray | None = None) -> FloatArray:
    """Link angles (N, J) rad of the load-gated play operator (see module doc).

    Parameters
    ----------
    q_shaft_rad : (N, J) shaft (encoder) angles, rad.
    tau_nm : (N, J) joint torques, N m (positive: the shaft pushes the link towards negative
        angles relative to it, as in ``inputs.backlash_corrected``); None: the plain operator.
    play_rad : the whole play ``b``, rad (the robot description's).
    gate_nm : ``|tau|`` above which the link sits on the loaded side, N m (inf: never).
    link0_rad : (J,) the links' angles before the first sample (None: the first shaft angles).
    """
    _check(q_shaft_rad, tau_nm, play_rad)
    half = 0.5 * play_rad
    link = (q_shaft_rad[0] if link0_rad is None else np.asarray(link0_rad, float)).copy()
    out = np.empty_like(q_shaft_rad)
    lo, hi = q_shaft_rad - half, q_shaft_rad + half
    loaded = None if tau_nm is None or not np.isfinite(gate_nm) else np.abs(tau_nm) > gate_nm
    side = None if tau_nm is None else q_shaft_rad - half * np.sign(tau_nm)
    for i in range(len(q_shaft_rad)):
        link = np.minimum(np.maximum(link, lo[i]), hi[i])
        if loaded is not None and side is not None:
            link = np.where(loaded[i], side[i], link)
        out[i] = link
    return out


def gear_torque(t_s: FloatArray, q_shaft_rad: FloatArray, tau_nm: FloatArray, rotor_inertia_kgm2: float) -> FloatArray:
    """The torque (N, J) N m crossing the gear: ``tau_nm`` less the rotor's inertia (at the
    output, kg m^2) times the shaft's acceleration (second central difference of the shaft
    angles at ``t_s`` (N,)). ``tau_nm`` is taken to have the gear friction out already (see
    module doc)."""
    if rotor_inertia_kgm2 < 0:
        raise ContactError(f"rotor inertia {rotor_inertia_kgm2} kg m^2 must be >= 0")
    if rotor_inertia_kgm2 == 0 or len(t_s) < 3:
        return tau_nm
    acc = np.gradient(np.gradient(q_shaft_rad, t_s, axis=0), t_s, axis=0)
    out: FloatArray = tau_nm - rotor_inertia_kgm2 * acc
    return out
