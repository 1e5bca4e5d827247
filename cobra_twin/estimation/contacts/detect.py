"""Contact detectors behind one Protocol, chosen by name from a small registry.

- ``observer``: momentum-observer residual -> friction-cone force fit -> contact state: on a
  ground of known kind (rigid, deformable) force and kinematic gap decoded together (see
  ``events.GapFusion``), otherwise a hysteresis on the force.
- ``inverse-dynamics``: the same with the direct inverse-dynamics residual.
- ``quasi-static``: the same with gravity and torques only (no inertial terms), to show
  what the dynamics add.
- ``threshold``: the naive baseline, hysteresis on |measured torque| of the joints next to
  each link, against that link's own median (on above 1.2 x, off at or below 1 x; no
  dynamics model).

Detectors see only measured motion (:class:`MotionInput`), never contact truth.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.compliance import (
    JointCompliance,
    calibrate_compliance,
    calibration_rows,
    compliance_corrected,
    gap_level,
    loaded_links,
)
from cobra_twin.estimation.contacts.depth import StanceDepth, stance_depth
from cobra_twin.estimation.contacts.dynamics import G_WORLD_MPS2, ChainModel
from cobra_twin.estimation.contacts.events import (
    HysteresisConfig,
    GAP_FUSION,
    GapFusion,
    contact_state,
    fused_contact_state,
    dominant_period_s,
    duty_factors,
    events_table,
    remove_short,
    hysteresis,
    lowpass,
)
from cobra_twin.estimation.contacts.inputs import backlash_corrected, condition_motion
from cobra_twin.estimation.contacts.isolate import ForceEstimate, IsolationConfig, isolate
from cobra_twin.estimation.contacts.junction import is_round_shell
from cobra_twin.estimation.contacts.play_gap import gap_play_sigma
from cobra_twin.estimation.contacts.play_fit import PLANES, PlayFit
from cobra_twin.estimation.contacts.play_fit_guard import falls_back, fit_from_first, fit_thresholds, still_misfit
from cobra_twin.estimation.contacts.still import (
    PLAY_BLEND_PERIODS,
    PLAY_FRACTION,
    StillStart,
    find_still_start,
    play_operator_angles,
)
from cobra_twin.estimation.contacts.residual import (
    DEFAULT_OBSERVER_GAIN_PER_S,
    MotionInput,
    Prepared,
    Residual,
    inverse_dynamics_residual,
    momentum_observer,
    prepare,
    quasi_static_residual,
)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ContactEstimate:
    """What a detector infers for one trial.

    Attributes
    ----------
    t_s : (N,) s; link_names : (L,); signal : (N, L) what the hysteresis ran on (estimated
    normal force in N for the residual methods, |torque| in N m for the baseline);
    state : (N, L) bool; events : onset/lift-off table (see ``events.events_table``);
    duty_per_link : (L,); duty_per_cycle : DataFrame; period_s : gait period used (or None);
    thresholds : dict with sigma / on / off; method : detector name; forces : the force fit
    (residual methods only).
    """

    t_s: FloatArray
    link_names: tuple[str, ...]
    signal: FloatArray
    state: NDArray[np.bool_]
    events: pd.DataFrame
    duty_per_link: FloatArray
    duty_per_cycle: pd.DataFrame
    period_s: float | None
    thresholds: dict[str, Any]
    method: str
    forces: ForceEstimate | None = None

    @property
    def duty_factor(self) -> float:
        """Mean over links of the fraction of time in contact."""
        return float(self.duty_per_link.mean())

    def timeline(self) -> pd.DataFrame:
        """Per-link contact timeline: t_s, contact_XX (bool), fn_XX_n (or score_XX)."""
        ids = [n.split("_")[-1] for n in self.link_names]
        unit = "fn_{}_n" if self.forces is not None else "score_{}"
        data: dict[str, Any] = {"t_s": self.t_s}
        data.update({f"contact_{i}": self.state[:, j] for j, i in enumerate(ids)})
        data.update({unit.format(i): self.signal[:, j] for j, i in enumerate(ids)})
        return pd.DataFrame(data)


class ContactDetector(Protocol):
    """A contact detector: measured motion in, per-link contact estimate out."""

    @property
    def name(self) -> str:
        """The detector's registry name (observer, inverse-dynamics, ...)."""
        ...

    def detect(self, motion: MotionInput, period_s: float | None = None) -> ContactEstimate:
        """Infer contact for one trial; ``period_s`` (gait period) for per-cycle duty factors."""
        ...


