"""The play fit's guard: the contact constraint refused where the ground is evidently not one plane.

The play fit (:mod:`play_fit`) assumes the loaded links lie on one level plane. On ``ripples``
(a rigid ground rippled 8 mm in amplitude over 0.5 m) it raised state F1 but broke a target
held out (duty error .023 -> .058), and on the 10 deg slopes its onsets fell. The guard
(``ResidualDetector.play_fit_guard``, m; off by default) falls back to the first pass (the
torque-sign angles, the fit not applied) where the loaded links lie further off one level plane
through the trial's straight still start than the guard (:func:`still_misfit`): while a straight
robot lies still the still start's play operator knows its link angles (``still``), so the
loaded links' heights there show the ground's own shape. The statistic is a figure of the log
alone; its threshold is the study's constant (``score_family.FIT_GUARDS``).

RESULTS
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobra_twin.estimation.contacts.compliance import loaded_links
from cobra_twin.estimation.contacts.dynamics import G_WORLD_MPS2, ChainModel
from cobra_twin.estimation.contacts.inputs import backlash_corrected, condition_motion
from cobra_twin.estimation.contacts.isolate import IsolationConfig
from cobra_twin.estimation.contacts.play_fit import PlayFit, fit_play, lowest_points, plane_residuals
from cobra_twin.estimation.contacts.residual import MotionInput, motion_rows, prepare
from cobra_twin.estimation.contacts.still import StillStart, hand_over_share, play_operator_angles

FloatArray = NDArray[np.float64]

#: the still start's misfit is read from this time on (s): the drop onto the ground before it
STILL_MISFIT_FROM_S = 0.5


def fit_from_first(model: ChainModel, motion: MotionInput, corrected: MotionInput, fn_n: FloatArray,
                   hand: tuple[StillStart, float] | None, play_rad: float, isolation: IsolationConfig,
                   cutoff_hz: float | None, gap_sigma_m: float, plane: str = "level",
                   still: StillStart | None = None) -> PlayFit:
    """:func:`fit_play` as the detector runs it (``ResidualDetector.play_fit_gap_m``): the loaded
    links those a first force fit's normal forces ``fn_n`` (N, L) N show (``compliance.loaded_links``),
    the shafts ``motion``'s, the prior ``corrected``'s; ``hand``: the straight still start and
    its play operator's hand-over (s) whose angles are known in its share
    (``still.hand_over_share``; None: nowhere); ``still``: the trial's still start, through which
    the guard's statistic is read (:func:`still_misfit`; None: not read)."""
    weight = model.total_mass_kg * abs(float(G_WORLD_MPS2[2]))
    known = None if hand is None else 1.0 - hand_over_share(motion.t_s, *hand)
    fit = fit_play(model, corrected, motion.q_rad, loaded_links(fn_n, weight), play_rad, isolation, cutoff_hz,
                   gap_sigma_m, known=known, plane=plane)
    return fit if still is None else replace(fit, still_misfit_m=still_misfit(model, motion, still, play_rad, fn_n,
                                                                              isolation, cutoff_hz))


def still_misfit(model: ChainModel, motion: MotionInput, still: StillStart, play_rad: float, fn_n: FloatArray,
                 isolation: IsolationConfig, cutoff_hz: float | None) -> float:
    """The guard's statistic (m): the robust RMS (1.4826 MAD) of the loaded links' lowest points'
    heights about each sample's plane height (``play_fit.plane_residuals``) through a straight still
    start, from :data:`STILL_MISFIT_FROM_S` to its end, on the still start's play operator's
    angles (``still.play_operator_angles``: exact while the robot lies straight and still, so the
    heights there show the ground's own shape, whatever hand-over the detector uses). NaN where
    there is no straight still start or no sample there with ``play_fit.MISFIT_MIN_LOADED`` loaded links.

    Parameters
    ----------
    motion : the measured motion (shaft angles), (N, J) rad.
    fn_n : (N, L) N a first force fit's normal forces (its loaded links: ``compliance.loaded_links``).
    """
    rows = np.flatnonzero((motion.t_s >= STILL_MISFIT_FROM_S) & (motion.t_s < still.end_s))
    if not (still.found and still.straight and rows.size):
        return float("nan")
    corrected = backlash_corrected(motion, play_rad)
    q = play_operator_angles(motion.t_s, motion.q_rad, corrected.q_rad, still, play_rad, 0.0)
    conditioned = motion_rows(condition_motion(replace(corrected, q_rad=q), cutoff_hz), rows)
    prep = prepare(model, conditioned)
    loaded = loaded_links(fn_n[rows], model.total_mass_kg * abs(float(G_WORLD_MPS2[2])))
    res = [plane_residuals(lowest_points(model, prep.state_rows(b), isolation)[..., 2], loaded[b])
           for b in prep.blocks()]
    r = np.concatenate(res)
    return 1.4826 * float(np.median(np.abs(r))) if r.size else float("nan")


def falls_back(statistic: float | None, guard: float | None) -> bool:
    """Whether the guard ``guard`` (m; None: no guard) refuses the play fit of a trial whose
    loaded links lie this far (``statistic``, m: :func:`still_misfit`) off one level plane: the
    ground evidently not one plane (ripples, a steep slope). NaN or None: nothing to judge by, kept."""
    return bool(guard is not None and statistic is not None and np.isfinite(statistic) and statistic > guard)


def fit_thresholds(gap_m: float | None, tilt: FloatArray | None, misfit: float | None,
                   guard: float | None) -> dict[str, Any]:
    """The play fit's entries of a detector's ``thresholds``: its gap scatter (m), its plane's
    slopes where that is the trial's, and with a guard the statistic (m) and whether
    the fit fell back to the torque-sign angles; each only where set (``gap_m`` None: none)."""
    if gap_m is None:
        return {}
    return {"play_fit_gap_m": gap_m, **({} if tilt is None else {"play_fit_tilt": [float(v) for v in tilt]}),
            **({} if guard is None else {"play_fit_guard": guard, "play_fit_misfit": misfit,
                                         "play_fit_fell_back": falls_back(misfit, guard)})}
