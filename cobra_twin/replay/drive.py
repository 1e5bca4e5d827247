"""The twin driven by a trial's own commands, from the trial's start, as a run on the log's clock.

- **Commands**: the log's ``/joint_commands`` (goal positions, ~100 Hz, jittered stamps)
  resampled to the twin's 1 kHz by linear interpolation between the logged goals
  (:class:`CommandGait`, a :class:`~cobra_twin.sim.gaits.Gait`); the servo emulation of the
  profile (the paper's PID, or the geared servo of a calibrated profile) runs in between.
  Before the first and after the last command the goals are held.
- **Start**: twin time 0 is the hardware run's first sample (``ReplayStart.t0_ns``); the
  robot starts in the trial's first encoder angles, lying on the ground at the head's first
  position and heading (from motion capture or the estimate, whichever the run carries).
- **Out**: the twin's run on the shared run model (``sim.run_view.run_of``), its stamps on
  the log's clock and its ``t0_ns`` the hardware run's, so both runs are cut into cycles by
  the same command-derived boundaries. With the geared servo the twin's encoder reads the
  servo's output shaft and its torque is the motor's (current through the servo model),
  as the robot's bus reports them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from cobra_twin.contract import NOMINAL_PACK_VOLTAGE_V
from cobra_twin.errors import MissingRoleError, ReplayError
from cobra_twin.ingest import Trial
from cobra_twin.locomotion import Run, interp_columns
from cobra_twin.model.servo import ServoModel
from cobra_twin.model.spec import COBRA, CobraSpec
from cobra_twin.replay.profile import NOMINAL, TwinProfile
from cobra_twin.sim.recording import SimRun
from cobra_twin.sim.run_view import record_view, run_of
from cobra_twin.sim.twin import SimConfig, Twin

F64 = NDArray[np.float64]


class CommandTrack(NamedTuple):
    """A trial's commanded joint goals: ``t_ns`` (N,) int64 on the log's clock, ``qcmd_rad`` (N, J)."""

    t_ns: NDArray[np.int64]
    qcmd_rad: F64

    @classmethod
    def from_trial(cls, trial: Trial, n_joints: int = COBRA.n_joints) -> CommandTrack:
        """The ``joint_commands`` role of a log, time ordered, duplicates dropped.

        Raises
        ------
        ReplayError
            The log has no joint commands, or they lack a joint or hold fewer than 2 samples.
        """
        try:
            df = trial.samples("joint_commands")
        except MissingRoleError as err:
            raise ReplayError(f"{trial.source}: no /joint_commands to replay ({err}); a replay drives the twin "
                              f"with the trial's own goals") from err
        return cls.from_table(df, n_joints, str(trial.source))

    @classmethod
    def from_table(cls, df: pd.DataFrame, n_joints: int, where: str = "commands") -> CommandTrack:
        names = [f"qcmd_{k:02d}_rad" for k in range(1, n_joints + 1)]
        missing = [c for c in names if c not in df.columns]
        if missing or len(df) < 2:
            raise ReplayError(f"{where}: joint commands lack {missing[:3]} or hold {len(df)} samples; "
                              f"need all {n_joints} joints and at least 2 samples")
        q = df[names].to_numpy(np.float64)
        ok = np.isfinite(q).all(axis=1)
        return cls(df["t_ns"].to_numpy(np.int64)[ok], q[ok])


@dataclass(frozen=True)
class CommandGait:
    """The commands of a track as a gait: ``targets(t)`` are the goals at ``t0_ns + t`` (linear)."""

    track: CommandTrack
    t0_ns: int
    name: str = "replay"
    freq_hz: float = 0.0
    latched: bool = False

    def targets(self, t_s: ArrayLike) -> F64:
        t = np.atleast_1d(np.asarray(t_s, np.float64))
        rel = (self.track.t_ns - self.t0_ns).astype(np.float64) * 1e-9
        return interp_columns(t, rel, self.track.qcmd_rad)


class ReplayStart(NamedTuple):
    """Where and when the replay starts: ``t0_ns`` (the hardware run's first sample), the
    joint angles there (J,) rad, the head's horizontal position (x, y) m and heading rad."""

    t0_ns: int
    q0_rad: F64
    head_xy_m: tuple[float, float]
    heading_rad: float

    @classmethod
    def of_run(cls, run: Run) -> ReplayStart:
        """The first sample of a (hardware) run."""
        x_axis = Rotation.from_quat(run.head_quat_xyzw[0]).apply([1.0, 0.0, 0.0])
        return cls(int(run.t_ns[0]), np.asarray(run.q_rad[0], np.float64),
                   (float(run.head_p_m[0, 0]), float(run.head_p_m[0, 1])), math.atan2(x_axis[1], x_axis[0]))


class TwinReplay(NamedTuple):
    """A replay's twin side: the raw twin run (None when not kept: ``drive(keep_sim=False)``,
    :meth:`view_only`), its run-model view (``run``), which is what every measure of the gap
    reads, and the twin's (N, L) contact states on the view's samples (None: taken from ``sim``)."""

    sim: SimRun | None
    run: Run
    contacts: NDArray[np.bool_] | None = None

    def view_only(self) -> TwinReplay:
        """The run view alone, without the raw twin run (its 200 Hz link, joint and contact tables:
        some 0.26 MB per simulated second) or the contact states, for results kept past the gap's
        measurement."""
        return TwinReplay(None, self.run)


def _encoder_view(run: Run, dt_s: float, servo: object, servo_model: ServoModel) -> Run:
    """With a geared servo: the shaft angle and the motor's torque, where the bus reads them."""
    log_fn = getattr(servo, "log", None)
    if log_fn is None:
        return run
    log = log_fn()
    k = np.clip(np.rint((run.t_ns - run.t_ns[0]).astype(np.float64) * 1e-9 / dt_s).astype(int), 0,
                log.shaft_rad.shape[0] - 1)
    dq = np.asarray(log.shaft_radps[k], np.float64)
    tau = np.asarray(log.motor_torque_nm[k], np.float64) - servo_model.friction_nm(dq)
    v = run.v_pack_v if run.v_pack_v is not None else np.full(len(run.t_ns), NOMINAL_PACK_VOLTAGE_V)
    return replace(run, q_rad=np.asarray(log.shaft_rad[k], np.float64), dq_radps=dq, tau_nm=tau,
                   i_a=servo_model.current_from_torque(tau, dq, v[:, None]))


def drive(track: CommandTrack, start: ReplayStart, duration_s: float, terrain: str, *,
          profile: TwinProfile = NOMINAL, spec: CobraSpec = COBRA, t0_ns: int | None = None,
          rate_hz: float = 100.0, name: str = "twin", keep_sim: bool = True) -> TwinReplay:
    """Drive the twin with ``track`` from ``start`` for ``duration_s`` on ``terrain``.

    Parameters
    ----------
    track : the trial's commands.
    start : the trial's first sample (time, joint angles, head position and heading).
    duration_s : how long to run, s (the hardware run's span).
    terrain : the terrain the trial's metadata names (``rigid``, ``sand``, ...).
    profile : the twin's ground and servo parameters.
    t0_ns : the origin of the twin run's ``t_s`` (the hardware run's ``t0_ns``); ``start.t0_ns``
        when None.
    rate_hz : sample rate of the twin's run view (the log's joint rate).
    keep_sim : keep the twin's tables (``TwinReplay.sim``); False records the run view and the
        contact states only, as the twin runs (``sim.run_view.record_view``: the same values,
        without the tables' 0.26 MB per simulated second).

    Raises
    ------
    ReplayError
        No command inside the replayed span; SimulationError / ConfigError from the twin.
    """
    rel = (track.t_ns - start.t0_ns).astype(np.float64) * 1e-9
    if not (rel[-1] > 0 and rel[0] < duration_s):
        raise ReplayError(f"the commands span [{rel[0]:.2f}, {rel[-1]:.2f}] s from the run's start, "
                          f"outside the replayed [0, {duration_s:.2f}] s")
    # the speed set-up fixes the step and the table rate (paper: 1 ms, 200 Hz; fast: 2 ms, 100 Hz)
    cfg = SimConfig.profile(profile.speed, start_xy_m=start.head_xy_m, start_heading_rad=start.heading_rad,
                            initial_q_rad=tuple(float(x) for x in start.q0_rad))
    servo = profile.servo_emulator(spec)
    servo_model = ServoModel()
    twin = Twin(spec, profile.terrain(terrain), cfg, servo=servo, servo_model=servo_model)
    gait = CommandGait(track, start.t0_ns)
    sim, contacts = None, None
    if keep_sim:
        sim = twin.run(gait, duration_s)
        run = run_of(sim, rate_hz=rate_hz, t0_ns=start.t0_ns, servo=servo_model, name=name)
    else:
        run, contacts = record_view(twin, gait, duration_s, rate_hz=rate_hz, t0_ns=start.t0_ns, servo=servo_model,
                                    name=name)
    run = _encoder_view(run, cfg.dt_s, servo, servo_model)
    if t0_ns is not None:
        run = replace(run, t0_ns=int(t0_ns))
    return TwinReplay(sim, run, contacts)


def twin_contacts(replay: TwinReplay) -> NDArray[np.bool_]:
    """(N, L) the twin's contact truth on its run view's samples.

    Raises
    ------
    ReplayError
        The replay holds neither its contact states nor its raw run.
    """
    sim, run = replay.sim, replay.run
    if replay.contacts is not None:
        return replay.contacts
    if sim is None:
        raise ReplayError("the twin's contacts need its raw run, which this replay no longer holds")
    cols = [c for c in sim.contacts.columns if c.startswith("contact_")]
    t_rel = (run.t_ns - run.t_ns[0]).astype(np.float64) * 1e-9
    idx = np.clip(np.searchsorted(sim.t_s, t_rel - 1e-9), 0, sim.t_s.size - 1)
    out: NDArray[np.bool_] = sim.contacts[cols].to_numpy(bool)[idx]
    return out
