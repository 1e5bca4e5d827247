"""Joint compliance read from a trial: the spring that puts the loaded links on the plane."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.compliance import (
    MIN_GAP_LEVEL_M,
    JointCompliance,
    calibrate_compliance,
    calibration_rows,
    compliance_corrected,
    gap_level,
    loaded_links,
)
from cobra_twin.estimation.contacts.detect import ResidualDetector
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.events import GapFusion
from cobra_twin.estimation.contacts.isolate import IsolationConfig
from cobra_twin.estimation.contacts.residual import MotionInput
from cobra_twin.model.spec import COBRA


def _lying_straight(c_true: float, n: int = 400) -> MotionInput:
    """COBRA lying straight and flat (every link on the ground: true link angles 0) while its
    joints push with slow torques of about 1 N m: the shafts read ``c_true * tau``."""
    t = np.arange(n) * 0.01
    phase = np.linspace(0.0, 2.0 * np.pi, 11)
    tau = np.sin(2.0 * np.pi * 0.3 * t[:, None] + phase[None, :])
    z = np.zeros((n, 3))
    return MotionInput(t, c_true * tau, np.zeros((n, 11)), tau, np.tile(np.eye(3), (n, 1, 1)), z, z)


@pytest.mark.parametrize("c_true", [0.0, 0.004, 0.011])
@pytest.mark.parametrize("cutoff_hz", [None, 3.0])
def test_the_spring_that_lays_the_loaded_links_flat_is_found(c_true: float, cutoff_hz: float | None) -> None:
    """Every link on the ground: only the true compliance gives every link zero gap, with or
    without the conditioning's low-pass (it is linear: the angles and torques pass it alike)."""
    model = ChainModel.from_spec(COBRA)
    motion = _lying_straight(c_true)
    loaded = np.ones((len(motion.t_s[calibration_rows()]), model.n_links), bool)
    found = calibrate_compliance(model, motion, loaded, 0.0, IsolationConfig(), cutoff_hz)
    assert found.c_rad_per_nm == pytest.approx(c_true, abs=1e-9)
    best = found.candidates.index(found.c_rad_per_nm)
    assert found.objective_m[best] == pytest.approx(0.0, abs=1e-6)
    assert min(o for k, o in enumerate(found.objective_m) if k != best) > 1e-4  # the others lift links
    assert found.n_loaded == loaded.sum() == 100 * 12  # every 4th of 400 samples


def test_no_loaded_link_after_the_still_start_leaves_the_joints_stiff() -> None:
    model = ChainModel.from_spec(COBRA)
    motion = _lying_straight(0.004)
    t = motion.t_s[calibration_rows()]
    loaded = np.zeros((len(t), model.n_links), bool)
    loaded[t < 1.0] = True  # loaded only before the gait starts (at 2 s): nothing to read
    found = calibrate_compliance(model, motion, loaded, 2.0, IsolationConfig(), None)
    assert found.c_rad_per_nm == 0.0 and found.n_loaded == 0 and np.isnan(found.objective_m).all()
    with pytest.raises(ContactError, match="loaded mask"):
        calibrate_compliance(model, motion, loaded[:, :3], 0.0, IsolationConfig(), None)


def test_corrected_angles_and_loaded_links() -> None:
    motion = _lying_straight(0.004)
    assert compliance_corrected(motion, 0.0) is motion
    assert np.abs(compliance_corrected(motion, 0.004).q_rad).max() == pytest.approx(0.0, abs=1e-15)
    with pytest.raises(ContactError, match="non-negative"):
        compliance_corrected(motion, -0.001)
    fn = np.array([[0.0, 7.9, 8.0, 20.0]])
    assert loaded_links(fn, 100.0).tolist() == [[False, False, True, True]]  # 8 % of the weight
    with pytest.raises(ContactError, match="robot weight"):
        loaded_links(fn, 0.0)


def test_on_rigid_ground_the_detector_takes_the_springs_out() -> None:
    """The detector reads the compliance on rigid ground only (and not when told not to),
    and with it the body lies flat again: every link down, the weight on the ground."""
    model = ChainModel.from_spec(COBRA)
    motion = _lying_straight(0.006)
    rigid = ResidualDetector(model, ground="rigid", backlash_rad=None, rigid_calibration=True)
    est = rigid.detect(motion)
    assert est.thresholds["joint_compliance_rad_per_nm"] == pytest.approx(0.006, abs=1e-9)
    assert est.thresholds["gap_level_m"] == MIN_GAP_LEVEL_M  # every link flat: the gaps' resolution
    assert est.state[100:].all()
    assert est.forces is not None
    total = est.forces.fn_n[100:].sum(axis=1)
    assert total == pytest.approx(model.total_mass_kg * GRAVITY_MPS2, rel=0.02)
    assert rigid.fit(motion).compliance is not None
    level_units = replace(rigid, rigid_calibration=None,
                          fusion=GapFusion(gap_mid_m=0.01, gap_scale_m=0.006, depth_fraction=2.0))
    fit = level_units.fit(motion)
    assert fit.compliance is not None
    decided, direct = level_units.decide(fit), level_units.detect(motion)
    assert np.array_equal(decided.state, direct.state) and decided.thresholds == direct.thresholds
    # the fusion's mid-point and scale at twice the trial's level (the gaps' 1 mm resolution)
    assert decided.thresholds["gap_fusion"]["gap_mid_m"] == pytest.approx(2.0 * MIN_GAP_LEVEL_M)
    assert decided.thresholds["gap_fusion"]["gap_scale_m"] == pytest.approx(1.2 * MIN_GAP_LEVEL_M)
    # by default only a fusion that reads the level has the fit read it: the built-in rigid
    # fusion (a fixed mid-point) fits once, as before
    for det in (replace(rigid, rigid_calibration=False), replace(rigid, ground="deformable"),
                replace(rigid, rigid_calibration=None)):
        assert det.fit(motion).compliance is None
        assert det.detect(motion).thresholds["joint_compliance_rad_per_nm"] is None


def test_the_gap_level_and_the_fusion_in_its_units() -> None:
    """The gap level is the least mean gap of the loaded links (at least what the gaps
    resolve); the leave-out study offers rigid fusions in units of it, whose mid-point and
    scale follow each trial's own level."""
    from cobra_twin.estimation.contacts import score_family as sf

    grid = (0.0, 0.004, 0.008)
    level = JointCompliance(0.004, grid, (0.009, 0.003, 0.005), 10)
    assert level.gap_level_m == 0.003 and gap_level(level).depth_m == 0.003
    assert JointCompliance(0.0, grid, (1e-5, 0.1, 0.1), 10).gap_level_m == MIN_GAP_LEVEL_M
    assert np.isnan(gap_level(None).depth_m)
    assert np.isnan(gap_level(JointCompliance(0.0, grid, (np.nan,) * 3, 0)).depth_m)

    # the study's candidates in level units on rigid ground, in depth units on sand
    rigid, sand = sf.depth_candidates("rigid", 0.01), sf.depth_candidates("deformable", 0.04)
    assert {c.depth_fraction for c in rigid} == set(sf.GRID["level_fraction"])
    assert {c.depth_fraction for c in sand} == set(sf.GRID["depth_fraction"])
    fusion = next(c for c in rigid if c.depth_fraction == 2.0)
    at = fusion.at_depth(0.0025)  # a trial whose loaded links sit 2.5 mm above the plane
    assert at.gap_mid_m == pytest.approx(0.005) and at.gap_scale_m / at.gap_mid_m == pytest.approx(
        fusion.gap_scale_m / fusion.gap_mid_m)