def _finish(name: str, model_links: tuple[str, ...], motion: MotionInput, signal: FloatArray,
            state: NDArray[np.bool_], period_s: float | None, thr: dict[str, Any],
            forces: ForceEstimate | None) -> ContactEstimate:
    period = period_s if period_s else dominant_period_s(motion.q_rad, motion.t_s)
    per_link, per_cycle = duty_factors(state, motion.t_s, period)
    return ContactEstimate(
        t_s=motion.t_s, link_names=model_links, signal=signal, state=state,
        events=events_table(state, motion.t_s, signal, model_links), duty_per_link=per_link,
        duty_per_cycle=per_cycle, period_s=period, thresholds=thr, method=name, forces=forces,
    )


#: a force fit's prepared chain, residual and forces
ForceFitParts = tuple[Prepared, Residual, ForceEstimate]


@dataclass(frozen=True)
class ForceFit:
    """What the residual detector computes before deciding contact: the motion it ran on, the
    prepared chain and residual, the force fit (normal force low-passed and clipped at 0), and
    the trial's stance depth (None where the detector's fusion does not read one), the
    joint compliance read from the trial (None where the detector does not read one; see
    ``compliance``), and the gaps' uncertainty from the gear play (N, L) m (None where the
    detector does not read it; see ``play_gap``)."""

    motion: MotionInput
    prep: Prepared
    residual: Residual
    forces: ForceEstimate
    depth: StanceDepth | None
    compliance: JointCompliance | None = None
    gap_sigma_m: FloatArray | None = None
    # the contact constraint's plane slopes (dz/dx, dz/dy) where its plane is the trial's, and where
    # it ran its loaded links' misfit to one plane through the still start (m; ``play_fit_guard.still_misfit``)
    play_tilt: FloatArray | None = None
    play_misfit: float | None = None


#: the play fit as ``analyze`` ships it (``stage.ContactConfig.play_fit``; the detector's own
#: defaults leave it off): the contact constraint's gap scatter and its guard, m. Held out on the
#: stand-in family (``benchmarks/contact_accuracy.py --leave-out``) the folds chose a guard in all
#: 11 and 5 mm with 12 mm in most; with them the built-in fusion meets the onset target on 5
#: members against 1 and no count falls (see ``play_fit_guard``). Off where the trial has no
#: straight still start (``play_fit_guard.falls_back``)
SHIPPED_PLAY_FIT_GAP_M = 0.005
SHIPPED_PLAY_FIT_GUARD_M = 0.012


def shipped_play_fit() -> dict[str, float]:
    """The residual detectors' keyword arguments of the play fit as shipped (see above)."""
    return {"play_fit_gap_m": SHIPPED_PLAY_FIT_GAP_M, "play_fit_guard": SHIPPED_PLAY_FIT_GUARD_M}


#: the junction model's margin as ``analyze`` ships it on rigid ground (``stage.ContactConfig.junction``;
#: ``junction``: only where the robot description's shell is round). Held out on the stand-in
#: family (``benchmarks/contact_accuracy.py --leave-out``, the grid offering it on rigid ground
#: beside the play fit) every rigid fold chose it (2 mm in 4, 1 mm in 2; 2 mm on all members),
#: and no rigid member's figure fell; on sand it is not offered (one round member: nothing to
#: choose it on, and shipped it scored ``sand_soft_round`` lower)
SHIPPED_JUNCTION_MARGIN_M = 0.002


def shipped_junction(ground: str | None, margin_m: float | None = SHIPPED_JUNCTION_MARGIN_M
                     ) -> dict[str, IsolationConfig]:
    """The residual detectors' keyword arguments of the junction model as shipped on ``ground``
    (the kind of ground, ``ground_kind``): rigid ground only, else none; ``margin_m``: in place of
    the shipped margin (None: off), for a study scoring the shipped detector with another."""
    if ground != "rigid" or margin_m is None:
        return {}
    return {"isolation": IsolationConfig(junction_margin_m=margin_m)}


