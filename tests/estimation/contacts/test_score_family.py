"""The leave-out study's joint-truth oracle reads the true link angles onto the detector's clock."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.score_family import true_link_angles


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
