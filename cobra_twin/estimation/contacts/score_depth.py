"""Which agreement identifies a sand trial's stance depth, cross-validated (issue 12;
``benchmarks/sand_depth_study.py``).

Reads contact truth (scoring only). On deformable ground the residual detector puts its gap
fusion's mid-point at a fraction of the trial's stance depth (``contacts.depth``): the gap
threshold that agrees best with the links a prior-free force fit finds loaded. The detector
scores that agreement by the F1 of the loaded class; where most link-samples are loaded (soft
sand) F1 favours counting every link down, the search runs to its top and no depth is found
(``sand_soft_round``). This study scores each agreement criterion of
:data:`depth.CRITERIA` (F1, macro-F1, balanced accuracy, the loaded fraction's gap quantile)
under the leave-out study's own folds: per criterion, each member's force fit carries the depth
that criterion reads (:class:`DepthRows`), the fold's constants are chosen on its training
members exactly as the leave-out study chooses (``score_folds.choose_fold`` over
``score_family.grid``: fixed mid-points, then fractions of the depth with the best fixed one as
fallback, then the still start's hold), and the held-out member is scored with them
(:func:`criterion_study`). The depth fractions offered are the leave-out study's (``study``:
0.6-1.0, chosen with F1's depth, whose ``f1`` figures are then the leave-out study's own sand
figures) or a wider set (``wide``, :data:`WIDE_FRACTIONS`), since a criterion whose depth lies
lower needs a mid-point above it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from functools import partial
from typing import Any

import numpy as np

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts import score_family as sf
from cobra_twin.estimation.contacts.depth import CRITERIA, FreeFit, StanceDepth, free_fit
from cobra_twin.estimation.contacts.detect import ForceFit, ResidualDetector, make_detector
from cobra_twin.estimation.contacts.events import GapFusion
from cobra_twin.estimation.contacts.score_folds import Grid, stability
from cobra_twin.estimation.contacts.score_study import GridRows, held_out_choices
from cobra_twin.estimation.contacts.still import find_still_start

#: the depth fractions of the ``wide`` grid (:func:`depth_grid`): the leave-out study's (0.6-1.0,
#: chosen with F1's depth) and above, for criteria whose depth lies lower (balanced accuracy)
WIDE_FRACTIONS = (0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0)
GRIDS = ("study", "wide")
#: the figures kept per member and criterion
FIGURES = ("state_f1_2pct", "onset_f1_5pct_2pct", "liftoff_f1_5pct_2pct", "duty_error_2pct", "first_liftoff_error_s")


def member_free_fit(run: sf.MemberRun, fit: ForceFit) -> FreeFit:
    """The prior-free fit a member's depth is read from, after its still start (as the
    detector reads it, ``ResidualDetector._depth``)."""
    det = make_detector(sf.MAIN, run.model, **run.params)
    if not isinstance(det, ResidualDetector):  # pragma: no cover - MAIN is a residual detector
        raise ContactError(f"{sf.MAIN} is not a residual detector")
    still = find_still_start(run.motion.t_s, run.motion.q_rad, play_rad=det.backlash_rad,
                             play_fraction=det.still_play_fraction)
    return free_fit(run.model, fit.prep, fit.residual, det.isolation, fit.forces.gap_m, still.end_s)


class DepthRows:
    """Each member's force fit and prior-free fit once, and per criterion of
    :data:`depth.CRITERIA` a ``score_folds.RowOf`` (:class:`score_study.GridRows`) deciding
    from the force fit with that criterion's depth. ``cpu_s``: CPU time of the fits (s)."""

    def __init__(self, runs: Sequence[sf.MemberRun]) -> None:
        self._runs = {r.member.name: r for r in runs}
        self._fits: dict[str, ForceFit] = {}
        self._free: dict[str, FreeFit] = {}
        self._depths: dict[tuple[str, str], StanceDepth] = {}
        self._rows = {c: GridRows(runs, fit_of=partial(self.fit_at, c)) for c in CRITERIA}
        self.cpu_s = 0.0

    def fit(self, name: str) -> ForceFit:
        """The member's force fit (``score_family.force_fit``) and its prior-free fit, once."""
        if name not in self._fits:
            c0, run = time.process_time(), self._runs[name]
            self._fits[name] = sf.force_fit(run)
            self._free[name] = member_free_fit(run, self._fits[name])
            self.cpu_s += time.process_time() - c0
        return self._fits[name]

    def depth(self, criterion: str, name: str) -> StanceDepth:
        """The member's stance depth by ``criterion``, once."""
        if (criterion, name) not in self._depths:
            self.fit(name)
            self._depths[criterion, name] = self._free[name].depth(criterion)
        return self._depths[criterion, name]

    def fit_at(self, criterion: str, run: sf.MemberRun) -> ForceFit:
        """The member's force fit carrying the depth ``criterion`` reads."""
        name = run.member.name
        return replace(self.fit(name), depth=self.depth(criterion, name))

    def rows(self, criterion: str) -> GridRows:
        """The candidate rows deciding at ``criterion``'s depths."""
        if criterion not in self._rows:
            raise ContactError(f"stance depth criterion {criterion!r}; choose one of {', '.join(CRITERIA)}")
        return self._rows[criterion]


