"""Joint compliance of a trial, read from the trial itself: loaded links lie on rigid ground.

The encoder reads the servo shaft; the link sits behind the gear play and a torsion spring
(the 3-D-printed housing), so the link angle is ``q_link = q_shaft - play(tau) - c * tau``
with ``c`` the housing's compliance (rad per N m). The robot description names the play
(:func:`~cobra_twin.estimation.contacts.inputs.backlash_corrected` takes it out) but not the
spring. Along a 12-link chain a fraction of a degree per joint adds up: on the stand-in
family's play-free member (``rigid_stiff_round``) the measured shaft angles put the links the
truth has in stance up to 3 cm above the ground plane (90th percentile of the gap over the
gait; 6 mm from the true link angles).

On rigid ground a loaded link touches the plane under the body: its kinematic gap is zero.
So the compliance is the one that brings the links the force fit finds loaded down onto the
plane: of the candidates (:data:`COMPLIANCE_GRID_RAD_PER_NM`), the one whose mean gap over
the loaded link-samples of the gait is least. Where the fit's forces are wrong the choice is
the less sharp, not biased: a link the fit loads wrongly is as likely to be raised as lowered
by a spring. ``c = 0`` is a candidate, so a trial whose shafts already give the best
kinematics keeps them (on ``rigid_nominal``, whose play dominates, it is chosen).

The least mean gap is itself a figure of the trial, its gap level (:func:`gap_level`): how
far above the plane its kinematics put a link that carries load (3.1 mm on
``rigid_stiff_round`` once the springs are out, 9.6 mm on ``rigid_nominal`` behind its play).
The detector's second force fit lets its gap prior grow tenfold at that level (in place of a
fixed 1 cm), and a rigid gap fusion with a ``depth_fraction`` puts its mid-point at that
fraction of the trial's level (the leave-out study offers such fusions beside fixed mid-points,
``score_family.depth_candidates``), so that a trial with sharper kinematics gets a sharper gap
term.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.depth import StanceDepth
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.events import lowpass
from cobra_twin.estimation.contacts.isolate import (
    FLAT_SUPPORT_SOFTNESS_M,
    IsolationConfig,
    candidate_points,
    link_gaps,
)
from cobra_twin.estimation.contacts.residual import MotionInput, motion_rows, prepare

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: compliances tried (rad per N m): 0 (a stiff joint) to 1/50 rad/N m (a housing deflecting
#: 1.1 deg per N m: at the 1-2 N m a joint carries in the gait, more than the paper's play)
COMPLIANCE_GRID_RAD_PER_NM: tuple[float, ...] = tuple(float(c) for c in np.arange(0.0, 0.0201, 0.001))
#: the calibration reads every STRIDE-th sample (one number per trial)
STRIDE = 4
#: a link is surely loaded above this share of the robot's weight: four times the middle of
#: the force-plate stance thresholds (2 %, ``score_stance``), where the gap fusion's force term
#: (mid-point 2 % of the weight, clip 3) is at its clip; a third of what one of the 3-5 links
#: in stance carries on average
LOADED_WEIGHT_FRACTION = 0.08
#: the least gap level (m): the candidate points resolve a shell's flat no finer than their
#: soft minimum (``isolate.FLAT_SUPPORT_SOFTNESS_M``), so a level under it is that resolution
MIN_GAP_LEVEL_M = FLAT_SUPPORT_SOFTNESS_M


@dataclass(frozen=True)
class JointCompliance:
    """A trial's joint compliance: ``c_rad_per_nm`` (the chosen candidate), the mean gap (m)
    of the loaded link-samples at each candidate (``objective_m``, same order as
    ``candidates``), and how many link-samples were loaded (0: not calibrated, ``c`` 0)."""

    c_rad_per_nm: float
    candidates: tuple[float, ...]
    objective_m: tuple[float, ...]
    n_loaded: int

    @property
    def gap_level_m(self) -> float:
        """Mean gap (m) of the loaded link-samples at the chosen compliance: how far above the
        plane the trial's kinematics put a link that carries load, at least
        :data:`MIN_GAP_LEVEL_M` (NaN: none loaded)."""
        if not self.n_loaded:
            return float("nan")
        return max(float(self.objective_m[self.candidates.index(self.c_rad_per_nm)]), MIN_GAP_LEVEL_M)


def compliance_corrected(motion: MotionInput, c_rad_per_nm: float) -> MotionInput:
    """``motion`` with link angles ``q - c * tau`` (the spring's deflection taken out); the
    rates are left to the conditioning that follows (:func:`inputs.condition_motion`)."""
    if not c_rad_per_nm:
        return motion
    if not c_rad_per_nm > 0:
        raise ContactError(f"joint compliance {c_rad_per_nm} rad/N m; give a non-negative one")
    return replace(motion, q_rad=motion.q_rad - c_rad_per_nm * motion.tau_nm)


def calibrate_compliance(model: ChainModel, conditioned: MotionInput, loaded: BoolArray, from_s: float,
                         isolation: IsolationConfig, cutoff_hz: float | None,
                         candidates: tuple[float, ...] = COMPLIANCE_GRID_RAD_PER_NM) -> JointCompliance:
    """The trial's compliance (see module doc).

    Parameters
    ----------
    conditioned : the motion the force fit ran on (play taken out, low-passed at ``cutoff_hz``).
    loaded : (M, L) link-samples found loaded at every :data:`STRIDE`-th sample of
        ``conditioned`` (M of them; see :func:`calibration_rows`).
    from_s : the gait's start (the still start's end, s): before it the torques hold still
        and say nothing about the spring.
    cutoff_hz : the conditioning's low-pass, applied to the torques too, so that the
        deflection taken out is that of the gait band the angles keep.
    """
    rows = calibration_rows()
    t = conditioned.t_s[rows]
    if loaded.shape != (len(t), model.n_links):
        raise ContactError(f"loaded mask {loaded.shape}; expected {(len(t), model.n_links)} (every {STRIDE}th sample)")
    use = loaded & (t >= from_s)[:, None]
    n_loaded = int(use.sum())
    if n_loaded == 0:
        return JointCompliance(0.0, candidates, tuple(float("nan") for _ in candidates), 0)
    sub = motion_rows(conditioned, rows)
    tau = lowpass(conditioned.tau_nm, conditioned.t_s, cutoff_hz)[rows]
    objective = []
    for c in candidates:
        prep = prepare(model, replace(sub, q_rad=sub.q_rad - c * tau))
        gap = link_gaps(candidate_points(model, prep, isolation), isolation.fit_ground_plane)
        objective.append(float(gap[use].mean()))
    best = int(np.argmin(objective))
    return JointCompliance(float(candidates[best]), candidates, tuple(objective), n_loaded)



def calibration_rows() -> slice:
    """The samples the calibration reads: every :data:`STRIDE`-th."""
    return slice(None, None, STRIDE)


def gap_level(compliance: JointCompliance | None) -> StanceDepth:
    """The trial's gap level on rigid ground (:attr:`JointCompliance.gap_level_m`) as the
    fusion's trial-own gap statistic (``events.GapFusion.at_depth``: on rigid ground the
    "depth" a loaded link shows is its kinematics' error, not a sinkage); NaN without one."""
    level = float("nan") if compliance is None else compliance.gap_level_m
    ok = np.isfinite(level) and level > 0
    return StanceDepth(level if ok else float("nan"), float("nan"), 0.0)


def loaded_links(fn_n: FloatArray, weight_n: float, fraction: float = LOADED_WEIGHT_FRACTION) -> BoolArray:
    """(N, L) link-samples whose normal force ``fn_n`` (N, L) is at least ``fraction`` of the
    robot's weight ``weight_n`` (N): the links the fit is surest carry load."""
    if not weight_n > 0:
        raise ContactError(f"robot weight {weight_n} N; a positive one is needed to tell loaded links")
    out: BoolArray = fn_n >= fraction * weight_n
    return out
