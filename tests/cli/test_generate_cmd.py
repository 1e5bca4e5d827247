"""``cobra-twin generate``: arguments, one trial end to end, errors as one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from cobra_twin.cli import main


def test_help_lists_generate(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["generate", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "--campaign" in out and "--trial" in out and "--repeats" in out and "--format" in out


def test_one_trial_writes_mcap_and_manifest_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["generate", "--trial", "gait2", "--terrain", "sand", "--freq", "0.4", "--duration", "1.5",
                 "--no-images", "--out", str(tmp_path), "--seed", "3", "--json"])
    assert code == 0
    out = capsys.readouterr().out.strip().splitlines()
    doc = json.loads(out[-1])
    assert len(out) == 1 and doc["trials"] == 1
    manifest = yaml.safe_load(Path(doc["manifest"]).read_text())
    (entry,) = manifest["trials"]
    assert (entry["gait"], entry["terrain"], entry["freq_hz"], entry["robot_seed"]) == ("gait2", "sand", 0.4, 3)
    assert (tmp_path / entry["path"]).is_file() and not entry["mocap"]


def test_user_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["generate", "--trial", "gait1"]) == 2  # no --out
    assert "--out" in capsys.readouterr().err
    assert main(["generate", "--trial", "nosuchgait", "--duration", "1.5", "--no-images", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "nosuchgait" in err and "gait1" in err and "Traceback" not in err
    assert main(["generate", "--campaign", "paper", "--repeats", "0", "--out", str(tmp_path)]) == 2
    assert "repeats" in capsys.readouterr().err


def test_start_and_turn_options_reach_the_trial(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["generate", "--trial", "gait1", "--freq", "0.4", "--duration", "7", "--no-images",
                 "--out", str(tmp_path), "--still-s", "0.5", "--ramp-s", "1", "--friction-asymmetry", "0.4", "0.6",
                 "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    manifest = yaml.safe_load(Path(doc["manifest"]).read_text())
    (entry,) = manifest["trials"]
    assert (entry["still_s"], entry["ramp_s"]) == (0.5, 1.0)
    assert 0.4 <= abs(entry["friction_asymmetry"]) <= 0.6
    # 7 s at 0.4 Hz: one whole cycle after 0.5 s still, 1 s ramp and a settling cycle
    assert isinstance(entry["turn_deg_per_cycle"], float) and abs(entry["turn_deg_per_cycle"]) < 30.0
    assert main(["generate", "--trial", "gait1", "--duration", "2", "--no-images", "--out", str(tmp_path),
                 "--still-s", "2"]) == 2
    assert "still start" in capsys.readouterr().err
