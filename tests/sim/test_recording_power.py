"""The recorder's record-interval power means, computed a block of steps at a time, equal the
whole-run computation bit for bit (NaN steps and a last partial interval included)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import cobra_twin.sim.recording as recording
from cobra_twin.model.servo import ServoModel
from cobra_twin.model.spec import COBRA


def test_power_in_blocks_equals_the_whole_run(monkeypatch: pytest.MonkeyPatch) -> None:
    every, n = 5, 1003  # the last interval is 3 steps long
    rec = recording.Recorder(COBRA, n, every, 0.001)
    rng = np.random.default_rng(0)
    rec.tau[:] = rng.normal(size=rec.tau.shape)
    rec.dq[:] = rng.normal(size=rec.dq.shape)
    rec.tau[7, 3] = np.nan
    t = np.arange(0, n, every) * 0.001
    monkeypatch.setattr(recording, "POWER_BLOCK_STEPS", 10**9)
    whole = rec._power(t, ServoModel(), 14.8)
    monkeypatch.setattr(recording, "POWER_BLOCK_STEPS", 64)  # rounded to 60 steps: 17 blocks
    blocks = rec._power(t, ServoModel(), 14.8)
    assert len(blocks) == len(t) == 201
    pd.testing.assert_frame_equal(blocks, whole, check_exact=True)
