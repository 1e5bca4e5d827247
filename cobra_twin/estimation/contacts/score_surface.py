"""Where stance starts on sand, cross-validated: gap mid-points from per-trial lengths compared
under the leave-out study's folds (issue 12; ``benchmarks/sand_surface_study.py``).

Reads contact truth (scoring only). On deformable ground the residual detector's gap fusion
puts its mid-point at a fixed height or at a fraction of one per-trial length. Four families of
candidates, each a :class:`score_folds.Grid` whose choice is made per fold by
:func:`score_folds.choose_fold` on the fold's training members, exactly as the leave-out study
chooses (fixed mid-points first, then the family's per-trial lengths with the best fixed
mid-point as fallback where a trial's length is not found, then the still start's hold):

- ``depth``: the trial's agreement stance depth (``contacts.depth``; ``GapFusion.depth_fraction``):
  the leave-out study's own sand grid (``score_family.grid``), so its figures are the study's;
- ``surface``: the sand surface's height above the plane under the body, per sample, from the
  support stiffness fitted to the trial's forces and gaps (``contacts.surface``);
- ``events``: the median gap at the estimated force's stance events (``surface.event_gap``);
- ``all``: the three offered together to the grid.

A ``surface`` or ``events`` candidate (:class:`UnitFusion`) decides from the member's force fit
with its gaps in units of that length (:func:`in_units`), its mid-point and scale fractions of
it. Every candidate's objective is computed once per member (:class:`FamilyRows`, over
``score_study.GridRows``) and shared by the families and folds. Beside them, per member, the
``oracle``: the fixed mid-point best on the member's OWN truth (:func:`oracle`; a ceiling of
any one-number-per-trial mid-point, not a detector), and per family its ``ceiling``: the
family's candidate best on the member's own truth (:func:`family_ceiling`): whether a family
lacks the reach or only fails to carry from the members it is chosen on.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from functools import partial
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts import score_family as sf
from cobra_twin.estimation.contacts.detect import ForceFit, ResidualDetector, make_detector
from cobra_twin.estimation.contacts.events import GapFusion
from cobra_twin.estimation.contacts.score_folds import (
    Grid,
    KindChoice,
    choose_kind,
    stability,
)
from cobra_twin.estimation.contacts.score_study import GridRows, held_out_choices, kind_of
from cobra_twin.estimation.contacts.still import PLAY_FRACTION, find_still_start
from cobra_twin.estimation.contacts.surface import event_gap, fit_compliance

FloatArray = NDArray[np.float64]

#: the per-trial lengths a :class:`UnitFusion` reads, and the families of candidates
UNITS = ("surface", "events")
FAMILIES = ("depth", "surface", "events", "all")
#: the mid-point as a fraction of each length (the scale, switch cost and force terms: ``score_family.GRID``)
UNIT_FRACTIONS = {"surface": (0.6, 0.8, 1.0, 1.25, 1.5, 2.0), "events": (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)}
#: the oracle's fixed mid-points (m), scales (fraction of the mid-point), switch costs (force term at 2 %)
ORACLE_GRID = {"gap_mid_m": (0.015, 0.02, 0.025, 0.03, 0.035, 0.04, 0.05, 0.06, 0.07),
               "gap_scale": (0.15, 0.3, 0.6), "switch_cost": (5.0, 10.0, 20.0)}
#: the figures kept per member and family
FIGURES = ("state_f1_2pct", "onset_f1_5pct_2pct", "liftoff_f1_5pct_2pct", "duty_error_2pct", "first_liftoff_error_s")


@dataclass(frozen=True)
class UnitFusion(GapFusion):
    """A gap fusion whose mid-point is ``unit_fraction`` of the trial's length ``unit`` (one of
    :data:`UNITS`), its scale in the ratio ``gap_scale_m / gap_mid_m`` to it; ``gap_mid_m`` and
    ``gap_scale_m`` (m) are the fallback where the trial's length is not found."""

    unit: str = "surface"
    unit_fraction: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.unit not in UNITS or not self.unit_fraction > 0 or self.depth_fraction is not None:
            raise ContactError(f"unit fusion on {self.unit!r} at fraction {self.unit_fraction} (depth fraction "
                               f"{self.depth_fraction}); give a unit of {UNITS}, a positive fraction, no depth fraction")

    def in_units(self) -> GapFusion:
        """The plain fusion deciding from gaps in units of the length."""
        f = self.unit_fraction
        return replace(self.fallback(), gap_mid_m=f, gap_scale_m=self.gap_scale_m / self.gap_mid_m * f)

    def fallback(self) -> GapFusion:
        """The plain fusion at the fixed fallback mid-point (m)."""
        return sf.fusion_of(asdict(self))


