"""cobra_twin.viewer: a trial as a rerun recording, hardware (``/hw``) beside the twin (``/sim``).

Entry points: :func:`write_recording` (``trial.rrd`` from a saved result folder and its log),
:func:`save_recording` / :func:`stream_recording` (from :class:`RecordingInputs`, to a file
or a live viewer), :func:`inputs_from_folder`. Layout in :mod:`blueprint`, the links' poses
in :mod:`body`, what is logged where in :mod:`recording`.
"""

from __future__ import annotations

from cobra_twin.viewer.inputs import RecordingInputs, inputs_from_folder
from cobra_twin.viewer.recording import (
    RECORDING_NAME,
    TIMELINE,
    RecordingOptions,
    RecordingSummary,
    describe,
    save_recording,
    stream_recording,
    write_recording,
)

__all__ = ["RECORDING_NAME", "TIMELINE", "RecordingInputs", "RecordingOptions", "RecordingSummary", "describe",
           "inputs_from_folder", "save_recording", "stream_recording", "write_recording"]
