"""The junction model (``contacts.junction``) as a choice of the leave-out study (issue 12).

Reads contact truth (scoring only). ``benchmarks/contact_accuracy.py --leave-out --junction``:
every fold chooses, on rigid ground (:data:`GROUNDS`) and on its training members only, the junction
margin (:data:`score_family.JUNCTIONS`, None: off) beside every other constant: for each margin the
study's own choice (``score_folds.choose_kind`` over the members' rows with that margin in their
force fits), the margin whose choice has the best mean hold objective winning (off first: a tie
keeps the model off). The model changes nothing on a flat-shelled member (``junction.is_round_shell``),
so such a member's rows at every margin are its rows without it (computed once). The held-out
member is then scored with its fold's margin (:meth:`JunctionRows.run_of`).

Why rigid ground only: the model's premise (a round shell's load sits on its end rims at the joints)
is what the truth shows on rigid ground; on sand a shell sinks and takes load along its length. The
study cannot judge it there (the family's only round shell on sand, ``sand_soft_round``, has no
round member to be chosen on when held out), and the shipped detector with it at 1 mm scored that
member lower (``--leave-out --shipped-junction 0.001``: state F1 0.897 -> 0.877, onset F1 0.27 ->
0.16, duty error 0.128 -> 0.155; a held-out figure, seen before this choice was made).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any, Generic, Protocol, TypeVar

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.isolate import IsolationConfig
from cobra_twin.estimation.contacts.junction import is_round_shell
from cobra_twin.estimation.contacts.score_family import JUNCTIONS, MemberRun
from cobra_twin.estimation.contacts.score_folds import Fold, Grid, KindChoice, RowOf, choose_kind

#: the chosen row's key of the margin (m; None: off)
KEY = "junction_margin_m"
#: the kinds of ground the margins are offered on (elsewhere only None: off; see the module doc)
GROUNDS = ("rigid",)


class Rows(Protocol):
    """A study's candidate rows (``score_study.GridRows``): a :data:`score_folds.RowOf` with its CPU time."""

    cpu_s: float

    def __call__(self, name: str, *args: Any) -> float: ...


def with_junction(run: MemberRun, margin_m: float | None) -> MemberRun:
    """``run`` whose residual detectors fit with the junction model at ``margin_m`` (m; None: ``run``)."""
    if margin_m is None:
        return run
    isolation = replace(run.params.get("isolation") or IsolationConfig(), junction_margin_m=margin_m)
    return replace(run, params={**run.params, "isolation": isolation})


R = TypeVar("R", bound=Rows)


class JunctionRows(Generic[R]):
    """Per margin of ``margins`` (None first), the rows (``rows_of``: e.g. ``score_study.GridRows``)
    of the members with it; a member the model leaves unchanged (not a round shell) is read from
    the rows without it."""

    def __init__(self, runs: Sequence[MemberRun], rows_of: Callable[[Sequence[MemberRun]], R],
                 margins: Sequence[float | None] = JUNCTIONS) -> None:
        if not margins or margins[0] is not None:
            raise ContactError(f"junction margins {tuple(margins)}; offer None (off) first, then margins in m")
        self.margins = tuple(margins)
        self.round = {r.member.name: is_round_shell(r.model) for r in runs}
        self.rows = {m: rows_of([with_junction(r, m) for r in runs if m is None or self.round[r.member.name]])
                     for m in self.margins}

    def row_of(self, margin_m: float | None) -> RowOf:
        """The :data:`score_folds.RowOf` of the members at ``margin_m``."""
        def row(name: str, *args: Any) -> float:
            return self.rows[margin_m if self.round[name] else None](name, *args)
        return row

    def run_of(self, run: MemberRun, choice: dict[str, Any]) -> MemberRun:
        """``run`` with the margin its kind's choice (JSON-shaped: kind -> ``chosen``) has."""
        chosen = choice.get(str(run.params.get("ground") or "none"), {}).get("chosen") or {}
        margin = chosen.get(KEY)
        return with_junction(run, None if margin is None or not self.round[run.member.name] else float(margin))

    @property
    def cpu_s(self) -> float:
        """CPU time (s) spent in every margin's rows."""
        return float(sum(r.cpu_s for r in self.rows.values()))


def choose_junction(kind: str, names: Sequence[str], grid: Grid, rows: JunctionRows[Any]) -> KindChoice:
    """The best of the study's choices over ``names`` at each margin (on :data:`GROUNDS`; elsewhere
    off; module doc); its row has :data:`KEY`."""
    best: KindChoice | None = None
    for margin in rows.margins if kind in GROUNDS else (None,):
        c = choose_kind(kind, names, grid, rows.row_of(margin))
        c = c._replace(chosen={**c.chosen, KEY: margin})
        if best is None or float(c.chosen["hold_objective"]) > float(best.chosen["hold_objective"]):
            best = c
    if best is None:  # pragma: no cover - JunctionRows always offers None
        raise ContactError("no junction margin to choose from; offer at least None (off)")
    return best


def choose_fold_junction(fold: Fold, grid: Grid, rows: JunctionRows[Any]) -> dict[str, KindChoice]:
    """Every kind of ground's choice of one fold with the junction margin (:func:`choose_junction`)."""
    overlap = set(fold.held_out) & {n for names in fold.train.values() for n in names}
    if overlap:
        raise ContactError(f"fold chooses on its held-out members {sorted(overlap)}; a fold must not see them")
    return {kind: choose_junction(kind, fold.train[kind], grid, rows) for kind in sorted(fold.train)}