class MemberLengths(NamedTuple):
    """A member's per-trial lengths: stance depth (m, NaN: not found), fitted support stiffness
    (N/m per link, NaN: not identified), surface level (N,) (m), the gap at the force's stance
    events (m, NaN: no event) and the CPU time (s) they took beyond the force fit."""

    depth_m: float
    stiffness_n_per_m: float
    level_m: FloatArray
    event_gap_m: float
    cpu_s: float

    def unit_m(self, unit: str) -> FloatArray | None:
        """The length ``unit`` is measured in ((N,) or scalar, m), None where not found."""
        u = np.asarray(self.level_m if unit == "surface" else self.event_gap_m, float)
        return u if u.size and bool(np.all(np.isfinite(u) & (u > 0))) else None

    def to_dict(self) -> dict[str, float]:
        level = self.level_m[np.isfinite(self.level_m)]
        return {"depth_m": self.depth_m, "stiffness_n_per_m": self.stiffness_n_per_m,
                "level_median_m": float(np.median(level)) if level.size else float("nan"),
                "event_gap_m": self.event_gap_m, "cpu_s": self.cpu_s}


def member_lengths(run: sf.MemberRun, fit: ForceFit) -> MemberLengths:
    """The member's lengths from its force fit: the surface level after its still start (the
    stiffness fitted there), the event gap at the force term's stance threshold."""
    c0 = time.process_time()
    det = make_detector(sf.MAIN, run.model, **run.params)
    if not isinstance(det, ResidualDetector):  # pragma: no cover - MAIN is a residual detector
        raise ContactError(f"{sf.MAIN} is not a residual detector")
    still = find_still_start(run.motion.t_s, run.motion.q_rad, play_rad=det.backlash_rad,
                             play_fraction=det.still_play_fraction)
    use = run.motion.t_s >= still.end_s
    weight = run.model.total_mass_kg * GRAVITY_MPS2
    surf = fit_compliance(fit.forces.fn_n, fit.forces.gap_m, weight,
                          len(run.model.link_names) * 2.0 * run.model.radius_m, use)
    off = max(det.hysteresis.f_off_n, 0.02 * weight)  # the stance threshold of the force term at 2 %
    ev = event_gap(fit.forces.fn_n, fit.forces.gap_m, run.motion.t_s, off, det.hysteresis.min_dwell_s, use)
    depth = fit.depth.depth_m if fit.depth is not None else float("nan")
    return MemberLengths(depth, surf.stiffness_n_per_m, surf.level_m, ev, time.process_time() - c0)


def in_units(fit: ForceFit, unit_m: FloatArray) -> ForceFit:
    """The force fit with its gaps (N, L) divided by ``unit_m`` (m: a scalar or one per sample
    (N,)), and no stance depth (a plain fusion decides from it)."""
    u = unit_m[:, None] if unit_m.ndim else unit_m
    return replace(fit, forces=replace(fit.forces, gap_m=fit.forces.gap_m / u), depth=None)


def unit_candidates(unit: str, fallback_mid_m: float) -> list[UnitFusion]:
    """The grid's fusions on the length ``unit`` (:data:`UNIT_FRACTIONS`, the scales, switch
    costs and force terms of ``score_family.GRID``), ``fallback_mid_m`` where it is not found."""
    return [UnitFusion(gap_mid_m=fallback_mid_m, gap_scale_m=scale * fallback_mid_m, switch_cost=cost,
                       force_weight_fraction=fw, gap_clip_on=cap, unit=unit, unit_fraction=f)
            for f, scale, cost, (fw, cap) in itertools.product(UNIT_FRACTIONS[unit], sf.grid_values("gap_scale"),
                                                                sf.grid_values("switch_cost"), sf.force_terms())]


