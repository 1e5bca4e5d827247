"""The twin measured through the shared run model agrees with its own recorded truth."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.locomotion import measure
from cobra_twin.model.servo import ServoModel
from cobra_twin.model.spec import COBRA
from cobra_twin.sim.gaits import make_gait
from cobra_twin.sim.metrics import com_positions
from cobra_twin.sim.run_view import run_of
from cobra_twin.sim.terrain import make_terrain
from cobra_twin.sim.twin import SimConfig, Twin


@pytest.fixture(scope="module")
def sim_run():  # type: ignore[no-untyped-def]
    return Twin(COBRA, make_terrain("rigid"), SimConfig()).run(make_gait("gait1", freq_hz=0.4), 12.0)


def test_twin_view_keeps_the_exact_com_and_the_logs_rate(sim_run) -> None:  # type: ignore[no-untyped-def]
    run = run_of(sim_run)
    assert np.median(np.diff(run.t_ns)) == 10_000_000  # 100 Hz, as the logs' joint states
    step = int(round(0.01 / float(np.median(np.diff(sim_run.t_s)))))
    com = com_positions(sim_run, COBRA)[::step]
    np.testing.assert_allclose(run.com_m, com[: len(run.com_m)], atol=1e-12)
    assert run.com_source == "exact"


def test_twin_cycles_are_steady_and_the_gait_is_found(sim_run) -> None:  # type: ignore[no-untyped-def]
    loc = measure(run_of(sim_run), servo=ServoModel())
    assert loc.segmentation.freq_hz == pytest.approx(0.4, rel=1e-4)
    adv = loc.cycles["com_advance_m"].to_numpy()
    assert loc.summary.n_cycles >= 3
    assert np.ptp(adv) < 0.02 * adv.mean()  # a periodic gait: every cycle the same within 2 %
    assert 0.3 < adv.mean() < 0.5  # the nominal twin's gait1 at 0.4 Hz: ~0.39 m per cycle
    assert 80.0 < loc.summary.motion_angle_deg <= 90.0  # sidewinding: motion across the body
