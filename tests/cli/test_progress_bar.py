"""The verbs' one progress bar: its total is the planned stages, a stage's units move it
through its share, and nothing is drawn when stderr is no terminal."""

from __future__ import annotations

from pathlib import Path

import pytest

from cobra_twin.cli import main
from cobra_twin.cli._progress import StageBar


def test_stages_and_their_units_walk_the_bar_to_the_end(capsys: pytest.CaptureFixture[str]) -> None:
    with StageBar("trial.mcap", ("read", "estimate", "write"), disable=False) as bar:
        bar.stage("read", 10)
        for _ in range(5):
            bar.update(1)
        assert bar.fraction == pytest.approx(0.5 / 3)
        bar.update(50)  # more than announced (a reader finding more than its index): capped
        assert bar.fraction == pytest.approx(1 / 3)
        bar.stage("estimate")  # no units: the stage moves the bar when it ends
        bar.update(3)
        assert bar.fraction == pytest.approx(1 / 3) and bar.current == "estimate"
        bar.stage("write")
        assert bar.fraction == pytest.approx(2 / 3)
    assert bar.fraction == pytest.approx(1.0) and bar.names == ["read", "estimate", "write"]
    err = capsys.readouterr().err
    assert "trial.mcap" in err and ", read" in err and ", write" in err and "67%" in err


def test_no_bar_when_stderr_is_no_terminal(rigid_trial: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(rigid_trial)]) == 0
    out, err = capsys.readouterr()
    assert "fixture_gait1_rigid_f040" in out and err == ""
