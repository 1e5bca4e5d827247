"""The gap between twin and hardware, per cycle and per trial, both measured by ``locomotion``.

Both runs go through the same :func:`cobra_twin.locomotion.cycle_table` with the hardware's
segmentation (``align``), so every per-cycle figure is defined once. Per cycle k:

- ``advance_gap`` = twin advance / hardware advance - 1 (centre of mass; the paper's
  "the simulation travelled the farthest" is a positive gap), ``slip`` = 1 - hardware /
  twin advance (the share of the twin's advance the hardware lost);
- ``heading_drift_deg``: twin minus hardware heading change over the cycle;
- ``joint_rms_deg``: RMS over joints and samples of twin minus hardware joint angle;
- ``tau_rms_nm``: RMS of twin minus hardware joint torque (hardware: logged current through
  the servo model);
- mechanical and electrical energy of each side (``locomotion.energy``), duty factor of each.

Per trial (:class:`ReplayGap`): sums over the cycles (advance gap and slip from the summed
advances), per-joint tracking, torque and current errors, per-link contact agreement (duty
of each side, the share of samples in the same state, and the phase difference of the
contact pattern's first harmonic in gait phase, deg), the residual lag and the head paths.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.locomotion import Run, Segmentation, cycle_table
from cobra_twin.model.servo import ServoModel
from cobra_twin.replay.align import PathComparison, on_samples, path_comparison, residual_lag_s, steady_mask

F64 = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

GAP_CYCLE_COLUMNS = (
    "cycle", "t_start_ns", "t_end_ns", "t_s", "com_advance_hw_m", "com_advance_twin_m", "advance_gap", "slip",
    "head_advance_hw_m", "head_advance_twin_m", "heading_change_hw_deg", "heading_change_twin_deg",
    "heading_drift_deg", "joint_rms_deg", "tau_rms_nm", "mech_energy_hw_j", "mech_energy_twin_j",
    "elec_energy_hw_j", "elec_energy_twin_j", "duty_factor_hw", "duty_factor_twin")
#: The dimensionless per-cycle columns: in ``metrics.json`` (``ReplayGap.per_cycle``), not in the
#: written table, whose float columns all name a unit (``advance_diff_m`` there: twin minus hardware).
RATIO_COLUMNS = ("advance_gap", "slip", "duty_factor_hw", "duty_factor_twin")


def written_cycles(cycles: pd.DataFrame) -> pd.DataFrame:
    """The per-cycle gap as the result folder's ``replay_cycles`` table (units in every float column)."""
    out = cycles.drop(columns=list(RATIO_COLUMNS))
    out.insert(6, "advance_diff_m", cycles["com_advance_twin_m"] - cycles["com_advance_hw_m"])
    return out


@dataclass(frozen=True)
class LinkContactGap:
    """Contact pattern agreement of one link over the steady cycles."""

    duty_hw: float
    duty_twin: float
    agreement: float
    phase_diff_deg: float | None


@dataclass(frozen=True)
class ReplayGap:
    """Twin against hardware over a trial's whole steady cycles (see the module docstring).

    Per-joint lists run joint_01 first; per-link mappings are keyed by link name. ``None``
    where a side lacks the signal (no hardware torque, no hardware contacts).
    """

    n_cycles: int
    advance_per_cycle_hw_m: float
    advance_per_cycle_twin_m: float
    advance_gap: float
    slip: float
    heading_change_per_cycle_hw_deg: float
    heading_change_per_cycle_twin_deg: float
    heading_drift_per_cycle_deg: float
    residual_lag_s: float
    joint_rms_deg: float
    joint_rms_lag_corrected_deg: float
    joint_rms_per_joint_deg: list[float]
    tau_rms_nm: float | None
    tau_rms_per_joint_nm: list[float] | None
    current_rms_per_joint_a: list[float] | None
    mech_energy_per_cycle_hw_j: float | None
    mech_energy_per_cycle_twin_j: float | None
    elec_energy_per_cycle_hw_j: float | None
    elec_energy_per_cycle_twin_j: float | None
    contacts: dict[str, LinkContactGap] | None
    path: PathComparison
    per_cycle: dict[str, list[float | None]]

    @property
    def twin_travelled_farther(self) -> bool:
        return self.advance_per_cycle_twin_m > self.advance_per_cycle_hw_m

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["path"] = self.path._asdict()
        out["twin_travelled_farther"] = self.twin_travelled_farther
        return out


