"""``cobra-twin replay``: a result folder with the gap, the twin's run and the per-cycle table."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cobra_twin.cli import main
from cobra_twin.locomotion.run_table import run_from_table
from cobra_twin.pipeline.results import COMPLETE_MARKER

# the units of the result schema (tests/test_result_schema.py)
UNIT = re.compile(r".*_(m|s|ns|n|nm|j|w|deg|rad|radps|mps|a|v|hz|j_per_kg_m)$")
DIMENSIONLESS = re.compile(r"^(duty_factor|cycle|link_index|score_\d\d|phase|head_q[xyzw])$")


def test_replay_writes_its_result_folder(nominal_trial: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r"
    assert main(["replay", str(nominal_trial), "--out", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (out / COMPLETE_MARKER).exists()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["verb"] == "replay" and metrics["replay"]["status"] == "done"
    gap = metrics["replay"]["gap"]
    assert gap == printed["gap"] | {"path": gap["path"]}
    assert abs(gap["advance_gap"]) < 0.02 and len(gap["tau_rms_per_joint_nm"]) == 11
    cycles = pd.read_parquet(out / "replay_cycles.parquet")
    assert len(cycles) == gap["n_cycles"] and cycles["t_ns"].dtype == "int64"
    assert set(gap["per_cycle"]) == {"advance_gap", "slip", "duty_factor_hw", "duty_factor_twin"}
    for path in out.glob("*.parquet"):  # the result schema: absolute clock, a unit in every float column
        df = pd.read_parquet(path)
        np.testing.assert_allclose((df["t_ns"] - metrics["t0_ns"]).to_numpy() * 1e-9, df["t_s"], atol=1e-6)
        for col in df.columns:
            if pd.api.types.is_float_dtype(df[col]):
                assert UNIT.match(col) or DIMENSIONLESS.match(col), f"{path.name}: {col}"
    twin = run_from_table(pd.read_parquet(out / "run_twin.parquet"), metrics["runs"]["twin"])
    hw = run_from_table(pd.read_parquet(out / "run_mocap.parquet"), metrics["runs"]["mocap"])
    assert twin.t0_ns == hw.t0_ns and twin.pose_source == "twin"


def test_replay_refuses_a_bad_profile_before_reading(nominal_trial: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(nominal_trial), "--out", str(tmp_path / "r"), "--terrain-profile", "nope"]) == 2
    err = capsys.readouterr().err
    assert "nope" in err and "calibrate" in err and not (tmp_path / "r").exists()
