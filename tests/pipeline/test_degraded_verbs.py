"""The one-stage verbs (``contacts``, ``estimate``) carry the input's defects too: in metrics.json,
on stdout, and as exit code 4 under ``--strict``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cobra_twin.cli import main
from . import damage


@pytest.fixture(scope="module")
def zeroed_log(rigid_trial: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return damage.zero_bytes(rigid_trial, tmp_path_factory.mktemp("damaged") / "zeroed.mcap", at_fraction=0.5)


@pytest.mark.parametrize(("verb", "extra"), [("contacts", []), ("estimate", ["--sensors", "imu,contacts"])])
def test_a_damaged_log_marks_the_verb_and_strict_fails(verb: str, extra: list[str], zeroed_log: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / verb
    assert main([verb, str(zeroed_log), "--out", str(out), "--strict", *extra]) == 4
    captured = capsys.readouterr()
    assert "DEGRADED: " in captured.out and "joint_states" in captured.out
    verdict = json.loads((out / "metrics.json").read_text())["verdict"]
    assert verdict["degraded"] and any("lost" in r for r in verdict["reasons"])


def test_the_undamaged_log_passes_contacts_strict(rigid_trial: Path, tmp_path: Path) -> None:
    assert main(["contacts", str(rigid_trial), "--out", str(tmp_path / "c"), "--strict"]) == 0
    assert json.loads((tmp_path / "c" / "metrics.json").read_text())["verdict"] == {"degraded": False, "reasons": []}
