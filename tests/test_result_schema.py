"""One schema for every result folder: the estimate, contacts and analyze verbs write the same
names for the same things, units in the names, every table on the log's absolute clock."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cobra_twin.cli import main
from cobra_twin.pipeline import TrialAnalysis, write_analysis
from cobra_twin.pipeline.results import COMPLETE_MARKER, DOCUMENTS, SCHEMA, TABLES

# a float column names its unit; these are the units (and the few dimensionless figures) in use
UNIT = re.compile(r".*_(m|s|ns|n|nm|j|w|deg|rad|radps|mps|a|v|hz|j_per_kg_m)$")
DIMENSIONLESS = re.compile(r"^(duty_factor|cycle|link_index|score_\d\d|phase|head_q[xyzw])$")


@pytest.fixture(scope="module")
def folders(rigid_trial: Path, rigid_analysis: TrialAnalysis, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("results")
    out = {"analyze": write_analysis(rigid_analysis, root / "analyze")}
    for verb in ("estimate", "contacts"):
        assert main([verb, str(rigid_trial), "--out", str(root / verb)]) == 0
        out[verb] = root / verb
    return out


def _metrics(folder: Path) -> dict[str, object]:
    data: dict[str, object] = json.loads((folder / "metrics.json").read_text())
    return data


@pytest.mark.parametrize("verb", ["estimate", "contacts", "analyze"])
def test_every_folder_has_the_header_and_only_schema_names(folders: dict[str, Path], verb: str) -> None:
    folder = folders[verb]
    m = _metrics(folder)
    assert m["schema"] == SCHEMA and m["verb"] == verb
    assert m["trial_id"] == "fixture_gait1_rigid_f040"
    assert isinstance(m["t0_ns"], int) and m["t0_ns"] > 1_700_000_000 * 10**9
    assert (folder / COMPLETE_MARKER).exists()
    known = {f"{d}.json" for d in DOCUMENTS} | {f"{t}.parquet" for t in TABLES} | {
        "trajectory_tum.txt", "ref.txt", "est.txt", "top_view.png", "gait_diagram.png", COMPLETE_MARKER}
    assert {p.name for p in folder.iterdir()} <= known


@pytest.mark.parametrize("verb", ["contacts", "analyze"])
def test_tables_are_on_the_absolute_clock_with_units_in_names(folders: dict[str, Path], verb: str) -> None:
    folder = folders[verb]
    t0 = _metrics(folder)["t0_ns"]
    for path in folder.glob("*.parquet"):
        df = pd.read_parquet(path)
        assert df["t_ns"].dtype == np.int64, path.name
        np.testing.assert_allclose((df["t_ns"] - t0).to_numpy() * 1e-9, df["t_s"].to_numpy(), atol=1e-6)
        for col in df.columns:
            if pd.api.types.is_float_dtype(df[col]):
                assert UNIT.match(col) or DIMENSIONLESS.match(col), f"{path.name}: column {col!r} names no unit"


def test_the_same_quantity_has_the_same_name_in_every_verb(folders: dict[str, Path]) -> None:
    contacts = _metrics(folders["contacts"])["contacts"]
    analyze = _metrics(folders["analyze"])["contacts"]
    assert isinstance(contacts, dict) and isinstance(analyze, dict)
    shared = {"method", "duty_factor", "duty_per_link", "n_events", "score", "thresholds"}
    assert shared <= set(contacts) and shared <= set(analyze)
    # one stage in both verbs; analyze feeds it the estimator's attitude, the verb the IMU alone
    assert contacts["duty_factor"] == pytest.approx(analyze["duty_factor"], abs=0.03)
    # both say which body model and which of the shipped models acted (a trial without a still start:
    # the guard keeps the play fit off and says so)
    for section in (contacts, analyze):
        thr = section["thresholds"]
        assert thr["body_model"]["source"] and thr["play_fit_fell_back"] is True
    estimate = _metrics(folders["estimate"])["estimate"]
    assert isinstance(estimate, dict) and {"sensors", "n_poses"} <= set(estimate)
    for verb in ("estimate", "analyze"):
        tum = np.loadtxt(folders[verb] / "trajectory_tum.txt")
        assert tum[0, 0] * 1e9 == pytest.approx(_metrics(folders[verb])["t0_ns"], abs=2e7)  # absolute seconds
