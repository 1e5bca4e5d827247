"""The time series analyze writes for the reports (``pipeline.series``) agree with the figures
computed beside them: the estimate's error with evo's APE, the power with the cycles' energy."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cobra_twin.reports.folder import TrialResults


def _res(results: Path) -> TrialResults:
    return TrialResults.open(next(p for p in results.iterdir() if p.is_dir()))


def test_estimate_error_matches_evo_ape(rigid_results: Path) -> None:
    res = _res(rigid_results)
    err = res.table("estimate_error")
    assert err is not None and (err["reference"] == "mocap").all()
    rmse = float(np.sqrt(np.mean(err["err_m"].to_numpy() ** 2)))
    ape = res.metrics["estimate"]["evaluation"]["ape_rmse_m"]
    # evo pairs the raw mocap poses; the table's reference is the mocap run, interpolated onto
    # the joint stamps, which averages part of the mocap's noise away: a little below evo's APE
    # (unaligned, or on the wrong stamps, it would be far above)
    assert 0.7 * ape < rmse < 1.05 * ape, (rmse, ape)
    assert np.allclose(err["err_m"], np.linalg.norm(err[["err_x_m", "err_y_m", "err_z_m"]], axis=1))


def test_power_integrates_to_the_cycles_energy(rigid_results: Path) -> None:
    res = _res(rigid_results)
    power, cycles = res.table("power"), res.table("cycles")
    assert power is not None and cycles is not None
    mocap = cycles[cycles["pose_source"] == "mocap"]
    t = power["t_s"].to_numpy()
    for _, c in mocap.iterrows():
        t_end = c["t_s"] + (c["t_end_ns"] - c["t_ns"]) * 1e-9
        inside = (t >= c["t_s"]) & (t <= t_end)
        e_elec = np.trapezoid(power["p_elec_w"].to_numpy()[inside], t[inside])
        e_mech = np.trapezoid(power["p_mech_w"].to_numpy()[inside], t[inside])
        assert abs(e_elec - c["elec_energy_j"]) < 0.02 * c["elec_energy_j"]
        assert abs(e_mech - c["mech_energy_j"]) < 0.02 * c["mech_energy_j"]


def test_fig_d_curves_end_at_the_head_advance(rigid_results: Path) -> None:
    res = _res(rigid_results)
    curves, cycles = res.table("head_advance"), res.table("cycles")
    assert curves is not None and cycles is not None
    for src in ("mocap", "estimate"):
        end = curves[(curves["pose_source"] == src) & (curves["phase"] == 1.0)].sort_values("cycle")
        measured = cycles[cycles["pose_source"] == src].sort_values("cycle")["head_advance_m"]
        assert np.allclose(end["head_advance_m"].to_numpy(), measured.to_numpy(), atol=2e-3)