def depth_grid(name: str) -> Grid:
    """The candidates: the leave-out study's own (``study``, ``score_family.grid``) or the same
    with the depth fractions :data:`WIDE_FRACTIONS` (``wide``)."""
    if name not in GRIDS:
        raise ContactError(f"depth study grid {name!r}; choose one of {', '.join(GRIDS)}")
    base = sf.grid()
    if name == "study":
        return base
    first = sf.grid_values("depth_fraction")[0]

    def candidates(kind: str, fallback_mid_m: float) -> list[GapFusion]:
        one = [f for f in sf.depth_candidates(kind, fallback_mid_m) if f.depth_fraction == first]
        return [replace(f, depth_fraction=x) for x in WIDE_FRACTIONS for f in one]
    return base._replace(depth=candidates)


def figures(row: dict[str, Any]) -> dict[str, float]:
    """The kept figures of a full score row, its objective and hold objective."""
    return {**{k: float(row[k]) for k in FIGURES}, "objective": sf.objective(row),
            "hold_objective": sf.hold_objective(row)}


def criterion_study(criterion: str, runs: Sequence[sf.MemberRun], rows: DepthRows, grid: str = "study",
                    protocol: str = "leave-one-out") -> dict[str, Any]:
    """One criterion's folds over ``runs`` (one kind of ground) with the candidates of
    ``grid`` (:func:`depth_grid`): per held-out member its
    depth, its fold's choice and its figures (and the issue's targets it misses against the
    |torque| baseline), the choices' stability and the mean held-out objectives."""
    held_out, choices = held_out_choices(runs, protocol, depth_grid(grid), rows.rows(criterion))
    members: dict[str, Any] = {}
    for run, c in held_out:
        row = sf.scores(run, *sf.detect(run, sf.MAIN, c.fusion, c.play_fraction, rows.fit_at(criterion, run)))
        base = sf.scores(run, *sf.detect(run, sf.BASELINE))
        members[run.member.name] = {**figures(row), "depth_m": rows.depth(criterion, run.member.name).depth_m,
                                    "decided_mid_m": row["gap_mid_m"], "chosen_on": list(c.members),
                                    "chosen": c.chosen, "misses": [k for k, ok in sf.checks(row, base).items() if not ok]}
    held = list(members.values())
    return {"criterion": criterion, "grid": grid, "members": members, "stability": stability(choices),
            "held_out_mean_objective": float(np.mean([m["objective"] for m in held])),
            "held_out_mean_hold_objective": float(np.mean([m["hold_objective"] for m in held])),
            "duty_error_max": float(max(m["duty_error_2pct"] for m in held))}
