"""Campaign layout, manifest, formats, and determinism of the written messages."""

from __future__ import annotations

import hashlib
from collections import Counter
from dataclasses import replace
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from cobra_twin.datasets.campaign import (
    CampaignOptions,
    campaign_trials,
    generate_trials,
    paper_campaign,
    single_trial,
    trial_path,
)
from cobra_twin.errors import ConfigError, DatasetError


def decoded_digests(path: Path) -> list[tuple[str, int, str]]:
    """(topic, log_time, sha256 of the decoded message's full repr) for every message."""
    out = []
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            out.append((channel.topic, message.log_time, hashlib.sha256(repr(decoded).encode()).hexdigest()))
    return out


def test_paper_grid_is_the_papers_study() -> None:
    trials = paper_campaign(CampaignOptions(repeats=3, duration_s=5.0, seed=4))
    assert len(trials) == 2 * 2 * 3 * 3
    cells = Counter((t.gait, t.terrain, t.freq_hz) for t in trials)
    assert set(cells) == {(g, t, f) for g in ("gait1", "gait2") for t in ("rigid", "sand") for f in (0.2, 0.3, 0.4)}
    assert set(cells.values()) == {3}
    assert len({t.seed for t in trials}) == len(trials)  # every repeat its own seed
    assert {t.hardware.seed for t in trials} == {4}  # one robot
    assert len({t.name for t in trials}) == len(trials)
    assert len({t.start_ns for t in trials}) == len(trials)
    assert all(t.with_mocap == (t.terrain == "rigid") for t in trials)
    with pytest.raises(ConfigError, match="campaign"):
        campaign_trials("moon", CampaignOptions())
    with pytest.raises(ConfigError, match="repeats"):
        CampaignOptions(repeats=0)


def test_generate_writes_trials_and_manifest(tmp_path: Path) -> None:
    opts = CampaignOptions(duration_s=1.5, images=False, seed=1)
    trials = [paper_campaign(opts)[0], paper_campaign(opts)[3]]  # gait1 rigid 0.2, gait1 sand 0.2
    manifest = generate_trials("paper", trials, tmp_path, opts)
    doc = yaml.safe_load(manifest.read_text())
    assert doc["campaign"] == "paper" and doc["seed"] == 1
    assert [t["trial_id"] for t in doc["trials"]] == ["gait1_rigid_f020_r01", "gait1_sand_f020_r01"]
    assert len(doc["robot"]["drawn"]["backlash_rad"]) == 11
    for entry in doc["trials"]:
        path = tmp_path / entry["path"]
        assert path.is_file() and entry["size_bytes"] == path.stat().st_size
        topics = {topic for topic, _, _ in decoded_digests(path)}
        assert ("/mocap/pose" in topics) == (entry["terrain"] == "rigid") == entry["mocap"]
        assert {"/camera/imu", "/joint_states", "/groundtruth/head_pose", "/groundtruth/contacts"} <= topics
    with pytest.raises(DatasetError, match="exists"):
        generate_trials("paper", trials[:1], tmp_path, opts)
    generate_trials("paper", trials[:1], tmp_path, replace(opts, overwrite=True))


@pytest.mark.parametrize("log_format", ["ros1", "ros2"])
def test_bag_formats_land_in_their_own_folders(tmp_path: Path, log_format: str) -> None:
    opts = CampaignOptions(duration_s=1.2, images=False, log_format=log_format)
    cfg = single_trial("gait1", "sand", 0.3, opts, trial_id="t1")
    generate_trials("single", [cfg], tmp_path, opts)
    path = trial_path(tmp_path, "t1", log_format)
    assert path.exists()
    assert (path.parent if log_format == "ros1" else path).joinpath("trial.yaml").is_file()


