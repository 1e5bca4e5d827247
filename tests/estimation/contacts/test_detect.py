"""The detector registry and the naive baseline."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.detect import DETECTORS, make_detector
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.residual import MotionInput
from cobra_twin.model.spec import COBRA


def _motion(tau: np.ndarray) -> MotionInput:
    n = len(tau)
    z = np.zeros((n, 3))
    return MotionInput(np.arange(n) * 0.01, np.zeros((n, 11)), np.zeros((n, 11)), tau,
                       np.tile(np.eye(3), (n, 1, 1)), z, z)


def test_registry_names_and_errors() -> None:
    model = ChainModel.from_spec(COBRA)
    assert set(DETECTORS) == {"observer", "inverse-dynamics", "quasi-static", "threshold"}
    for name in DETECTORS:
        assert make_detector(name, model).name == name
    with pytest.raises(ContactError, match="unknown contact method"):
        make_detector("magic", model)


def test_threshold_baseline_follows_the_torque_of_a_links_joints() -> None:
    tau = np.ones((300, 11))
    tau[100:200, 4] = 5.0  # joint_05 sits between link_04 and link_05
    est = make_detector("threshold", ChainModel.from_spec(COBRA)).detect(_motion(tau), None)
    assert est.state[100:200, 4].all() and est.state[100:200, 5].all()
    assert not est.state[:100, 4].any() and not est.state[:, 0].any()
    tl = est.timeline()
    assert list(tl.columns[:2]) == ["t_s", "contact_00"] and "score_11" in tl
    assert est.events.query("link == 'link_04'")["event"].tolist() == ["onset", "liftoff"]


def test_lying_still_every_residual_method_puts_the_weight_on_the_ground() -> None:
    """Flat and still, torques zero: 70.6 N carried, spread over the links that touch."""
    model = ChainModel.from_spec(COBRA)
    for name in ("observer", "inverse-dynamics", "quasi-static"):
        est = make_detector(name, model).detect(_motion(np.zeros((200, 11))), None)
        total = est.forces.fn_n[100:].sum(axis=1)
        assert total == pytest.approx(model.total_mass_kg * GRAVITY_MPS2, rel=0.02), name


def test_ground_kind_comes_from_the_trial_metadata() -> None:
    from cobra_twin.estimation.contacts.detect import ground_kind

    assert ground_kind({"terrain": "rigid"}) == ground_kind({"terrain": " Rigid "}) == "rigid"
    assert ground_kind({"terrain": "sand"}) == "deformable"
    assert ground_kind({"terrain": "heightfield"}) == "rigid"  # rigid relief the fitted plane follows
    assert ground_kind({"terrain": "slope"}) is None and ground_kind({}) is None and ground_kind(None) is None
    with pytest.raises(ContactError, match="unknown ground"):
        make_detector("observer", ChainModel.from_spec(COBRA), ground="ice")


def test_on_rigid_ground_the_weight_still_lands_on_the_ground() -> None:
    """Flat and still: with the gap evidence on, the links at the ground (all of them, the body
    lying straight) are in contact and the fitted weight is unchanged."""
    model = ChainModel.from_spec(COBRA)
    est = make_detector("observer", model, ground="rigid").detect(_motion(np.zeros((200, 11))), None)
    assert est.thresholds["ground"] == "rigid"
    assert est.state[100:].all()
    assert est.forces.fn_n[100:].sum(axis=1) == pytest.approx(model.total_mass_kg * GRAVITY_MPS2, rel=0.02)


def test_deciding_from_one_force_fit_equals_detecting_again() -> None:
    """The leave-out grid decides many fusions from one fit: the same states as a full detect."""
    from dataclasses import replace

    from cobra_twin.estimation.contacts.detect import ResidualDetector
    from cobra_twin.estimation.contacts.events import GapFusion

    tau = np.zeros((300, 11))
    tau[120:220, 3:6] = 0.6  # a bend: some links take more load than others
    motion = _motion(tau)
    base = ResidualDetector(ChainModel.from_spec(COBRA), ground="deformable")
    fit = base.fit(motion)
    assert fit.depth is not None  # the deformable ground's fusion reads the trial's stance depth
    other = replace(base, fusion=GapFusion(gap_mid_m=0.02, gap_scale_m=0.01, switch_cost=5.0))
    for det in (base, other):
        direct, decided = det.detect(motion), det.decide(fit)
        assert np.array_equal(direct.state, decided.state)
        assert direct.thresholds == decided.thresholds


@pytest.mark.parametrize("ground", ["rigid", "deformable"])
def test_blocks_over_time_change_no_bit_of_the_detection(monkeypatch: pytest.MonkeyPatch, ground: str) -> None:
    """The chain state, the rigid-body terms and the force fit are computed block by block
    (residual.TERMS_BLOCK, isolate.CHUNK_SAMPLES): blocks of a few samples, misaligned with
    each other, give the residuals, forces, gaps, misfits and states of one block over the
    whole (moving, loaded) motion, bit for bit; on sand the stance depth's strided fit too."""
    import cobra_twin.estimation.contacts.isolate as iso
    import cobra_twin.estimation.contacts.residual as resid
    from cobra_twin.estimation.contacts.detect import ResidualDetector

    n = 260
    t = np.arange(n) * 0.01
    rng = np.random.default_rng(4)
    q = 0.4 * np.sin(2.0 * t[:, None] + rng.uniform(0, 6, 11)[None, :])
    tau = 0.3 * np.cos(3.0 * t[:, None] + rng.uniform(0, 6, 11)[None, :]) + rng.normal(0, 0.05, (n, 11))
    w = np.column_stack([0.1 * np.sin(t), 0.05 * np.cos(2 * t), 0.2 * np.sin(0.5 * t)])
    v = np.column_stack([0.05 * np.cos(t), 0.02 * np.sin(t), 0.01 * np.sin(3 * t)])
    R = np.tile(np.eye(3), (n, 1, 1))
    motion = MotionInput(t, q, np.gradient(q, t, axis=0), tau, R, w, v)
    model = ChainModel.from_spec(COBRA)

    def run() -> tuple[np.ndarray, ...]:
        fits = {name: ResidualDetector(model, name, ground=ground).fit(motion)
                for name in ("observer", "inverse-dynamics", "quasi-static")}
        est = ResidualDetector(model, "observer", ground=ground).decide(fits["observer"])
        assert est.forces is not None
        return (*(f.residual.r for f in fits.values()), est.state, est.forces.fn_n, est.forces.f_world_n,
                est.forces.gap_m, est.forces.fit_rms, np.array(est.thresholds["stance_depth_m"], float))

    monkeypatch.setattr(resid, "TERMS_BLOCK", 10**6)
    monkeypatch.setattr(iso, "CHUNK_SAMPLES", 10**6)
    whole = run()
    monkeypatch.setattr(resid, "TERMS_BLOCK", 7)
    monkeypatch.setattr(iso, "CHUNK_SAMPLES", 11)
    blocked = run()
    for k, (a, b) in enumerate(zip(whole, blocked)):
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), k
    assert whole[3].any() and not whole[3].all()  # some link-samples in contact, some not
