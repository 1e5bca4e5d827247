"""``analyze`` on the real logs of ../shared/data that carry an IMU: each gives a report of what
could be done, or a one-line reason (none of them is a snake robot's log: they have no joint
states, so the reason is what is missing)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cobra_twin.cli import main
from cobra_twin.errors import CobraTwinError
from cobra_twin.reports.set_page import build_set_page


def _imu_logs(shared_data: Path) -> list[Path]:
    """Every log in ``shared_data`` whose IMU role ingest can serve."""
    from cobra_twin.ingest import find_trials, open_trial

    out = []
    for ref in find_trials([shared_data]):
        try:
            trial = open_trial(ref.path, require=())
        except CobraTwinError:
            continue
        if "imu" in trial.roles:
            out.append(ref.path)
        if trial.images is not None:
            trial.images.close()
    return out


def _check_reports(logs: list[Path], out: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["analyze", *map(str, logs), "--out", str(out)])
    err = capsys.readouterr().err
    page = build_set_page(out)
    assert (out / "report.html").is_file()
    assert len(page.failed) + len(page.trials) == len(logs)
    for f in page.failed:
        assert f["error"] and "\n" not in f["error"], f
        assert f"{f['source']}: {f['error']}" in err  # the same one line on stderr
    for t in page.trials:
        assert (out / t.href.removeprefix("./").removesuffix("/report.html") / "report.html").is_file()
    assert (code != 0) == bool(page.failed)


def test_two_real_imu_logs(shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = [shared_data / "robot_localization" / "test2.bag",
            next(iter(sorted((shared_data / "imu_tools" / "noetic").glob("*.bag"))))]
    _check_reports(logs, tmp_path / "out", capsys)
    page = build_set_page(tmp_path / "out")
    assert all("joint_states" in f["error"] for f in page.failed) and len(page.failed) == 2


@pytest.mark.slow
def test_every_real_imu_log(shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = _imu_logs(shared_data)
    assert len(logs) >= 5, logs
    _check_reports(logs, tmp_path / "out", capsys)
