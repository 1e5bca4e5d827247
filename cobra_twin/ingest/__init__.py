"""cobra_twin.ingest: any COBRA log (MCAP, ROS 2 bag, ROS 1 bag, EuRoC) into one Trial.

Entry points :func:`open_trial` (one trial) and :func:`find_trials` (the trials in any
files, folders and campaign manifests); see COMMON.md ("ingest") for the tables' columns.
"""

from __future__ import annotations

from cobra_twin.ingest.calibration import Calibration
from cobra_twin.ingest.discover import TrialRef, find_trials
from cobra_twin.ingest.images import ImageIndex
from cobra_twin.ingest.opener import open_trial
from cobra_twin.ingest.readers.base import Loss
from cobra_twin.ingest.topic_map import DEFAULT_TOPICS, ROLES, TopicMap
from cobra_twin.ingest.trial import TopicInfo, Trial
from cobra_twin.ingest.validate import StreamStats, ValidationReport

__all__ = ["DEFAULT_TOPICS", "ROLES", "Calibration", "ImageIndex", "Loss", "StreamStats",
           "TopicInfo", "TopicMap", "Trial", "TrialRef", "ValidationReport", "find_trials",
           "open_trial"]
