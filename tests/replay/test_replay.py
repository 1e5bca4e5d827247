"""Replay: the nominal robot's own trial comes back through the nominal twin; the perturbed stand-in
travels less far than the twin (the paper: "the simulation travelled the farthest")."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cobra_twin.errors import ReplayError
from cobra_twin.pipeline.replay_stage import open_case
from cobra_twin.replay.drive import CommandGait, CommandTrack
from cobra_twin.replay.gap import GAP_CYCLE_COLUMNS
from cobra_twin.replay.session import replay_case


@pytest.fixture(scope="module")
def nominal_replay(nominal_trial: Path):  # type: ignore[no-untyped-def]
    case, source, notes = open_case(nominal_trial)
    assert source == "mocap"
    return case, replay_case(case)


def test_nominal_trial_replays_within_two_percent_and_one_degree(nominal_replay) -> None:  # type: ignore[no-untyped-def]
    case, res = nominal_replay
    gap = res.gap
    assert gap.n_cycles >= 2
    assert abs(gap.advance_gap) < 0.02
    per_cycle = res.cycles["advance_gap"].to_numpy()
    assert np.all(np.abs(per_cycle) < 0.02), per_cycle
    assert gap.joint_rms_deg < 1.0
    assert abs(gap.residual_lag_s) < 0.02
    assert abs(gap.heading_drift_per_cycle_deg) < 1.0
    # the twin starts on the trial's pose: its head stays within a few cm of the hardware's
    assert gap.path.ape_rmse_m < 0.05 and gap.path.ape_se3_rmse_m <= gap.path.ape_rmse_m + 1e-9


def test_path_comparison_keeps_evaluates_evo_figures(nominal_replay) -> None:  # type: ignore[no-untyped-def]
    """The path gap (one association, two APE calls) is what ``evaluate`` (evo, RPE included) gives."""
    from cobra_twin.estimation.evaluate import evaluate
    from cobra_twin.replay.align import _head_track, steady_mask

    case, res = nominal_replay
    hw, twin, seg = res.hw, res.twin.run, case.segmentation
    ref = _head_track(hw, steady_mask(hw, seg), "hw")
    est = _head_track(twin, steady_mask(twin, seg), "twin")
    raw = evaluate(est, ref, max_diff_s=0.006, align="none")
    se3 = evaluate(est, ref, max_diff_s=0.006, align="se3")
    path = res.gap.path
    assert path.ape_rmse_m == raw.ape_rmse_m
    assert path.ape_se3_rmse_m == se3.ape_rmse_m
    assert path.path_length_hw_m == raw.path_length_ref_m
    assert 0.0 < path.ape_se3_rmse_m < path.ape_rmse_m


def test_the_blockwise_alignment_is_evos_whole_path_alignment(nominal_replay) -> None:  # type: ignore[no-untyped-def]
    """The aligned head path, its SE(3) matrices formed a few poses at a time, is what evo's own
    ``align`` leaves on the whole path (its poses derived by evo, pose by pose), bit for bit, for
    blocks smaller than the path (one not dividing it) and one block; and so is the path gap."""
    import copy

    from cobra_twin.replay.align import _associate, _head_track, aligned_positions, path_comparison, steady_mask

    case, res = nominal_replay
    hw, twin, seg = res.hw, res.twin.run, case.segmentation
    ref_sync, est_sync = _associate(_head_track(twin, steady_mask(twin, seg), "twin"),
                                    _head_track(hw, steady_mask(hw, seg), "hw"), "twin")
    by_evo = copy.deepcopy(est_sync)
    by_evo.align(ref_sync)
    n = est_sync.num_poses
    assert n > 100
    for block in (7, n // 3, n):
        got = aligned_positions(ref_sync, est_sync, block)
        assert got.dtype == by_evo.positions_xyz.dtype and np.array_equal(got, by_evo.positions_xyz), block
    assert path_comparison(hw, twin, seg, block=7) == res.gap.path


def test_both_sides_cut_into_the_same_cycles(nominal_replay) -> None:  # type: ignore[no-untyped-def]
    case, res = nominal_replay
    assert list(res.cycles.columns) == list(GAP_CYCLE_COLUMNS)
    b = case.segmentation.cycle_bounds_s
    np.testing.assert_allclose(res.cycles["t_s"].to_numpy(), b[:-1])
    assert res.twin.run.t0_ns == case.hw.t0_ns
    # the twin starts in the trial's first encoder angles and at its head's position
    np.testing.assert_allclose(res.twin.run.q_rad[0], case.hw.q_rad[0], atol=1e-6)
    np.testing.assert_allclose(res.twin.run.head_p_m[0, :2], case.hw.head_p_m[0, :2], atol=0.02)
    # the gap's definitions hold row by row
    c = res.cycles
    np.testing.assert_allclose(c["slip"], 1.0 - c["com_advance_hw_m"] / c["com_advance_twin_m"])
    np.testing.assert_allclose(c["heading_drift_deg"], c["heading_change_twin_deg"] - c["heading_change_hw_deg"])


def test_contacts_compared_per_link(nominal_replay) -> None:  # type: ignore[no-untyped-def]
    _, res = nominal_replay
    contacts = res.gap.contacts
    assert contacts is not None and len(contacts) == 12
    agree = [c.agreement for c in contacts.values()]
    assert 0.5 < float(np.mean(agree)) <= 1.0
    for c in contacts.values():
        assert 0.0 <= c.duty_hw <= 1.0 and 0.0 <= c.duty_twin <= 1.0


def test_command_gait_interpolates_and_holds() -> None:
    t_ns = np.array([0, 10_000_000, 20_000_000], dtype=np.int64) + 5
    q = np.array([[0.0] * 11, [1.0] * 11, [3.0] * 11])
    gait = CommandGait(CommandTrack(t_ns, q), t0_ns=5)
    out = gait.targets([0.0, 0.005, 0.015, 0.5])
    np.testing.assert_allclose(out[:, 0], [0.0, 0.5, 2.0, 3.0])
    with pytest.raises(ReplayError, match="qcmd_01_rad"):
        import pandas as pd
        CommandTrack.from_table(pd.DataFrame({"t_ns": [1, 2]}), 11)


def test_perturbed_stand_in_travels_less_far_than_the_twin(rigid_analysis) -> None:  # type: ignore[no-untyped-def]
    """analyze's replay stage on the shared perturbed trial: the twin goes farther, the gap is reported."""
    outcome = rigid_analysis.replay
    assert outcome is not None and outcome.status == "done", outcome
    gap = outcome.result.gap
    assert gap.twin_travelled_farther and gap.slip > 0.03
    assert math.isfinite(gap.joint_rms_deg) and gap.tau_rms_nm is not None


