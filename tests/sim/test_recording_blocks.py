"""The twin holds a block of steps at a time (``recording.BLOCK_STEPS``): its commands, its
record-rate tables and the record-interval power means, computed block by block, equal the
whole-run computation bit for bit (NaN steps, a last partial interval and block included)."""

from __future__ import annotations


import numpy as np
import pandas as pd
import pytest

pytest.importorskip("pybullet")

import cobra_twin.sim.recording as recording  # noqa: E402
from cobra_twin.model.servo import ServoModel  # noqa: E402
from cobra_twin.model.spec import COBRA  # noqa: E402
from cobra_twin.sim.gaits import make_gait  # noqa: E402
from cobra_twin.sim.twin import SimConfig, Twin  # noqa: E402

TABLES = ("head", "links", "joints", "contacts", "power")


def _power(tau: np.ndarray, dq: np.ndarray, every: int, block_steps: int) -> pd.DataFrame:
    """The power table of a recorder fed ``tau``, ``dq`` (n, J) through its blocks."""
    n = tau.shape[0]
    rec = recording.Recorder(COBRA, n, every, 0.001, ServoModel(), 14.8, block_steps=block_steps)
    for a in range(0, n, rec.block):
        b = min(a + rec.block, n)
        rec.tau[:b - a], rec.dq[:b - a], rec.q[:b - a] = tau[a:b], dq[a:b], 0.0
        assert rec.end_block(a, np.zeros((b - a, COBRA.n_joints)))
    return pd.DataFrame(rec._power.T.copy(), columns=["t_s", "p_mech_w", "p_mech_abs_w", "p_elec_w"])


def test_power_in_blocks_equals_the_whole_run() -> None:
    every, n = 5, 1003  # the last interval is 3 steps long
    rng = np.random.default_rng(0)
    tau, dq = rng.normal(size=(n, COBRA.n_joints)), rng.normal(size=(n, COBRA.n_joints))
    tau[7, 3] = np.nan
    whole = _power(tau, dq, every, 10**9)
    blocks = _power(tau, dq, every, 64)  # rounded to 60 steps: 17 blocks
    assert len(blocks) == len(whole) == 201
    pd.testing.assert_frame_equal(blocks, whole, check_exact=True)
    assert np.isfinite(blocks["p_mech_w"][1])  # nanmean skips the NaN step


@pytest.mark.parametrize("gait, record_hz", [("gait1", 200.0), ("hex_ring", 1000.0)])
def test_a_run_in_small_blocks_equals_the_run_in_one(monkeypatch: pytest.MonkeyPatch, gait: str,
                                                     record_hz: float) -> None:
    """Blocks of 45 (or 47) steps, the last one partial, against one block for the whole run."""
    twin = Twin(config=SimConfig(record_hz=record_hz))
    monkeypatch.setattr(recording, "BLOCK_STEPS", 10**9)
    whole = twin.run(make_gait(gait), 0.503)
    monkeypatch.setattr(recording, "BLOCK_STEPS", 47)
    blocks = twin.run(make_gait(gait), 0.503)
    np.testing.assert_array_equal(blocks.t_s, whole.t_s)
    for name in TABLES:
        pd.testing.assert_frame_equal(getattr(blocks, name), getattr(whole, name), check_exact=True, obj=name)


def test_command_blocks_equal_the_whole_runs_commands() -> None:
    twin, gait = Twin(), make_gait("gait1")
    q, dq = twin.commands(gait, 0.2)
    parts = [twin.command_block(gait, 200, a, min(a + 30, 200)) for a in range(0, 200, 30)]
    np.testing.assert_array_equal(np.concatenate([x for x, _ in parts]), q)
    np.testing.assert_array_equal(np.concatenate([x for _, x in parts]), dq)
    # the rates at the block edges are the run's central differences, one-sided only at its ends
    np.testing.assert_array_equal(dq, np.gradient(q, 1e-3, axis=0))
