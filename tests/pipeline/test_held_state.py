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


def test_before_the_replay_the_trial_keeps_only_the_commands(rigid_trial: Path) -> None:
    """What the analysis leaves the replay of its trial: the commands' table, and no other."""
    from cobra_twin.pipeline.analysis import REPLAY_ROLES, _keep_only

    trial = open_trial(rigid_trial)
    commands = trial.table("joint_commands")
    _keep_only(trial, REPLAY_ROLES)
    assert trial.table("joint_commands").equals(commands)
    for role in ("imu", "joint_states", "mocap", "groundtruth_contacts"):
        assert role in trial.roles
        with pytest.raises(MissingRoleError):
            trial.table(role)
    if trial.images is not None:
        trial.images.close()


def test_a_table_set_aside_reads_back_bit_for_bit(rigid_trial: Path) -> None:
    """The contact truth set aside (on disk until the scoring asks for it) is the table as read:
    same columns, dtypes, index and values; let go while aside, it is gone as any other."""
    trial = open_trial(rigid_trial)
    truth = trial.table("groundtruth_contacts")
    trial.set_aside(("groundtruth_contacts",))
    assert "groundtruth_contacts" not in {r for r, t in trial.roles.items() if t in trial._tables}
    back = trial.table("groundtruth_contacts")
    assert back.equals(truth) and list(back.columns) == list(truth.columns)
    assert (back.dtypes == truth.dtypes).all() and back.index.equals(truth.index)
    for c in truth.columns:
        assert np.array_equal(back[c].to_numpy(), truth[c].to_numpy()), c
    trial.set_aside(("groundtruth_contacts",))
    trial.let_go(("groundtruth_contacts",))
    with pytest.raises(MissingRoleError):
        trial.table("groundtruth_contacts")
    if trial.images is not None:
        trial.images.close()


def test_the_truth_read_by_columns_from_aside_is_the_truth_of_the_whole_table(rigid_analysis: Any,
                                                                              rigid_trial: Path) -> None:
    """The scoring reads the contact truth's columns straight from the file it is set aside in
    (:meth:`Trial.stacked`), the table staying aside: the same arrays (values, dtypes, layout)
    as from the whole table read back, and the same score to the last bit."""
    from dataclasses import asdict

    from cobra_twin.estimation.contacts.score import score_estimate, truth_from_table, truth_from_trial

    trial = open_trial(rigid_trial)
    try:
        t0 = int(trial.table("joint_states")["t_ns"].iloc[0])
        whole = truth_from_table(trial.table("groundtruth_contacts"), 12, t0)
        trial.set_aside(("groundtruth_contacts",))
        by_columns = truth_from_trial(trial, 12)
        by_rows = truth_from_trial(trial, 12, forces="rows")  # the forces read a block of rows at a time
        states_only = truth_from_trial(trial, 12, forces="none")
        assert "/groundtruth/contacts" not in trial._tables  # still aside: nothing was taken back
        for name in ("t_s", "in_contact", "fn_n"):
            a, b = getattr(whole, name), getattr(by_columns, name)
            assert a.dtype == b.dtype and a.shape == b.shape and a.strides == b.strides, name
            assert np.array_equal(a, b), name
        assert np.array_equal(states_only.in_contact, whole.in_contact) and states_only.fn_n.shape[1] == 0
        est = rigid_analysis.contacts
        score_whole, score_cols = asdict(score_estimate(est, whole, t_from_s=1.0)), asdict(score_estimate(
            est, by_columns, t_from_s=1.0))
        assert repr(score_whole) == repr(score_cols)  # floats' repr round-trips: equal to the last bit
        assert repr(score_whole) == repr(asdict(score_estimate(est, by_rows, t_from_s=1.0)))
        assert np.array_equal(by_rows.forces_whole(), whole.fn_n)
    finally:
        if trial.images is not None:
            trial.images.close()


def test_the_analysis_reads_its_late_truth_straight_into_temporary_files(rigid_trial: Path) -> None:
    """``open_for_analysis`` sets the contact and head-pose truth aside as it reads the log (never
    whole in memory): the trial holds them aside, and read back they are the whole read's."""
    import pandas as pd

    from cobra_twin.pipeline import AnalysisConfig
    from cobra_twin.pipeline.analysis import open_for_analysis
    from cobra_twin.pipeline.truth_series import TRUTH_THE_ANALYSIS_SETS_ASIDE

    trial, whole = open_for_analysis(rigid_trial, AnalysisConfig()), open_trial(rigid_trial)
    try:
        topics = {trial.roles[r] for r in TRUTH_THE_ANALYSIS_SETS_ASIDE}
        assert set(trial._aside) == topics and not topics & set(trial._tables)
        for role in TRUTH_THE_ANALYSIS_SETS_ASIDE:
            pd.testing.assert_frame_equal(trial.table(role), whole.table(role), check_exact=True, obj=role)
    finally:
        for t in (trial, whole):
            if t.images is not None:
                t.images.close()