@dataclass(frozen=True)
class ResidualDetector:
    """Residual (observer or inverse dynamics) + force isolation + hysteresis."""

    model: ChainModel
    residual: str = "observer"
    observer_gain_per_s: float = DEFAULT_OBSERVER_GAIN_PER_S
    isolation: IsolationConfig = field(default_factory=IsolationConfig)
    hysteresis: HysteresisConfig = field(default_factory=HysteresisConfig)
    motion_cutoff_hz: float | None = 3.0
    # the paper's servos have "up to 10 deg" of play ("Experiments"); half that as nominal
    backlash_rad: float | None = math.radians(5.0)
    force_cutoff_hz: float | None = None
    # the kind of ground, "rigid" or "deformable" (see ground_kind()): gap evidence joins the
    # force with that ground's GAP_FUSION constants (or ``fusion``); None: force alone
    ground: str | None = None
    fusion: GapFusion | None = None
    # hold every link down through a still start of a straight robot (see ``still``), and
    # after it until a shaft has turned through this share of the gear play
    still_start: bool = True
    still_play_fraction: float = PLAY_FRACTION
    # from a straight still start, the link angles through the play taken up (the play
    # operator, see ``still.play_operator_angles``) until the hold ends, blended into the
    # torque-sign model over this many gait periods after it (None: the torque-sign model alone)
    still_play_blend_periods: float | None = PLAY_BLEND_PERIODS
    # on rigid ground, read the joints' compliance and the loaded links' gap level from the
    # trial (loaded links lie on the plane, see ``compliance``) and fit again with the springs'
    # deflection taken out and the gap prior's scale at that level: True always, False never,
    # None where the fusion reads the level (a rigid fusion with a ``depth_fraction``)
    rigid_calibration: bool | None = None
    # the fit also gives the gaps' uncertainty from the gear play (``play_gap``): True always
    # (a study whose candidate fusions may read it), None where the fusion reads it
    play_gap_sigma: bool | None = None
    # the link angles behind the play refitted to the contact constraint (``play_fit``): after a
    # first fit, the links it finds loaded put onto a level ground plane up to this scatter (m),
    # then the fit run again on those angles; None: off
    play_fit_gap_m: float | None = None
    # that plane level in the head attitude's world frame (``level``), or tilted as the trial's
    # loaded links show (``trial``: ``play_fit.plane_tilt``; ``joint``: that tilt fitted with the
    # play offsets); neither tilted plane did better on slopes or held out (see ``play_fit``)
    play_fit_plane: str = "level"
    # fall back to the first pass where the loaded links lie further off one plane through the still
    # start (m; ``play_fit_guard.still_misfit``, ``falls_back``: ripples, steep slopes) or where the
    # trial has no straight still start to show it; None: no guard
    play_fit_guard: float | None = None

    def __post_init__(self) -> None:
        if self.play_fit_plane not in PLANES:
            raise ContactError(f"play fit plane {self.play_fit_plane!r}; use one of {', '.join(PLANES)}")
        if self.play_fit_gap_m is not None and not self.play_fit_gap_m > 0:
            raise ContactError(f"play fit gap scatter {self.play_fit_gap_m} m must be > 0 (None: off)")
        if self.play_fit_guard is not None and not self.play_fit_guard > 0:
            raise ContactError(f"play fit guard {self.play_fit_guard} m must be > 0 (None: no guard)")
        if self.ground is not None and self.ground not in GAP_FUSION:
            raise ContactError(f"unknown ground {self.ground!r}; use one of {list(GAP_FUSION)} or None")

    @property
    def name(self) -> str:
        return self.residual

    def detect(self, motion: MotionInput, period_s: float | None = None) -> ContactEstimate:
        return self.decide(self.fit(motion), period_s)

    def effective_fusion(self) -> GapFusion | None:
        """The gap fusion this detector decodes with (``fusion``, else its ground's constants)."""
        return self.fusion or (GAP_FUSION[self.ground] if self.ground is not None else None)

    def fit(self, motion: MotionInput, first: ForceFit | None = None) -> ForceFit:
        """Residual and force fit of one trial (the costly part), and its stance depth where
        this detector's fusion reads one; :meth:`decide` turns it into contact states. On
        rigid ground (see ``rigid_calibration``) the fit runs twice: once on the
        play-corrected angles, whose loaded links give the joints' compliance and the trial's
        gap level (:func:`calibrate_compliance`), then with the springs' deflection taken out
        and the force fit's gap prior growing tenfold at that level (``IsolationConfig.gap_scale_m``:
        a link as far above the plane as a loaded link typically shows needs ten times the
        evidence to carry load; 1 cm by default, the trial's own figure here). With
        ``play_fit_gap_m`` all that runs twice, the second time on the link angles of the contact
        constraint from the first's loaded links (:meth:`_play_fit`); ``first``: that first fit
        where already made (the fit of this detector without the play fit), reused."""
        corrected = self._link_angles(motion)
        if self.play_fit_gap_m is None or not self.backlash_rad:
            return self._fit_angles(motion, corrected)
        out = self._fit_angles(motion, corrected) if first is None else first
        misfit = still_misfit(self.model, motion, self._still(motion), float(self.backlash_rad or 0.0), out.forces.fn_n,
                              self.isolation, self.motion_cutoff_hz)
        if falls_back(misfit, self.play_fit_guard):  # the ground not shown to be one plane: the first pass
            return replace(out, play_misfit=misfit)
        # the stance depth stays the first pass's: the constraint lays the loaded links onto one
        # plane, so the second pass's gaps no longer show how far they sink below one another
        fitted = self._play_fit(motion, corrected, out)
        again = self._fit_angles(motion, replace(corrected, q_rad=fitted.q_link_rad), out.depth)
        return replace(again, play_misfit=misfit, play_tilt=None if self.play_fit_plane == "level" else fitted.tilt)

    def _play_fit(self, motion: MotionInput, corrected: MotionInput, first: ForceFit) -> PlayFit:
        """The contact constraint's link angles from ``first``'s loaded links (``play_fit_guard.fit_from_first``)."""
        return fit_from_first(self.model, motion, corrected, first.forces.fn_n, self._operator_hand_over(motion),
                              float(self.backlash_rad or 0.0),
                              self.isolation, self.motion_cutoff_hz, float(self.play_fit_gap_m or 0.0),
                              self.play_fit_plane)

    def _fit_angles(self, motion: MotionInput, corrected: MotionInput, depth: StanceDepth | None = None) -> ForceFit:
        """The whole of :meth:`fit` on the link angles ``corrected`` (with the stance depth
        ``depth`` where given, else read from this fit where the fusion reads one)."""
        conditioned = condition_motion(corrected, self.motion_cutoff_hz)
        compliance = None
        if not self._calibrates():
            prep, res, forces = self._fit_conditioned(conditioned, self.isolation)
        else:
            compliance, (prep, res, forces) = self._calibration(conditioned, motion)
            if compliance.n_loaded:
                conditioned = condition_motion(compliance_corrected(corrected, compliance.c_rad_per_nm),
                                               self.motion_cutoff_hz)
                isolation = self.isolation if self.isolation.gap_scale_m is None \
                    else replace(self.isolation, gap_scale_m=compliance.gap_level_m)
                prep, res, forces = self._fit_conditioned(conditioned, isolation)
        out = ForceFit(motion, prep, res, forces, None, compliance)
        fusion = self.effective_fusion()
        if self.play_gap_sigma or (self.play_gap_sigma is None and fusion is not None and fusion.play_sigma):
            out = replace(out, gap_sigma_m=gap_play_sigma(prep, self.isolation, self.backlash_rad))
        if fusion is None or fusion.depth_fraction is None:
            return out
        return replace(out, depth=self._depth(out) if depth is None else depth)

    def _link_angles(self, motion: MotionInput) -> MotionInput:
        """``motion`` with its shaft angles turned into link angles behind the gear play: the
        torque-sign model with the still start's play taken up (:meth:`_play_taken_up`);
        ``motion`` without play."""
        return self._play_taken_up(motion, backlash_corrected(motion, self.backlash_rad))

    def _play_taken_up(self, motion: MotionInput, corrected: MotionInput) -> MotionInput:
        """``corrected`` (the torque-sign model's link angles) with a straight still start's
        play taken up from the links lying straight (:func:`play_operator_angles`), handed
        back to ``corrected`` over ``still_play_blend_periods`` of the trial's gait period
        (see ``still``); ``corrected`` where the detector does not hold the still start, the
        robot does not lie straight or has no play."""
        hand = self._operator_hand_over(motion)
        if hand is None:
            return corrected
        still, blend = hand
        return replace(corrected, q_rad=play_operator_angles(motion.t_s, motion.q_rad, corrected.q_rad, still,
                                                             float(self.backlash_rad or 0.0), blend))

    def _operator_hand_over(self, motion: MotionInput) -> tuple[StillStart, float] | None:
        """The straight still start whose play operator :meth:`_play_taken_up` runs, and its
        hand-over (s); None where it does not run."""
        if self.still_play_blend_periods is None or not (self.still_start and self.backlash_rad):
            return None
        still = self._still(motion)
        if not (still.found and still.straight):
            return None
        period = dominant_period_s(motion.q_rad, motion.t_s)
        return still, (self.still_play_blend_periods * period if period else 0.0)

    def _calibration(self, conditioned: MotionInput, motion: MotionInput) -> tuple[JointCompliance, ForceFitParts]:
        """The joints' compliance and gap level from a first force fit of the play-corrected,
        conditioned motion, and that fit."""
        parts = self._fit_conditioned(conditioned, self.isolation)
        weight = self.model.total_mass_kg * abs(float(G_WORLD_MPS2[2]))
        loaded = loaded_links(parts[2].fn_n[calibration_rows()], weight)
        return calibrate_compliance(self.model, conditioned, loaded, self._still(motion).end_s, self.isolation,
                                    self.motion_cutoff_hz), parts

    def _residual(self, prep: Prepared) -> Residual:
        if self.residual == "observer":
            return momentum_observer(prep, self.observer_gain_per_s)
        if self.residual == "inverse-dynamics":
            return inverse_dynamics_residual(prep)
        if self.residual == "quasi-static":
            return quasi_static_residual(prep)
        raise ContactError(f"unknown residual {self.residual!r}; use observer, inverse-dynamics or quasi-static")

    def _calibrates(self) -> bool:
        """Whether :meth:`fit` reads the joints' compliance and the gap level (see ``rigid_calibration``)."""
        if self.ground != "rigid" or self.rigid_calibration is False:
            return False
        fusion = self.effective_fusion()
        return bool(self.rigid_calibration) or (fusion is not None and fusion.depth_fraction is not None)

    def _fit_conditioned(self, conditioned: MotionInput, isolation: IsolationConfig) -> ForceFitParts:
        """The residual and the force fit (normal force low-passed, clipped at 0) on a motion
        already corrected and conditioned."""
        prep = prepare(self.model, conditioned)
        res = self._residual(prep)
        forces = isolate(self.model, prep, res, isolation)
        # the per-sample fit hands load between neighbours from one sample to the next;
        # a zero-phase low-pass (offline, no lag) keeps the contact episodes whole
        fn = np.maximum(lowpass(forces.fn_n, conditioned.t_s, self.force_cutoff_hz), 0.0)
        return prep, res, replace(forces, fn_n=fn)

    def _depth(self, fit: ForceFit) -> StanceDepth:
        if self.ground == "rigid":  # the loaded links' gap level (see ``compliance``)
            return gap_level(fit.compliance)
        still = self._still(fit.motion)
        return stance_depth(self.model, fit.prep, fit.residual, self.isolation, fit.forces.gap_m, still.end_s)

    def _still(self, motion: MotionInput) -> StillStart:
        if not self.still_start:
            return StillStart(0.0, False, 0.0)
        return find_still_start(motion.t_s, motion.q_rad, play_rad=self.backlash_rad,
                                play_fraction=self.still_play_fraction)

    def decide(self, fit: ForceFit, period_s: float | None = None) -> ContactEstimate:
        """Contact states from a force fit (of this detector's residual and isolation) with
        this detector's fusion and still-start hold."""
        motion, fn, gap = fit.motion, fit.forces.fn_n, fit.forces.gap_m
        fusion = self.effective_fusion()
        still = self._still(motion)
        down = (motion.t_s < still.hold_s) if still.straight else None
        depth = None
        if fusion is not None and fusion.depth_fraction is not None:
            depth = fit.depth if fit.depth is not None else self._depth(fit)
            fusion = fusion.at_depth(depth.depth_m)
        if fusion is not None:
            gap_sigma = None if not fusion.play_sigma else fit.gap_sigma_m if fit.gap_sigma_m is not None \
                else gap_play_sigma(fit.prep, self.isolation, self.backlash_rad)
            state, sigma, on, off = fused_contact_state(fn, gap, self.hysteresis, fusion, down,
                                                        self.model.total_mass_kg * abs(float(G_WORLD_MPS2[2])),
                                                        gap_sigma)
        else:
            state, sigma, on, off = contact_state(fn, motion.t_s, self.hysteresis)
            if down is not None:
                state[down] = True
        thr = {"sigma_n": sigma, "on_n": on, "off_n": off, "ground": self.ground,
               "still_start_end_s": still.end_s, "still_start_straight": still.straight,
               "still_hold_s": still.hold_s,
               # the gait periods over which the fit's play operator hands over (None: not used)
               "still_play_blend_periods": self.still_play_blend_periods
               if still.found and still.straight and self.backlash_rad else None,
               # the contact constraint's gap scatter (m), its plane's slopes, its guard (where used)
               **fit_thresholds(self.play_fit_gap_m if self.backlash_rad else None, fit.play_tilt, fit.play_misfit,
                                self.play_fit_guard),
               # the junction model's margin (m), only where it acts (a round shell: ``junction``)
               **({"junction_margin_m": self.isolation.junction_margin_m}
                  if self.isolation.junction_margin_m is not None and is_round_shell(self.model) else {}),
               # the joints' compliance read from the trial (rad/N m; None: not read)
               "joint_compliance_rad_per_nm": None if fit.compliance is None else fit.compliance.c_rad_per_nm,
               # the loaded links' mean gap at it (m; the force fit's gap prior scale; None: not read)
               "gap_level_m": None if fit.compliance is None or not fit.compliance.n_loaded
               else fit.compliance.gap_level_m,
               # the trial's stance depth (m) where the fusion reads it; None: not read or not found
               "stance_depth_m": depth.depth_m if depth is not None and np.isfinite(depth.depth_m) else None,
               "gap_fusion": None if fusion is None else {"gap_mid_m": fusion.gap_mid_m,
                                                          "gap_scale_m": fusion.gap_scale_m,
                                                          "switch_cost": fusion.switch_cost,
                                                          "force_weight_fraction": fusion.force_weight_fraction,
                                                          "gap_clip_on": fusion.gap_clip_on,
                                                          "play_sigma": fusion.play_sigma}}
        return _finish(self.name, self.model.link_names, motion, fn, state, period_s, thr, fit.forces)


