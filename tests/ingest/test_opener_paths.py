"""open_trial on paths that are not simply one log: a folder of MCAP files, a campaign, a
lone .db3 among other files, a folder holding one trial (issue 11, ingest items)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from cobra_twin.errors import IngestError
from cobra_twin.ingest import TopicMap, cache, open_trial, opener
from cobra_twin.ingest.readers import detect_format

from .layouts import IMU_TOPIC, imu_count, loose_db3, write_campaign, write_log
from .synthetic import frame_pixels


def _no_reading(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make any attempt to read messages fail the test: refusals must come before reading."""
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("open_trial started reading a log it should have refused")

    monkeypatch.setattr(opener, "ingest_source", refuse)


def test_folder_of_mcap_files_is_refused_before_reading(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    for name, dur in (("run_a", 0.2), ("run_b", 0.3), ("run_c", 0.25)):
        write_log(tmp_path / "logs" / f"{name}.mcap", name, dur)
    _no_reading(monkeypatch)
    with pytest.raises(IngestError) as info:
        open_trial(tmp_path / "logs")
    msg = str(info.value)
    assert "holds 3 trials" in msg and "run_a, run_b, run_c" in msg
    assert "cobra-twin analyze" in msg and str(tmp_path / "logs" / "run_a.mcap") in msg
    assert "\n" not in msg
    with pytest.raises(IngestError, match="3 separate logs"):  # the readers' own check agrees
        detect_format(tmp_path / "logs")


def test_campaign_folder_is_refused_before_reading(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    write_campaign(tmp_path / "camp", [("t1", 0.2), ("t2", 0.3)], "ros2")
    _no_reading(monkeypatch)
    with pytest.raises(IngestError, match=r"holds 2 trials \(t1, t2\), not one.*analyze"):
        open_trial(tmp_path / "camp")


def test_one_file_of_the_folder_still_opens(tmp_path: Path) -> None:
    for name, dur in (("run_a", 0.2), ("run_b", 0.3)):
        write_log(tmp_path / "logs" / f"{name}.mcap", name, dur)
    trial = open_trial(tmp_path / "logs" / "run_b.mcap")
    assert trial.format == "mcap"
    assert trial.topics[IMU_TOPIC].count == imu_count(0.3) == 61
    assert trial.metadata["trial_id"] == "run_b"


def test_folder_holding_one_trial_opens_it(tmp_path: Path) -> None:
    # the ROS 1 layout of a campaign: <id>/<id>.bag beside its trial.yaml
    bag = write_log(tmp_path / "t7" / "t7.bag", "t7", 0.25, "ros1")
    trial = open_trial(tmp_path / "t7")
    assert (trial.format, Path(trial.source)) == ("ros1", bag.resolve())
    assert trial.topics[IMU_TOPIC].count == imu_count(0.25) == 51
    assert trial.metadata["trial_id"] == "t7"  # from the sidecar trial.yaml


def test_lone_db3_is_read_alone(tmp_path: Path) -> None:
    a = loose_db3(write_log(tmp_path / "a", "a", 0.2, "ros2"), tmp_path / "loose" / "a.db3")
    b = loose_db3(write_log(tmp_path / "b", "b", 0.3, "ros2"), tmp_path / "loose" / "b.db3")
    assert detect_format(a) == ("ros2", a)
    trial = open_trial(a)
    assert trial.format == "ros2" and Path(trial.source) == a
    assert trial.topics[IMU_TOPIC].count == imu_count(0.2) == 41  # not 41 + 61: b is not merged
    assert trial.report.losses == ()
    assert any("read alone" in n for n in trial.report.notes)
    assert trial.images is not None and len(trial.images) == 4  # 15 Hz over 0.2 s
    np.testing.assert_array_equal(trial.images.left(3), frame_pixels(3, False))
    assert open_trial(b).topics[IMU_TOPIC].count == imu_count(0.3)


def test_db3_listed_by_metadata_yaml_opens_its_bag(tmp_path: Path) -> None:
    bag = write_log(tmp_path / "bag", "bag", 0.2, "ros2")
    db3 = next(bag.glob("*.db3"))
    stray = tmp_path / "bag" / "other.db3"  # not listed by metadata.yaml: a log of its own
    shutil.copy(loose_db3(write_log(tmp_path / "o", "o", 0.3, "ros2"), tmp_path / "x.db3"), stray)
    assert detect_format(db3) == ("ros2", bag)
    assert detect_format(stray) == ("ros2", stray)
    trial = open_trial(db3)
    assert Path(trial.source) == bag and trial.metadata["trial_id"] == "bag"
    assert trial.topics[IMU_TOPIC].count == imu_count(0.2)
    assert open_trial(stray).topics[IMU_TOPIC].count == imu_count(0.3)


def test_cache_is_keyed_by_what_is_read(tmp_path: Path) -> None:
    """A .db3 named inside a bag folder reads the folder, so the folder's content is the key."""
    bag = write_log(tmp_path / "bag", "bag", 0.2, "ros2")
    db3 = next(bag.glob("*.db3"))
    first = open_trial(db3, cache_dir=tmp_path / "cache")
    hints = opener._type_hints(TopicMap.default())
    key = cache.cache_key(bag, hints, tmp_path / "cache")
    assert (tmp_path / "cache" / key).is_dir()
    again = open_trial(bag, cache_dir=tmp_path / "cache")
    assert again.topics == first.topics


def test_split_bag_without_metadata_reads_in_split_order(tmp_path: Path) -> None:
    """Without metadata.yaml, files named as rosbag2 names split files are one bag, read
    ``_0, _1, ..., _10`` (not by name, which puts ``_10`` before ``_2``)."""
    from cobra_twin.ingest.readers.layout import is_split_bag, split_order

    names = [tmp_path / f"bag_{k}.db3" for k in range(12)]
    assert is_split_bag(names)
    assert [p.name for p in split_order(names)][:3] == ["bag_0.db3", "bag_1.db3", "bag_2.db3"]
    assert not is_split_bag(names[1:])  # no _0: separate logs
    assert not is_split_bag([tmp_path / "run_0.mcap", tmp_path / "run_1.db3"])
    assert not is_split_bag([tmp_path / "a_0.mcap", tmp_path / "b_1.mcap"])


def test_campaign_listing_no_trials_says_so(tmp_path: Path) -> None:
    (tmp_path / "campaign.yaml").write_text("campaign: empty\ntrials: []\n")
    with pytest.raises(IngestError, match="campaign.yaml lists no trials"):
        open_trial(tmp_path)


def test_folder_without_trials_keeps_the_readers_message(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("no log")
    with pytest.raises(IngestError, match="folder holds no log"):
        open_trial(tmp_path)
