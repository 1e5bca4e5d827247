"""The junction margin as a choice of the leave-out study, from fake candidate rows: the margin whose
choice scores best on the training members wins, a tie keeps the model off, and a flat-shelled
member is read from the rows without it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.events import GapFusion
from cobra_twin.estimation.contacts.isolate import IsolationConfig
from cobra_twin.estimation.contacts.score_folds import Fold, Grid
from cobra_twin.estimation.contacts.score_junction import (
    KEY,
    JunctionRows,
    choose_fold_junction,
    with_junction,
)

F1 = GapFusion(gap_mid_m=0.01, gap_scale_m=0.006)
GRID = Grid([F1], lambda kind, mid: [], (), (1.0,), 1.0)
ROUND = np.array([[0.0, -0.05], [0.05, 0.0], [0.0, 0.05], [-0.05, 0.0]])  # one lowest vertex: round
FLAT = np.array([[-0.04, -0.05], [0.04, -0.05], [0.05, 0.0], [-0.05, 0.0]])  # an 8 cm flat


@dataclass(frozen=True)
class FakeRun:
    """What the junction study reads of a ``score_family.MemberRun``."""

    member: Any
    model: Any
    params: dict[str, Any]


def _run(name: str, profile: np.ndarray) -> Any:
    model = SimpleNamespace(shell_profile_yz=profile, radius_m=0.05)
    return FakeRun(SimpleNamespace(name=name), model, {"ground": "rigid"})


class FakeRows:
    """Hold objectives per member for one margin's runs; records the runs it was made from."""

    cpu_s = 0.0

    def __init__(self, runs: Sequence[Any], hold: dict[str, float]) -> None:
        self.names = [r.member.name for r in runs]
        self.margins = {r.member.name: getattr(r.params.get("isolation"), "junction_margin_m", None) for r in runs}
        self.hold = hold

    def __call__(self, name: str, fusion: GapFusion, play: float | None, *rest: Any) -> float:
        assert name in self.names  # never asked for a member it was not made with
        return 0.0 if play is None else self.hold[name]


def _rows(holds: dict[float | None, dict[str, float]], runs: Sequence[Any]) -> JunctionRows[FakeRows]:
    made = iter(holds.items())

    def rows_of(these: Sequence[Any]) -> FakeRows:
        margin, hold = next(made)
        rows = FakeRows(these, hold)
        assert set(rows.margins.values()) == {margin}  # every run made with its margin
        return rows

    return JunctionRows(runs, rows_of, tuple(holds))


def test_with_junction_sets_the_fit_margin_and_none_is_the_run_itself() -> None:
    run = _run("a", ROUND)
    assert with_junction(run, None) is run
    on = with_junction(run, 0.001)
    assert on.params["isolation"] == IsolationConfig(junction_margin_m=0.001) and on.params["ground"] == "rigid"


def test_the_better_margin_wins_and_a_flat_member_reads_the_rows_without_it() -> None:
    runs = [_run("round", ROUND), _run("flat", FLAT), _run("held", ROUND)]
    rows = _rows({None: {"round": 1.0, "flat": 2.0, "held": 0.0}, 0.001: {"round": 1.5, "held": 9.0}}, runs)
    assert rows.rows[0.001].names == ["round", "held"]  # the flat member is not fitted again
    choice = choose_fold_junction(Fold(("held",), {"rigid": ("round", "flat")}), GRID, rows)["rigid"]
    assert choice.chosen[KEY] == 0.001
    assert choice.chosen["hold_objective"] == pytest.approx((1.5 + 2.0) / 2)  # flat read at None
    held = rows.run_of(runs[2], {"rigid": {"chosen": choice.chosen}})
    assert held.params["isolation"].junction_margin_m == 0.001
    assert rows.run_of(runs[1], {"rigid": {"chosen": choice.chosen}}) is runs[1]  # out of the model's scope


def test_a_tie_keeps_the_model_off_and_none_must_come_first() -> None:
    runs = [_run("round", ROUND), _run("held", ROUND)]
    rows = _rows({None: {"round": 1.0, "held": 0.0}, 0.001: {"round": 1.0, "held": 0.0}}, runs)
    choice = choose_fold_junction(Fold(("held",), {"rigid": ("round",)}), GRID, rows)["rigid"]
    assert choice.chosen[KEY] is None
    with pytest.raises(ContactError, match="held-out"):
        choose_fold_junction(Fold(("round",), {"rigid": ("round",)}), GRID, rows)
    with pytest.raises(ContactError, match="None"):
        JunctionRows(runs, lambda these: FakeRows(these, {}), (0.001,))


def test_off_rigid_ground_only_the_model_off_is_offered() -> None:
    runs = [replace(_run(n, ROUND), params={"ground": "deformable"}) for n in ("round", "held")]
    rows = _rows({None: {"round": 1.0, "held": 0.0}, 0.001: {"round": 5.0, "held": 0.0}}, runs)
    choice = choose_fold_junction(Fold(("held",), {"deformable": ("round",)}), GRID, rows)["deformable"]
    assert choice.chosen[KEY] is None and choice.chosen["hold_objective"] == 1.0
