"""``cobra-twin contacts``: a synthetic log in, events / duty / diagram / metrics out."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from cobra_twin.cli import main

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"


@pytest.fixture(scope="module")
def synthetic_log(tmp_path_factory) -> Path:
    from cobra_twin.datasets.bag_export import write_trial
    from cobra_twin.datasets.trial import TrialConfig, generate_trial

    out = tmp_path_factory.mktemp("log")
    res = generate_trial(TrialConfig(gait="gait1", terrain="rigid", freq_hz=0.4, duration_s=4.0, seed=3,
                                     images=False))
    return Path(write_trial(res.recording, out / "trial.mcap", "mcap"))


def test_contacts_writes_its_outputs_and_scores(synthetic_log: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["contacts", str(synthetic_log), "--out", str(tmp_path / "o"), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    out = tmp_path / "o"
    for name in ("contact_events.parquet", "contact_timeline.parquet", "gait_diagram.png", "metrics.json"):
        assert (out / name).stat().st_size > 0, name
    events = pd.read_parquet(out / "contact_events.parquet")
    assert set(events["event"]) <= {"onset", "liftoff"} and len(events) == summary["n_events"]
    assert list(events.columns) == ["t_ns", "link", "link_index", "event", "t_s", "fn_n"]
    timeline = pd.read_parquet(out / "contact_timeline.parquet")
    assert len(timeline) == pytest.approx(400, abs=2) and "contact_11" in timeline and "fn_00_n" in timeline
    contacts = json.loads((out / "metrics.json").read_text())["contacts"]
    assert 0.0 < contacts["duty_factor"] < 1.0 and len(contacts["duty_per_link"]) == 12
    assert contacts["period_s"] == pytest.approx(2.5)
    # a 4 s log scores poorly, but the residual must know where the body touches
    assert contacts["score"]["state_f1"] > 0.5
    assert contacts["score"]["duty_error"] < 0.2


def test_baseline_method_runs(synthetic_log: Path, tmp_path: Path) -> None:
    assert main(["contacts", str(synthetic_log), "--out", str(tmp_path / "b"), "--method", "threshold"]) == 0
    assert not pd.read_parquet(tmp_path / "b" / "contact_timeline.parquet").filter(like="score_").empty


def test_a_log_without_joints_fails_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = DATA / "evo" / "nav2_turtlebot.mcap"
    if not log.exists():
        pytest.skip("shared test data not mounted")
    code = main(["contacts", str(log), "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0
    assert err[-1].startswith("cobra-twin contacts: error:") and "joint_states" in err[-1]


def test_ground_follows_the_metadata_unless_told(synthetic_log: Path, tmp_path: Path) -> None:
    """The log says terrain 'rigid': auto takes the rigid-ground constants; the flag overrides."""
    for ground, expected in (("auto", "rigid"), ("deformable", "deformable"), ("none", None)):
        out = tmp_path / ground
        assert main(["contacts", str(synthetic_log), "--out", str(out), "--ground", ground]) == 0
        assert json.loads((out / "metrics.json").read_text())["contacts"]["thresholds"]["ground"] == expected