def length_candidates(family: str, kind: str, fallback_mid_m: float) -> list[GapFusion]:
    """The family's fusions on per-trial lengths (after the fixed ones; see module doc)."""
    if family not in FAMILIES:
        raise ContactError(f"mid-point family {family!r}; choose one of {', '.join(FAMILIES)}")
    out: list[GapFusion] = list(sf.depth_candidates(kind, fallback_mid_m)) if family in ("depth", "all") else []
    for unit in UNITS:
        if family in (unit, "all"):
            out += unit_candidates(unit, fallback_mid_m)
    return out


def family_grid(family: str) -> Grid:
    """The candidates of one family (``score_family.grid`` with its per-trial lengths)."""
    base = sf.grid()
    return base._replace(depth=lambda kind, mid: length_candidates(family, kind, mid))


def label(fusion: GapFusion) -> str:
    """Which length a fusion's mid-point follows: ``fixed``, ``depth`` or one of :data:`UNITS`."""
    if isinstance(fusion, UnitFusion):
        return fusion.unit
    return "fixed" if fusion.depth_fraction is None else "depth"


class FamilyRows:
    """A ``score_folds.RowOf`` over every family: each member's force fit and lengths once,
    each candidate's objective once (plain fusions on the force fit, :class:`UnitFusion` on the
    fit in units of its length or at its fallback). ``cpu_s``: CPU time spent in them (s)."""

    def __init__(self, runs: Sequence[sf.MemberRun]) -> None:
        self._runs = {r.member.name: r for r in runs}
        self._fits: dict[str, ForceFit] = {}
        self._lengths: dict[str, MemberLengths] = {}
        self.fit_cpu_s: dict[str, float] = {}
        self.plain = GridRows(runs, fit_of=self.fit)
        self._unit = {u: GridRows(runs, fit_of=partial(self._unit_fit_of, u)) for u in UNITS}
        self._baselines: dict[str, dict[str, Any]] = {}

    def fit(self, run: sf.MemberRun) -> ForceFit:
        """The member's force fit (``score_family.force_fit``), once."""
        name = run.member.name
        if name not in self._fits:
            c0 = time.process_time()
            self._fits[name] = sf.force_fit(run)
            self.fit_cpu_s[name] = time.process_time() - c0
        return self._fits[name]

    def lengths(self, name: str) -> MemberLengths:
        """The member's per-trial lengths, once."""
        if name not in self._lengths:
            run = self._runs[name]
            self._lengths[name] = member_lengths(run, self.fit(run))
        return self._lengths[name]

    def unit_fit(self, unit: str, name: str) -> ForceFit:
        """The member's force fit in units of its length ``unit`` (found: see :meth:`resolve`)."""
        u = self.lengths(name).unit_m(unit)
        if u is None:
            raise ContactError(f"{name}: no {unit} length; a unit candidate decides at its fallback there")
        return in_units(self.fit(self._runs[name]), u)

    def _unit_fit_of(self, unit: str, run: sf.MemberRun) -> ForceFit:
        return self.unit_fit(unit, run.member.name)

    def baseline(self, name: str) -> dict[str, Any]:
        """The member's |torque| threshold baseline scores (``score_family.scores``), once."""
        if name not in self._baselines:
            run = self._runs[name]
            self._baselines[name] = sf.scores(run, *sf.detect(run, sf.BASELINE))
        return self._baselines[name]

    def resolve(self, name: str, fusion: GapFusion) -> tuple[ForceFit, GapFusion, str]:
        """What a candidate decides on a member: the fit, the plain fusion, the rows' key
        (``plain`` or the unit)."""
        run = self._runs[name]
        if isinstance(fusion, UnitFusion):
            if self.lengths(name).unit_m(fusion.unit) is None:
                return self.fit(run), fusion.fallback(), "plain"
            return self.unit_fit(fusion.unit, name), fusion.in_units(), fusion.unit
        return self.fit(run), fusion, "plain"

    def __call__(self, name: str, fusion: GapFusion, play_fraction: float | None) -> float:
        _, plain, key = self.resolve(name, fusion)
        return (self.plain if key == "plain" else self._unit[key])(name, plain, play_fraction)

    @property
    def cpu_s(self) -> float:
        return self.plain.cpu_s + sum(r.cpu_s for r in self._unit.values())

    @property
    def rows(self) -> int:
        return self.plain.counts["rows"] + sum(r.counts["rows"] for r in self._unit.values())