@dataclass(frozen=True)
class TorqueThresholdDetector:
    """Naive baseline: a link touches when the mean |torque| of its neighbouring joints is
    above that score's median over the trial (on above 1.2 x the median, off at or below it)."""

    link_names: tuple[str, ...]
    hysteresis: HysteresisConfig = field(default_factory=HysteresisConfig)
    name: str = "threshold"

    def detect(self, motion: MotionInput, period_s: float | None = None) -> ContactEstimate:
        tau = np.abs(motion.tau_nm)
        n, nj = tau.shape
        L = nj + 1
        score = np.zeros((n, L))
        for link in range(L):
            adj = [j for j in (link - 1, link) if 0 <= j < nj]
            score[:, link] = tau[:, adj].mean(axis=1)
        med = np.median(score, axis=0)
        state = remove_short(hysteresis(score, 1.2 * med, med), motion.t_s, self.hysteresis.min_dwell_s)
        thr = {"on_nm": (1.2 * med).tolist(), "off_nm": med.tolist()}
        return _finish(self.name, self.link_names, motion, score, state, period_s, thr, None)


def _observer(model: ChainModel, **kw: Any) -> ContactDetector:
    return ResidualDetector(model, "observer", **kw)


def _inverse_dynamics(model: ChainModel, **kw: Any) -> ContactDetector:
    return ResidualDetector(model, "inverse-dynamics", **kw)


