"""The contact stage as the pipeline and the ``contacts`` verb both run it: a Trial in, contacts out."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.detect import DETECTORS, ContactEstimate, ground_kind, make_detector
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.inputs import motion_from_trial
from cobra_twin.ingest import Trial
from cobra_twin.model.spec import CobraSpec

GROUNDS = ("auto", "rigid", "deformable", "none")


@dataclass(frozen=True)
class ContactConfig:
    """How contacts are inferred.

    ``ground``: ``auto`` (from the trial metadata's terrain), ``rigid``, ``deformable`` or
    ``none`` (force alone). ``backlash_deg``: servo play the encoders see; None keeps the
    detector's default (5 deg, half the paper's "up to 10 deg").
    """

    method: str = "observer"
    ground: str = "auto"
    backlash_deg: float | None = None

    def __post_init__(self) -> None:
        if self.method not in DETECTORS:
            raise ContactError(f"unknown contact method {self.method!r}; choose one of {', '.join(DETECTORS)}")
        if self.ground not in GROUNDS:
            raise ContactError(f"unknown ground {self.ground!r}; choose one of {', '.join(GROUNDS)}")
        if self.backlash_deg is not None and not 0 <= self.backlash_deg < 20:
            raise ContactError(f"backlash {self.backlash_deg} deg; give 0 .. 20 degrees")


def infer_contacts(trial: Trial, config: ContactConfig, spec: CobraSpec,
                   period_s: float | None = None) -> ContactEstimate:
    """Per-link contact states and events of one trial.

    Raises
    ------
    ContactError
        The log lacks joint torques or the head IMU, or the IMU cannot be placed.
    """
    motion = motion_from_trial(trial, spec.n_joints)
    params: dict[str, Any] = {}
    if config.method != "threshold":
        if config.backlash_deg is not None:
            params["backlash_rad"] = math.radians(config.backlash_deg) if config.backlash_deg > 0 else None
        params["ground"] = (ground_kind(trial.metadata) if config.ground == "auto"
                            else None if config.ground == "none" else config.ground)
    return make_detector(config.method, ChainModel.from_spec(spec), **params).detect(motion, period_s)
