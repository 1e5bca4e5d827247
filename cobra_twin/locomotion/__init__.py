"""Locomotion: the run model shared by hardware and twin, gait segmentation, per-cycle advance,
energy and cost of transport, and sand against rigid ground.

Pure numpy on a :class:`Run`: it knows nothing of PyBullet or of logs, so the twin
(``sim``) and the field-log analysis (``pipeline``) are measured by the same code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import LocomotionError
from cobra_twin.locomotion.compare import TerrainComparison, TrialCycles, compare_terrains
from cobra_twin.locomotion.cycles import (
    CYCLE_COLUMNS,
    LocomotionSummary,
    cycle_table,
    head_advance_curve,
    summarize,
)
from cobra_twin.locomotion.run import Run, com_from_kinematics, interp_columns
from cobra_twin.locomotion.segment import Segmentation, SegmentOptions, segment_gait
from cobra_twin.model.servo import ServoModel


@dataclass(frozen=True)
class Locomotion:
    """What :func:`measure` found: the gait's timing, one row per steady cycle, the summary."""

    segmentation: Segmentation
    cycles: pd.DataFrame
    summary: LocomotionSummary


def measure(run: Run, options: SegmentOptions | None = None, servo: ServoModel | None = None,
            contacts: NDArray[np.bool_] | None = None) -> Locomotion:
    """Segment a run's gait from its commands and measure every whole steady cycle.

    Raises
    ------
    LocomotionError
        The run has no joint commands, or they hold no whole steady cycle.
    """
    if run.qcmd_rad is None:
        raise LocomotionError(f"run {run.name}: no joint commands; the gait cannot be segmented "
                              f"(give the steady window and frequency to measure it anyway)")
    seg = segment_gait(run.t_s, run.qcmd_rad, options)
    cycles = cycle_table(run, seg, servo, contacts)
    return Locomotion(seg, cycles, summarize(run, seg, cycles))


__all__ = ["CYCLE_COLUMNS", "Locomotion", "LocomotionError", "LocomotionSummary", "Run", "SegmentOptions",
           "Segmentation", "TerrainComparison", "TrialCycles", "com_from_kinematics", "compare_terrains",
           "cycle_table", "head_advance_curve", "interp_columns", "measure", "segment_gait", "summarize"]
