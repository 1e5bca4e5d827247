"""Per-cycle locomotion figures of a run, and the run's figures over its whole steady cycles.

Per steady gait cycle ``[t_k, t_k+1]`` (boundaries from :mod:`segment`):

- ``com_advance_m``: horizontal displacement of the whole-body centre of mass: the headline
  "advance per cycle" (robust to a turning body: the head sits ~0.85 m from the centre of
  mass and sweeps a longer arc whenever the body turns);
- ``head_advance_m``: the head's displacement along the cycle's travel axis (the direction of
  the centre of mass's advance): the paper's Fig. D quantity (motion capture and the head
  camera tracked only the head), reported beside the headline so the two can be compared;
- ``heading_change_deg``: rotation of the body axis (rear half -> front half of the link
  centres, horizontal) over the cycle, signed counter-clockwise; same gait phase at both
  ends, so the body's shape cancels;
- ``motion_angle_deg``: angle between the advance and the body axis, 0..90 deg (about 90 for
  sidewinding, near 0 for slip along the body);
- ``speed_mps``: ``com_advance_m`` over the period;
- ``mech_energy_j``, ``elec_energy_j`` (:mod:`energy`) and the costs of transport
  ``E / (m d)`` in J/kg/m, as the paper writes them;
- ``duty_factor``: fraction of link-samples in contact, where contacts are given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import LocomotionError
from cobra_twin.locomotion.energy import (
    GAIT_HARMONICS,
    electrical_power_w,
    energy_between_j,
    mechanical_power_w,
)
from cobra_twin.locomotion.run import Run, interp_columns
from cobra_twin.locomotion.segment import Segmentation
from cobra_twin.model.servo import ServoModel

F64 = NDArray[np.float64]

CYCLE_COLUMNS = ("cycle", "t_start_ns", "t_end_ns", "t_start_s", "com_advance_m", "head_advance_m",
                 "head_displacement_m", "heading_change_deg", "motion_angle_deg", "speed_mps",
                 "mech_energy_j", "elec_energy_j", "cot_mech_j_per_kg_m", "cot_elec_j_per_kg_m",
                 "duty_factor")


@dataclass(frozen=True)
class LocomotionSummary:
    """A run's figures over its whole steady cycles (means over cycles; see module docstring).

    ``cot_*`` divide the summed energy by mass times the summed advance (a mean of ratios
    would weigh slow cycles up). ``None`` where the run lacks the signal.
    """

    n_cycles: int
    period_s: float
    advance_per_cycle_m: float
    head_advance_per_cycle_m: float
    heading_change_per_cycle_deg: float
    motion_angle_deg: float
    speed_mps: float
    mean_mech_power_w: float | None
    mean_elec_power_w: float | None
    cot_mech_j_per_kg_m: float | None
    cot_elec_j_per_kg_m: float | None
    duty_factor: float | None
    pose_source: str
    com_source: str
    mass_kg: float


def _body_axis_rad(run: Run, t_s: F64, t: F64) -> F64:
    """Heading of the body axis (rear half -> front half of the link centres) at ``t``, rad."""
    n = run.link_p_m.shape[1]
    front = run.link_p_m[:, : n // 2, :2].mean(axis=1)
    rear = run.link_p_m[:, n - n // 2:, :2].mean(axis=1)
    axis = interp_columns(t, t_s, front - rear)
    result: F64 = np.arctan2(axis[:, 1], axis[:, 0])
    return result


def _wrap(a: F64) -> F64:
    result: F64 = (a + np.pi) % (2.0 * np.pi) - np.pi
    return result


def cycle_table(run: Run, seg: Segmentation, servo: ServoModel | None = None,
                contacts: NDArray[np.bool_] | None = None) -> pd.DataFrame:
    """One row per whole steady cycle, columns :data:`CYCLE_COLUMNS` (see module docstring).

    Parameters
    ----------
    run : the run (hardware or twin).
    seg : its segmentation (``segment_gait`` on the run's commands).
    servo : the servo model for electrical power; None leaves the electrical columns NaN.
    contacts : (N, L) contact state on the run's time base, or None.

    Raises
    ------
    LocomotionError if the run does not cover the cycles of ``seg``.
    """
    t_s = run.t_s
    b = seg.cycle_bounds_s
    if b.size < 2:
        raise LocomotionError(f"run {run.name}: no whole gait cycle to measure")
    if b[0] < t_s[0] - 1e-6 or b[-1] > t_s[-1] + 1e-6:
        raise LocomotionError(f"run {run.name}: cycles [{b[0]:.2f}, {b[-1]:.2f}] s lie outside the "
                              f"run's [{t_s[0]:.2f}, {t_s[-1]:.2f}] s")
    com = interp_columns(b, t_s, run.com_m)
    head = interp_columns(b, t_s, run.head_p_m)
    d_com = np.diff(com[:, :2], axis=0)
    adv = np.linalg.norm(d_com, axis=1)
    u = d_com / np.maximum(adv, 1e-12)[:, None]
    d_head = np.diff(head[:, :2], axis=0)
    yaw = np.unwrap(_body_axis_rad(run, t_s, b))
    travel = np.arctan2(d_com[:, 1], d_com[:, 0])
    mid_axis = 0.5 * (yaw[:-1] + yaw[1:])
    rel = np.abs(_wrap(travel - mid_axis))
    motion = np.degrees(np.minimum(rel, np.pi - rel))
    period = np.diff(b)
    rows = {"cycle": np.arange(adv.size), "t_start_s": b[:-1],
            "t_start_ns": run.t0_ns + np.rint(b[:-1] * 1e9).astype(np.int64),
            "t_end_ns": run.t0_ns + np.rint(b[1:] * 1e9).astype(np.int64),
            "com_advance_m": adv, "head_advance_m": np.einsum("ij,ij->i", d_head, u),
            "head_displacement_m": np.linalg.norm(d_head, axis=1),
            "heading_change_deg": np.degrees(np.diff(yaw)), "motion_angle_deg": motion,
            "speed_mps": adv / period}
    nan = np.full(adv.size, np.nan)
    e_mech, e_elec = nan.copy(), nan.copy()
    if run.tau_nm is not None:
        p = mechanical_power_w(run, GAIT_HARMONICS * seg.freq_hz)
        e_mech = np.array([energy_between_j(t_s, p, b[k], b[k + 1]) for k in range(adv.size)])
    if servo is not None and run.i_a is not None:
        p, _ = electrical_power_w(run, servo)
        e_elec = np.array([energy_between_j(t_s, p, b[k], b[k + 1]) for k in range(adv.size)])
    rows.update({"mech_energy_j": e_mech, "elec_energy_j": e_elec,
                 "cot_mech_j_per_kg_m": e_mech / (run.mass_kg * adv),
                 "cot_elec_j_per_kg_m": e_elec / (run.mass_kg * adv), "duty_factor": _duty(t_s, b, contacts)})
    return pd.DataFrame(rows, columns=list(CYCLE_COLUMNS))


def _duty(t_s: F64, b: F64, contacts: NDArray[np.bool_] | None) -> F64:
    if contacts is None:
        return np.full(b.size - 1, np.nan)
    c = np.asarray(contacts, dtype=bool)
    if c.shape[0] != t_s.size:
        raise LocomotionError(f"contact states have {c.shape[0]} rows for {t_s.size} run samples")
    out = np.empty(b.size - 1)
    for k in range(b.size - 1):
        sel = (t_s >= b[k]) & (t_s < b[k + 1])
        out[k] = float(c[sel].mean()) if sel.any() else math.nan
    return out


def _opt(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def summarize(run: Run, seg: Segmentation, cycles: pd.DataFrame) -> LocomotionSummary:
    """The run's figures over its whole steady cycles (``cycles`` from :func:`cycle_table`)."""
    if not len(cycles):
        raise LocomotionError(f"run {run.name}: no whole gait cycle to summarise")
    dist = float(cycles["com_advance_m"].sum())
    span = float(seg.cycle_bounds_s[-1] - seg.cycle_bounds_s[0])
    e_mech = float(cycles["mech_energy_j"].sum(min_count=len(cycles)))
    e_elec = float(cycles["elec_energy_j"].sum(min_count=len(cycles)))
    denom = run.mass_kg * dist
    return LocomotionSummary(
        n_cycles=int(len(cycles)), period_s=seg.period_s,
        advance_per_cycle_m=float(cycles["com_advance_m"].mean()),
        head_advance_per_cycle_m=float(cycles["head_advance_m"].mean()),
        heading_change_per_cycle_deg=float(cycles["heading_change_deg"].mean()),
        motion_angle_deg=float(cycles["motion_angle_deg"].mean()),
        speed_mps=dist / span,
        mean_mech_power_w=_opt(e_mech / span), mean_elec_power_w=_opt(e_elec / span),
        cot_mech_j_per_kg_m=_opt(e_mech / denom) if denom > 0 else None,
        cot_elec_j_per_kg_m=_opt(e_elec / denom) if denom > 0 else None,
        duty_factor=_opt(float(cycles["duty_factor"].mean())),
        pose_source=run.pose_source, com_source=run.com_source, mass_kg=run.mass_kg)


def head_advance_curve(run: Run, seg: Segmentation, n_bins: int = 50) -> pd.DataFrame:
    """The paper's Fig. D: the head's advance along each cycle's travel axis against gait phase.

    Returns one row per (cycle, phase bin): ``cycle``, ``phase`` (bin centre, 0..1),
    ``head_advance_m`` (from the cycle's start, along its centre-of-mass travel axis).
    """
    t_s = run.t_s
    b = seg.cycle_bounds_s
    phases = (np.arange(n_bins + 1)) / n_bins
    out = []
    for k in range(b.size - 1):
        t = b[k] + phases * (b[k + 1] - b[k])
        head = interp_columns(t, t_s, run.head_p_m[:, :2])
        com = interp_columns(b[k:k + 2], t_s, run.com_m[:, :2])
        d = com[1] - com[0]
        u = d / max(float(np.linalg.norm(d)), 1e-12)
        out.append(pd.DataFrame({"cycle": k, "phase": phases, "head_advance_m": (head - head[0]) @ u}))
    if not out:
        return pd.DataFrame(columns=["cycle", "phase", "head_advance_m"])
    return pd.concat(out, ignore_index=True)
