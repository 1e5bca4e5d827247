"""Power drawn by the joints: the one definition both hardware and twin are measured by.

- Mechanical: ``sum_j |tau_j dq_j|``, the absolute joint power (braking costs as much as
  driving, as for servos that cannot store energy), in the gait band: torque and joint
  angle low-passed (zero-phase, 2nd-order Butterworth at ``GAIT_HARMONICS`` times the gait
  frequency, the wave and its first harmonics) and the rate taken as the derivative of the
  smoothed angle. Why: the servo bus samples the current and the rate register at the servo
  loop's own phase, right where each 100 Hz goal step jerks the shaft, so the raw rate
  register reads the shaft's jerks, not its motion: on the hardware stand-in (gait1, rigid)
  raw |tau dq| from the bus came out 30 % above the true link-side power (joint torque x
  link rate, 1 kHz) at 0.2 Hz; in the gait band -2 % at 0.2 Hz and +6 % at 0.4 Hz (the
  rest is the encoder on the servo shaft, not the link, and the current's friction model).
- Electrical: per joint ``max((R i + ke dq) i, 0)`` from the servo current (winding loss plus
  back-EMF work, no regeneration credited; the Dynamixel driver reports none), plus each
  servo's standby draw at the pack voltage (``cobra_twin.model.servo``).

On hardware ``i`` is the logged present current and ``tau`` comes from it through the servo
model; in the twin ``tau`` is the applied torque and ``i`` the current the servo model needs
for it, so both sides pass through the same servo model once.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.signal import butter, filtfilt

from cobra_twin.contract import NOMINAL_PACK_VOLTAGE_V
from cobra_twin.errors import LocomotionError
from cobra_twin.locomotion.run import Run
from cobra_twin.model.servo import ServoModel

F64 = NDArray[np.float64]


#: The gait band's upper edge, in multiples of the gait frequency (see the module docstring).
GAIT_HARMONICS = 10.0
#: The band's edge where the gait frequency is unknown, Hz.
DEFAULT_BAND_HZ = 5.0
#: Samples per block of the per-sample powers (:func:`mechanical_power_w`,
#: :func:`electrical_power_w`): a sample's sum over the joints depends on its own row alone, so
#: any block gives the same powers, bit for bit, with one block's (rows, J) temporaries alive
#: instead of the run's (2.6 MB each over a 300 s run of 11 joints at 100 Hz, four or five at once).
POWER_BLOCK_ROWS = 4096
#: Joints band-filtered and differentiated together (:func:`gait_band`): the filter's and the
#: derivative's (N + pad, k) temporaries are those of k joints, not of all. Measured on a 300 s
#: run of 11 joints, ``cycle_table``'s peak above its start: 14.7 MB with all joints at once,
#: 9.8 MB at k = 3, 8.0 MB at k = 1, which costs some 2 ms more per call in the filter's set-up.
JOINTS_PER_PASS = 3


def gait_band(run: Run, cutoff_hz: float = DEFAULT_BAND_HZ) -> tuple[F64, F64]:
    """Joint torque (N m) and rate (rad/s), (N, J), in the gait band (see the module docstring).

    Runs sampled too slowly for the cutoff, or too short to filter, are returned as they are
    (rate from the angle's derivative).

    Raises
    ------
    LocomotionError if the run carries no joint torques.
    """
    if run.tau_nm is None:
        raise LocomotionError(f"run {run.name}: no joint torques; cannot compute mechanical power")
    t = run.t_s
    fs = 1.0 / float(np.median(np.diff(t)))
    tau, q = run.tau_nm, run.q_rad
    if cutoff_hz < 0.5 * fs and len(t) > 15:
        b, a = butter(2, cutoff_hz / (0.5 * fs))
        return _band_by_joint(b, a, tau, q, t)
    dq: F64 = np.gradient(q, t, axis=0)
    return np.asarray(tau, np.float64), dq


def _band_by_joint(b: F64, a: F64, tau: F64, q: F64, t: F64) -> tuple[F64, F64]:
    """``filtfilt(b, a, tau, axis=0)`` and ``np.gradient(filtfilt(b, a, q, axis=0), t, axis=0)``
    ((N, J) each), :data:`JOINTS_PER_PASS` joints at a time into the two results: each column
    is filtered and differentiated on its own either way (the same values, bit for bit), and the
    filter's padded copies and passes and the derivative's weighted terms (several (N, J) arrays
    at once for the whole) are those of a few columns; the filtered angles are never held whole."""
    tau_band, dq = np.empty(tau.shape, np.float64), np.empty(q.shape, np.float64)
    for j in range(0, q.shape[1], JOINTS_PER_PASS):
        cols = slice(j, j + JOINTS_PER_PASS)
        tau_band[:, cols] = filtfilt(b, a, tau[:, cols], axis=0)
        dq[:, cols] = np.gradient(filtfilt(b, a, q[:, cols], axis=0), t, axis=0)
    return tau_band, dq


def _row_sums(n: int, per_joint: Callable[[slice], F64]) -> F64:
    """(n,) the row sums of ``per_joint(rows)`` ((rows, J)), :data:`POWER_BLOCK_ROWS` rows at a time."""
    block = POWER_BLOCK_ROWS
    out = np.empty(n, np.float64)
    for a in range(0, n, block):
        rows = slice(a, min(a + block, n))
        out[rows] = per_joint(rows).sum(axis=1)
    return out


def mechanical_power_w(run: Run, cutoff_hz: float = DEFAULT_BAND_HZ) -> F64:
    """(N,) absolute joint power summed over joints, W, in the gait band.

    Raises
    ------
    LocomotionError if the run carries no joint torques.
    """
    tau, dq = gait_band(run, cutoff_hz)
    return _row_sums(len(tau), lambda r: np.abs(tau[r] * dq[r]))


def electrical_power_w(run: Run, servo: ServoModel) -> tuple[F64, bool]:
    """(N,) electrical input of all servos, W, and whether the pack voltage was logged.

    Without ``v_pack_v`` the standby draw is taken at the nominal pack voltage (the caller
    notes it).

    Raises
    ------
    LocomotionError if the run carries no servo currents.
    """
    if run.i_a is None:
        raise LocomotionError(f"run {run.name}: no servo currents; cannot compute electrical power")
    logged = run.v_pack_v is not None
    v = run.v_pack_v if run.v_pack_v is not None else np.full(len(run.t_ns), NOMINAL_PACK_VOLTAGE_V)
    i_a, dq = run.i_a, run.dq_radps

    def per_joint(r: slice) -> F64:
        winding = np.maximum(servo.applied_voltage_v(i_a[r], dq[r]) * i_a[r], 0.0)
        out: F64 = winding + servo.standby_power_w(v[r, None])
        return out

    return _row_sums(len(i_a), per_joint), logged


def energy_between_j(t_s: F64, p_w: F64, t_from_s: float, t_to_s: float) -> float:
    """Energy (J): the trapezoidal integral of ``p_w`` over ``[t_from_s, t_to_s]``.

    The ends are interpolated, so a cycle boundary between samples is honoured.
    """
    inside = (t_s > t_from_s) & (t_s < t_to_s)
    t = np.concatenate([[t_from_s], t_s[inside], [t_to_s]])
    p = np.concatenate([[np.interp(t_from_s, t_s, p_w)], p_w[inside], [np.interp(t_to_s, t_s, p_w)]])
    return float(np.trapezoid(p, t))