@pytest.mark.slow  # two whole trials generated and compared message by message (~7 s)
def test_same_seed_writes_the_same_messages(tmp_path: Path) -> None:
    """Decoded content, not bytes: images, IMU, joints, truth, metadata all equal."""
    opts = CampaignOptions(duration_s=1.0, images=True, seed=9)
    cfg = single_trial("gait1", "rigid", 0.3, opts, trial_id="det")
    a = generate_trials("single", [cfg], tmp_path / "a", opts).parent / "det.mcap"
    b = generate_trials("single", [cfg], tmp_path / "b", opts).parent / "det.mcap"
    da, db = decoded_digests(a), decoded_digests(b)
    assert len(da) > 500
    assert sum(1 for d in da if d[0] == "/camera/infra1/image_rect_raw") == 15  # 0 .. 14 / 15 s
    assert da == db
    other_opts = replace(opts, seed=10, images=False)
    other = single_trial("gait1", "rigid", 0.3, other_opts, trial_id="det")
    c = generate_trials("single", [other], tmp_path / "c", other_opts).parent / "det.mcap"
    imu = [d for d in da if d[0] == "/camera/imu"]
    assert imu != [d for d in decoded_digests(c) if d[0] == "/camera/imu"]


def test_sample_is_generated_once_and_reused(tmp_path: Path) -> None:
    from cobra_twin.datasets.sample import DIGEST_NAME, SAMPLE_VERSION, file_sha256, read_digests, sample_paths

    made: list[str] = []
    frames: list[tuple[int, int]] = []
    first = sample_paths(tmp_path, duration_s=1.0, on_trial=made.append, on_frame=lambda *f: frames.append(f))
    assert set(first) == {"rigid", "sand"} and all(p.is_file() for p in first.values())
    assert len(made) == 2
    per_trial = frames[0][1]  # the progress bar's total: every stereo pair of a trial, once
    assert per_trial >= 10 and frames == [(k, per_trial) for k in range(1, per_trial + 1)] * 2
    again = sample_paths(tmp_path, duration_s=1.0, on_trial=made.append)
    assert again == first and len(made) == 2  # cached: nothing regenerated
    topics = {t for t, _, _ in decoded_digests(first["rigid"])}
    assert "/camera/infra1/image_rect_raw/compressed" in topics and "/mocap/pose" in topics
    assert {"/groundtruth/com", "/groundtruth/joint_states"} <= topics
    folder = first["rigid"].parent
    assert folder.name.startswith(f"sample-v{SAMPLE_VERSION}-")
    digests = read_digests(folder)
    assert digests == {p.name: file_sha256(p) for p in first.values()}
    assert (folder / DIGEST_NAME).read_text().splitlines()[0] == f"{digests[first['rigid'].name]}  {first['rigid'].name}"


def _tiny_sample() -> dict[str, object]:
    from cobra_twin.datasets.sample import sample_configs

    return {k: replace(c, images=False) for k, c in sample_configs(1.0).items()}


