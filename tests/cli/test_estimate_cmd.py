"""``cobra-twin estimate``: files written, numbers evo agrees with, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cobra_twin import cli

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: the estimation fixture
from estimation.trial_fixture import write_trial  # noqa: E402


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    return write_trial(tmp_path_factory.mktemp("cli") / "trial.mcap", duration_s=6.0, cam_offset_s=0.03)


def test_estimate_writes_everything_and_evo_agrees(log, tmp_path, capsys) -> None:
    out = tmp_path / "est"
    code = cli.main(["estimate", str(log), "--out", str(out), "--reference", "groundtruth",
                     "--clock-offset", "0", "--json"])
    assert code == 0
    m = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for f in ("trajectory_tum.txt", "diagnostics.json", "metrics.json", "ref.txt", "est.txt", "top_view.png"):
        assert (out / f).stat().st_size > 0, f
    assert m["reference"] == "groundtruth" and m["align"] == "se3"
    assert 0 < m["n_associated"] <= m["n_est"]
    assert m["ape_rmse_m"] < 0.02
    diag = json.loads((out / "diagnostics.json").read_text())
    assert diag["cam_imu_offset_s"] == pytest.approx(-0.03, abs=0.008)
    assert diag["filter"]["measurements"]["relative_pose"]["accepted"] > 50
    evo_ape = Path(sys.executable).with_name("evo_ape")
    txt = subprocess.run([str(evo_ape), "tum", str(out / "ref.txt"), str(out / "est.txt"), "-a"],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    rmse = float(next(s for s in txt.splitlines() if s.strip().startswith("rmse")).split()[-1])
    assert rmse == pytest.approx(m["ape_rmse_m"], abs=1e-5)


def test_estimate_vo_only_with_auto_reference(log, tmp_path, capsys) -> None:
    out = tmp_path / "vo"
    assert cli.main(["estimate", str(log), "--out", str(out), "--sensors", "vo"]) == 0
    text = capsys.readouterr().out
    assert "reference mocap" in text and "APE RMSE" in text
    assert json.loads((out / "metrics.json").read_text())["estimate"]["sensors"] == ["vo"]


@pytest.mark.parametrize(("argv", "message"), [
    (["--sensors", "imu,sonar"], "unknown sensor"),
    (["--reference", "/nonexistent.txt"], "--reference"),
    (["--clock-offset", "soon"], "--clock-offset"),
])
def test_user_errors_are_one_line(log, tmp_path, capsys, argv, message) -> None:
    code = cli.main(["estimate", str(log), "--out", str(tmp_path / "x"), *argv])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("cobra-twin estimate: error:") and message in err[-1]
