"""A member of the leave-out study: the joint-truth oracle reads the true link angles onto the
detector's clock; a chosen row reads back as its fusion."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts import score_family as sf
from cobra_twin.estimation.contacts.events import GapFusion
from cobra_twin.estimation.contacts.score_family import true_link_angles
from cobra_twin.estimation.contacts.score_folds import fusion_fields


def _trial(with_truth: bool) -> SimpleNamespace:
    t0 = 1_000_000_000
    joints = pd.DataFrame({"t_ns": t0 + np.arange(0, 50) * 10_000_000})  # 100 Hz, from t0
    t_true = t0 + 5_000_000 + np.arange(0, 500) * 1_000_000  # 1 kHz, 5 ms later
    truth = pd.DataFrame({"t_ns": t_true, **{f"q_{k:02d}_rad": (t_true - t0) * 1e-9 * k for k in (1, 2)},
                          **{f"dq_{k:02d}_radps": np.zeros(500) for k in (1, 2)},
                          **{f"tau_{k:02d}_nm": np.zeros(500) for k in (1, 2)}})
    tables = {"joint_states": joints, "groundtruth_joint_states": truth}
    roles = {"joint_states": "/joint_states", **({"groundtruth_joint_states": "/gt"} if with_truth else {})}
    return SimpleNamespace(source="fake.mcap", roles=roles, table=lambda role: tables[role])


def test_true_link_angles_on_the_detector_clock() -> None:
    t = np.arange(0.01, 0.4, 0.01)  # seconds since the first joint_states stamp
    q = true_link_angles(_trial(True), t, 2)
    assert q.shape == (len(t), 2)
    assert q[:, 0] == pytest.approx(t) and q[:, 1] == pytest.approx(2 * t)  # link k's angle is k * t


def test_true_link_angles_need_the_truth_role() -> None:
    with pytest.raises(ContactError, match="groundtruth/joint_states"):
        true_link_angles(_trial(False), np.arange(0.0, 0.1, 0.01), 2)


def test_fusion_of_reads_back_a_chosen_row() -> None:
    fusion = GapFusion(gap_mid_m=0.04, gap_scale_m=0.024, switch_cost=20.0, depth_fraction=0.9,
                       force_weight_fraction=0.02)
    assert sf.fusion_of({**fusion_fields(fusion), "objective": 2.3, "still_play_fraction": 1.0}) == fusion
