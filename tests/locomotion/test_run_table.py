"""A run written as a table and read back is the same run (the saved-results contract)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cobra_twin.errors import LocomotionError
from cobra_twin.locomotion.run_table import run_from_table, run_header, run_table
from cobra_twin.pipeline import write_analysis


def test_every_signal_survives_the_table(rigid_analysis):  # type: ignore[no-untyped-def]
    for run in rigid_analysis.runs.values():
        back = run_from_table(run_table(run), run_header(run))
        for attr in ("t_ns", "q_rad", "dq_radps", "qcmd_rad", "tau_nm", "i_a", "v_pack_v", "head_p_m",
                     "head_quat_xyzw", "com_m", "link_p_m"):
            a, b = getattr(run, attr), getattr(back, attr)
            assert (a is None) == (b is None), attr
            if a is not None:
                np.testing.assert_array_equal(a, b, err_msg=attr)
        assert (back.name, back.t0_ns, back.pose_source, back.mass_kg) == (run.name, run.t0_ns, run.pose_source,
                                                                           run.mass_kg)


def test_the_result_folder_holds_each_head_source_run(rigid_analysis, tmp_path: Path):  # type: ignore[no-untyped-def]
    out = write_analysis(rigid_analysis, tmp_path / "r")
    header = json.loads((out / "metrics.json").read_text())["runs"]
    assert set(header) == set(rigid_analysis.runs) | {"twin"}  # the analysis replayed the trial
    for source, run in rigid_analysis.runs.items():
        back = run_from_table(pd.read_parquet(out / f"run_{source}.parquet"), header[source])
        np.testing.assert_allclose(back.com_m, run.com_m)


def test_a_table_missing_a_required_block_is_refused(rigid_analysis):  # type: ignore[no-untyped-def]
    run = next(iter(rigid_analysis.runs.values()))
    df = run_table(run).drop(columns=["com_y_m"])
    with pytest.raises(LocomotionError, match="centre of mass"):
        run_from_table(df, run_header(run))
    with pytest.raises(LocomotionError, match="header"):
        run_from_table(run_table(run), {"name": "x"})


def test_a_run_written_in_small_row_blocks_reads_back_as_written_whole(rigid_analysis, tmp_path: Path):  # type: ignore[no-untyped-def]
    """``run_<source>.parquet`` written a few rows at a time (row groups of 7, the last one short)
    is, read back, the table written whole, value for value."""
    import pyarrow.parquet as pq

    from cobra_twin.locomotion.run_table import run_table_blocks
    from cobra_twin.pipeline.results import ResultWriter

    run = rigid_analysis.runs[rigid_analysis.pose_source]
    assert len(run.t_ns) % 7 != 0
    blocks = list(run_table_blocks(run, 7))
    assert len(blocks) == -(-len(run.t_ns) // 7)
    with ResultWriter(tmp_path / "r", verb="analyze", trial_id="t", source="s", t0_ns=int(run.t0_ns)) as w:
        whole = w.table("run_mocap", run_table(run))
        blocked = w.table_blocks("run_estimate", iter(blocks))
        assert pq.ParquetFile(blocked).metadata.num_row_groups == len(blocks)
        pd.testing.assert_frame_equal(pd.read_parquet(blocked), pd.read_parquet(whole), check_exact=True)
    with pytest.raises(LocomotionError, match="at least 1"):
        next(run_table_blocks(run, 0))
