"""The twin: determinism, contact truth, latch, sinkage on sand and rigid ground, plug points."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

pytest.importorskip("pybullet")

from cobra_twin.contract import GRAVITY_MPS2 as G  # noqa: E402
from cobra_twin.errors import ConfigError  # noqa: E402
from cobra_twin.model.kinematics import face_points, pose_matrix  # noqa: E402
from cobra_twin.model.spec import COBRA  # noqa: E402
from cobra_twin.sim.placement import shell_penetration_m  # noqa: E402
from cobra_twin.sim.terrain import make_terrain  # noqa: E402
from cobra_twin.sim.twin import SimConfig, Twin  # noqa: E402



@dataclass(frozen=True)
class Wave:
    """A small travelling wave on both axes (the test's own gait, independent of gaits.py)."""

    name: str = "test_wave"
    freq_hz: float = 0.5
    latched: bool = False
    amp_rad: float = math.radians(25.0)

    def targets(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)[:, None]
        k = np.arange(COBRA.n_joints)[None, :]
        ramp = np.clip(t / 0.5, 0.0, 1.0)
        return ramp * self.amp_rad * np.sin(2 * math.pi * self.freq_hz * t - 0.8 * k)


@dataclass(frozen=True)
class Still:
    name: str = "still"
    freq_hz: float = 0.0
    latched: bool = False

    def targets(self, t_s: np.ndarray) -> np.ndarray:
        return np.zeros((np.asarray(t_s).size, COBRA.n_joints))


def _link_T(run) -> np.ndarray:
    L = run.links
    pos = np.stack([L[[f"x_{i:02d}_m", f"y_{i:02d}_m", f"z_{i:02d}_m"]].to_numpy() for i in range(12)], 1)
    quat = np.stack([L[[f"qx_{i:02d}", f"qy_{i:02d}", f"qz_{i:02d}", f"qw_{i:02d}"]].to_numpy()
                     for i in range(12)], 1)
    T = pose_matrix(pos, quat)
    # the links table holds centres; move to link frames (centre is -L/2 along x, head at 0)
    off = np.array([0.0] + [COBRA.module_length_m / 2] * 11)
    T[..., :3, 3] += T[..., :3, 0] * off[:, None]
    return T


def test_same_inputs_same_run_and_seed_matters() -> None:
    cfg = SimConfig(record_hz=100.0, friction_spread=0.2)
    a = Twin(config=cfg).run(Wave(), 0.6)
    b = Twin(config=cfg).run(Wave(), 0.6)
    for name in ("head", "links", "joints", "contacts", "power"):
        assert getattr(a, name).equals(getattr(b, name)), name
    c = Twin(config=cfg).run(Wave(), 0.6, seed=7)
    assert not a.joints.equals(c.joints)
    assert a.info["link_mu"] != c.info["link_mu"]


def test_rest_on_rigid_contact_truth_and_sinkage() -> None:
    terrain = make_terrain("rigid")
    run = Twin(terrain=terrain, config=SimConfig(record_hz=50.0)).run(Still(), 1.0)
    late = run.t_s > 0.5
    fn = run.contacts.filter(regex=r"^fn_").to_numpy()[late]
    assert fn.sum(axis=1) == pytest.approx(COBRA.total_mass_kg * G, rel=0.02)
    assert run.contacts.filter(like="contact_").to_numpy()[late].all()
    # every module carries about its own weight; none sinks 2 mm into stiff ground
    assert fn.mean(axis=0) == pytest.approx(0.6 * G, rel=0.35)
    depth = shell_penetration_m(COBRA, _link_T(run), terrain)[late]
    assert depth.max() < 2e-3


def test_sand_sinkage_at_rest_is_rft_and_centimetres_in_a_gait() -> None:
    sand, rigid = make_terrain("sand"), make_terrain("rigid")
    depth = {}
    for terrain in (sand, rigid):
        run = Twin(terrain=terrain, config=SimConfig(record_hz=50.0)).run(Still(), 1.2)
        depth[terrain.name] = shell_penetration_m(COBRA, _link_T(run), terrain)[run.t_s > 0.8].mean()
        fn = run.contacts.filter(regex=r"^fn_").to_numpy()[run.t_s > 0.8]
        assert fn.sum(axis=1) == pytest.approx(COBRA.total_mass_kg * G, rel=0.05)
    # at rest the flat sinks what the RFT support predicts, m g / k (relative to rigid ground,
    # which takes out the collision margin and the 4e4 N/m of a flat link on it)
    expect = 0.6 * G * (1.0 / sand.link_stiffness_n_per_m - 1.0 / 4.0e4)
    assert depth["sand"] - depth["rigid"] == pytest.approx(expect, rel=0.25)
    # in a sidewinding gait the few links carrying the weight sink centimetres
    from cobra_twin.sim.gaits import make_gait

    run = Twin(terrain=sand, config=SimConfig(record_hz=100.0)).run(make_gait("gait1", freq_hz=0.4), 5.0)
    d = shell_penetration_m(COBRA, _link_T(run), sand)[run.t_s > 3.0]
    c = run.contacts.filter(like="contact_").to_numpy()[run.t_s > 3.0]
    assert 0.005 < d[c].mean() < 0.03


def test_hex_ring_latch_holds_and_rolls_downhill() -> None:
    from cobra_twin.sim.gaits import make_gait

    gait = make_gait("hex_ring")
    run = Twin(terrain=make_terrain("slope", angle_deg=10.0),
               config=SimConfig(record_hz=100.0)).run(gait, 2.5)
    assert run.info["latch"] and run.info["latch_gap_start_m"] < 1e-9
    head, tail = face_points(COBRA, _link_T(run))
    gap = np.linalg.norm(head - tail, axis=-1)
    assert gap.max() < 5e-3
    x = run.links.filter(regex=r"^x_\d\d_m").to_numpy().mean(axis=1)
    z = run.links.filter(regex=r"^z_\d\d_m").to_numpy().mean(axis=1)
    assert x[-1] - x[0] > 0.5  # rolls down the slope (+x)
    assert z[-1] < z[0] - 0.5 * (x[-1] - x[0]) * math.tan(math.radians(10))


def test_servo_plug_point_and_errors() -> None:
    class Limp:
        def reset(self, n_joints: int, dt_s: float, rng: np.random.Generator) -> None:
            self.n = n_joints

        def torque_nm(self, qcmd, dqcmd, q, dq):
            return np.zeros(self.n)

    run = Twin(servo=Limp(), config=SimConfig(record_hz=100.0)).run(Wave(), 0.5)
    assert np.all(run.joints.filter(like="tau_").to_numpy() == 0.0)
    with pytest.raises(ConfigError, match="record_hz"):
        SimConfig(record_hz=300.0)

    @dataclass(frozen=True)
    class Bad(Still):
        def targets(self, t_s: np.ndarray) -> np.ndarray:
            return np.zeros((np.asarray(t_s).size, 3))

    with pytest.raises(ConfigError, match="shape"):
        Twin().run(Bad(), 0.1)


def test_heightfield_start_on_bumps() -> None:
    x = np.linspace(-2, 2, 41)
    heights = 0.05 * np.sin(2 * x)[None, :] * np.ones((21, 1))  # ridges across x
    terrain = make_terrain("heightfield", heights_m=heights, cell_m=0.1)
    run = Twin(terrain=terrain, config=SimConfig(record_hz=50.0)).run(Still(), 1.0)
    depth = shell_penetration_m(COBRA, _link_T(run), terrain)
    assert depth[0].max() == pytest.approx(-1e-3, abs=1e-4)  # placed 1 mm above the surface
    assert depth[-1].max() < 3e-3  # settled onto it, not through it
    fn = run.contacts.filter(regex=r"^fn_").to_numpy()[run.t_s > 0.6]
    assert fn.sum(axis=1).mean() == pytest.approx(COBRA.total_mass_kg * G, rel=0.1)


@pytest.mark.slow
def test_sand_costs_advance_per_cycle() -> None:
    from cobra_twin.sim.gaits import make_gait

    gait = make_gait("gait1")
    adv = {}
    for name in ("rigid", "sand"):
        run = Twin(terrain=make_terrain(name)).run(gait, 12.0)
        y = run.links.filter(regex=r"^y_\d\d_m").to_numpy().mean(axis=1)
        x = run.links.filter(regex=r"^x_\d\d_m").to_numpy().mean(axis=1)
        i0 = np.searchsorted(run.t_s, 12.0 - 3 / gait.freq_hz)
        adv[name] = float(np.hypot(x[-1] - x[i0], y[-1] - y[i0]))
    assert 0.0 < adv["sand"] < adv["rigid"]


def test_snake_starts_lying_on_a_slope() -> None:
    terrain = make_terrain("slope", angle_deg=10.0)
    run = Twin(terrain=terrain, config=SimConfig(record_hz=100.0)).run(Still(), 0.3)
    depth = shell_penetration_m(COBRA, _link_T(run), terrain)
    assert depth[0] == pytest.approx(np.full(12, -1e-3), abs=2e-4)  # every module 1 mm above
    assert run.contacts.filter(like="contact_").to_numpy()[-1].sum() >= 10  # then resting on it


def test_hex_ring_tip_release_falls_forward_on_level_ground() -> None:
    from cobra_twin.sim.gaits import make_gait

    run = Twin(terrain=make_terrain("rigid"), config=SimConfig(record_hz=50.0)).run(make_gait("hex_ring"), 3.0)
    x = run.links.filter(regex=r"^x_\d\d_m").to_numpy().mean(axis=1)
    # one tip onto the next side (hull side ~0.32 m): the centre of mass ends over its middle,
    # about half a side minus the start's offset past the corner further on
    assert 0.10 < x[-1] - x[0] < 0.20
    assert abs(x[-1] - x[-10]) < 2e-3  # and stays there
    rest = Twin(terrain=make_terrain("rigid"),
                config=SimConfig(record_hz=50.0, hex_release="rest")).run(make_gait("hex_ring"), 1.0)
    xr = rest.links.filter(regex=r"^x_\d\d_m").to_numpy().mean(axis=1)
    assert abs(xr[-1] - xr[0]) < 0.01


def test_rotations_are_the_textbook_formula_entry_by_entry() -> None:
    """``_rotations`` (shared products, whole-array entries) gives the per-entry formula's bits."""
    from scipy.spatial.transform import Rotation

    from cobra_twin.sim.twin import _rotations

    q = Rotation.random(64, random_state=3).as_quat()  # xyzw, unit
    x, y, z, w = q.T
    want = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                     2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                     2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=1).reshape(-1, 3, 3)
    got = _rotations(q)
    assert np.array_equal(got, want)
    assert np.allclose(got, Rotation.from_quat(q).as_matrix(), atol=1e-14)
