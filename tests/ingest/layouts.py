"""Trials laid out on disk the ways users point ingest at them: loose files, bag folders,
campaigns with a ``campaign.yaml``; written with the datasets writers into a test's folder.

Each trial is the short synthetic recording of ``synthetic.py``, its duration chosen per
trial so that a test can tell trials apart by their IMU message count.
"""

from __future__ import annotations

import dataclasses
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cobra_twin.datasets.bag_export import LogFormat, write_trial
from cobra_twin.datasets.campaign import CampaignOptions, trial_path, write_manifest

from .synthetic import METADATA, recording, stamps

IMU_TOPIC = "/camera/imu"


def imu_count(duration_s: float) -> int:
    """IMU messages in a synthetic trial of ``duration_s`` (200 Hz, both ends included)."""
    return int(stamps(200.0, duration_s).size)


def write_log(path: Path, trial_id: str, duration_s: float = 0.2, log_format: LogFormat = "mcap") -> Path:
    """One synthetic trial at ``path`` (file or bag folder, by ``log_format``)."""
    rec = dataclasses.replace(recording(duration_s), metadata={**METADATA, "trial_id": trial_id})
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_trial(rec, path, log_format)


def write_campaign(folder: Path, trials: Sequence[tuple[str, float]],
                   log_format: LogFormat = "mcap") -> Path:
    """Trials ``(trial_id, duration_s)`` laid out as ``cobra-twin generate`` lays out a
    campaign, with the manifest written by the datasets' own writer; returns campaign.yaml."""
    options = CampaignOptions(duration_s=1.0, log_format=log_format, images=False)
    entries: list[dict[str, Any]] = []
    for k, (trial_id, duration_s) in enumerate(trials):
        path = write_log(trial_path(folder, trial_id, log_format), trial_id, duration_s, log_format)
        entries.append({"trial_id": trial_id, "path": str(path.relative_to(folder)),
                        "format": log_format, "gait": "gait1",
                        "terrain": "sand" if k % 2 else "rigid", "freq_hz": 0.3,
                        "duration_s": duration_s})
    return write_manifest(folder, "test", options, entries, options.robot())


def loose_db3(bag: Path, dest: Path) -> Path:
    """Move the .db3 of ROS 2 bag folder ``bag`` to ``dest`` (no metadata.yaml beside it)."""
    db3 = next(bag.glob("*.db3"))
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.move(str(db3), dest)
    shutil.rmtree(bag)
    return dest