@pytest.mark.parametrize("damage", ["truncate", "flip", "no_digest"])
def test_damaged_cached_sample_is_rebuilt_with_a_note(tmp_path: Path, damage: str) -> None:
    from cobra_twin.datasets.sample import DIGEST_NAME, file_sha256, sample_paths

    configs = _tiny_sample()
    made: list[str] = []
    notes: list[str] = []
    first = sample_paths(tmp_path, configs=configs, on_trial=made.append, on_note=notes.append)  # type: ignore[arg-type]
    sand = first["sand"]
    good = sand.read_bytes()
    if damage == "truncate":
        sand.write_bytes(good[: len(good) // 2])
    elif damage == "flip":  # one byte inside a chunk: the size is right, the content not
        sand.write_bytes(good[:4000] + bytes([good[4000] ^ 0xFF]) + good[4001:])
    else:
        (sand.parent / DIGEST_NAME).write_text("")
    again = sample_paths(tmp_path, configs=configs, on_trial=made.append, on_note=notes.append)  # type: ignore[arg-type]
    assert again == first
    assert sand.read_bytes() == good  # rebuilt, deterministically, to the same bytes
    rebuilt = ["sample_gait1_sand_f030"] if damage != "no_digest" else ["sample_gait1_rigid_f030", "sample_gait1_sand_f030"]
    assert made[2:] == rebuilt
    assert len(notes) == len(rebuilt) and all(n.count("\n") == 0 and "generating it again" in n for n in notes)
    assert str(sand) in notes[-1]
    assert ("sha256 mismatch" in notes[-1]) == (damage != "no_digest")
    assert file_sha256(first["rigid"]) == file_sha256(again["rigid"])


def test_damaged_sample_note_goes_to_stderr_by_default(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from cobra_twin.datasets.sample import sample_paths

    configs = _tiny_sample()
    first = sample_paths(tmp_path, configs=configs)  # type: ignore[arg-type]
    capsys.readouterr()
    first["rigid"].write_bytes(first["rigid"].read_bytes()[:-10])
    sample_paths(tmp_path, configs=configs)  # type: ignore[arg-type]
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unusable (sha256 mismatch" in err[0]


def test_trial_start_and_asymmetry_options_reach_trials_and_manifest(tmp_path: Path) -> None:
    opts = CampaignOptions(duration_s=3.0, images=False, seed=5, still_s=0.5, ramp_s=1.0,
                           friction_asymmetry=(0.4, 0.6))
    trials = paper_campaign(opts)
    base = paper_campaign(replace(opts, still_s=0.0, ramp_s=2.0, friction_asymmetry=None))
    assert [t.seed for t in trials] == [t.seed for t in base]  # same grid, same seeds
    assert all((t.still_s, t.ramp_s) == (0.5, 1.0) for t in trials)
    assert all(0.4 <= abs(t.friction_asymmetry) <= 0.6 for t in trials)
    assert {t.friction_asymmetry > 0 for t in trials} == {True, False}  # random sign per trial
    assert all(t.friction_asymmetry == 0.0 for t in base)
    manifest = generate_trials("paper", [trials[2]], tmp_path, opts)  # gait1 rigid 0.4 Hz
    doc = yaml.safe_load(manifest.read_text())
    assert (doc["still_s"], doc["ramp_s"], doc["friction_asymmetry"]) == (0.5, 1.0, [0.4, 0.6])
    (entry,) = doc["trials"]
    assert (entry["still_s"], entry["ramp_s"]) == (0.5, 1.0)
    assert entry["friction_asymmetry"] == pytest.approx(trials[2].friction_asymmetry, abs=1e-6)
    assert entry["turn_deg_per_cycle"] is None  # 3 s: no whole cycle after still, ramp and one settling cycle
    with pytest.raises(ConfigError, match="MIN <= MAX"):
        CampaignOptions(friction_asymmetry=(0.6, 0.4))


def test_robot_options_change_only_the_robot() -> None:
    """--robot nominal and --backlash-deg give the campaign's one robot other hardware; the
    trial grid and seeds stay the same, so the two campaigns differ only in the robot."""
    base = paper_campaign(CampaignOptions(duration_s=5.0, seed=2))
    no_play = paper_campaign(CampaignOptions(duration_s=5.0, seed=2, backlash_deg=(0.0, 0.0)))
    nominal = paper_campaign(CampaignOptions(duration_s=5.0, seed=2, robot_kind="nominal"))
    assert [t.seed for t in no_play] == [t.seed for t in base] == [t.seed for t in nominal]
    assert base[0].hardware.backlash_max_deg == 10.0
    hw = no_play[0].hardware
    assert (hw.backlash_min_deg, hw.backlash_max_deg, hw.seed) == (0.0, 0.0, 2)
    assert hw.lag_s == base[0].hardware.lag_s > 0  # everything else is the stand-in's
    nom = nominal[0].hardware
    assert (nom.backlash_max_deg, nom.lag_s, nom.mass_spread, nom.seed) == (0.0, 0.0, 0.0, 2)
    with pytest.raises(ConfigError, match="backlash"):
        CampaignOptions(backlash_deg=(5.0, 2.0))
    with pytest.raises(ConfigError, match="--robot"):
        CampaignOptions(robot_kind="ideal")
