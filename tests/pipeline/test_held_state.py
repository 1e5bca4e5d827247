"""What the analysis holds between its stages: one copy of the joint data across the head
sources' runs (the same values as each source's own run), and no truth past the scoring."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cobra_twin.errors import MissingRoleError
from cobra_twin.ingest import open_trial
from cobra_twin.model.spec import COBRA
from cobra_twin.pipeline.analysis import _JOINT_FIELDS, head_sources
from cobra_twin.pipeline.hardware import hardware_run


def test_the_runs_share_their_joint_arrays_and_hold_their_own_values(rigid_analysis: Any, rigid_trial: Path) -> None:
    mocap, estimate = rigid_analysis.runs["mocap"], rigid_analysis.runs["estimate"]
    trial = open_trial(rigid_trial)
    try:
        own = hardware_run(trial, head_sources(trial, rigid_analysis.estimate)["estimate"], "estimate", COBRA)
    finally:
        if trial.images is not None:
            trial.images.close()
    for name in _JOINT_FIELDS:
        shared, alone = getattr(estimate, name), getattr(own, name)
        assert np.shares_memory(shared, getattr(mocap, name)), name
        assert not shared.flags.writeable, name
        np.testing.assert_array_equal(shared, alone, err_msg=name)
        assert shared.dtype == alone.dtype and shared.shape == alone.shape, name


def test_let_go_drops_the_truth_for_every_holder_of_the_trial(rigid_trial: Path) -> None:
    trial = open_trial(rigid_trial)
    same = trial
    assert set(trial.truth_roles) >= {"groundtruth_contacts", "groundtruth_head_pose"}
    joints = trial.table("joint_states")
    trial.let_go(trial.truth_roles)
    for role in same.truth_roles:
        with pytest.raises(MissingRoleError):
            same.table(role)
    assert set(same.roles) >= set(same.truth_roles)  # what the log holds is unchanged
    assert same.table("joint_states").equals(joints)
