"""Scoring locomotion figures against a simulated log's ground truth (evaluation code only).

This module, like ``estimation.evaluate`` and ``estimation.contacts.score``, reads
``/groundtruth/*`` (hence its name); no stage of the analysis imports it. It measures the
truth over the very cycles the analysis measured (the same boundaries from the same
commands), so that the difference is the platform's error, not a different window:

- advance per cycle: ``/groundtruth/com`` (the exact whole-body centre of mass);
- mechanical energy: ``/groundtruth/joint_states`` (true shaft rate and the torque the
  servo applies, ``sum_j |tau_j dq_j|``), over the same cycles and divided by the same
  mass as the measured cost of transport, so the comparison is of the energy alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import MissingRoleError
from cobra_twin.ingest import Trial
from cobra_twin.locomotion import Locomotion, Run
from cobra_twin.locomotion.energy import energy_between_j

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class LocomotionTruth:
    """The truth over the measured cycles: per cycle (K,) and the run's figures."""

    advance_m: F64
    mech_energy_j: F64 | None
    advance_per_cycle_m: float
    cot_mech_j_per_kg_m: float | None


def _truth_t_s(table_t_ns: NDArray[np.int64], run: Run) -> F64:
    out: F64 = (table_t_ns - run.t0_ns).astype(np.float64) * 1e-9
    return out


def com_truth(trial: Trial, run: Run, bounds_s: F64) -> F64 | None:
    """(K,) true horizontal advance of the centre of mass over the cycles ``bounds_s`` (K + 1,)."""
    try:
        com = trial.samples("groundtruth_com")
    except MissingRoleError:
        return None
    t = _truth_t_s(com["t_ns"].to_numpy(np.int64), run)
    xy = np.column_stack([np.interp(bounds_s, t, com[c].to_numpy(np.float64)) for c in ("x_m", "y_m")])
    adv: F64 = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    return adv


def mech_energy_truth(trial: Trial, run: Run, bounds_s: F64) -> F64 | None:
    """(K,) true mechanical joint energy per cycle, J (``sum_j |tau_j dq_j|``, integrated)."""
    try:
        js = trial.samples("groundtruth_joint_states")
    except MissingRoleError:
        return None
    n = run.n_joints
    dq = js[[f"dq_{k:02d}_radps" for k in range(1, n + 1)]].to_numpy(np.float64)
    tau = js[[f"tau_{k:02d}_nm" for k in range(1, n + 1)]].to_numpy(np.float64)
    t = _truth_t_s(js["t_ns"].to_numpy(np.int64), run)
    p = np.abs(tau * dq).sum(axis=1)
    return np.array([energy_between_j(t, p, bounds_s[k], bounds_s[k + 1]) for k in range(bounds_s.size - 1)])


def locomotion_truth(trial: Trial, run: Run, measured: Locomotion) -> LocomotionTruth | None:
    """The truth over ``measured``'s cycles; None when the log has no centre-of-mass truth."""
    b = measured.segmentation.cycle_bounds_s
    adv = com_truth(trial, run, b)
    if adv is None:
        return None
    e = mech_energy_truth(trial, run, b)
    cot = float(e.sum() / (run.mass_kg * adv.sum())) if e is not None else None
    return LocomotionTruth(adv, e, float(adv.mean()), cot)
