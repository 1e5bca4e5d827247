"""Run metrics: speed, advance per cycle, power, cost of transport, torques, contacts.

``summarize(run)`` reduces one twin run (a ``SimRun``, or any value with the same
tables) to a frozen :class:`RunMetrics`. Every figure is taken over the same
**steady-state window**: it starts after the gait's start-up ramp plus one full gait
period (``settle_s``, so the transient of leaving the straight pose is out) and spans the
largest whole number of gait cycles that fits before the run ends, so that the gait's own
oscillation of the body cancels out of displacements and means. For a posture (hex-ring,
``freq_hz == 0``) the window runs from ``settle_s`` to the end and a "cycle" is one full
roll of the ring (:func:`roll_cycles`); the twin starts a latched ring already folded, so
its window starts at the release (t = 0).

Definitions (all over the window):

- ``speed_mps``: net 3-D displacement of the robot's centre of mass (mass-weighted mean of
  the link frame origins) divided by the window's duration.
- ``displacement_per_cycle_m``: that displacement divided by the number of cycles.
- ``mean_mech_power_w``: time mean of sum_j |tau_j dq_j|, the absolute joint power, i.e.
  negative work (braking) costs as much as positive work, as for servos that cannot
  store energy. ``mean_mech_power_pos_w`` is the alternative that counts positive work
  only, sum_j max(tau_j dq_j, 0).
- ``mean_elec_power_w``: time mean of the electrical input power summed over joints, from
  the servo model (``cobra_twin.model.servo``): the current that makes the simulated
  torque, i = (tau + friction) / kt, and P = R i^2 + ke dq i per joint (copper loss,
  friction and mechanical work); a joint feeding power back counts as zero (no
  regeneration credited). The current is not clipped to the servo's torque-speed
  envelope: the twin's PID saturates at the flat 10 N m only and may ask for torque the
  bus cannot give at speed; ``over_envelope_frac`` is the fraction of joint-samples where
  it does (the twin's ``p_elec_w`` column clips the current there and reads lower).
  Plus the servos' standby (electronics) power, ``ServoModel.standby_power_w`` summed over
  the joints, also reported alone as ``standby_power_w``: the pack pays it while walking.
- ``cot_mech_j_per_kg_m = P_mech / (m v)`` and ``cot_elec_j_per_kg_m = P_elec / (m v)``,
  J/kg/m as the paper writes its cost of transport (not the dimensionless P/(m g v)).
- ``peak_tau_nm``: max |tau| over joints; ``rms_tau_nm``: the largest per-joint RMS torque,
  to hold against the continuous rating.
- ``duty_factor``: fraction of link-samples in contact (the run's contact truth).
- ``peak_normal_force_n``: largest normal force on one link; ``peak_total_normal_force_n``:
  largest sum over links.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import SimulationError
from cobra_twin.model.spec import COBRA, CobraSpec

G_MPS2 = 9.81


@dataclass(frozen=True)
class RunMetrics:
    """Figures of one run over its steady-state window (see module docstring)."""

    speed_mps: float
    displacement_per_cycle_m: float
    cycles: float
    window_start_s: float
    window_end_s: float
    mean_mech_power_w: float
    mean_mech_power_pos_w: float
    mean_elec_power_w: float
    standby_power_w: float
    cot_mech_j_per_kg_m: float
    cot_elec_j_per_kg_m: float
    peak_tau_nm: float
    rms_tau_nm: float
    tau_peak_limit_nm: float
    tau_continuous_limit_nm: float
    duty_factor: float
    peak_normal_force_n: float
    peak_total_normal_force_n: float
    mass_kg: float
    over_envelope_frac: float

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.__dict__.items()}


# ----------------------------------------------------------------------------- helpers


def _columns(df: pd.DataFrame, pattern: str) -> list[str]:
    rx = re.compile(pattern)
    cols = sorted(c for c in df.columns if rx.fullmatch(str(c)))
    return cols


def _matrix(df: pd.DataFrame, pattern: str, what: str) -> NDArray[np.float64]:
    cols = _columns(df, pattern)
    if not cols:
        raise SimulationError(
            f"run table has no {what} columns (looked for {pattern!r} among "
            f"{list(df.columns)[:8]}...)"
        )
    return df[cols].to_numpy(dtype=np.float64)


def _gait_info(run: Any) -> tuple[float, float]:
    """(freq_hz, end of the start-up ramp in s: still start + ramp) of the run's gait; (0, 0)
    when the run does not say."""
    gait = getattr(run, "gait", None)
    freq = float(getattr(gait, "freq_hz", getattr(run, "freq_hz", 0.0)) or 0.0)
    ramp = float(getattr(gait, "ramp_s", getattr(run, "ramp_s", 0.0)) or 0.0)
    still = float(getattr(gait, "still_s", 0.0) or 0.0)  # the ramp starts after the still start
    return freq, still + ramp


def com_positions(run: Any, spec: CobraSpec = COBRA) -> NDArray[np.float64]:
    """(N, 3) mass-weighted mean of the link frame origins, world frame, m.

    Falls back to the head position when the run has no ``links`` table.
    """
    links = getattr(run, "links", None)
    if links is None or not _columns(links, r"x_\d\d_m"):
        head = run.head
        result: NDArray[np.float64] = head[["x_m", "y_m", "z_m"]].to_numpy(dtype=np.float64)
        return result
    xs = _matrix(links, r"x_\d\d_m", "link x")
    ys = _matrix(links, r"y_\d\d_m", "link y")
    zs = _matrix(links, r"z_\d\d_m", "link z")
    m = np.asarray(spec.module_masses_kg, dtype=np.float64)
    if m.size != xs.shape[1]:
        m = np.ones(xs.shape[1])
    w = m / m.sum()
    return np.stack([xs @ w, ys @ w, zs @ w], axis=1)


def steady_window(
    t_s: NDArray[np.float64], freq_hz: float, settle_s: float
) -> tuple[int, int, float]:
    """Indices [i0, i1] of the steady-state window and the number of whole cycles in it.

    For ``freq_hz > 0`` the window starts at the first sample at or after ``settle_s`` and
    ends at the sample nearest ``start + n / freq_hz`` for the largest whole ``n`` that fits.
    For ``freq_hz == 0`` it runs to the last sample and the cycle count is returned as 0.
    """
    if t_s.size < 2:
        raise SimulationError("run has fewer than 2 samples; run it for longer")
    i0 = int(np.searchsorted(t_s, settle_s - 1e-9))
    if i0 >= t_s.size - 1:
        raise SimulationError(
            f"run ends at {t_s[-1]:.2f} s, before the steady state starts at {settle_s:.2f} s "
            f"(ramp + one gait period); run it for longer"
        )
    if freq_hz <= 0.0:
        return i0, t_s.size - 1, 0.0
    period = 1.0 / freq_hz
    n = math.floor((t_s[-1] - t_s[i0]) / period + 1e-6)
    if n < 1:
        raise SimulationError(
            f"steady window from {t_s[i0]:.2f} s to {t_s[-1]:.2f} s holds no whole gait cycle "
            f"of {period:.2f} s; run for at least {settle_s + period:.1f} s"
        )
    i1 = int(np.argmin(np.abs(t_s - (t_s[i0] + n * period))))
    return i0, i1, float(n)


def roll_cycles(run: Any, i0: int = 0, i1: int | None = None) -> float:
    """Number of full turns the head makes about the ring's axis between samples i0 and i1.

    The axis is the mean direction, over the span, of the head's y axis (the pitch axis, normal
    to the plane of a ring folded by pitch joints); the head's x axis is projected into the
    plane normal to it and its angle unwrapped. Used for the hex-ring's roll cycles.
    """
    q = run.head[["qx", "qy", "qz", "qw"]].to_numpy(dtype=np.float64)[i0 : None if i1 is None else i1 + 1]
    x_ax, y_ax = _quat_axes_xyzw(q)
    n = y_ax.mean(axis=0)
    norm = float(np.linalg.norm(n))
    if norm < 1e-6:
        raise SimulationError("head pitch axis averages to zero: the head is not rolling about one axis")
    n /= norm
    ref = np.cross(n, [0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.cross(n, [1.0, 0.0, 0.0])
    ref /= np.linalg.norm(ref)
    ref2 = np.cross(n, ref)
    ang = np.unwrap(np.arctan2(x_ax @ ref2, x_ax @ ref))
    return float(abs(ang[-1] - ang[0]) / (2.0 * math.pi))


def _quat_axes_xyzw(q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Body x and y axes in the world frame, (N, 3) each, from (N, 4) quaternions x, y, z, w."""
    x, y, z, w = (q[:, i] for i in range(4))
    x_ax = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=1)
    y_ax = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], axis=1)
    return x_ax, y_ax


