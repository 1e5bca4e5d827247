"""cobra_twin.replay: a field trial's own commands driven through the twin, twin and hardware laid
side by side cycle by cycle (the gap), and the twin calibrated to the hardware.

``drive`` (the twin on the log's commands and start), ``align`` (time, space, cycles),
``gap`` (per cycle and per trial), ``session`` (one replay), ``profile`` (named, versioned
twin parameters), ``calibrate`` (fit a profile to trials). Names load on first use (PEP 562):
the twin imports PyBullet, whose import prints a banner on stdout.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CommandTrack": "cobra_twin.replay.drive",
    "ReplayStart": "cobra_twin.replay.drive",
    "drive": "cobra_twin.replay.drive",
    "ReplayGap": "cobra_twin.replay.gap",
    "ReplayCase": "cobra_twin.replay.session",
    "ReplayResult": "cobra_twin.replay.session",
    "replay_case": "cobra_twin.replay.session",
    "TwinProfile": "cobra_twin.replay.profile",
    "TwinParams": "cobra_twin.replay.profile",
    "NOMINAL": "cobra_twin.replay.profile",
    "load_profile": "cobra_twin.replay.profile",
    "save_profile": "cobra_twin.replay.profile",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'cobra_twin.replay' has no attribute {name!r}")