def test_analyze_writes_the_replay_into_its_result_folder(rigid_analysis, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import json

    import pandas as pd

    from cobra_twin.pipeline import write_analysis

    out = write_analysis(rigid_analysis, tmp_path / "a")
    replay = json.loads((out / "metrics.json").read_text())["replay"]
    assert replay["status"] == "done" and replay["gap"]["twin_travelled_farther"] is True
    assert replay["profile"]["name"] == "nominal" and replay["pose_source"] == "mocap"
    assert len(pd.read_parquet(out / "replay_cycles.parquet")) == replay["gap"]["n_cycles"]
    assert (out / "run_twin.parquet").exists()


def test_replay_stage_skips_with_its_reason(nominal_trial: Path) -> None:
    from cobra_twin.ingest import open_trial
    from cobra_twin.pipeline.replay_stage import replay_stage

    trial = open_trial(nominal_trial)
    out = replay_stage(trial, None, None, None, skip="campaign asked for no replay")
    assert out.status == "skipped" and out.to_dict()["reason"] == "campaign asked for no replay"
    assert replay_stage(trial, None, None, None).status == "skipped"


def test_the_fast_set_up_is_a_named_profile_and_costs_little_gap(nominal_replay) -> None:  # type: ignore[no-untyped-def]
    """``fast`` is the paper's twin at a 2 ms step (``sim.twin.SPEED_PROFILES``): the nominal
    trial, generated at 1 ms, replays with it within the same targets as at 1 ms (measured:
    +0.05 % advance, 0.63 deg, against -0.63 %, 0.54 deg at 1 ms)."""
    from cobra_twin.replay.profile import load_profile, profile_from_dict

    fast = load_profile("fast")
    assert fast.speed == "fast" and fast.params == load_profile("nominal").params
    assert profile_from_dict(fast.to_dict()) == fast
    case, paper = nominal_replay
    res = replay_case(case, fast)
    assert res.twin.sim.config.dt_s == 2.0e-3
    gap, ref = res.gap, paper.gap
    print(f"fast: advance gap {gap.advance_gap:+.4f} (paper step {ref.advance_gap:+.4f}), "
          f"joint RMS {gap.joint_rms_deg:.3f} deg ({ref.joint_rms_deg:.3f})")
    assert abs(gap.advance_gap) < 0.02 and abs(gap.advance_gap - ref.advance_gap) < 0.02
    assert gap.joint_rms_deg < 1.0
