"""Smoke test of the twin on rigid ground with a tiny sinusoid (independent of gaits.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

pytest.importorskip("pybullet")

from cobra_twin.contract import GRAVITY_MPS2  # noqa: E402
from cobra_twin.model.spec import COBRA  # noqa: E402
from cobra_twin.sim.terrain import make_terrain  # noqa: E402
from cobra_twin.sim.twin import SimConfig, Twin  # noqa: E402


@dataclass(frozen=True)
class Sinusoid:
    """A travelling yaw wave, 20 deg, with a 0.5 s ramp: enough to move the joints."""

    name: str = "test_sinusoid"
    freq_hz: float = 0.5
    latched: bool = False
    ramp_s: float = 0.5

    def targets(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)[:, None]
        k = np.arange(COBRA.n_joints)[None, :]
        ramp = np.clip(t / self.ramp_s, 0.0, 1.0)
        yaw = (k % 2 == 1)
        return ramp * np.where(yaw, math.radians(20.0) * np.sin(2 * math.pi * self.freq_hz * t - k), 0.0)


def test_rigid_run_tables_and_tracking() -> None:
    run = Twin(terrain=make_terrain("rigid"), config=SimConfig(record_hz=100.0)).run(Sinusoid(), 1.5)
    assert len(run.t_s) == 150
    assert list(run.head.columns[:4]) == ["t_s", "x_m", "y_m", "z_m"]
    for col in ("q_01_rad", "dq_11_radps", "tau_05_nm", "qcmd_11_rad"):
        assert col in run.joints
    assert {"fn_00_n", "contact_11"} <= set(run.contacts.columns)
    # the PID tracks the goal within a few degrees once the ramp is over
    err = run.joints["qcmd_04_rad"] - run.joints["q_04_rad"]
    assert np.degrees(np.abs(err[run.t_s > 1.0]).max()) < 5.0
    # lying on the ground: the normal forces carry the weight (7.2 kg)
    total = run.contacts.filter(like="fn_").sum(axis=1)[run.t_s > 1.0].mean()
    assert total == pytest.approx(COBRA.total_mass_kg * GRAVITY_MPS2, rel=0.1)
    assert np.all(np.isfinite(run.power["p_mech_w"]))
