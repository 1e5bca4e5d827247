"""A campaign on a real two-process LocalCluster: good trials in the catalog, bad ones recorded as
failed with their reasons; a re-run does no work and leaves the catalog byte-identical; a
changed file re-runs only its trial."""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest

from cobra_twin.campaign import CampaignResult, read_catalog, run_campaign
from cobra_twin.campaign.query import run_query
from .conftest import BAD, GOOD, OPTIONS, make_campaign


@pytest.fixture(scope="module")
def cluster_address() -> Iterator[str]:
    """A LocalCluster of two single-threaded worker processes, shared by this module's runs."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.WARNING) as cluster:
        yield str(cluster.scheduler_address)


def _catalog_bytes(catalog: Path) -> dict[str, str]:
    """Every file of the catalog by relative path, as its SHA-256."""
    return {p.relative_to(catalog).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(catalog.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def first_run(campaign_logs: dict[str, Path], tmp_path_factory: pytest.TempPathFactory,
              cluster_address: str) -> tuple[Path, CampaignResult]:
    root = tmp_path_factory.mktemp("engine")
    folder = make_campaign(campaign_logs, root / "trials")
    return folder, run_campaign([folder], root / "out", OPTIONS, scheduler=cluster_address)


def test_good_trials_in_catalog_bad_ones_failed_with_reasons(first_run: tuple[Path, CampaignResult]) -> None:
    folder, result = first_run
    status = {o.trial_id: o.status for o in result.outcomes}
    assert status == {**{g: "ok" for g in GOOD}, **{b: "failed" for b in BAD}}
    assert result.n_workers == 2
    # the trials table, through DuckDB, against what each trial's own result folder says
    q = run_query(result.catalog, "SELECT trial_id, terrain, gait, advance_per_cycle_m, n_cycles FROM trials "
                                  "ORDER BY trial_id")
    assert [r[:3] for r in q.rows] == [("gait2", "rigid", "gait2"), ("rigid", "rigid", "gait1"),
                                       ("sand", "sand", "gait1")]
    for trial_id, _, _, advance, n_cycles in q.rows:
        metrics = json.loads((result.out / "results" / trial_id / "metrics.json").read_text())
        assert n_cycles == metrics["n_cycles"] >= 1
        assert advance == pytest.approx(metrics["advance_per_cycle_m"], rel=0, abs=0)
    # the cycles table equals the result folders' cycles.parquet, row for row
    cycles = pd.read_parquet(result.catalog / "cycles")  # any Parquet reader: Hive partitions come back
    assert set(cycles["terrain"].astype(str)) == {"rigid", "sand"}
    for trial_id in GOOD:
        ours = cycles[cycles["trial_id"] == trial_id].sort_values(["pose_source", "cycle"])
        theirs = pd.read_parquet(result.out / "results" / trial_id / "cycles.parquet")
        theirs = theirs.sort_values(["pose_source", "cycle"])
        assert len(ours) == len(theirs) >= 1
        for col in ("t_ns", "com_advance_m", "cot_elec_j_per_kg_m", "elec_energy_j"):
            assert ours[col].tolist() == theirs[col].tolist(), col
    # the failures, with their reasons and the digest of the very bytes that failed
    f = run_query(result.catalog, "SELECT trial_id, kind, reason, retry, input_sha256 FROM failures ORDER BY 1")
    by_id = {r[0]: r for r in f.rows}
    assert set(by_id) == set(BAD)
    assert by_id["damaged"][1] == "MissingRoleError" and "no messages" in by_id["damaged"][2]
    assert by_id["unreadable"][1] == "IngestError" and "unknown log format" in by_id["unreadable"][2]
    for name in BAD:
        assert by_id[name][3] is False  # about the content: kept until the file changes
        assert by_id[name][4] == hashlib.sha256((folder / f"{name}.mcap").read_bytes()).hexdigest()


def test_sand_against_rigid_from_the_catalog_alone(first_run: tuple[Path, CampaignResult]) -> None:
    import numpy as np

    from cobra_twin.campaign.compare import catalog_comparisons
    from cobra_twin.locomotion import TrialCycles, compare_terrains

    result = first_run[1]
    ours = catalog_comparisons(read_catalog(result.catalog))
    # the reference: the same comparison from the trials' result folders (metrics.json, cycles.parquet)
    folders = []
    for trial_id in ("rigid", "sand"):
        m = json.loads((result.out / "results" / trial_id / "metrics.json").read_text())
        src = m["locomotion"]["pose_source"]
        c = pd.read_parquet(result.out / "results" / trial_id / "cycles.parquet").query("pose_source == @src")
        folders.append(TrialCycles(trial_id, m["gait"], m["terrain"], float(m["metadata"]["freq_hz"]),
                                   c["com_advance_m"].to_numpy(np.float64), c["elec_energy_j"].to_numpy(np.float64),
                                   c["mech_energy_j"].to_numpy(np.float64),
                                   m["locomotion"]["by_source"][src]["mass_kg"], m["verdict"]["degraded"]))
    theirs = compare_terrains(folders)
    assert len(ours) == len(theirs) == 1
    assert (ours[0].gait, ours[0].freq_hz) == ("gait1", 0.4)
    assert ours[0].loss_fraction == theirs[0].loss_fraction and ours[0].loss_ci == theirs[0].loss_ci
    assert ours[0].degraded_trials == theirs[0].degraded_trials


def test_query_prints_a_table_json_and_csv(first_run: tuple[Path, CampaignResult],
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from cobra_twin.cli import main

    catalog = first_run[1].catalog
    sql = "SELECT terrain, gait, avg(cot_elec_j_per_kg_m) AS cot FROM cycles GROUP BY ALL ORDER BY ALL"
    expected = run_query(catalog, sql).rows
    assert len(expected) == 3 and all(r[2] is not None and r[2] > 0 for r in expected)
    assert main(["query", "--catalog", str(first_run[1].out), sql]) == 0  # the --out folder finds catalog/
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["terrain", "gait", "cot"] and lines[-1] == "(3 rows)"
    assert [ln.split()[:2] for ln in lines[2:5]] == [[t, g] for t, g, _ in expected]
    assert main(["query", "--catalog", str(catalog), "--json", sql]) == 0
    records = json.loads(capsys.readouterr().out)
    assert [(r["terrain"], r["gait"], r["cot"]) for r in records] == expected
    assert main(["query", "--catalog", str(catalog), "--csv", sql]) == 0
    csv_lines = capsys.readouterr().out.splitlines()
    assert csv_lines[0] == "terrain,gait,cot" and len(csv_lines) == 4
    assert float(csv_lines[1].split(",")[2]) == pytest.approx(expected[0][2], rel=1e-12)


def test_query_errors_are_one_line(first_run: tuple[Path, CampaignResult], tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    from cobra_twin.cli import main

    assert main(["query", "--catalog", str(first_run[1].catalog), "SELEC nonsense FROM trials"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the query failed" in err and "syntax error" in err
    assert main(["query", "--catalog", str(first_run[1].catalog), "SELECT no_such_column FROM trials"]) == 2
    assert "no_such_column" in capsys.readouterr().err
    monkeypatch.chdir(tmp_path)  # --catalog defaults to the current folder, which holds none
    assert main(["query", "SELECT 1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no results catalog there" in err


def test_rerun_does_no_work_and_a_changed_file_reruns_only_its_trial(
        first_run: tuple[Path, CampaignResult], cluster_address: str) -> None:
    folder, first = first_run
    before = _catalog_bytes(first.catalog)
    rows_before = read_catalog(first.catalog)
    os.utime(folder / "sand.mcap", (1.0e9, 1.0e9))  # a new mtime, the same bytes: still current
    again = run_campaign([folder], first.out, OPTIONS, scheduler=cluster_address)
    assert {o.status for o in again.outcomes} == {"skipped"}
    assert all(o.elapsed_s < 2.0 for o in again.outcomes)  # hashing only, no analysis
    assert _catalog_bytes(again.catalog) == before

    shutil.copy(folder / "gait2.mcap", folder / "unreadable.mcap")  # the broken log replaced by a good one
    fixed = run_campaign([folder], first.out, OPTIONS, scheduler=cluster_address)
    status = {o.trial_id: o.status for o in fixed.outcomes}
    assert status == {"unreadable": "ok", **{k: "skipped" for k in status if k != "unreadable"}}
    rows = read_catalog(fixed.catalog)
    assert [r["trial_id"] for r in rows.failures] == ["damaged"]
    assert sorted(r["trial_id"] for r in rows.trials) == sorted([*GOOD, "unreadable"])
    unchanged = [r for r in rows.trials if r["trial_id"] != "unreadable"]
    assert sorted(unchanged, key=lambda r: r["trial_id"]) == sorted(rows_before.trials, key=lambda r: r["trial_id"])
    # the same content as gait2 gives the same figures
    new = next(r for r in rows.trials if r["trial_id"] == "unreadable")
    twin = next(r for r in rows.trials if r["trial_id"] == "gait2")
    assert new["input_sha256"] == twin["input_sha256"]
    assert new["advance_per_cycle_m"] == twin["advance_per_cycle_m"]