def _rms(x: F64, axis: int | None = None) -> Any:
    return np.sqrt(np.mean(np.square(x), axis=axis))


def _rms_consuming(x: F64, axis: int | None = None) -> Any:
    """:func:`_rms` of ``x``, squared in place (``x`` is the caller's own temporary, spent here)."""
    return np.sqrt(np.mean(np.square(x, out=x), axis=axis))


def _opt(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def cycle_gap_table(hw: Run, twin: Run, seg: Segmentation, servo: ServoModel,
                    hw_contacts: BoolArray | None, twin_contacts: BoolArray | None) -> pd.DataFrame:
    """One row per steady cycle, columns :data:`GAP_CYCLE_COLUMNS` (see the module docstring)."""
    c_hw = cycle_table(hw, seg, servo, hw_contacts)
    c_tw = cycle_table(twin, seg, servo, twin_contacts)
    b = seg.cycle_bounds_s
    t = hw.t_s
    q_tw = on_samples(hw.t_ns, twin, twin.q_rad)
    tau_tw = on_samples(hw.t_ns, twin, twin.tau_nm) if twin.tau_nm is not None else None
    joint_rms, tau_rms = [], []
    for k in range(b.size - 1):
        sel = (t >= b[k]) & (t < b[k + 1])
        joint_rms.append(math.degrees(float(_rms(q_tw[sel] - hw.q_rad[sel]))))
        tau_rms.append(float(_rms(tau_tw[sel] - hw.tau_nm[sel])) if tau_tw is not None and hw.tau_nm is not None
                       else math.nan)
    a_hw, a_tw = c_hw["com_advance_m"].to_numpy(), c_tw["com_advance_m"].to_numpy()
    return pd.DataFrame({
        "cycle": c_hw["cycle"], "t_start_ns": c_hw["t_start_ns"], "t_end_ns": c_hw["t_end_ns"],
        "t_s": c_hw["t_start_s"], "com_advance_hw_m": a_hw, "com_advance_twin_m": a_tw,
        "advance_gap": a_tw / a_hw - 1.0, "slip": 1.0 - a_hw / a_tw,
        "head_advance_hw_m": c_hw["head_advance_m"], "head_advance_twin_m": c_tw["head_advance_m"],
        "heading_change_hw_deg": c_hw["heading_change_deg"], "heading_change_twin_deg": c_tw["heading_change_deg"],
        "heading_drift_deg": c_tw["heading_change_deg"] - c_hw["heading_change_deg"],
        "joint_rms_deg": joint_rms, "tau_rms_nm": tau_rms,
        "mech_energy_hw_j": c_hw["mech_energy_j"], "mech_energy_twin_j": c_tw["mech_energy_j"],
        "elec_energy_hw_j": c_hw["elec_energy_j"], "elec_energy_twin_j": c_tw["elec_energy_j"],
        "duty_factor_hw": c_hw["duty_factor"], "duty_factor_twin": c_tw["duty_factor"]},
        columns=list(GAP_CYCLE_COLUMNS))


def _first_harmonic_deg(state: BoolArray, phase: F64) -> float | None:
    """Phase (deg) of a contact indicator's first harmonic in gait phase; None if it never changes."""
    x = state.astype(np.float64)
    if x.min() == x.max():
        return None
    z = np.sum((x - x.mean()) * np.exp(-2j * np.pi * phase))
    return math.degrees(float(np.angle(z)))


def contact_gap(hw: Run, twin: Run, seg: Segmentation, hw_contacts: BoolArray, twin_contacts: BoolArray,
                link_names: list[str]) -> dict[str, LinkContactGap]:
    """Per link: duty of each side, share of samples in the same state, first-harmonic phase difference."""
    mask = steady_mask(hw, seg)
    idx = np.clip(np.searchsorted(twin.t_ns, hw.t_ns[mask]), 0, twin.t_ns.size - 1)
    c_hw, c_tw = np.asarray(hw_contacts, bool)[mask], np.asarray(twin_contacts, bool)[idx]
    phase = seg.phase(hw.t_s[mask])
    out: dict[str, LinkContactGap] = {}
    for k, name in enumerate(link_names):
        ph_hw, ph_tw = _first_harmonic_deg(c_hw[:, k], phase), _first_harmonic_deg(c_tw[:, k], phase)
        diff = None if ph_hw is None or ph_tw is None else (ph_tw - ph_hw + 180.0) % 360.0 - 180.0
        out[name] = LinkContactGap(float(c_hw[:, k].mean()), float(c_tw[:, k].mean()),
                                   float(np.mean(c_hw[:, k] == c_tw[:, k])), diff)
    return out


def _joint_errors(hw: Run, twin: Run, seg: Segmentation, lag_s: float) -> tuple[F64, float]:
    """Per-joint RMS angle error (deg) as aligned by the commands, and the overall one with the lag removed."""
    mask = steady_mask(hw, seg)
    t_ns, q_hw = hw.t_ns[mask], hw.q_rad[mask]
    err = on_samples(t_ns, twin, twin.q_rad)
    err -= q_hw  # the error in place: one (N, J) array beside the hardware's, each in turn
    per_joint = np.degrees(_rms_consuming(err, axis=0))
    del err
    shifted = on_samples(t_ns - int(round(lag_s * 1e9)), twin, twin.q_rad)
    shifted -= q_hw
    return per_joint, math.degrees(float(_rms_consuming(shifted)))


def _signal_rms(hw: Run, twin: Run, seg: Segmentation, attr: str) -> F64 | None:
    a, b = getattr(hw, attr), getattr(twin, attr)
    if a is None or b is None:
        return None
    mask = steady_mask(hw, seg)
    diff = on_samples(hw.t_ns[mask], twin, b)
    diff -= a[mask]
    err: F64 = _rms_consuming(diff, axis=0)
    return err


def _per_cycle_mean(cycles: pd.DataFrame, col: str) -> float | None:
    return _opt(float(cycles[col].mean()))


def replay_gap(hw: Run, twin: Run, seg: Segmentation, cycles: pd.DataFrame, *,
               hw_contacts: BoolArray | None, twin_contacts: BoolArray | None,
               link_names: list[str]) -> ReplayGap:
    """The trial's gap (see :class:`ReplayGap`) from the per-cycle table of :func:`cycle_gap_table`."""
    lag = residual_lag_s(hw, twin, seg)
    per_joint, lag_corrected = _joint_errors(hw, twin, seg, lag)
    tau = _signal_rms(hw, twin, seg, "tau_nm")
    cur = _signal_rms(hw, twin, seg, "i_a")
    a_hw, a_tw = float(cycles["com_advance_hw_m"].sum()), float(cycles["com_advance_twin_m"].sum())
    n = int(len(cycles))
    contacts = None
    if hw_contacts is not None and twin_contacts is not None:
        contacts = contact_gap(hw, twin, seg, hw_contacts, twin_contacts, link_names)
    return ReplayGap(
        n_cycles=n, advance_per_cycle_hw_m=a_hw / n, advance_per_cycle_twin_m=a_tw / n,
        advance_gap=a_tw / a_hw - 1.0, slip=1.0 - a_hw / a_tw,
        heading_change_per_cycle_hw_deg=float(cycles["heading_change_hw_deg"].mean()),
        heading_change_per_cycle_twin_deg=float(cycles["heading_change_twin_deg"].mean()),
        heading_drift_per_cycle_deg=float(cycles["heading_drift_deg"].mean()),
        residual_lag_s=lag, joint_rms_deg=float(np.sqrt(np.mean(per_joint ** 2))),
        joint_rms_lag_corrected_deg=lag_corrected, joint_rms_per_joint_deg=[float(x) for x in per_joint],
        tau_rms_nm=None if tau is None else float(np.sqrt(np.mean(tau ** 2))),
        tau_rms_per_joint_nm=None if tau is None else [float(x) for x in tau],
        current_rms_per_joint_a=None if cur is None else [float(x) for x in cur],
        mech_energy_per_cycle_hw_j=_per_cycle_mean(cycles, "mech_energy_hw_j"),
        mech_energy_per_cycle_twin_j=_per_cycle_mean(cycles, "mech_energy_twin_j"),
        elec_energy_per_cycle_hw_j=_per_cycle_mean(cycles, "elec_energy_hw_j"),
        elec_energy_per_cycle_twin_j=_per_cycle_mean(cycles, "elec_energy_twin_j"),
        contacts=contacts, path=path_comparison(hw, twin, seg),
        per_cycle={k: [_opt(float(x)) for x in cycles[k]] for k in RATIO_COLUMNS})
