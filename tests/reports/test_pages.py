"""The report pages from a result folder: figures as the folder has them, the twin when a replay
ran (and why not when it did not), and ``cobra-twin report`` rebuilding them from the folder alone."""

from __future__ import annotations

import base64
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cobra_twin.cli import main
from cobra_twin.reports.folder import TrialResults
from cobra_twin.reports.set_page import build_set_page
from cobra_twin.reports.trial_page import build_trial_page


def _trial(results: Path) -> Path:
    return next(p for p in results.iterdir() if p.is_dir())


def test_trial_page_shows_the_folder_figures(rigid_results: Path) -> None:
    res = TrialResults.open(_trial(rigid_results))
    page = build_trial_page(res)
    facts = {f.label: f.value for f in page.facts}
    head = res.metrics["locomotion"]["by_source"]["mocap"]
    assert facts["advance per cycle"] == f"{head['advance_per_cycle_m']:.3f}"
    assert facts["cost of transport, electrical"] == f"{head['cot_elec_j_per_kg_m']:.2f}"
    cycles = res.table("cycles")
    assert cycles is not None
    assert facts["distance over the steady cycles"] == \
        f"{cycles.loc[cycles['pose_source'] == 'mocap', 'com_advance_m'].sum():.3f}"
    missing = {s.title: s.missing for s in page.sections if s.missing}
    assert not missing, missing  # the analysis replayed the trial: every figure is there
    assert page.replay.startswith("replay run")
    assert len(page.validation) == len(res.diagnostics["validation"]["streams"])


def test_report_verb_rebuilds_from_the_folder_alone(rigid_results: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    copy = shutil.copytree(rigid_results, tmp_path / "copy")
    trial = _trial(copy)
    before = (trial / "report.html").read_bytes()
    metrics = json.loads((trial / "metrics.json").read_text())
    metrics["source"] = str(tmp_path / "no-such-log.mcap")  # the log is not needed
    (trial / "metrics.json").write_text(json.dumps(metrics))
    (trial / "report.html").unlink()
    (copy / "report.html").unlink()
    assert main(["report", str(copy)]) == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(trial / "report.html"), str(copy / "report.html")]
    after = (trial / "report.html").read_bytes()
    assert len(after) > 100_000
    assert after.replace(str(tmp_path / "no-such-log.mcap").encode(), metrics_source(rigid_results)) == before
    assert main(["report", str(tmp_path / "nothing-here")]) == 2


def metrics_source(results: Path) -> bytes:
    return str(json.loads((_trial(results) / "metrics.json").read_text())["source"]).encode()


def _with_twin(rigid_results: Path, tmp_path: Path) -> Path:
    """A copy of the results whose twin run is the mocap run with torques offset by 0.1 N m and
    the path moved 5 cm (known residuals); the replay section is the analysis's own."""
    copy = shutil.copytree(rigid_results, tmp_path / "twin")
    trial = _trial(copy)
    run = pd.read_parquet(trial / "run_mocap.parquet")
    tau = [c for c in run.columns if c.startswith("tau_")]
    run[tau] = run[tau] + 0.1
    run["head_x_m"] = run["head_x_m"] + 0.05
    run.to_parquet(trial / "run_twin.parquet", index=False)
    return copy


def test_twin_path_residuals_and_gap_when_a_replay_ran(rigid_results: Path, tmp_path: Path) -> None:
    copy = _with_twin(rigid_results, tmp_path)
    page = build_trial_page(TrialResults.open(_trial(copy)))
    sections = {s.title: s for s in page.sections}
    assert page.replay.startswith("replay run")
    spec = sections["Torque residuals"].plot
    assert spec is not None
    y = np.concatenate([_values(trace["y"]) for trace in spec["data"]])
    assert y.size > 100 and np.allclose(y, -0.1, atol=1e-9)  # hardware minus twin: exactly the offset
    assert sections["Head path from above"].image is not None
    gap = {k: v for _, k, v in build_set_page(copy).twin_gap}
    saved = json.loads((_trial(copy) / "metrics.json").read_text())["replay"]["gap"]
    assert gap["advance gap, twin / hardware - 1 (%)"] == f"{100 * saved['advance_gap']:+.1f}"
    assert gap["advance per cycle, twin (m)"] == f"{saved['advance_per_cycle_twin_m']:.3f}"
    assert len(gap) == 7


def _values(arr: object) -> np.ndarray:
    """A plotly spec's array: a list, or plotly's typed-array form (``dtype`` + base64 ``bdata``)."""
    if isinstance(arr, dict):
        return np.frombuffer(base64.b64decode(arr["bdata"]), dtype=np.dtype(arr["dtype"]))
    return np.asarray(arr, np.float64)


def test_replay_not_run_says_why(rigid_results: Path, tmp_path: Path) -> None:
    copy = shutil.copytree(rigid_results, tmp_path / "noreplay")
    trial = _trial(copy)
    metrics = json.loads((trial / "metrics.json").read_text())
    metrics["replay"] = {"status": "skipped", "reason": "the log has no /joint_commands"}  # the stage's layout
    (trial / "metrics.json").write_text(json.dumps(metrics))
    (trial / "run_twin.parquet").unlink()
    assert build_trial_page(TrialResults.open(trial)).replay == "replay not run: the log has no /joint_commands"
