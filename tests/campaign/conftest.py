"""A small campaign for the campaign tests: three good trials, one damaged and one unreadable log.

The good trials are the session's ``rigid_trial`` (copied: the tests change files in their
campaign) and two short trials without rendered images (gait1 on sand, gait2 on rigid
ground); the analysis runs on IMU only (``--sensors imu``), which needs no images.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from cobra_twin.campaign import CampaignOptions
from cobra_twin.pipeline import AnalysisConfig

GOOD = ("rigid", "sand", "gait2")
BAD = ("damaged", "unreadable")
#: IMU only: the fastest analysis that still measures every cycle (no stereo VO)
# the engine is under test, not the stages: no replay in the twin (analyze's tests cover it)
OPTIONS = CampaignOptions(AnalysisConfig(sensors=("imu",), replay_skip="campaign engine tests"))


def _short_trial(out: Path, gait: str, terrain: str, seed: int) -> Path:
    from cobra_twin.datasets.bag_export import write_trial
    from cobra_twin.datasets.trial import TrialConfig, generate_trial

    cfg = TrialConfig(gait=gait, terrain=terrain, freq_hz=0.4, duration_s=9.0, seed=seed, images=False,
                      trial_id=f"campaign_{gait}_{terrain}")
    return write_trial(generate_trial(cfg).recording, out, "mcap", "raw")


@pytest.fixture(scope="session")
def campaign_logs(tmp_path_factory: pytest.TempPathFactory, rigid_trial: Path) -> dict[str, Path]:
    """The pristine logs by name (``GOOD`` + ``BAD``); tests copy them with :func:`make_campaign`."""
    src = tmp_path_factory.mktemp("campaign_logs")
    logs = {"rigid": Path(shutil.copy(rigid_trial, src / "rigid.mcap")),
            "sand": _short_trial(src / "sand.mcap", "gait1", "sand", 31),
            "gait2": _short_trial(src / "gait2.mcap", "gait2", "rigid", 32)}
    whole = logs["sand"].read_bytes()
    logs["damaged"] = src / "damaged.mcap"  # cut short after its first 20 kB: a log that ends early
    logs["damaged"].write_bytes(whole[:20_000])
    logs["unreadable"] = src / "unreadable.mcap"  # no log at all behind a log's name
    logs["unreadable"].write_bytes(b"this is no MCAP file\n" * 500)
    return logs


def make_campaign(logs: dict[str, Path], folder: Path, names: tuple[str, ...] = GOOD + BAD) -> Path:
    """A campaign folder holding copies of ``names`` (file stem = trial id)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        shutil.copy(logs[name], folder / f"{name}.mcap")
    return folder
