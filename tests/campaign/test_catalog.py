"""The catalog writer (same rows, same bytes; all or nothing), the skip key's digests, and the plan."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pyarrow as pa
import pytest

from cobra_twin.campaign import CampaignOptions, CatalogTables, read_catalog, write_catalog
from cobra_twin.campaign.catalog import find_catalog
from cobra_twin.campaign.digest import input_digest, options_digest, skip_key
from cobra_twin.campaign.engine import plan
from cobra_twin.campaign.schema import CYCLES, TRIALS
from cobra_twin.errors import ConfigError, IngestError
from cobra_twin.ingest import find_trials
from cobra_twin.locomotion import SegmentOptions
from cobra_twin.pipeline import AnalysisConfig


def _trial(trial_id: str, terrain: str, gait: str, advance: float | None) -> dict[str, object]:
    row: dict[str, object] = {n: None for n in TRIALS.names}
    row.update(trial_id=trial_id, terrain=terrain, gait=gait, advance_per_cycle_m=advance, n_cycles=2,
               degraded=False, skip_key=f"k-{trial_id}", result_dir=f"results/{trial_id}")
    return row


def _cycle(trial_id: str, terrain: str, gait: str, k: int) -> dict[str, object]:
    row: dict[str, object] = {n: None for n in CYCLES.names}
    row.update(trial_id=trial_id, terrain=terrain, gait=gait, pose_source="mocap", cycle=k,
               t_ns=1_767_226_800_000_000_000 + k * 2_500_000_000, cot_elec_j_per_kg_m=30.0 + k)
    return row


TABLES = CatalogTables(
    trials=(_trial("b", "sand", "gait1", 0.33), _trial("a", "rigid", "gait1", 0.35),
            _trial("c", "rigid", "gait2", None)),
    cycles=tuple(_cycle(t, terr, g, k) for t, terr, g in (("b", "sand", "gait1"), ("a", "rigid", "gait1"))
                 for k in (1, 0)),
)


def _bytes(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_rows_give_the_same_bytes_in_any_order_and_read_back(tmp_path: Path) -> None:
    one = write_catalog(tmp_path / "one" / "catalog", TABLES, source="campaign")
    shuffled = CatalogTables(TABLES.trials[::-1], TABLES.cycles[::-1])
    two = write_catalog(tmp_path / "two" / "catalog", shuffled, source="campaign")
    assert _bytes(one) == _bytes(two)
    assert sorted(_bytes(one)) == [
        ".complete", "cycles/terrain=rigid/gait=gait1/part-0.parquet", "cycles/terrain=sand/gait=gait1/part-0.parquet",
        "failures/part-0.parquet", "metrics.json", "trials/terrain=rigid/gait=gait1/part-0.parquet",
        "trials/terrain=rigid/gait=gait2/part-0.parquet", "trials/terrain=sand/gait=gait1/part-0.parquet"]
    back = read_catalog(tmp_path / "one")  # the --out folder finds its catalog/ child
    by_id = {str(r["trial_id"]): r for r in TABLES.trials}
    assert {str(r["trial_id"]): r for r in back.trials} == by_id
    assert [(r["trial_id"], r["cycle"]) for r in back.cycles] == [("a", 0), ("a", 1), ("b", 0), ("b", 1)]
    write_catalog(tmp_path / "three" / "catalog", back, source="campaign")  # read, rewritten: unchanged
    assert _bytes(tmp_path / "three" / "catalog") == _bytes(one)


def test_a_failed_write_leaves_the_previous_catalog_whole(tmp_path: Path) -> None:
    catalog = write_catalog(tmp_path / "catalog", TABLES, source="campaign")
    before = _bytes(catalog)
    broken = CatalogTables(TABLES.trials + (_trial("d", "sand", "gait2", "not a number"),),  # type: ignore[arg-type]
                           TABLES.cycles)
    with pytest.raises(pa.ArrowInvalid):
        write_catalog(catalog, broken, source="campaign")
    assert _bytes(catalog) == before
    assert [p.name for p in tmp_path.iterdir()] == ["catalog"]  # no temporary folder left beside it


def test_no_catalog_is_found_where_none_is_complete(tmp_path: Path) -> None:
    assert find_catalog(tmp_path) is None
    assert read_catalog(tmp_path) == CatalogTables()
    catalog = write_catalog(tmp_path / "catalog", TABLES, source="campaign")
    (catalog / ".complete").unlink()
    assert find_catalog(tmp_path) is None


def test_input_digest_streams_the_content_of_files_and_folders(tmp_path: Path) -> None:
    log = tmp_path / "a.mcap"
    log.write_bytes(bytes(range(256)) * 9000)  # over two read chunks
    assert input_digest(log) == hashlib.sha256(log.read_bytes()).hexdigest()
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("x: 1\n")
    (bag / "bag_0.db3").write_bytes(b"\0" * 10)
    first = input_digest(bag)
    (bag / "bag_0.db3").write_bytes(b"\0" * 9 + b"\1")
    assert input_digest(bag) != first
    with pytest.raises(IngestError, match="cannot be read"):
        input_digest(tmp_path / "missing.mcap")


def test_options_digest_sees_every_option_and_the_topic_map_content(tmp_path: Path) -> None:
    base = options_digest(AnalysisConfig())
    assert options_digest(AnalysisConfig()) == base
    assert options_digest(AnalysisConfig(sensors=("imu",))) != base
    assert options_digest(AnalysisConfig(segment=SegmentOptions(settle_periods=1.0))) != base
    topic_map = tmp_path / "map.yaml"
    topic_map.write_text("imu: /imu/data\n")
    with_map = options_digest(AnalysisConfig(), topic_map)
    topic_map.write_text("imu: /imu/raw\n")
    assert with_map != base and options_digest(AnalysisConfig(), topic_map) != with_map
    assert skip_key("a", "b") != skip_key("a", "b", "9.9.9")


def test_plan_skips_only_current_results_and_force_skips_none(tmp_path: Path) -> None:
    for name in ("x", "y"):
        (tmp_path / "in" / f"{name}.mcap").parent.mkdir(exist_ok=True)
        (tmp_path / "in" / f"{name}.mcap").write_bytes(b"no log")
    refs = find_trials([tmp_path / "in"])
    (tmp_path / "out" / "results" / "x").mkdir(parents=True)
    (tmp_path / "out" / "results" / "x" / ".complete").write_text("")
    previous = CatalogTables(trials=(_trial("x", "rigid", "gait1", 0.3), _trial("y", "rigid", "gait1", 0.3)))
    tasks = plan(refs, tmp_path / "out", CampaignOptions(), previous)
    assert [(t.trial_id, t.previous_key) for t in tasks] == [("x", "k-x"), ("y", None)]  # y's folder is gone
    forced = plan(refs, tmp_path / "out", CampaignOptions(force=True), previous)
    assert [t.previous_key for t in forced] == [None, None]


def test_a_bad_catalog_folder_is_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="cannot write results"):
        write_catalog(tmp_path / "file" / "catalog", TABLES, source="campaign")


def test_an_unreadable_catalog_is_not_used_and_says_so(tmp_path: Path) -> None:
    catalog = write_catalog(tmp_path / "catalog", TABLES, source="campaign")
    part = next((catalog / "trials").rglob("*.parquet"))
    part.write_bytes(part.read_bytes()[:100])  # a part file damaged by hand
    back = read_catalog(catalog)
    assert back.trials == () and len(back.notes) == 1 and "every trial is analysed again" in back.notes[0]
