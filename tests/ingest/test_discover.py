"""find_trials: every trial in whatever files, folders and campaign manifests it is given."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import yaml

from cobra_twin.errors import IngestError
from cobra_twin.ingest import TrialRef, find_trials, open_trial

from .layouts import IMU_TOPIC, imu_count, loose_db3, write_campaign, write_log


def _ids(refs: list[TrialRef]) -> list[str]:
    return [r.trial_id for r in refs]


def test_each_kind_of_log_is_one_trial(tmp_path: Path) -> None:
    mcap = write_log(tmp_path / "m.mcap", "m")
    ros2 = write_log(tmp_path / "r2", "r2", log_format="ros2")
    ros2_mcap = write_log(tmp_path / "r2m", "r2m", log_format="ros2-mcap")
    ros1 = write_log(tmp_path / "r1" / "r1.bag", "r1", log_format="ros1")
    db3 = loose_db3(write_log(tmp_path / "tmp", "d", log_format="ros2"), tmp_path / "d.db3")
    refs = find_trials([mcap, ros2, ros2_mcap, ros1, db3])
    assert [(r.path, r.format, r.trial_id) for r in refs] == [
        (mcap.resolve(), "mcap", "m"), (ros2.resolve(), "ros2", "r2"),
        (ros2_mcap.resolve(), "ros2", "r2m"), (ros1.resolve(), "ros1", "r1"),
        (db3.resolve(), "ros2", "d")]
    assert all(r.manifest is None and dict(r.metadata) == {} for r in refs)


def test_file_inside_a_bag_folder_is_the_bag(tmp_path: Path) -> None:
    bag = write_log(tmp_path / "bag", "bag", log_format="ros2-mcap")
    inner = next(bag.glob("*.mcap"))
    refs = find_trials([inner, bag, bag / "metadata.yaml"])
    assert [(r.path, r.format) for r in refs] == [(bag.resolve(), "ros2")]  # listed once


def test_folder_of_mcap_files_is_one_trial_per_file(tmp_path: Path) -> None:
    for name, dur in (("b", 0.3), ("a", 0.2), ("c", 0.25)):
        write_log(tmp_path / "logs" / f"{name}.mcap", name, dur)
    refs = find_trials([tmp_path / "logs"])
    assert _ids(refs) == ["a", "b", "c"] and {r.format for r in refs} == {"mcap"}
    counts = [open_trial(r.path).topics[IMU_TOPIC].count for r in refs]
    assert counts == [imu_count(0.2), imu_count(0.3), imu_count(0.25)] == [41, 61, 51]


def test_folders_are_searched_but_not_trial_folders(tmp_path: Path) -> None:
    root = tmp_path / "root"
    write_log(root / "day1" / "x.mcap", "x")
    bag = write_log(root / "day1" / "bag", "bag", log_format="ros2-mcap")
    shutil.copy(root / "day1" / "x.mcap", bag / "extra.mcap")  # inside a trial folder: not a trial
    write_log(root / "day2" / "deep" / "y" / "y.bag", "y", log_format="ros1")
    write_log(root / ".snapshots" / "z.mcap", "z")  # hidden folders are not searched
    (root / "notes.txt").write_text("not a log")
    (root / "empty").mkdir()
    refs = find_trials([root])
    assert [(r.trial_id, r.format) for r in refs] == [("bag", "ros2"), ("x", "mcap"), ("y", "ros1")]
    assert refs[0].path == bag.resolve()


def test_euroc_folder_is_one_trial(tmp_path: Path, data_dir: Path) -> None:
    seq = tmp_path / "V102"
    shutil.copytree(data_dir / "euroc_imu_gt" / "mav0", seq / "mav0")
    assert [(r.trial_id, r.format, r.path) for r in find_trials([tmp_path])] == [
        ("V102", "euroc", seq.resolve())]
    assert _ids(find_trials([seq / "mav0"])) == ["V102"]  # mav0 itself goes by its parent


def test_real_data_folder(data_dir: Path) -> None:
    refs = {r.path.relative_to(data_dir.resolve()).as_posix(): r for r in find_trials([data_dir])}
    assert refs["evo/tf_example"].format == "ros2"  # the .db3 bag folder, not its file
    assert refs["evo/tf_example.bag"].format == "ros1"
    assert refs["evo/nav2_turtlebot.mcap"].format == "mcap"
    assert refs["euroc_imu_gt"].format == "euroc"
    assert "euroc_stereo_pair" not in refs  # PNG pairs and yaml: no ASL folder
    # same names in fuerte/ and noetic/: both kept, the second renamed
    assert refs["imu_tools/fuerte/ardrone_imu.bag"].trial_id == "ardrone_imu"
    assert refs["imu_tools/noetic/ardrone_imu.bag"].trial_id == "ardrone_imu~2"
    assert len(refs) == 20 and len({r.trial_id for r in refs.values()}) == 20


def test_campaign_manifest_lists_its_trials(tmp_path: Path) -> None:
    manifest = write_campaign(tmp_path / "camp", [("g1_rigid", 0.2), ("g1_sand", 0.3)], "ros1")
    write_log(tmp_path / "camp" / "stray.mcap", "stray")  # in the folder, not in the manifest
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    cwd = Path.cwd()
    os.chdir(elsewhere)  # manifest paths are relative to the manifest, not the working folder
    try:
        for given in (manifest, tmp_path / "camp", tmp_path):
            refs = find_trials([given])
            assert _ids(refs) == ["g1_rigid", "g1_sand"], given
    finally:
        os.chdir(cwd)
    first, second = refs
    assert first.path == (tmp_path / "camp" / "g1_rigid" / "g1_rigid.bag").resolve()
    assert (first.format, first.manifest) == ("ros1", manifest.resolve())
    assert (first.metadata["terrain"], second.metadata["terrain"]) == ("rigid", "sand")
    assert second.metadata["freq_hz"] == 0.3 and second.metadata["path"] == "g1_sand/g1_sand.bag"
    with pytest.raises(TypeError):
        first.metadata["terrain"] = "ice"  # type: ignore[index]
    assert open_trial(second.path).topics[IMU_TOPIC].count == imu_count(0.3)


def test_manifest_with_a_missing_trial_names_it(tmp_path: Path) -> None:
    manifest = write_campaign(tmp_path / "camp", [("t1", 0.2), ("t2", 0.2)])
    (tmp_path / "camp" / "t2.mcap").unlink()
    with pytest.raises(IngestError, match=r"campaign.yaml: trial t2 is listed at t2.mcap.*remove its entry"):
        find_trials([tmp_path / "camp"])


@pytest.mark.parametrize("text", ["trials: [", "- just\n- a list\n", "trials:\n  - {trial_id: x}\n"])
def test_bad_manifest_is_a_clear_error(tmp_path: Path, text: str) -> None:
    (tmp_path / "campaign.yaml").write_text(text)
    with pytest.raises(IngestError, match="campaign.yaml") as info:
        find_trials([tmp_path])
    assert "\n" not in str(info.value)


def test_duplicates_listed_once_same_ids_kept_apart(tmp_path: Path) -> None:
    a = write_log(tmp_path / "day1" / "run.mcap", "run", 0.2)
    b = write_log(tmp_path / "day2" / "run.mcap", "run", 0.3)
    c = write_log(tmp_path / "day3" / "run~2.mcap", "run~2", 0.25)  # a name the renaming would take
    refs = find_trials([a, tmp_path / "day1", a.parent / ".." / "day1" / "run.mcap", b, c])
    assert [(r.trial_id, r.path) for r in refs] == [
        ("run", a.resolve()), ("run~3", b.resolve()), ("run~2", c.resolve())]


def test_ids_differing_only_in_case_are_kept_apart(tmp_path: Path) -> None:
    a = write_log(tmp_path / "x" / "Run.mcap", "Run")
    b = write_log(tmp_path / "y" / "run.mcap", "run")
    assert _ids(find_trials([a, b])) == ["Run", "run~2"]  # one folder each, even on macOS


def test_damaged_log_found_by_search_is_kept(tmp_path: Path) -> None:
    """An empty .mcap is still a trial of the folder: opening it says what is wrong."""
    write_log(tmp_path / "logs" / "good.mcap", "good")
    (tmp_path / "logs" / "cut.mcap").write_bytes(b"")
    refs = find_trials([tmp_path / "logs"])
    assert [(r.trial_id, r.format) for r in refs] == [("cut", "mcap"), ("good", "mcap")]
    with pytest.raises(IngestError, match="empty file"):
        open_trial(refs[0].path)


def test_nothing_found_names_paths_and_formats(tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "readme.txt").write_text("no logs here")
    with pytest.raises(IngestError) as info:
        find_trials([tmp_path / "docs", tmp_path / "docs" / ".." / "docs"])
    msg = str(info.value)
    assert str(tmp_path / "docs") in msg
    for fmt in (".mcap", "metadata.yaml", ".db3", ".bag", "mav0", "campaign.yaml"):
        assert fmt in msg
    with pytest.raises(IngestError, match="no such file"):
        find_trials([tmp_path / "nope.mcap"])
    with pytest.raises(IngestError, match="unknown log format"):
        find_trials([tmp_path / "docs" / "readme.txt"])  # named explicitly: not a log
    with pytest.raises(IngestError, match="no paths given"):
        find_trials([])


def test_a_bare_path_is_one_path(tmp_path: Path) -> None:
    log = write_log(tmp_path / "solo.mcap", "solo")
    assert _ids(find_trials(str(log))) == ["solo"]  # not a sequence of characters


def test_manifest_entry_without_trial_id_goes_by_file_name(tmp_path: Path) -> None:
    write_log(tmp_path / "logs" / "a.mcap", "a")
    doc = {"campaign": "hand-made", "trials": [{"path": "logs/a.mcap", "terrain": "sand"}]}
    (tmp_path / "campaign.yaml").write_text(yaml.safe_dump(doc))
    (ref,) = find_trials([tmp_path])
    assert (ref.trial_id, ref.metadata["terrain"]) == ("a", "sand")
