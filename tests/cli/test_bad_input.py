"""Bad input as a new user gives it: one line on stderr naming the problem, exit code 2, no
traceback and no partial result folder, before any long work."""

from __future__ import annotations

from pathlib import Path

import pytest

from cobra_twin.cli import main


@pytest.fixture()
def a_file(tmp_path: Path) -> Path:
    path = tmp_path / "already_here.txt"
    path.write_text("not a folder")
    return path


def _one_line_error(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0] and "internal error" not in err[0]
    assert all(n in err[0] for n in needles), err[0]
    return err[0]


@pytest.mark.parametrize("verb", ["estimate", "contacts", "analyze"])
def test_out_that_is_a_file_is_refused_first(verb: str, rigid_trial: Path, a_file: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main([verb, str(rigid_trial), "--out", str(a_file)]) == 2
    _one_line_error(capsys, "--out", "existing file")
    assert a_file.read_text() == "not a folder"


def test_generate_out_that_is_a_file_is_refused_first(a_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["generate", "--trial", "gait1", "--duration", "2", "--no-images", "--out", str(a_file)]) == 2
    _one_line_error(capsys, "--out", "existing file")


@pytest.mark.parametrize("verb", ["analyze", "demo"])
def test_a_cache_folder_that_is_a_file_is_blamed_not_the_log(verb: str, rigid_trial: Path, a_file: Path,
                                                              tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = [str(rigid_trial)] if verb == "analyze" else []
    assert main([verb, *logs, "--out", str(tmp_path / "out"), "--cache-dir", str(a_file)]) == 2
    _one_line_error(capsys, "--cache-dir", "existing file")
    assert not (tmp_path / "out").exists()


def test_a_role_mapped_to_a_topic_of_another_type_is_named(shared_data: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    tm = tmp_path / "map.yaml"
    tm.write_text("imu: /odom\n")
    log = shared_data / "evo" / "nav2_turtlebot.mcap"
    code = main(["estimate", str(log), "--topic-map", str(tm), "--sensors", "imu", "--out", str(tmp_path / "e")])
    assert code == 2
    _one_line_error(capsys, "imu", "/odom", "nav_msgs/msg/Odometry", "sensor_msgs/msg/Imu")
    assert not (tmp_path / "e").exists()


def test_contacts_skip_longer_than_the_log(rigid_trial: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["contacts", str(rigid_trial), "--out", str(tmp_path / "c"), "--skip", "100"]) == 2
    _one_line_error(capsys, "--skip", str(rigid_trial))
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize(("argv", "needle"), [
    (["estimate", "{log}", "--max-diff", "-1"], "--max-diff"),
    (["analyze", "{log}", "--max-unaided-s", "-1"], "--max-unaided-s"),
    (["analyze", "{log}", "--sensors", ""], "--sensors"),
    (["analyze", "{log}", "--freq-hz", "0"], "frequency"),
])
def test_values_are_checked_before_any_work(argv: list[str], needle: str, rigid_trial: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    args = [a.format(log=rigid_trial) for a in argv] + ["--out", str(tmp_path / "o")]
    assert main(args) == 2
    _one_line_error(capsys, needle)
    assert not (tmp_path / "o").exists()