def test_past_their_stage_the_filter_states_and_the_fit_detail_are_let_go(rigid_analysis: Any) -> None:
    """What the analysis hands the writer of the estimate and the contacts: the filter's
    per-state arrays and the fit's world forces, gaps and misfit with no rows (their trailing
    shape kept), everything the results read whole."""
    from cobra_twin.pipeline.released import (
        CONTACT_FIT_LET_GO,
        FILTER_STATES_PAST_CONTACTS,
        FILTER_STATES_PAST_ESTIMATE,
    )

    est, contacts = rigid_analysis.estimate, rigid_analysis.contacts
    eskf, fit = est.eskf, contacts.forces
    assert eskf is not None and fit is not None
    trailing = {"p_m": (3,), "v_mps": (3,), "quat_xyzw": (4,), "ba_mps2": (3,), "bg_radps": (3,), "sigma": (15,)}
    for name in FILTER_STATES_PAST_ESTIMATE + FILTER_STATES_PAST_CONTACTS:
        assert getattr(eskf, name).shape == (0, *trailing[name]), name
    n, links = contacts.state.shape
    for name, shape in zip(CONTACT_FIT_LET_GO, ((0, links, 3), (0, links), (0,)), strict=True):
        assert getattr(fit, name).shape == shape, name
    assert len(eskf.t_s) == len(est.head) > 0 and len(eskf.updates) > 0
    assert est.diagnostics()["filter"]["n_states"] == len(est.head)
    assert fit.fn_n.shape == (n, links) and fit.t_s.shape == (n,)
    timeline = contacts.timeline()
    ids = [k.split("_")[-1] for k in contacts.link_names]
    assert [c for c in timeline.columns if c.startswith("fn_")] == [f"fn_{i}_n" for i in ids]
    assert np.array_equal(timeline.filter(like="fn_").to_numpy(), contacts.signal)


def test_the_replay_lets_go_of_the_commands_once_read(rigid_analysis: Any, rigid_trial: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """The replay stage, the commands' last reader in the analysis, lets them go before the twin runs."""
    import cobra_twin.replay.session as session
    from cobra_twin.errors import ReplayError
    from cobra_twin.pipeline.replay_stage import replay_stage

    seen: list[bool] = []

    def drive_case(case: Any, *args: Any, **kwargs: Any) -> Any:
        seen.append(len(case.track.t_ns) > 1)
        with pytest.raises(MissingRoleError):
            trial.table("joint_commands")
        raise ReplayError("stopped before the twin runs")

    monkeypatch.setattr(session, "drive_case", drive_case)
    trial = open_trial(rigid_trial)
    try:
        out = replay_stage(trial, rigid_analysis.run, rigid_analysis.locomotion.segmentation, None, last_reader=True)
    finally:
        if trial.images is not None:
            trial.images.close()
    assert seen == [True] and out.status == "failed" and "stopped" in out.reason


def test_the_reference_is_not_held_where_the_mocap_run_stands_for_it(rigid_analysis: Any) -> None:
    """The error series take the mocap run as their reference: the analysis hands on no other."""
    from cobra_twin.pipeline.series import report_series

    assert "mocap" in rigid_analysis.runs and rigid_analysis.evaluation is not None
    assert rigid_analysis.reference is None
    assert report_series(rigid_analysis)["estimate_error"]["reference"].iloc[0] == "mocap"


def test_the_contacts_run_with_the_locomotions_tables_set_aside(rigid_trial: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """The commands, motion capture and battery are on disk over the contacts stage, in memory
    again for the locomotion that reads them next."""
    import cobra_twin.pipeline.analysis as analysis

    seen: dict[str, set[str]] = {}
    infer, hardware = analysis.infer_contacts, analysis.hardware_run

    def contacts(trial: Any, *args: Any, **kwargs: Any) -> Any:
        seen["contacts"] = set(trial._aside)
        return infer(trial, *args, **kwargs)

    def run(trial: Any, *args: Any, **kwargs: Any) -> Any:
        out = hardware(trial, *args, **kwargs)
        seen["locomotion"] = set(trial._aside)
        return out

    monkeypatch.setattr(analysis, "infer_contacts", contacts)
    monkeypatch.setattr(analysis, "hardware_run", run)
    analysis.analyze_trial(rigid_trial, analysis.AnalysisConfig(replay_skip="not under test"))
    trial = open_trial(rigid_trial)
    topics = {trial.roles[r] for r in analysis.PAST_CONTACTS_ROLES if r in trial.roles}
    if trial.images is not None:
        trial.images.close()
    assert "/joint_commands" in topics and "/mocap/pose" in topics
    assert topics <= seen["contacts"] and not topics & seen["locomotion"]