def _default_servo(servo: Any) -> Any:
    if servo is not None:
        return servo
    from cobra_twin.model.servo import ServoModel

    return ServoModel()


def _elec_power_w(
    tau: NDArray[np.float64], dq: NDArray[np.float64], servo: Any, v_bus_v: float
) -> NDArray[np.float64]:
    """(N,) electrical input power summed over joints, W, no regeneration credited.

    With a ``ServoModel`` the current is the one that produces the simulated torque,
    i = (tau + friction(dq)) / kt, NOT clipped to the servo's torque-speed envelope (the
    twin's PID saturates at the flat peak torque only, so it can ask for more than the bus
    can give at speed; ``over_envelope_frac`` counts those samples), and per joint
    P = R i^2 + ke dq i (copper loss + back-EMF work), clipped at 0. Any other object with
    ``electrical_power_w(tau, dq, v)`` is used as it is.
    """
    params = getattr(servo, "params", None)
    if params is not None and hasattr(params, "array") and hasattr(servo, "friction_nm"):
        kt, r, ke = (params.array(k) for k in ("kt_nm_per_a", "r_ohm", "ke_v_s_per_rad"))
        i = (tau + servo.friction_nm(dq)) / kt
        p = r * i * i + ke * dq * i
    else:
        p = np.asarray(servo.electrical_power_w(tau, dq, v_bus_v), dtype=np.float64)
    result: NDArray[np.float64] = np.clip(p, 0.0, None).sum(axis=1)
    return result


