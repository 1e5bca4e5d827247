"""Folds of the contact leave-out study: which members each choice of constants rests on, the
choice made on them, and how stable the choices are across folds (issue 12).

A fold names the members it scores (held out) and, per kind of ground, the members its
constants are chosen on; the two never share a member. Two protocols:

- :func:`leave_one_out_folds` (cross-validation, the study's default): one fold per member,
  scored with constants chosen on every OTHER member of its kind of ground, so every member
  gets a held-out score and every choice rests on all but one member of its kind;
- :func:`single_train_fold`: one fold, constants chosen on the members marked for training
  (one per kind of ground in ``standin_family.TRAIN``), every other member scored.

The choice (:func:`choose_kind`) reads only a lookup of each (member, fusion, still-start
hold, play operator's hand-over) candidate's objectives (:data:`RowOf`), which the study
computes once per member and candidate and shares between folds; so this module is pure, and
its tests use fake rows.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict
from typing import Any, NamedTuple

import numpy as np

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.events import GapFusion
from cobra_twin.estimation.contacts.still import PLAY_BLEND_PERIODS

#: a candidate's objective on one member: ``(member name, fusion, still-start play fraction[,
#: hand-over periods])`` -> the fusion's objective where the play fraction is None (the detector's
#: default hold), else the hold's objective (which also weighs the still start's first lift-off);
#: the fourth argument (the play operator's hand-over in gait periods, None: no operator; the
#: detector's default where not given) only where the grid has ``blends`` (or ``play_fits``); a
#: fifth (the contact constraint's gap scatter in m) only where a play fit is chosen; a sixth (its
#: guard in m, ``play_fit_guard.falls_back``) only where a guard is
RowOf = Callable[..., float]
PROTOCOLS = ("leave-one-out", "single-train")


class Fold(NamedTuple):
    """One fold: the members scored with its choice, and per kind of ground the members
    (in the family's order) the constants of that kind are chosen on."""

    held_out: tuple[str, ...]
    train: dict[str, tuple[str, ...]]


class Grid(NamedTuple):
    """The candidates: fusions with a fixed gap mid-point (in the order ties go by), on
    ``depth_kinds`` also fusions from the trial's own length (stance depth, gap level) given
    the kind and the best fixed mid-point as fallback (``depth``), then the still start's play fractions (``holds``;
    ``default_hold`` wins a tie); with ``blends``, the play operator's hand-overs (gait periods,
    None: no operator) chosen with the hold, the pair (``default_hold``, ``default_blend``)
    winning a tie (see :func:`choose_kind`); with ``play_fits`` other than ``(None,)``, the
    contact constraint's gap scatters (m; None: off, first in a tie; ``play_fit``), each a
    choice of its own."""

    fixed: Sequence[GapFusion]
    depth: Callable[[str, float], Sequence[GapFusion]]
    depth_kinds: tuple[str, ...]
    holds: Sequence[float]
    default_hold: float
    blends: Sequence[float | None] = ()
    default_blend: float | None = PLAY_BLEND_PERIODS
    play_fits: Sequence[float | None] = (None,)
    # the play fit's guards (m; None: no guard), each with every gap scatter
    fit_guards: Sequence[float | None] = (None,)


class KindChoice(NamedTuple):
    """The constants chosen for one kind of ground: the members they rest on, the fusion,
    the still-start play fraction, the JSON row (the fusion's fields, ``objective``,
    ``still_play_fraction``, ``hold_objective``: mean objectives over ``members``; with the
    grid's ``blends`` also ``still_play_blend_periods``), and the play operator's hand-over
    (gait periods; None: no operator; the detector's default where the grid has no ``blends``), and
    the contact constraint's gap scatter (m; None: no play fit), and its guard (m; None: none)."""

    members: tuple[str, ...]
    fusion: GapFusion
    play_fraction: float
    chosen: dict[str, Any]
    blend_periods: float | None = PLAY_BLEND_PERIODS
    play_fit: float | None = None
    play_fit_guard: float | None = None


def leave_one_out_folds(members: Sequence[tuple[str, str]]) -> list[Fold]:
    """One fold per ``(name, kind)`` member: it alone held out, the constants of its kind
    chosen on every other member of that kind (none, where it is its kind's only member:
    the detector's built-in constants then score it)."""
    names = [n for n, _ in members]
    if len(set(names)) != len(names):
        raise ContactError(f"member names repeat in {names}; each fold holds out one member by name")
    folds = []
    for name, kind in members:
        others = tuple(n for n, k in members if k == kind and n != name)
        folds.append(Fold((name,), {kind: others} if others else {}))
    return folds


def single_train_fold(members: Sequence[tuple[str, str, bool]]) -> list[Fold]:
    """The one fold of ``(name, kind, train)`` members: chosen on those marked for training
    (per kind), every other member scored."""
    train = all_members_fold([(n, k) for n, k, t in members if t]).train
    return [Fold(tuple(n for n, _, t in members if not t), train)]


def folds_for(protocol: str, members: Sequence[tuple[str, str, bool]]) -> list[Fold]:
    """The folds of ``protocol`` (one of :data:`PROTOCOLS`) over ``(name, kind, train)`` members."""
    if protocol == "leave-one-out":
        return leave_one_out_folds([(n, k) for n, k, _ in members])
    if protocol == "single-train":
        return single_train_fold(members)
    raise ContactError(f"leave-out protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")


def fusion_fields(fusion: GapFusion) -> dict[str, Any]:
    """A fusion's constants by name (JSON-able)."""
    return asdict(fusion)


def _best(table: list[tuple[GapFusion, float]]) -> tuple[GapFusion, float]:
    # max() keeps the first of equal objectives: ties go to the grid's order
    return max(table, key=lambda t: t[1])


def _table(names: Sequence[str], fusions: Sequence[GapFusion], row_of: RowOf) -> list[tuple[GapFusion, float]]:
    return [(f, float(np.mean([row_of(n, f, None) for n in names]))) for f in fusions]


def _pick(table: Sequence[tuple[Any, float]], default: Any) -> tuple[Any, float]:
    """The best-scoring key of ``(key, mean objective)`` rows: ``default`` where it ties for
    the best, else the first (in the grid's order) of the best."""
    top = max(v for _, v in table)
    tied = [k for k, v in table if v == top]
    return (default if default in tied else tied[0]), top


def choose_kind(kind: str, names: Sequence[str], grid: Grid, row_of: RowOf) -> KindChoice:
    """The best choice of :func:`choose_one` over ``names`` for each of the grid's gap scatters
    (only ``(None,)``: that one alone, ``row_of`` read without a scatter), each made as
    :func:`choose_one` makes it, the scatter ``row_of``'s fifth argument (given only where set);
    the choices compete on their mean hold objective, a tie to the first (None first in
    :data:`score_family.PLAY_FITS`: ties keep the play fit off), the choice's row then has
    ``play_fit_gap_m``; with ``fit_guards`` each scatter also with each guard (``row_of``'s sixth
    argument, the row's ``play_fit_guard``), in the grid's order (``score_family.FIT_GUARDS``)."""
    if tuple(grid.play_fits) == (None,):
        return choose_one(kind, names, grid, row_of)
    choices = []
    settings = [(f, guard) for f in grid.play_fits for guard in (grid.fit_guards if f is not None else (None,))]
    for play_fit, guard in settings:
        sub = grid._replace(play_fits=(None,), fit_guards=(None,))
        extra = () if play_fit is None else (play_fit,) if guard is None else (play_fit, guard)

        def setting(n: str, f: GapFusion, h: float | None, b: float | None = PLAY_BLEND_PERIODS,
                    more: tuple[float | None, ...] = extra) -> float:
            return row_of(n, f, h, b, *more)

        c = choose_one(kind, names, sub, setting)
        fitted = {"play_fit_gap_m": play_fit, **({} if tuple(grid.fit_guards) == (None,) else {"play_fit_guard": guard})}
        choices.append(c._replace(play_fit=play_fit, play_fit_guard=guard, chosen={**c.chosen, **fitted}))
    # max() keeps the first of equal objectives: a tie goes to the grid's order
    return max(choices, key=lambda c: float(c.chosen["hold_objective"]))


def choose_one(kind: str, names: Sequence[str], grid: Grid, row_of: RowOf) -> KindChoice:
    """The candidate with the best mean objective over ``names`` (members of one kind of
    ground): first the fixed fusions, on ``grid.depth_kinds`` then also the depth fusions
    with the best fixed mid-point as fallback; then, with the chosen fusion, the still
    start's hold by its mean objective (a tie to ``grid.default_hold``, else to the
    first, objective). With ``grid.blends`` the fusion is chosen without the play operator
    (hand-over None: the torque-sign model, whose force fit does not read the hold, and no
    hand-over chosen before this choice), then the hold and the hand-over together, every
    (hold, hand-over) pair by its mean hold objective (a tie to the defaults' pair, else to the
    first). Reads ``row_of`` for ``names`` only."""
    if not names:
        raise ContactError(f"no member to choose the {kind} constants on; a fold needs at least one")
    search: RowOf = (lambda n, f, h: row_of(n, f, h, None)) if grid.blends else row_of
    table = _table(names, grid.fixed, search)
    if kind in grid.depth_kinds:
        table += _table(names, grid.depth(kind, _best(table)[0].gap_mid_m), search)
    fusion, obj = _best(table)
    if not grid.blends:
        holds = [(h, float(np.mean([row_of(n, fusion, h) for n in names]))) for h in grid.holds]
        play, top = _pick(holds, grid.default_hold)
        chosen = {**fusion_fields(fusion), "objective": obj, "still_play_fraction": play, "hold_objective": top}
        return KindChoice(tuple(names), fusion, play, chosen)
    pairs = [((h, b), float(np.mean([row_of(n, fusion, h, b) for n in names])))
             for h in grid.holds for b in grid.blends]
    (play, blend), top = _pick(pairs, (grid.default_hold, grid.default_blend))
    chosen = {**fusion_fields(fusion), "objective": obj, "still_play_fraction": play,
              "still_play_blend_periods": blend, "hold_objective": top}
    return KindChoice(tuple(names), fusion, play, chosen, blend)


def choose_fold(fold: Fold, grid: Grid, row_of: RowOf) -> dict[str, KindChoice]:
    """Every kind of ground's choice of one fold (kinds in sorted order), on its training
    members only."""
    overlap = set(fold.held_out) & {n for names in fold.train.values() for n in names}
    if overlap:
        raise ContactError(f"fold chooses on its held-out members {sorted(overlap)}; a fold must not see them")
    return {kind: choose_kind(kind, fold.train[kind], grid, row_of) for kind in sorted(fold.train)}


def stability(choices: Sequence[tuple[str, KindChoice]]) -> dict[str, dict[str, Any]]:
    """How alike the folds' choices are, per kind of ground, from ``(kind, choice)`` pairs:
    the number of folds, of distinct choices, the most common choice (fusion, hold and the play
    operator's hand-over) and how many folds made it (the first made on a tie), and per
    constant how many folds chose each value."""
    out: dict[str, dict[str, Any]] = {}
    for kind in sorted({k for k, _ in choices}):
        mine = [c for k, c in choices if k == kind]
        keys = [(c.fusion, c.play_fraction, c.blend_periods, c.play_fit, c.play_fit_guard) for c in mine]
        common, n_common = Counter(keys).most_common(1)[0]
        rows = [{**fusion_fields(c.fusion), "still_play_fraction": c.play_fraction,
                 "still_play_blend_periods": c.blend_periods,
                 **({} if c.play_fit is None else {"play_fit_gap_m": c.play_fit}),
                 **({} if c.play_fit_guard is None else {"play_fit_guard": c.play_fit_guard})} for c in mine]
        # every constant any fold's fusion has (a fusion type of the study may add some; None where absent)
        names = dict.fromkeys(name for r in rows for name in r)
        per_constant = {name: dict(Counter(str(r.get(name)) for r in rows)) for name in names}
        out[kind] = {"folds": len(mine), "distinct": len(set(keys)), "same_as_most_common": n_common,
                     "most_common": {**fusion_fields(common[0]), "still_play_fraction": common[1],
                                     "still_play_blend_periods": common[2],
                                     **({} if common[3] is None else {"play_fit_gap_m": common[3]}),
                                     **({} if common[4] is None else {"play_fit_guard": common[4]})},
                     "per_constant": per_constant}
    return out


def all_members_fold(members: Sequence[tuple[str, str]]) -> Fold:
    """The fold that chooses on every ``(name, kind)`` member of each kind and scores none
    (the constants the whole family would give; no held-out score rests on them)."""
    train: dict[str, tuple[str, ...]] = {}
    for name, kind in members:
        train[kind] = (*train.get(kind, ()), name)
    return Fold((), train)