def _quasi_static(model: ChainModel, **kw: Any) -> ContactDetector:
    return ResidualDetector(model, "quasi-static", **kw)


def _threshold(model: ChainModel, **kw: Any) -> ContactDetector:
    return TorqueThresholdDetector(model.link_names, **kw)


DETECTORS: dict[str, Callable[..., ContactDetector]] = {
    "observer": _observer,
    "inverse-dynamics": _inverse_dynamics,
    "quasi-static": _quasi_static,
    "threshold": _threshold,
}


#: trial-metadata terrains and the kind of ground each is (a heightfield is rigid ground whose
#: gentle relief the plane fitted under the body follows; slopes get the force alone)
GROUND_OF_TERRAIN = {"rigid": "rigid", "sand": "deformable", "heightfield": "rigid"}


def ground_kind(metadata: Mapping[str, str] | None) -> str | None:
    """The kind of ground (``rigid``, ``deformable``) a log's trial metadata names in
    ``terrain``, or None when it names none or another terrain."""
    if not metadata:
        return None
    return GROUND_OF_TERRAIN.get(str(metadata.get("terrain", "")).strip().lower())


def make_detector(name: str, model: ChainModel, **params: Any) -> ContactDetector:
    """The detector registered as ``name`` (observer | inverse-dynamics | threshold)."""
    try:
        factory = DETECTORS[name]
    except KeyError:
        raise ContactError(f"unknown contact method {name!r}; choose one of {', '.join(DETECTORS)}") from None
    return factory(model, **params)