def _over_envelope_frac(tau: NDArray[np.float64], dq: NDArray[np.float64], servo: Any,
                        v_bus_v: float) -> float:
    """Fraction of joint-samples whose torque lies outside the servo's torque-speed range."""
    limits = getattr(servo, "torque_limits_nm", None)
    if limits is None:
        return float("nan")
    lo, hi = limits(dq, v_bus_v)
    return float(np.mean((tau < lo - 1e-9) | (tau > hi + 1e-9)))


# ----------------------------------------------------------------------------- summarize


def summarize(
    run: Any,
    *,
    spec: CobraSpec | None = None,
    freq_hz: float | None = None,
    settle_s: float | None = None,
    servo: Any | None = None,
    v_bus_v: float | None = None,
) -> RunMetrics:
    """Reduce one run to its :class:`RunMetrics` over the steady-state window.

    Parameters
    ----------
    run : a ``SimRun`` (``t_s`` (N,), tables ``head``, ``links``, ``joints``, ``contacts``).
    spec : the robot, for masses and torque limits; default the run's ``spec`` or ``COBRA``.
    freq_hz : gait frequency; default the run's gait's. 0 means a posture (hex-ring).
    settle_s : start of the steady window, s; default the gait's ramp plus one period
        (0 for a latched posture: the twin starts the hex-ring folded, from the release).
    servo : a ``ServoModel`` for electrical power; default nominal XH540 parameters.
    v_bus_v : bus voltage for the servo model; default the servo's nominal.

    Raises
    ------
    SimulationError : tables missing, or the run too short for one steady cycle.
    """
    spec = spec or getattr(run, "spec", None) or COBRA
    f_run, ramp_s = _gait_info(run)
    freq = f_run if freq_hz is None else float(freq_hz)
    if settle_s is None:
        # the twin starts a latched gait (hex-ring) already folded: its ramp is not in the run
        latched = bool(getattr(getattr(run, "gait", None), "latched", False))
        settle_s = (0.0 if latched else ramp_s) + (1.0 / freq if freq > 0 else 0.0)
    t = np.asarray(run.t_s, dtype=np.float64)
    i0, i1, n_cycles = steady_window(t, freq, settle_s)
    sl = slice(i0, i1 + 1)
    duration = float(t[i1] - t[i0])

    com = com_positions(run, spec)
    disp = float(np.linalg.norm(com[i1] - com[i0]))
    speed = disp / duration
    if freq <= 0.0:
        n_cycles = roll_cycles(run, i0, i1)
    per_cycle = disp / n_cycles if n_cycles > 0 else float("nan")

    joints = run.joints
    tau = _matrix(joints, r"tau_\d\d_nm", "joint torque")[sl]
    dq = _matrix(joints, r"dq_\d\d_radps", "joint velocity")[sl]
    p_joint = tau * dq
    p_pos = float(np.clip(p_joint, 0.0, None).sum(axis=1).mean())
    power = getattr(run, "power", None)
    if power is not None and "p_mech_abs_w" in power.columns:
        # the twin's own interval means cover every physics step, not just the recorded ones
        p_abs = float(power["p_mech_abs_w"].to_numpy()[sl].mean())
    else:
        p_abs = float(np.abs(p_joint).sum(axis=1).mean())
    servo = _default_servo(servo)
    if v_bus_v is None:
        v_bus_v = getattr(getattr(run, "config", None), "v_bus_v", None)
    if v_bus_v is None:
        v_bus_v = float(getattr(getattr(servo, "params", None), "v_nominal_v", 14.8))
    p_motor = float(_elec_power_w(tau, dq, servo, v_bus_v).mean())
    standby = getattr(servo, "standby_power_w", None)
    p_standby = float(np.sum(standby(v_bus_v))) if standby is not None else 0.0
    p_elec = p_motor + p_standby
    over = _over_envelope_frac(tau, dq, servo, v_bus_v)

    contacts = run.contacts
    in_contact = _matrix(contacts, r"contact_\d\d", "contact flag")[sl] > 0.5
    fn = _matrix(contacts, r"fn_\d\d_n", "normal force")[sl]

    mass = spec.total_mass_kg
    mv = mass * speed
    return RunMetrics(
        speed_mps=speed,
        displacement_per_cycle_m=per_cycle,
        cycles=n_cycles,
        window_start_s=float(t[i0]),
        window_end_s=float(t[i1]),
        mean_mech_power_w=p_abs,
        mean_mech_power_pos_w=p_pos,
        mean_elec_power_w=p_elec,
        standby_power_w=p_standby,
        cot_mech_j_per_kg_m=p_abs / mv if mv > 0 else float("inf"),
        cot_elec_j_per_kg_m=p_elec / mv if mv > 0 else float("inf"),
        peak_tau_nm=float(np.abs(tau).max()),
        rms_tau_nm=float(np.sqrt((tau * tau).mean(axis=0)).max()),
        tau_peak_limit_nm=spec.tau_peak_nm,
        tau_continuous_limit_nm=spec.tau_continuous_nm,
        duty_factor=float(in_contact.mean()),
        peak_normal_force_n=float(fn.max()),
        peak_total_normal_force_n=float(fn.sum(axis=1).max()),
        mass_kg=mass,
        over_envelope_frac=over,
    )
