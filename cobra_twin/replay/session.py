"""One replay: a trial's hardware run and commands in, the twin's run and the gap out.

:class:`ReplayCase` is everything a replay needs from a trial, gathered once (and small
enough to send to a worker process, as calibration does); :func:`replay_case` drives the
twin (:func:`drive_case`, ``drive``), then :func:`measure_gap` aligns it (``align``) and measures
the gap (``gap``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import ReplayError
from cobra_twin.locomotion import Run, Segmentation, SegmentOptions, segment_gait
from cobra_twin.locomotion.run_table import run_header
from cobra_twin.model.servo import ServoModel
from cobra_twin.model.spec import COBRA, CobraSpec
from cobra_twin.replay.drive import CommandTrack, ReplayStart, TwinReplay, drive, twin_contacts
from cobra_twin.replay.gap import ReplayGap, cycle_gap_table, replay_gap
from cobra_twin.replay.profile import NOMINAL, TwinProfile

#: Extra twin time after the hardware run's last sample, s (the last cycle boundary is inside).
_TAIL_S = 0.05


@dataclass(frozen=True)
class ReplayCase:
    """A trial as replay sees it.

    Attributes
    ----------
    trial_id : the trial's name.
    terrain : what the trial's metadata names (``rigid``, ``sand``).
    hw : the hardware run (head pose from mocap or the estimate; encoder angles, torques).
    track : the logged commands.
    segmentation : the hardware run's gait segmentation (its commands): the cycles both sides use.
    hw_contacts : (N, L) contact states on the hardware run's samples (torque-residual
        inference), or None.
    """

    trial_id: str
    terrain: str
    hw: Run
    track: CommandTrack
    segmentation: Segmentation
    hw_contacts: NDArray[np.bool_] | None = None

    @classmethod
    def build(cls, trial_id: str, terrain: str, hw: Run, track: CommandTrack,
              segmentation: Segmentation | None = None, options: SegmentOptions | None = None,
              hw_contacts: NDArray[np.bool_] | None = None) -> ReplayCase:
        """A case; the segmentation from the hardware run's commands when not given.

        Raises
        ------
        ReplayError if the hardware run carries no commands to segment.
        """
        if segmentation is None:
            if hw.qcmd_rad is None:
                raise ReplayError(f"trial {trial_id}: the hardware run has no joint commands to cut cycles by")
            segmentation = segment_gait(hw.t_s, hw.qcmd_rad, options)
        return cls(trial_id, terrain, hw, track, segmentation, hw_contacts)


@dataclass(frozen=True)
class ReplayResult:
    """A replay: the hardware run it was held against (``hw``), the twin's side (``twin``), the
    per-cycle gap table and the trial's gap."""

    trial_id: str
    terrain: str
    profile: TwinProfile
    hw: Run
    twin: TwinReplay
    cycles: pd.DataFrame
    gap: ReplayGap

    def to_dict(self) -> dict[str, object]:
        """The ``replay`` section of a result folder's ``metrics.json``."""
        return {"trial_id": self.trial_id, "terrain": self.terrain,
                "profile": {"name": self.profile.name, "version": self.profile.version,
                            "servo": self.profile.servo},
                "segmentation_from": "hardware commands", "twin_run": run_header(self.twin.run),
                "gap": self.gap.to_dict()}


def replay_case(case: ReplayCase, profile: TwinProfile = NOMINAL, spec: CobraSpec = COBRA,
                servo: ServoModel | None = None, *, keep_sim: bool = True) -> ReplayResult:
    """Replay ``case`` in the twin set up by ``profile`` and measure the gap
    (:func:`drive_case`, then :func:`measure_gap`).

    ``keep_sim``: keep the twin's tables in the result (``result.twin.sim``); False records only
    the twin's run view and contact states (``drive``): the same gap, in less memory.

    Raises
    ------
    ReplayError, SimulationError, LocomotionError
        The commands do not cover the run, the twin failed, or a cycle cannot be measured.
    """
    return measure_gap(case, drive_case(case, profile, spec, keep_sim=keep_sim), profile, spec, servo)


def drive_case(case: ReplayCase, profile: TwinProfile = NOMINAL, spec: CobraSpec = COBRA, *,
               keep_sim: bool = True) -> TwinReplay:
    """The twin driven by ``case``'s commands from its hardware run's start, over its span
    (and :data:`_TAIL_S`), on its terrain (``keep_sim`` as :func:`replay_case`).

    Raises
    ------
    ReplayError, SimulationError
        The commands do not cover the run, or the twin failed.
    """
    return drive(case.track, ReplayStart.of_run(case.hw), case.hw.duration_s + _TAIL_S, case.terrain,
                 profile=profile, spec=spec, t0_ns=case.hw.t0_ns, name=f"twin:{case.trial_id}", keep_sim=keep_sim)


def measure_gap(case: ReplayCase, twin: TwinReplay, profile: TwinProfile = NOMINAL, spec: CobraSpec = COBRA,
                servo: ServoModel | None = None) -> ReplayResult:
    """The gap of a driven twin (``drive``, as :func:`replay_case` runs it) against ``case``'s hardware.

    Raises
    ------
    ReplayError, LocomotionError
        A cycle cannot be measured, or the runs do not overlap.
    """
    hw = case.hw
    sm = servo if servo is not None else ServoModel()
    contacts_twin = twin_contacts(twin)
    cycles = cycle_gap_table(hw, twin.run, case.segmentation, sm, case.hw_contacts, contacts_twin)
    gap = replay_gap(hw, twin.run, case.segmentation, cycles, hw_contacts=case.hw_contacts,
                     twin_contacts=contacts_twin, link_names=list(spec.link_names))
    return ReplayResult(case.trial_id, case.terrain, profile, hw, twin, cycles, gap)
