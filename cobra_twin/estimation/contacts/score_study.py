"""The contact leave-out study on the family of stand-ins (issue 12): the folds' choices, each
held-out member's figures with its fold's choice, and the benchmark's JSON.

Reads contact truth (scoring only). The members are read and scored by :mod:`score_family`;
the folds and the choice in each come from :mod:`score_folds`; every figure is measured on a
fold's held-out members only (see ``benchmarks/contact_accuracy.py --leave-out``), and beside
the observer's: the |torque| threshold baseline, the raw per-sample figures, where its onsets
are missed (``score_stance.onset_misses``: timing, split, spurious, merged, missed), how far
they sit from the truth's (``score_offsets.onset_offsets``: signed offsets within half a period) and how far
the truth's own stance definition moves them (``definition_ceiling``).

Protocols (``protocol``). ``leave-one-out`` (the default, cross-validation): every member is
held out once and scored with constants chosen on all the other members of its kind of ground
(rigid, ripples among them, or sand). It is the better estimate of how the constants carry to a
robot and ground they were not tuned on: every choice rests on 4-5 members instead of one, so
one member's quirks weigh a quarter or a fifth of it, not all of it (the single-train choice is
one member's optimum, and the folds show the optimum moves with the members it is taken on);
every member gets a held-out score (11, not 9: the nominal members are scored too); how far the
folds' choices agree (``stability``) says whether an optimum belongs to the kind of ground or to
a member; and the gap between the objective a fold chose by and the one its held-out member
then gets (``hold_objective``: ``optimism``) says how much a choice flatters itself. What it
scores is the choosing (grid, objective, members of a kind), not one set of constants: each
fold may choose differently, and the constants all members of a kind would give
(``choice_on_all``) have no held-out score. ``single-train``: constants chosen on the members
``FamilyLog.train`` marks (one per kind), the others scored, kept to compare figures.

The play operator's hand-over (``still_play_blend_periods``, :data:`score_family.HAND_OVERS`)
is chosen per fold as the other constants are: the fusion on the torque-sign model (no
operator), then the still start's hold and the hand-over together (``score_folds.choose_kind``).
The hand-over changes the force fit (and with it the hold, where the operator runs until it).

Cost: each member's force fit (``ResidualDetector.fit``) is computed once per fit setting
(the torque-sign model; with the operator, each (hold, hand-over) pair) and each candidate
decided from it once per member (:class:`GridRows`, a fusion's objective from the figures it
reads alone); a fold only averages those rows over its training members. So the
cross-validated study decides every candidate on all 11 members instead of 2, and no more
(``cpu_s`` in the output: its CPU time, reading and choosing apart).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.detect import (
    SHIPPED_JUNCTION_MARGIN_M,
    SHIPPED_PLAY_FIT_GAP_M,
    SHIPPED_PLAY_FIT_GUARD_M,
    ContactEstimate,
    ForceFit,
    make_detector,
    shipped_junction,
)
from cobra_twin.estimation.contacts.events import GAP_FUSION, GapFusion
from cobra_twin.estimation.contacts.play_fit_guard import falls_back
from cobra_twin.estimation.contacts.score_family import (
    BASELINE,
    GRID,
    MAIN,
    SKIP_S,
    TARGETS,
    FamilyLog,
    MemberRun,
    checks,
    detect,
    force_fit,
    fusion_for,
    blend_for,
    play_fit_for,
    play_fit_guard_for,
    grid,
    hold_objective,
    member_line,
    misses_line,
    objective,
    play_fraction_for,
    read_member,
    scores,
    timed,
)
from cobra_twin.estimation.contacts.score_folds import (
    Fold,
    Grid,
    KindChoice,
    RowOf,
    all_members_fold,
    choose_fold,
    folds_for,
    fusion_fields,
    stability,
)
from cobra_twin.estimation.contacts.still import PLAY_BLEND_PERIODS, PLAY_FRACTION
from cobra_twin.estimation.contacts.score_junction import JunctionRows, choose_fold_junction
from cobra_twin.estimation.contacts.score_offsets import diagnose_offsets, offsets_line
from cobra_twin.estimation.contacts.score_stance import (
    StanceRule,
    clean_phases,
    definition_ceiling,
    diagnose_onsets,
    score_phases,
    still_start_liftoff,
    true_stance,
)

BoolArray = NDArray[np.bool_]

#: the weight fraction and onset tolerance :func:`objective` reads (stance at 2 % of the weight,
#: 5 % of the period)
OBJECTIVE_RULE, OBJECTIVE_TOL = StanceRule(weight_fraction=0.02), "5pct"


def objective_figures(run: MemberRun, est: ContactEstimate, true_state: BoolArray, hold: bool) -> dict[str, float]:
    """The figures :func:`objective` reads (and with ``hold``, :func:`hold_objective`: the
    still start's first lift-off) of one estimate, as :func:`scores` gives them, at a third of
    its cost (the grid's bulk); ``true_state`` (N, L): the member's true stance by
    :data:`OBJECTIVE_RULE` at ``est.t_s``, computed once per member."""
    sel = est.t_s >= SKIP_S
    s = score_phases(clean_phases(est.state, est.t_s, OBJECTIVE_RULE)[sel], true_state[sel], est.t_s[sel],
                     run.period_s, OBJECTIVE_RULE.weight_fraction)
    out = {"state_f1_2pct": s.state_f1, "onset_f1_5pct_2pct": s.onset_f1[OBJECTIVE_TOL],
           "liftoff_f1_5pct_2pct": s.liftoff_f1[OBJECTIVE_TOL], "duty_error_2pct": s.duty_error}
    if hold:
        lift = still_start_liftoff(est.state, est.t_s, run.truth, run.mass_kg, run.member.still_s)
        out["first_liftoff_error_s"] = lift.first_error_s
    return out


def _decided_as(fusion: GapFusion, fit: ForceFit) -> GapFusion:
    # a depth fusion decides as its fixed fusion at the fit's stance depth (ResidualDetector.decide):
    # depth candidates that differ only in the fallback mid-point share one row where the depth is found
    if fusion.depth_fraction is None or fit.depth is None:
        return fusion
    return fusion.at_depth(fit.depth.depth_m)


class GridRows:
    """Each member's force fit (:func:`force_fit`) once per fit setting and true stance by
    :data:`OBJECTIVE_RULE` once, and each (member, fusion, hold, hand-over) candidate's
    objective once, shared by every fold (a :data:`score_folds.RowOf`: :func:`objective` where
    the hold is None, else :func:`hold_objective`, of :func:`objective_figures`; the hand-over
    the detector's default where not given). A fit setting is the hand-over, and with the play
    operator also the hold (it runs until the hold ends; without it the fit does not read the
    hold). ``cpu_s``: the CPU time spent in them (s). ``fit_of``: how a member's fit is computed
    (:func:`force_fit` where None; another study's fit, e.g. its gaps in units of a per-trial
    length, see ``score_surface``), one per member, for the default hand-over only."""

    def __init__(self, runs: Sequence[MemberRun], fit_of: Callable[[MemberRun], ForceFit] | None = None,
                 play_gap_sigma: bool = False) -> None:
        self._runs = {r.member.name: r for r in runs}
        self._fit_of = fit_of
        self._play_gap_sigma = play_gap_sigma  # the fits carry the gaps' play uncertainty (``play_sigma`` rows)
        self._fits: dict[tuple[str, float | None, float | None, float | None], ForceFit] = {}
        self._true: dict[str, BoolArray] = {}
        self._rows: dict[tuple[str, GapFusion, float | None, float | None, float | None, float | None], float] = {}
        self.cpu_s = 0.0

    def fit(self, name: str, play_fraction: float | None, blend_periods: float | None,
            play_fit: float | None = None, play_fit_guard: float | None = None) -> ForceFit:
        """The member's force fit with this hold and hand-over (with the contact constraint's
        ``play_fit``, a second pass from the fit without it; with its guard ``play_fit_guard``,
        that second pass or, where the guard refuses it, the first: ``play_fit_guard.falls_back``),
        once per fit setting."""
        if play_fit is not None and play_fit_guard is not None:
            full = self.fit(name, play_fraction, blend_periods, play_fit)
            return self.fit(name, play_fraction, blend_periods) if falls_back(full.play_misfit, play_fit_guard) \
                else full
        if self._fit_of is not None and (blend_periods != PLAY_BLEND_PERIODS or play_fit is not None):
            raise ContactError(f"hand-over {blend_periods} with a study's own fit; its rows are for the detector's "
                               f"default {PLAY_BLEND_PERIODS:.3f} only (use GridRows without fit_of)")
        hold = None if blend_periods is None or self._fit_of is not None else \
            PLAY_FRACTION if play_fraction is None else play_fraction
        key = (name, hold, blend_periods, play_fit)
        if key not in self._fits:
            run = self._runs[name]
            fitted: dict[str, Any] = {}
            if play_fit is not None:  # its first pass is the fit without it
                fitted.update(play_fit=play_fit, first=self.fit(name, play_fraction, blend_periods))
            self._fits[key] = self._fit_of(run) if self._fit_of is not None else force_fit(run, hold, blend_periods,
                                                                                          self._play_gap_sigma, **fitted)
        return self._fits[key]

    def __call__(self, name: str, fusion: GapFusion, play_fraction: float | None,
                 blend_periods: float | None = PLAY_BLEND_PERIODS, play_fit: float | None = None,
                 play_fit_guard: float | None = None) -> float:
        c0, run = time.process_time(), self._runs[name]
        fit = self.fit(name, play_fraction, blend_periods, play_fit, play_fit_guard)
        key = (name, _decided_as(fusion, fit), play_fraction, blend_periods, play_fit, play_fit_guard)
        if key not in self._rows:
            est, _ = detect(run, MAIN, fusion, play_fraction, fit, blend_periods,
                            **({} if play_fit is None else {"play_fit": play_fit}),
                            **({} if play_fit_guard is None else {"play_fit_guard": play_fit_guard}))
            if name not in self._true:
                self._true[name] = true_stance(run.truth, est.t_s, run.mass_kg * GRAVITY_MPS2, OBJECTIVE_RULE)
            figures = objective_figures(run, est, self._true[name], play_fraction is not None)
            self._rows[key] = objective(figures) if play_fraction is None else hold_objective(figures)
        self.cpu_s += time.process_time() - c0
        return self._rows[key]

    @property
    def counts(self) -> dict[str, int]:
        """How many force fits and candidate rows were computed."""
        return {"fits": len(self._fits), "rows": len(self._rows)}



def _read_all(logs: Sequence[FamilyLog], motion_source: str, joint_truth: bool,
              rigid_calibration: bool, play_fit_plane: str = "level") -> list[MemberRun]:
    runs = []
    for m in logs:
        t0 = time.perf_counter()
        runs.append(read_member(m, motion_source, joint_truth, rigid_calibration, play_fit_plane))
        print(f"{m.name}: {m.path.name} read in {time.perf_counter() - t0:.1f} s, body model: {runs[-1].body_source}",
              file=sys.stderr)
    return runs


def kind_of(run: MemberRun) -> str:
    """A member's kind of ground as the constants are chosen per kind (``none``: force alone)."""
    return str(run.params.get("ground") or "none")


def held_out_choices(runs: Sequence[MemberRun], protocol: str, the_grid: Grid,
                     row_of: RowOf) -> tuple[list[tuple[MemberRun, KindChoice]], list[tuple[str, KindChoice]]]:
    """Every fold of ``protocol`` over ``runs`` chosen on its training members
    (:func:`~score_folds.choose_fold`): each held-out run with its kind's choice, in fold order,
    and every fold's (kind, choice) for :func:`~score_folds.stability`."""
    by_name = {r.member.name: r for r in runs}
    held: list[tuple[MemberRun, KindChoice]] = []
    choices: list[tuple[str, KindChoice]] = []
    for fold in folds_for(protocol, [(r.member.name, kind_of(r), r.member.train) for r in runs]):
        choice = choose_fold(fold, the_grid, row_of)
        choices += choice.items()
        held += [(by_name[n], choice[kind_of(by_name[n])]) for n in fold.held_out if kind_of(by_name[n]) in choice]
    return held, choices


def _json_choice(choice: dict[str, KindChoice]) -> dict[str, Any]:
    return {kind: {"members": list(c.members), "chosen": c.chosen} for kind, c in choice.items()}


def score_member(run: MemberRun, choice: dict[str, Any]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """One held-out member scored with a fold's choice (JSON-shaped: kind -> ``chosen``):
    its per-member entry (checks, observer and baseline figures, onset misses, the truth's
    ceiling) and its two rows (observer, baseline); the lines printed on stderr."""
    est, cpu = timed(run, MAIN, fusion_for(choice, run), play_fraction_for(choice, run), blend_for(choice, run),
                     play_fit_for(choice, run), play_fit_guard_for(choice, run))
    main = scores(run, est, cpu)
    base = scores(run, *detect(run, BASELINE))
    misses = diagnose_onsets(est.state, est.t_s, run.truth, run.mass_kg, run.period_s, t_from_s=SKIP_S)
    ceiling = definition_ceiling(run.truth, est.t_s, run.mass_kg, run.period_s, t_from_s=SKIP_S)
    offsets = diagnose_offsets(est.state, est.t_s, run.truth, run.mass_kg, run.period_s, t_from_s=SKIP_S)
    print(member_line(main) + "\n" + member_line(base) + "\n" + misses_line(misses, ceiling) + "\n"
          + offsets_line(offsets), file=sys.stderr)
    mine = choice.get(kind_of(run)) or {}
    entry = {"ground": run.member.ground, "checks": checks(main, base), "observer": main, "baseline": base,
             "onset_misses": misses.to_dict(), "onset_offsets": offsets.to_dict(), "definition_ceiling": ceiling,
             "chosen_on": mine.get("members", []),
             # the grid's hold objective here, and the mean its fold chose by (NaN: built-in constants)
             "hold_objective": {"held_out": hold_objective(main),
                                "train": (mine.get("chosen") or {}).get("hold_objective", float("nan"))}}
    return entry, [main, base]


def leave_out_study(logs: Sequence[FamilyLog], rows_path: Path | None = None, motion_source: str = "imu",
                    joint_truth: bool = False, protocol: str = "leave-one-out",
                    rigid_calibration: bool = False,
                    shipped_blend_periods: float | None = PLAY_BLEND_PERIODS, play_sigma: bool = False,
                    play_fit: bool = True, shipped_play_fit: float | None = SHIPPED_PLAY_FIT_GAP_M,
                    play_fit_plane: str = "level", play_fit_guard: bool = True,
                    shipped_play_fit_guard: float | None = SHIPPED_PLAY_FIT_GUARD_M, junction: bool = True,
                    shipped_junction: float | None = SHIPPED_JUNCTION_MARGIN_M) -> dict[str, Any]:
    """The whole study (see module doc) under ``protocol`` (one of ``score_folds.PROTOCOLS``):
    one JSON-able summary; ``joint_truth``: the oracle of :func:`read_member` (constants
    chosen and members scored on the true link angles); ``rigid_calibration``: every rigid
    member's fit reads its joints' compliance and gap level, and the grid offers mid-points in
    units of that level (see ``compliance``; off by default: under leave-one-out it scored
    below the plain fit, see the README); ``shipped_blend_periods``: the play operator's
    hand-over the ``shipped`` part scores (:func:`score_shipped`; the detector's default);
    ``play_sigma``: the grid also offers every fusion with the gaps' play uncertainty
    (``play_gap``; off by default: ``analyze`` does not ship it, see its module doc);
    ``play_fit``: the grid also offers the contact constraint's link angles at each of
    ``score_family.PLAY_FITS`` (``play_fit``, off among them); ``shipped_play_fit``: the
    ``shipped`` part scored with the contact constraint at that gap scatter (m; None: off; the
    default as shipped); ``play_fit_plane``: the plane of every play fit (``level``, or ``trial``:
    ``play_fit.plane_tilt``); ``play_fit_guard``: with ``play_fit`` the grid also offers each
    scatter with each guard of ``score_family.FIT_GUARDS`` (``play_fit_guard.falls_back``);
    ``shipped_play_fit_guard``: the ``shipped`` part's play fit with that guard (m; None: none;
    the default as shipped); ``junction``: the folds also choose the junction model's margin on
    rigid ground (``score_junction``, off among them); ``shipped_junction``: the ``shipped`` part
    with the junction model at that margin on rigid ground (m; None: off; the default as shipped)."""
    c0 = time.process_time()
    runs = _read_all(logs, motion_source, joint_truth, rigid_calibration, play_fit_plane)
    by_name = {r.member.name: r for r in runs}
    folds = folds_for(protocol, [(r.member.name, kind_of(r), r.member.train) for r in runs])
    c_read, rows_of, the_grid = time.process_time(), GridRows(runs, play_gap_sigma=play_sigma), \
        grid(rigid_calibration, blends=True, plays=play_sigma, fits=play_fit, guards=play_fit_guard)
    jrows = JunctionRows(runs, lambda rs: GridRows(rs, play_gap_sigma=play_sigma)) if junction else None
    rows_of = rows_of if jrows is None else jrows.rows[None]  # the rows without the model: the margin None's

    def choose(fold: Fold) -> dict[str, KindChoice]:
        return choose_fold(fold, the_grid, rows_of) if jrows is None else choose_fold_junction(fold, the_grid, jrows)

    rows, per_member, fold_choices = [], {}, []
    for fold in folds:
        choice = choose(fold)
        for kind, c in choice.items():
            print(f"chosen on {list(c.members)} ({kind}): {c.chosen}", file=sys.stderr)
        fold_choices.append(choice)
        for name in fold.held_out:
            run = by_name[name] if jrows is None else jrows.run_of(by_name[name], _json_choice(choice))
            per_member[name], pair = score_member(run, _json_choice(choice))
            rows += pair
    # what every member of a kind would choose (the constants a default would ship; no held-out score)
    on_all = choose(all_members_fold([(r.member.name, kind_of(r)) for r in runs])) if protocol == "leave-one-out" else None
    cpu = {"read_s": c_read - c0, "choose_s": (jrows or rows_of).cpu_s, "total_s": time.process_time() - c0, **rows_of.counts}
    print(f"study CPU {cpu['total_s']:.1f} s: reading {cpu['read_s']:.1f} s, choosing {cpu['choose_s']:.1f} s "
          f"({cpu['fits']} force fits, {cpu['rows']} candidate rows), scoring the rest", file=sys.stderr)
    if rows_path is not None:
        rows_path.write_text(json.dumps(rows, indent=1, default=float), encoding="utf-8")
    summary = summarize_study(logs, protocol, list(zip(folds, fold_choices)), per_member, on_all)
    summary["shipped"] = score_shipped(runs, per_member, shipped_blend_periods, shipped_play_fit,
                                       shipped_play_fit_guard, shipped_junction)
    for ground, o in summary["hold_objective"].items():
        print(f"{ground}: hold objective chosen by {o['train_mean']:.3f} on the training members, "
              f"{o['held_out_mean']:.3f} held out (mean over {o['members']} held-out members)", file=sys.stderr)
    for kind, st in summary.get("stability", {}).items():
        print(f"{kind}: {st['same_as_most_common']} of {st['folds']} folds chose {st['most_common']} "
              f"({st['distinct']} distinct choices); on all members: {summary['choice_on_all'][kind]['chosen']}",
              file=sys.stderr)
    summary.update({"motion_source": motion_source, "cpu_s": cpu, "rigid_calibration": rigid_calibration,
                    "play_fit_plane": play_fit_plane, "junction": junction,
                    "joint_angles": "truth (oracle: /groundtruth/joint_states, no backlash correction)" if joint_truth
                    else "measured (shaft angles, backlash-corrected)"})
    return summary


#: the figures of the shipped detector the JSON keeps per member (:func:`score_shipped`)
SHIPPED_FIGURES = ("state_f1_1pct", "state_f1_2pct", "state_f1_5pct", "onset_f1_5pct_2pct", "liftoff_f1_5pct_2pct",
                   "duty_error_2pct", "first_liftoff_error_s", "raw_state_f1", "rtf_cpu")


def score_shipped(runs: Sequence[MemberRun], per_member: dict[str, Any],
                  blend_periods: float | None = PLAY_BLEND_PERIODS,
                  play_fit: float | None = SHIPPED_PLAY_FIT_GAP_M,
                  play_fit_guard: float | None = SHIPPED_PLAY_FIT_GUARD_M,
                  junction: float | None = SHIPPED_JUNCTION_MARGIN_M) -> dict[str, Any]:
    """Every member scored with the detector as ``analyze`` runs it: the built-in fusion
    constants (``events.GAP_FUSION``), the default still-start hold, the play fit with its guard
    as shipped (``detect.shipped_play_fit``), none of the study's other options. Held out
    wherever those constants were not chosen on the member (the rigid ones on the twin's paper
    campaigns, the sand ones on ``sand_nominal``: see ``GAP_FUSION``; the play fit's read off the
    family's figures, see ``play_fit_guard``).
    ``per_member``: the study's entries, whose baseline rows are reused where present;
    ``blend_periods``: the play operator's hand-over (the detector's default
    ``still.PLAY_BLEND_PERIODS``; another to score the shipped detector with it);
    ``play_fit``: with the contact constraint's link angles at that gap scatter (m; None: off);
    ``play_fit_guard``: its guard (m; None: none); ``junction``: on the rigid members, with the
    junction model at that margin (m; None: off; ``junction``, ``detect.shipped_junction``). The
    tag of each printed line names only what differs from the shipped detector."""
    out: dict[str, Any] = {}
    for run in runs:
        params = {**{k: v for k, v in run.params.items() if k != "rigid_calibration"},
                  "still_play_blend_periods": blend_periods,
                  **({} if play_fit is None else {"play_fit_gap_m": play_fit}),
                  **({} if play_fit_guard is None else {"play_fit_guard": play_fit_guard}),
                  **shipped_junction(run.params.get("ground"), junction)}
        c0 = time.process_time()
        est = make_detector(MAIN, run.model, **params).detect(run.motion, run.period_s)
        row = scores(run, est, time.process_time() - c0)
        name = run.member.name
        base = per_member[name]["baseline"] if name in per_member else scores(run, *detect(run, BASELINE))
        out[name] = {"ground": run.member.ground, "checks": checks(row, base), "hold_objective": hold_objective(row),
                     **{k: row[k] for k in SHIPPED_FIGURES}}
        tag = ('' if blend_periods == PLAY_BLEND_PERIODS else f' @{blend_periods}') + \
            ('' if play_fit == SHIPPED_PLAY_FIT_GAP_M else f' fit {play_fit}') + \
            ('' if play_fit_guard == SHIPPED_PLAY_FIT_GUARD_M else f' guard {play_fit_guard}') + \
            ('' if junction == SHIPPED_JUNCTION_MARGIN_M else f' junction {junction}')
        print(f"shipped{tag}   " + member_line(row),
              file=sys.stderr)
    means = {g: float(np.mean([d["hold_objective"] for d in out.values() if d["ground"] == g]))
             for g in sorted({d["ground"] for d in out.values()})}
    return {"constants": {kind: fusion_fields(f) for kind, f in GAP_FUSION.items()},
            "still_play_fraction": PLAY_FRACTION, "still_play_blend_periods": blend_periods,
            **({} if play_fit is None else {"play_fit_gap_m": play_fit}),
            **({} if play_fit_guard is None else {"play_fit_guard": play_fit_guard}),
            **({} if junction is None else {"junction_margin_m": junction}),
            "per_member": out,
            # per member's ground, beside the study's own held-out mean (``hold_objective``)
            "hold_objective_mean": means,
            "misses": {n: [k for k, ok in d["checks"].items() if not ok] for n, d in out.items()
                       if not all(d["checks"].values())}}


def _choice_summary(logs: Sequence[FamilyLog], protocol: str, folds: Sequence[tuple[Fold, dict[str, KindChoice]]],
                    on_all: dict[str, KindChoice] | None) -> dict[str, Any]:
    """The choice part of the JSON: single-train, per kind (as the study always gave it);
    leave-one-out, per held-out member its fold's choice, how stable those are per kind, and
    the choice on every member of each kind."""
    if protocol != "leave-one-out":
        return {"train": [m.name for m in logs if m.train],
                "choice": {k: v for _, ch in folds for k, v in _json_choice(ch).items()}}
    per_fold = {name: {"ground": kind, **_json_choice(ch)[kind]}
                for fold, ch in folds for name in fold.held_out for kind in ch}
    return {"train": "per held-out member, every other member of its kind of ground", "choice": per_fold,
            "stability": stability([(k, c) for _, ch in folds for k, c in ch.items()]),
            "choice_on_all": _json_choice(on_all or {})}


def _objective_summary(per_member: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Per member's ``ground``: the mean hold objective the folds chose by on their training
    members, and the mean held-out one (their difference: how much the choice flatters itself)."""
    out = {}
    for ground in sorted({d["ground"] for d in per_member.values()}):
        mine = [d["hold_objective"] for d in per_member.values() if d["ground"] == ground]
        train, held = (float(np.mean([o[k] for o in mine])) for k in ("train", "held_out"))
        out[ground] = {"members": len(mine), "train_mean": train, "held_out_mean": held, "optimism": train - held}
    return out


def summarize_study(logs: Sequence[FamilyLog], protocol: str, folds: Sequence[tuple[Fold, dict[str, KindChoice]]],
                    per_member: dict[str, Any], on_all: dict[str, KindChoice] | None = None) -> dict[str, Any]:
    """The benchmark's JSON: the protocol and its choices, per held-out member its figures
    and checks, the misses."""
    failed = {n: [k for k, v in d["checks"].items() if not v] for n, d in per_member.items()}
    mains = [d["observer"] for d in per_member.values()]
    summary: dict[str, Any] = {
        "study": "leave-out", "protocol": protocol, **_choice_summary(logs, protocol, folds, on_all),
        "held_out": list(per_member), "members": {m.name: m.description for m in logs},
        "grid": GRID, "targets": TARGETS,
        "rtf": float(min(r["rtf_cpu"] for r in mains)) if mains else float("nan"),
        "held_out_min": {k: float(min(r[k] for r in mains)) for k in
                         ("state_f1_1pct", "state_f1_2pct", "state_f1_5pct", "onset_f1_5pct_2pct",
                          "raw_state_f1")} if mains else {},
        "held_out_max": {k: float(max(abs(r[k]) for r in mains)) for k in
                         ("duty_error_2pct", "first_liftoff_error_s")} if mains else {},
        "per_member": per_member, "misses": {n: f for n, f in failed.items() if f},
        "hold_objective": _objective_summary(per_member),
        # where each held-out member's onsets are missed (2 %, 5 % of the period; see score_stance.OnsetMisses)
        "onset_diagnosis": {n: {k: v for k, v in d["onset_misses"].items() if k != "missed_durations_s"}
                            for n, d in per_member.items() if "onset_misses" in d},
        "definition_ceiling": {n: d["definition_ceiling"] for n, d in per_member.items() if "definition_ceiling" in d},
        # how far the onsets sit from the truth's (matched within half a period; see score_offsets)
        "onset_offsets": {n: d["onset_offsets"] for n, d in per_member.items() if "onset_offsets" in d},
    }
    summary["rtf_pass"] = summary["rtf"] >= TARGETS["rtf"]
    summary["pass"] = bool(per_member) and not summary["misses"] and summary["rtf_pass"]
    return summary
