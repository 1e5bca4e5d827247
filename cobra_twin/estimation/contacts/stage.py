"""The contact stage as the pipeline and the ``contacts`` verb both run it: a Trial in, contacts out."""

from __future__ import annotations

import math
from itertools import chain
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.detect import (
    DETECTORS,
    ContactEstimate,
    ground_kind,
    make_detector,
    shipped_junction,
    shipped_play_fit,
)
from cobra_twin.estimation.contacts.dynamics import ChainModel, quat_xyzw_to_matrix
from cobra_twin.estimation.contacts.inputs import (
    IMU_RATE_COLUMNS,
    joint_columns,
    motion_from_estimate,
    motion_from_trial,
    only_columns,
)
from cobra_twin.estimation.contacts.residual import MotionInput
from cobra_twin.estimation.pipeline import EstimateResult
from cobra_twin.ingest import Trial
from cobra_twin.ingest.robot_description import robot_model
from cobra_twin.model.spec import CobraSpec
from cobra_twin.model.urdf_read import RobotModel, built_in

GROUNDS = ("auto", "rigid", "deformable", "none")
BODIES = ("auto", "built-in")


@dataclass(frozen=True)
class ContactConfig:
    """How contacts are inferred.

    ``ground``: ``auto`` (from the trial metadata's terrain), ``rigid``, ``deformable`` or
    ``none`` (force alone). ``backlash_deg``: servo play the encoders see; None takes the
    robot description's, else the detector's default (5 deg, half the paper's "up to 10 deg").
    ``body``: ``auto`` (the body model from the log's ``/robot_description`` where it has
    one, else the spec given) or ``built-in`` (always the spec given). ``play_fit``: the link
    angles behind the play refitted to the contact constraint, with its guard
    (``detect.shipped_play_fit``: only where a straight still start shows the ground one plane);
    False: the torque-sign model's angles alone. ``junction``: on rigid ground, on a round shell,
    a load at a joint given only to the lower of the two links meeting there
    (``detect.shipped_junction``, ``junction``); False: to either.
    """

    method: str = "observer"
    ground: str = "auto"
    backlash_deg: float | None = None
    body: str = "auto"
    play_fit: bool = True
    junction: bool = True

    def __post_init__(self) -> None:
        if self.method not in DETECTORS:
            raise ContactError(f"unknown contact method {self.method!r}; choose one of {', '.join(DETECTORS)}")
        if self.ground not in GROUNDS:
            raise ContactError(f"unknown ground {self.ground!r}; choose one of {', '.join(GROUNDS)}")
        if self.body not in BODIES:
            raise ContactError(f"unknown body model {self.body!r}; choose one of {', '.join(BODIES)}")
        if self.backlash_deg is not None and not 0 <= self.backlash_deg < 20:
            raise ContactError(f"backlash {self.backlash_deg} deg; give 0 .. 20 degrees")


def motion_of(trial: Trial, spec: CobraSpec, estimate: EstimateResult | None) -> MotionInput:
    """The detector's input: the head state from the estimator where it ran (one filter for the
    whole analysis), else from the IMU alone (:func:`motion_from_trial`).

    Raises
    ------
    ContactError
        The log lacks joint torques or the head IMU, or the IMU cannot be placed.
    """
    calib = trial.calibration
    eskf = estimate.eskf if estimate is not None else None
    if eskf is None or calib is None or calib.T_head_imu is None or "joint_states" not in trial.roles:
        return motion_from_trial(trial, spec.n_joints)
    # one table at a time, only the columns read: each whole table's copies die at once
    imu = only_columns(trial.samples("imu"), IMU_RATE_COLUMNS)
    joints = only_columns(trial.samples("joint_states"), ["t_ns", *chain(*joint_columns(spec.n_joints))])
    R = quat_xyzw_to_matrix(np.asarray(eskf.quat_xyzw, float))  # all samples at once
    t0_imu_ns = int(imu["t_ns"].iloc[0])
    return motion_from_estimate(joints, imu, eskf.t_s, R, eskf.v_mps, eskf.bg_radps, t0_imu_ns,
                                np.asarray(calib.T_head_imu, float), spec.n_joints)


def body_model(trial: Trial, config: ContactConfig, spec: CobraSpec) -> RobotModel:
    """The body model the detector uses: the log's robot description (``body`` auto, where
    the log has a readable one) or ``spec``, saying which."""
    if config.body == "built-in":
        return built_in("the built-in spec was asked for (body: built-in)", spec)
    return robot_model(trial, spec)


def detector_params(config: ContactConfig, trial: Trial, body: RobotModel) -> dict[str, Any]:
    """Keyword arguments of the residual detectors: backlash (config, else the description's,
    else the detector's default), the kind of ground, the play fit and the junction model as
    shipped (``config.play_fit``, ``config.junction``)."""
    params: dict[str, Any] = {}
    if config.method == "threshold":
        return params
    backlash = math.radians(config.backlash_deg) if config.backlash_deg is not None else body.backlash_rad
    if backlash is not None:
        params["backlash_rad"] = backlash if backlash > 0 else None
    params["ground"] = (ground_kind(trial.metadata) if config.ground == "auto"
                        else None if config.ground == "none" else config.ground)
    if config.play_fit:
        params.update(shipped_play_fit())
    if config.junction:
        params.update(shipped_junction(params["ground"]))
    return params


def infer_contacts(trial: Trial, config: ContactConfig, spec: CobraSpec, period_s: float | None = None,
                   estimate: EstimateResult | None = None) -> ContactEstimate:
    """Per-link contact states and events of one trial, fed the head estimator's state when given.

    The body model comes from the log's robot description where it has one (see
    :func:`body_model`); ``thresholds["body_model"]`` of the result says which was used.

    Raises
    ------
    ContactError
        The log lacks joint torques or the head IMU, or the IMU cannot be placed.
    """
    body = body_model(trial, config, spec)
    motion = motion_of(trial, body.spec, estimate)
    detector = make_detector(config.method, ChainModel.from_spec(body.spec), **detector_params(config, trial, body))
    est = detector.detect(motion, period_s)
    return replace(est, thresholds={**est.thresholds, "body_model": body.describe()})
