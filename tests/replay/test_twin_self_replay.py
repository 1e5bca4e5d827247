"""The twin's own run on sand replayed in the twin: both sides exact, so the gap is the machinery's own."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cobra_twin.locomotion import interp_columns
from cobra_twin.replay.align import residual_lag_s
from cobra_twin.replay.drive import CommandTrack, TwinReplay, twin_contacts
from cobra_twin.replay.session import ReplayCase, replay_case


@pytest.fixture(scope="module")
def sand_self_replay():  # type: ignore[no-untyped-def]
    from cobra_twin.sim.gaits import make_gait
    from cobra_twin.sim.run_view import run_of
    from cobra_twin.sim.terrain import make_terrain
    from cobra_twin.sim.twin import SimConfig, Twin

    sim = Twin(terrain=make_terrain("sand"), config=SimConfig(start_heading_rad=-1.2, start_xy_m=(0.5, 2.0))).run(
        make_gait("gait1", freq_hz=0.4), 9.0)
    hw = run_of(sim, name="twin-made trial")
    truth = twin_contacts(TwinReplay(sim, hw))
    case = ReplayCase.build("sand_self", "sand", hw, CommandTrack(hw.t_ns, hw.qcmd_rad), hw_contacts=truth)
    return case, replay_case(case)


def test_the_twins_own_sand_run_comes_back(sand_self_replay) -> None:  # type: ignore[no-untyped-def]
    _, res = sand_self_replay
    g = res.gap
    assert abs(g.advance_gap) < 0.005 and g.joint_rms_deg < 0.1
    assert abs(g.residual_lag_s) < 1e-3
    assert g.path.end_error_m < 0.01 and abs(g.heading_drift_per_cycle_deg) < 0.2
    assert g.contacts is not None and min(c.agreement for c in g.contacts.values()) > 0.9


def test_residual_lag_finds_a_known_delay(sand_self_replay) -> None:  # type: ignore[no-untyped-def]
    case, res = sand_self_replay
    hw = case.hw
    delayed = replace(hw, q_rad=interp_columns(hw.t_s - 0.032, hw.t_s, hw.q_rad))
    assert residual_lag_s(delayed, res.twin.run, case.segmentation) == pytest.approx(0.032, abs=1e-3)
    early = replace(hw, q_rad=interp_columns(hw.t_s + 0.017, hw.t_s, hw.q_rad))
    assert residual_lag_s(early, res.twin.run, case.segmentation) == pytest.approx(-0.017, abs=1e-3)
    assert np.isfinite(res.gap.joint_rms_lag_corrected_deg)
