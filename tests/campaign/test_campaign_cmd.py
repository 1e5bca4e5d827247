"""``cobra-twin campaign`` end to end on its own LocalCluster: progress and the dashboard on stderr,
the failures on stdout, and the exit code = the number of trials that failed."""

from __future__ import annotations

from pathlib import Path

import pytest

from cobra_twin.campaign.query import run_query
from cobra_twin.cli import main

from .conftest import BAD, make_campaign


def test_campaign_verb_counts_failures_in_its_exit_code(campaign_logs: dict[str, Path], tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    folder = make_campaign(campaign_logs, tmp_path / "trials", BAD)
    code = main(["campaign", str(folder), "--out", str(tmp_path / "out"), "--workers", "1", "--sensors", "imu",
                 "--no-replay"])
    out, err = capsys.readouterr()
    assert code == len(BAD)
    assert "dashboard http://" in err and "on 1 worker(s)" in err
    assert "done 2/2 (skipped 0), failed 2, remaining 0" in err
    assert "FAILED damaged: MissingRoleError" in out and "FAILED unreadable: IngestError" in out
    assert run_query(tmp_path / "out", "SELECT count(*) FROM failures").rows == [(2,)]
    assert run_query(tmp_path / "out", "SELECT count(*) FROM trials").rows == [(0,)]  # empty, still a view


def test_campaign_verb_refuses_workers_beside_a_scheduler(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["campaign", str(tmp_path), "--out", str(tmp_path / "out"), "--workers", "2",
                 "--scheduler", "tcp://127.0.0.1:1"])
    assert code == 2 and "drop one of the two" in capsys.readouterr().err
