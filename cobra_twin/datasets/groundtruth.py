"""Ground truth of a synthetic trial, from the hardware run: what ``/groundtruth/*`` carries.

For scoring only (field-log contract: no estimator, detector or replay may read it). All at
the simulator's record rate (1 kHz for a trial: ``TrialConfig.dt_s``), stamps int64 ns on
the trial clock, world frame z up:

- ``/groundtruth/head_pose`` (PoseStamped): the head link's centre and orientation;
- ``/groundtruth/contacts`` (LinkContacts): per-link contact flag and normal force, N;
- ``/groundtruth/com`` (PointStamped, frame ``world``): the whole-body centre of mass, m,
  the mass-weighted mean of the link centres (each link's own centre of mass) with the
  stand-in's actual, perturbed module masses (``run.spec.module_masses_kg``);
- ``/groundtruth/joint_states`` (JointState, ``joint_01`` .. ``joint_11``): the joints as the
  body feels them: position = true link angle, rad (behind the servo play and the housing
  spring, where the encoder on the servo shaft cannot see), velocity = true link rate,
  rad/s, effort = the torque the link receives from its servo, N m
  (``ServoLog.joint_torque_nm``: the motor's torque less gear friction and the shaft's own
  acceleration). The mechanical power truth is ``sum_j |effort_j * velocity_j|``, W, the
  power the servos put into the body (no regeneration), as the twin's ``p_mech_abs_w``; its
  time integral is the mechanical energy truth. Written at the sim rate: the goals reach
  the servos in 100 Hz steps and the torque carries that ripple.

:func:`heading_change_per_cycle_deg` measures how much a run turns per gait cycle, from the
link truth; the yaw-bias figures of ``TrialConfig.yaw_bias_deg`` come from it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from cobra_twin.datasets.hardware import ServoLog
from cobra_twin.datasets.recording import ContactStream, GroundTruth, JointTruthStream, PointStream, PoseStream
from cobra_twin.datasets.sensors import to_ns
from cobra_twin.errors import DatasetError
from cobra_twin.sim.recording import SimRun


def link_centres_m(run: SimRun) -> NDArray[np.float64]:
    """(N, L, 3) link centres (each link's centre of mass), world frame, m, at ``run.t_s``."""
    ids = [n.split("_")[1] for n in run.spec.link_names]
    links = run.links
    return np.stack([links[[f"{a}_{n}_m" for a in "xyz"]].to_numpy(np.float64) for n in ids], axis=1)


def com_m(run: SimRun) -> NDArray[np.float64]:
    """(N, 3) whole-body centre of mass, world frame, m: link centres weighted by the run's
    module masses (the stand-in's perturbed masses for a hardware run)."""
    m = np.asarray(run.spec.module_masses_kg, dtype=np.float64)
    pos = link_centres_m(run)
    if pos.shape[1] != m.size:
        raise DatasetError(f"run has {pos.shape[1]} link centres for {m.size} module masses")
    out: NDArray[np.float64] = np.einsum("nlk,l->nk", pos, m / m.sum())
    return out


def groundtruth_of(run: SimRun, log: ServoLog, start_ns: int, dt_s: float) -> GroundTruth:
    """Every ``/groundtruth/*`` stream of a hardware run (see the module doc).

    Parameters
    ----------
    run : the stand-in's twin run, recorded at every physics step or a divisor of it.
    log : the perturbed servos' per-step record of the same run.
    start_ns : trial clock origin, ns since the Unix epoch.
    dt_s : physics step, s (``log`` has one row per step).

    Raises
    ------
    DatasetError
        If the run's records do not fall on the servo log's steps.
    """
    h, c = run.head, run.contacts
    t_s = h["t_s"].to_numpy(np.float64)
    t_ns = to_ns(start_ns, t_s)
    q = h[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    pose = PoseStream(t_ns, h[["x_m", "y_m", "z_m"]].to_numpy(np.float64), q)
    ids = [n.split("_")[1] for n in run.spec.link_names]
    contacts = ContactStream(t_ns, c[[f"contact_{n}" for n in ids]].to_numpy(bool),
                             np.maximum(c[[f"fn_{n}_n" for n in ids]].to_numpy(np.float64), 0.0))
    k = np.rint(t_s / dt_s).astype(np.int64)
    if np.any(np.abs(k * dt_s - t_s) > 1e-6 * dt_s + 1e-12) or k[-1] >= log.shaft_rad.shape[0]:
        raise DatasetError(f"run records (at {t_s[:3]} s ...) are not on the servo log's {dt_s} s steps")
    jn = [n.split("_")[1] for n in run.spec.joint_names]
    q_link = run.joints[[f"q_{n}_rad" for n in jn]].to_numpy(np.float64)
    dq_link = run.joints[[f"dq_{n}_radps" for n in jn]].to_numpy(np.float64)
    joints = JointTruthStream(t_ns, q_link, dq_link, log.joint_torque_nm[k], names=tuple(run.spec.joint_names))
    return GroundTruth(pose, contacts, PointStream(t_ns, com_m(run)), joints)


def heading_change_per_cycle_deg(run: SimRun, period_s: float, start_s: float) -> NDArray[np.float64]:
    """Signed turn of the whole body over each whole gait cycle from ``start_s``, deg.

    For cycle k the link centres at ``start_s + k T`` and ``start_s + (k + 1) T`` (the same
    gait phase, so the same body shape) are aligned in the ground plane by the least-squares
    rotation (2-D Kabsch about their centroids, each link weighted by its mass); its angle
    is the cycle's heading change, positive counter-clockwise seen from above (world +z).
    Independent of the gait's travel direction and of which link one watches.

    Returns
    -------
    (K,) float64, one value per whole cycle inside the run.

    Raises
    ------
    DatasetError
        If ``period_s`` is not positive or no whole cycle fits after ``start_s``.
    """
    if not period_s > 0:
        raise DatasetError(f"gait period {period_s} s must be > 0")
    t = np.asarray(run.t_s, dtype=np.float64)
    n_cycles = int(math.floor((t[-1] - start_s) / period_s + 1e-9))
    if start_s < t[0] or n_cycles < 1:
        raise DatasetError(f"no whole {period_s:g} s cycle between {start_s:g} s and the run's end {t[-1]:g} s")
    xy = link_centres_m(run)[:, :, :2]
    w = np.asarray(run.spec.module_masses_kg, dtype=np.float64)
    marks = np.clip(np.searchsorted(t, start_s + period_s * np.arange(n_cycles + 1) - 1e-9), 0, t.size - 1)
    out = np.empty(n_cycles)
    for i in range(n_cycles):
        a, b = xy[marks[i]], xy[marks[i + 1]]
        a = a - np.average(a, axis=0, weights=w)
        b = b - np.average(b, axis=0, weights=w)
        cross = np.sum(w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
        dot = np.sum(w * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
        out[i] = math.degrees(math.atan2(cross, dot))
    return out