def figures(row: dict[str, Any]) -> dict[str, float]:
    """The kept figures of a full score row, its objective and hold objective."""
    return {**{k: float(row[k]) for k in FIGURES}, "objective": sf.objective(row),
            "hold_objective": sf.hold_objective(row)}


def score_choice(rows: FamilyRows, run: sf.MemberRun, choice: KindChoice) -> dict[str, Any]:
    """A held-out member's every figure under its fold's choice, decided as the choice was."""
    fit, plain, _ = rows.resolve(run.member.name, choice.fusion)
    row = sf.scores(run, *sf.detect(run, sf.MAIN, plain, choice.play_fraction, fit))
    misses = [k for k, ok in sf.checks(row, rows.baseline(run.member.name)).items() if not ok]
    return {**figures(row), "misses": misses, "mid_point": label(choice.fusion), "decided_mid": row["gap_mid_m"]}


def oracle(rows: FamilyRows, run: sf.MemberRun) -> dict[str, Any]:
    """The :data:`ORACLE_GRID` fusion best on the member's OWN truth (a ceiling, not held out)."""
    g = ORACLE_GRID
    cands = [GapFusion(gap_mid_m=m, gap_scale_m=m * sc, switch_cost=c, force_weight_fraction=0.02)
             for m, sc, c in itertools.product(g["gap_mid_m"], g["gap_scale"], g["switch_cost"])]
    best = max(cands, key=lambda fu: rows(run.member.name, fu, None))  # the first of equal objectives
    row = sf.scores(run, *sf.detect(run, sf.MAIN, best, None, rows.fit(run)))
    return {**figures(row), "gap_mid_m": best.gap_mid_m, "gap_scale_m": best.gap_scale_m,
            "switch_cost": best.switch_cost}


def family_ceiling(family: str, run: sf.MemberRun, rows: FamilyRows) -> dict[str, Any]:
    """The family's candidate (and hold) best on the member's OWN truth, chosen as a fold
    chooses (``score_folds.choose_kind`` on the member alone), and its figures: how far the
    family's lengths could take this member at best (a ceiling, not held out)."""
    c = choose_kind(kind_of(run), (run.member.name,), family_grid(family), rows)
    return {**score_choice(rows, run, c), "chosen": {**c.chosen, "mid_point": label(c.fusion)}}


def family_study(family: str, runs: Sequence[sf.MemberRun], rows: FamilyRows,
                 protocol: str = "leave-one-out") -> dict[str, Any]:
    """One family's folds over ``runs`` (one kind of ground): per held-out member its fold's
    choice and figures, the choices' stability, the mean held-out objectives, CPU time."""
    c0, cpu0 = time.process_time(), rows.cpu_s
    held_out, choices = held_out_choices(runs, protocol, family_grid(family), rows)
    members = {run.member.name: {**score_choice(rows, run, c), "chosen_on": list(c.members),
                                 "chosen": {**c.chosen, "mid_point": label(c.fusion)}} for run, c in held_out}
    ceilings = {r.member.name: family_ceiling(family, r, rows) for r in runs}
    held = list(members.values())
    return {"members": members, "ceiling": ceilings,
            "ceiling_mean_objective": float(np.mean([c["objective"] for c in ceilings.values()])), "stability": stability(choices),
            "mid_points_chosen": {lab: sum(m["mid_point"] == lab for m in held) for lab in sorted({m["mid_point"]
                                                                                                     for m in held})},
            "held_out_mean_objective": float(np.mean([m["objective"] for m in held])),
            "held_out_mean_hold_objective": float(np.mean([m["hold_objective"] for m in held])),
            "train_mean_hold_objective": float(np.mean([m["chosen"]["hold_objective"] for m in held])),
            "cpu_s": {"total_s": time.process_time() - c0, "rows_s": rows.cpu_s - cpu0}}
