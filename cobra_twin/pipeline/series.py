"""Time series a report draws that the stage results do not keep: power, Fig. D curves, the
estimator's error over time, and (simulated logs only) the contact truth behind the gait diagram.

Written into the result folder beside the stage tables (``results.TABLES``), so that
``cobra-twin report`` rebuilds a report from the folder alone:

=============================  ==============================================================
``power.parquet``              ``t_ns``, ``t_s``, ``p_mech_w`` (absolute joint power in the gait
                               band), ``p_elec_w`` (servo model on the logged currents): the
                               headline run, by the one definition of ``locomotion.energy``
``head_advance.parquet``       the paper's Fig. D per head source: ``pose_source``, ``cycle``,
                               ``phase`` (0..1), ``head_advance_m`` (``head_advance_curve``),
                               ``t_s`` of each point
``estimate_error.parquet``     the estimate moved onto its reference by the evaluation's
                               ``T_ref_est`` against the reference, at the estimate's stamps:
                               ``est_{x,y,z}_m``, ``ref_{x,y,z}_m``, ``err_{x,y,z}_m``,
                               ``err_m`` (world frame of the reference; the mocap reference is
                               the mocap run, on the joint stamps, whose interpolation averages
                               part of the mocap noise away: RMSE a little below evo's APE)
``contact_truth.parquet``      the log's contact truth at the detector's stamps:
                               ``contact_NN`` (bool), only where the contacts were scored
=============================  ==============================================================

Nothing here reads the log: the estimate's reference and the contact truth are what the
analysis scored against (``TrialAnalysis.reference``, ``contact_truth``, from the evaluation
modules and :mod:`cobra_twin.pipeline.truth_series` on the trial it had open).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import CobraTwinError
from cobra_twin.estimation.trajectory import Trajectory
from cobra_twin.locomotion import head_advance_curve, interp_columns
from cobra_twin.locomotion.energy import electrical_power_w, mechanical_power_w
from cobra_twin.model.servo import ServoModel
from cobra_twin.pipeline.analysis import TrialAnalysis

F64 = NDArray[np.float64]
_XYZ = ("x", "y", "z")


def power_table(a: TrialAnalysis) -> pd.DataFrame | None:
    """Mechanical and electrical power of the headline run over time (None without a run)."""
    run = a.run
    if run is None or run.tau_nm is None:
        return None
    cols: dict[str, object] = {"t_s": run.t_s, "p_mech_w": mechanical_power_w(run, _band_hz(a))}
    if run.i_a is not None:
        cols["p_elec_w"] = electrical_power_w(run, ServoModel())[0]
    return pd.DataFrame(cols)


def _band_hz(a: TrialAnalysis) -> float:
    """The gait band the locomotion stage used (``GAIT_HARMONICS`` x the gait frequency)."""
    from cobra_twin.locomotion.energy import DEFAULT_BAND_HZ, GAIT_HARMONICS

    f = a.freq_hz
    return GAIT_HARMONICS * f if f else DEFAULT_BAND_HZ


def head_advance_table(a: TrialAnalysis) -> pd.DataFrame | None:
    """Fig. D curves of every head source measured (None when none was), each point stamped
    ``t_s`` (the instant of its phase in its cycle, seconds since the run's t0)."""
    parts = []
    for src, loc in a.by_source.items():
        if src not in a.runs:
            continue
        curve = head_advance_curve(a.runs[src], loc.segmentation)
        b = loc.segmentation.cycle_bounds_s
        k = curve["cycle"].to_numpy(np.int64)
        t_s = b[k] + curve["phase"].to_numpy(np.float64) * (b[k + 1] - b[k])
        parts.append(curve.assign(t_s=t_s, pose_source=src))
    return pd.concat(parts, ignore_index=True) if parts else None


def _aligned(est: Trajectory, T: F64) -> F64:
    p: F64 = est.p_xyz_m @ T[:3, :3].T + T[:3, 3]
    return p


def estimate_error_table(a: TrialAnalysis, ref: Trajectory) -> pd.DataFrame | None:
    """The aligned estimate against ``ref`` (absolute-second stamps), at the estimate's stamps
    (shifted by the evaluation's clock offset) inside the span the reference covers."""
    ev = a.evaluation
    if ev is None or not ev.T_ref_est:
        return None
    est = a.estimate.head
    t_all = est.t_s + ev.clock_offset_s
    inside = (t_all >= ref.t_s[0]) & (t_all <= ref.t_s[-1])
    if inside.sum() < 2:
        return None
    t = t_all[inside]
    p_est = _aligned(est, np.asarray(ev.T_ref_est, np.float64))[inside]
    p_ref = interp_columns(t, ref.t_s, ref.p_xyz_m)
    err = p_est - p_ref
    t0 = est.t_s[0] if a.run is None else a.run.t0_ns * 1e-9
    cols: dict[str, object] = {"t_ns": np.rint(t * 1e9).astype(np.int64), "t_s": t - t0}
    for k, ax in enumerate(_XYZ):
        cols.update({f"est_{ax}_m": p_est[:, k], f"ref_{ax}_m": p_ref[:, k], f"err_{ax}_m": err[:, k]})
    cols["err_m"] = np.linalg.norm(err, axis=1)
    return pd.DataFrame(cols).assign(reference=ref.name)


def _mocap_reference(a: TrialAnalysis) -> Trajectory | None:
    run = a.runs.get("mocap")
    if run is None:
        return None
    return Trajectory(run.t_ns.astype(np.float64) * 1e-9, run.head_p_m, run.head_quat_xyzw, "mocap")


def report_series(a: TrialAnalysis) -> dict[str, pd.DataFrame]:
    """The tables of the module docstring that this analysis can give, by table name.

    Stamps: ``t_s`` since the run's t0 (the writer adds ``t_ns``), except ``estimate_error``,
    which carries the estimate's own ``t_ns`` (on the reference's clock).
    """
    out: dict[str, pd.DataFrame | None] = {"power": None, "head_advance": head_advance_table(a)}
    try:
        out["power"] = power_table(a)
    except CobraTwinError:
        pass
    ref = _mocap_reference(a) or a.reference
    out["estimate_error"] = estimate_error_table(a, ref) if ref is not None else None
    out["contact_truth"] = a.contact_truth
    return {k: v for k, v in out.items() if v is not None and len(v)}
