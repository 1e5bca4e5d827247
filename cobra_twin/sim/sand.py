"""Dry sand: compliant support (centimetre sinkage) plus granular resistive drag (RFT).

Model, in the spirit of resistive force theory (Li, Zhang & Goldman, Science 339, 1408,
2013: the stress on a small plate element in granular media is alpha(beta, gamma) times
its depth, independent of speed, with alpha from a 9-coefficient Fourier fit scaled by a
single material factor zeta):

- Vertical support: PyBullet's compliant contact (``contactStiffness`` /
  ``contactDamping`` on the sand body). The per-link stiffness is the RFT lift of the
  link's flat underside pressed straight down, k = zeta alpha_z(0, pi/2) A_flat
  (A_flat = module length x flat width; gamma = pi/2 is downward intrusion in Li et al.'s
  convention, alpha_z = 1.0 zeta N/cm^3), so that the sinkage is what RFT predicts for a
  flat plate: about 2 mm for a module at rest (700 Pa under its flat: RFT says loose sand
  carries that at a few mm), about a centimetre under the few links a sidewinding gait
  loads with the whole weight and pushes into the sand. Damping: ``damping_ratio`` of critical for one module on that spring
  (granular media dissipate, they do not bounce). Both are spread over PyBullet's contact
  points per link (see ``terrain``).
- Horizontal resistance: Coulomb friction of the contact (sheath on sand, ``mu``) plus the
  RFT drag on the leading face of each submerged part of a link ("bulldozing"): a
  vertical plate (beta = pi/2) moving horizontally (gamma = 0), stress zeta alpha_x
  times depth, integrated over the face's submerged area: F = zeta alpha_x w d^2 / 2
  against the horizontal velocity, with w the part's width across the motion and d its
  depth. Speed enters only through a tanh(|v| / v_reg) regularisation of the direction,
  as RFT is rate independent. Each link is cut into ``n_segments`` parts along its axis;
  a part's depth is the sand surface minus the lowest point of its shell cross-section.
  The force acts at two thirds of the depth (the centroid of a linear stress profile).
- Not modelled: the RFT lift on the leading face (alpha_z(pi/2, 0) = 0.037 zeta N/cm^3,
  under 10 % of alpha_x), the extra support of the round shell once it sinks past its flat,
  sand flow and memory of earlier tracks.

Rate dependence: none in the granular model, on purpose. Granular drag is speed
independent well past the gaits' speeds (Li et al. 2013; Brzinski & Durian, Soft Matter 6,
3038, 2010: torque on a rod rate independent at low speed, quadratic only at high rates;
the inertial term rho v^2 of Katsuragi & Durian, Nature Physics 3, 420, 2007, is about 6 % of
the RFT stress at 1 cm depth at 0.2 m/s), and rate-and-state friction of granular
layers (Dieterich 1979; Ruina 1983; Marone, Annu. Rev. Earth Planet. Sci. 26, 643, 1998:
a, b ~ 0.01) moves mu by under 0.01 for a 2x change of rate or dwell. Both were tried on
the paper's sand findings (that inertial term with rho 1600 kg/m^3; mu raised by 0.01 and
0.05) and change the advance per cycle by <= 0.15 %; the paper's
"slowing reduced slippage on both surfaces" is not a sand effect in this model
(``tests/sim/test_sand_findings.py`` has the measured grid and the xfails). The only
rate-dependent parts are the support's damping and the drag's tanh regularisation, both
numerical conveniences with < 2 % effect on the advance per cycle.

Defaults: zeta = 0.3 (loose dry sand, near Li et al.'s loosely packed poppy seeds, whose
coefficients are about 0.25 of the generic ones; the paper's volleyball-court sand is loose
and dry, 0.1-1 mm grains): a module at rest sinks 2.3 mm, links in contact during Gait 1
about 1.5 cm on average (2.6 cm at the 95th percentile). mu = 0.4 (neoprene sheath on dry
sand that yields under shear, below the rigid floor's 0.5), v_reg = 5 mm/s.

Contact truth on sand: a link is in contact when PyBullet's compliant contact with the
sand body carries a normal force on it (summed over its contact points); the drag is not
part of the normal force.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pybullet as p
from numpy.typing import ArrayLike, NDArray

from cobra_twin.errors import ConfigError
from cobra_twin.model.spec import COBRA
from cobra_twin.sim.ground import (
    CONTACT_POINTS_PER_LINK,
    FlatGround,
    LinkForces,
    ShellGeometry,
    check_positive,
)

# Li, Zhang & Goldman 2013, supplementary: generic coefficients, N/cm^3 at zeta = 1
RFT_GENERIC_N_PER_CM3 = {
    "A00": 0.206, "A10": 0.169, "B11": 0.212, "B01": 0.358, "Bm11": 0.055,
    "C11": -0.124, "C01": 0.253, "Cm11": 0.007, "D10": 0.088,
}
_CM3_TO_M3 = 1.0e6


def rft_alpha_n_per_m3(beta_rad: ArrayLike, gamma_rad: ArrayLike,
                       zeta: float = 1.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """RFT stress-per-depth (alpha_x, alpha_z), N/m^3, for plate angle beta and motion angle gamma.

    beta in [-pi/2, pi/2] is the plate's attack angle, gamma in [-pi/2, pi/2] the direction
    of motion in the vertical plane (0: horizontal, +pi/2: straight down into the medium,
    -pi/2: pulled straight out), alpha_z > 0 an upward stress. Li et al. 2013; the fit holds
    for gamma in [-pi/2, pi/2] (other directions follow by symmetry, not needed here).
    """
    c = RFT_GENERIC_N_PER_CM3
    b = np.asarray(beta_rad, dtype=np.float64)
    g = np.asarray(gamma_rad, dtype=np.float64)
    az = (c["A00"] + c["A10"] * np.cos(2 * b) + c["B11"] * np.sin(2 * b + g)
          + c["B01"] * np.sin(g) + c["Bm11"] * np.sin(-2 * b + g))
    ax = (c["C11"] * np.cos(2 * b + g) + c["C01"] * np.cos(g) + c["Cm11"] * np.cos(-2 * b + g)
          + c["D10"] * np.sin(2 * b))
    return zeta * ax * _CM3_TO_M3, zeta * az * _CM3_TO_M3


_ZX = np.array([2, 0])  # columns (z, x) of a (K, 3) array
_MINUS_PLUS = np.array([-1.0, 1.0])  # a - b as a + (-1) b: the same bits


@functools.lru_cache(maxsize=8)
def _segment_centres_m(n_segments: int, length_m: float) -> NDArray[np.float64]:
    """(S,) centres of a link's ``n_segments`` equal parts along its axis, from its centre, m (read-only)."""
    ds = length_m / n_segments
    s: NDArray[np.float64] = (np.arange(n_segments, dtype=np.float64) + 0.5) * ds - length_m / 2.0
    s.flags.writeable = False
    return s


def _flat_width_m(radius_m: float, flat_cut_m: float) -> float:
    off = radius_m - flat_cut_m
    return 2.0 * math.sqrt(radius_m ** 2 - off ** 2)


@dataclass(frozen=True)
class SandTerrain(FlatGround):
    """Level dry sand, surface at z = 0 (see module doc for the model and its defaults)."""

    zeta: float = 0.3
    mu: float = 0.4
    stiffness_n_per_m: float | None = None  # per link; None: from RFT (module doc)
    damping_ratio: float = 1.0
    n_segments: int = 3
    v_reg_mps: float = 0.005
    drag_scale: float = 1.0  # multiplies the RFT drag (1 = the model as documented)
    name: str = "sand"
    has_drag: bool = True
    # per-instance cache of face_alpha_n_per_m3, set in __post_init__ with object.__setattr__;
    # declared ClassVar so that it stays out of the dataclass fields (init, repr, eq)
    _face_alpha: ClassVar[float]

    def __post_init__(self) -> None:
        check_positive(self.name, zeta=self.zeta, mu=self.mu, damping_ratio=self.damping_ratio,
                        v_reg_mps=self.v_reg_mps, stiffness_n_per_m=self.stiffness_n_per_m)
        if not (isinstance(self.n_segments, int) and 1 <= self.n_segments <= 16):
            raise ConfigError(f"terrain sand: n_segments is {self.n_segments}; use an integer in 1..16")
        if not (math.isfinite(self.drag_scale) and self.drag_scale >= 0):
            raise ConfigError(f"terrain sand: drag_scale must be >= 0, got {self.drag_scale}")
        object.__setattr__(self, "_face_alpha", self.face_alpha_n_per_m3)

    @property
    def link_stiffness_n_per_m(self) -> float:
        """Vertical stiffness per link, N/m (RFT flat-plate lift unless given)."""
        if self.stiffness_n_per_m is not None:
            return float(self.stiffness_n_per_m)
        _, az = rft_alpha_n_per_m3(0.0, math.pi / 2.0, self.zeta)  # intrusion: gamma = +pi/2
        area = COBRA.module_length_m * _flat_width_m(COBRA.radius_m, COBRA.flat_bottom_cut_m)
        return float(abs(az) * area)

    @property
    def link_damping_ns_per_m(self) -> float:
        m = float(np.mean(COBRA.module_masses_kg))
        return self.damping_ratio * 2.0 * math.sqrt(self.link_stiffness_n_per_m * m)

    @property
    def face_alpha_n_per_m3(self) -> float:
        """zeta alpha_x(beta = pi/2, gamma = 0): leading-face drag per depth, N/m^3."""
        ax, _ = rft_alpha_n_per_m3(math.pi / 2.0, 0.0, self.zeta)
        return float(ax) * self.drag_scale

    def build(self, client_id: int, points_per_link: int = CONTACT_POINTS_PER_LINK) -> int:
        return self._build_plane(client_id, self.mu, self.link_stiffness_n_per_m / points_per_link,
                                 self.link_damping_ns_per_m / points_per_link)


    def drag_forces(self, centre_m: NDArray[np.float64], R_world_link: NDArray[np.float64],
                    v_mps: NDArray[np.float64], w_radps: NDArray[np.float64],
                    shell: ShellGeometry) -> LinkForces | None:
        """RFT leading-face drag on the submerged parts of the links.

        Parameters: link centres (n, 3), orientations (n, 3, 3), centre velocities (n, 3)
        and angular velocities (n, 3), world frame. Returns None when nothing is submerged.
        """
        n_seg = self.n_segments
        L = shell.length_m
        ds = L / n_seg
        s = _segment_centres_m(n_seg, L)  # (S,) along the link axis
        prof = shell.profile_yz_m
        # lowest point of each cross-section below the link axis (profile in link y-z)
        low = (R_world_link[:, 2, 1, None] * prof[None, :, 0]
               + R_world_link[:, 2, 2, None] * prof[None, :, 1]).min(axis=1)  # (n,)
        depth = -(centre_m[:, 2, None] + low[:, None] + R_world_link[:, 2, 0, None] * s[None, :])
        if depth.max() <= 0.0:  # surface at z = 0; nothing submerged: the common case
            return None
        li, si = np.nonzero(depth > 0.0)
        d = np.minimum(depth[li, si], 2.0 * shell.radius_m)
        axis = R_world_link[li, :, 0]  # (K, 3)
        r = axis * s[si, None]  # segment centre relative to the link centre
        w = w_radps[li]
        # horizontal x and y as the two columns of (K, 2) arrays (fewer numpy calls: this runs
        # every drag update). v + w x r, horizontal part (np.cross is slow on small arrays):
        # (v_x + w_y r_z - w_z r_y, v_y + w_z r_x - w_x r_z)
        vh = v_mps[li, :2] + w[:, 1:] * r[:, _ZX] - w[:, _ZX] * r[:, 1:]
        sq = vh * vh
        speed = np.sqrt(sq[:, 0] + sq[:, 1])
        u = vh * (1.0 / np.maximum(speed, 1e-12))[:, None]  # (ux, uy)
        # (|a_x u_y - a_y u_x|, |a_x u_x + a_y u_y|): |sin| and |cos| between axis and motion
        along, across = np.abs(axis[:, :1] * u[:, ::-1] + _MINUS_PLUS * (axis[:, 1:2] * u)).T
        off = np.maximum(shell.flat_offset_m - d, 0.0)
        chord = 2.0 * np.sqrt(np.maximum(shell.radius_m ** 2 - off * off, 0.0))
        width = ds * along + chord * across
        mag = self._face_alpha * width * d * d * 0.5 * np.tanh(speed / self.v_reg_mps)
        force = np.zeros((li.size, 3))
        force[:, :2] = -mag[:, None] * u
        point = centre_m[li] + r
        point[:, 2] = -2.0 * d / 3.0
        return LinkForces(li.astype(np.int64), point, force)

    def info(self) -> dict[str, Any]:
        return {"terrain": self.name, "zeta": self.zeta, "mu": self.mu,
                "stiffness_n_per_m": self.link_stiffness_n_per_m,
                "damping_ns_per_m": self.link_damping_ns_per_m, "n_segments": self.n_segments,
                "v_reg_mps": self.v_reg_mps, "drag_scale": self.drag_scale}


_SEVEN = np.arange(7)
HeldForces = list[tuple[int, list[float], list[float]]]
"""Per-link totals of a ``LinkForces`` as ``applyExternalForce`` takes them: (PyBullet link
index, world force (N), world point (m)), one entry per pushed link."""


def hold_link_forces(forces: LinkForces) -> HeldForces:
    """The sum of each link's forces, at their |F|-weighted mean point (the parts of one link
    push nearly parallel; this keeps the moment to first order at a third of the calls). Link 0
    (head) is PyBullet's base (-1). Computed once per drag update and re-applied on the steps
    in between (``drag_every``): the twin's hot loop then only calls ``applyExternalForce``."""
    links = forces.link
    if links.size == 0:
        return []
    n = int(links.max()) + 1
    mag = np.sqrt(np.einsum("ij,ij->i", forces.force_n, forces.force_n)) + 1e-12
    # one bincount for |F|, F and |F|-weighted point, bin (link, column): per bin the same
    # additions in the same order as a bincount per column
    cols = np.empty((links.size, 7))
    cols[:, 0] = mag
    cols[:, 1:4] = forces.force_n
    np.multiply(forces.point_m, mag[:, None], out=cols[:, 4:7])
    bins = (links[:, None] * 7 + _SEVEN).ravel()
    sums = np.bincount(bins, weights=cols.ravel(), minlength=7 * n).reshape(n, 7)
    w = sums[:, 0]
    used = np.flatnonzero(w > 0.0)
    pts = sums[used, 4:7] / w[used, None]
    return list(zip((used - 1).tolist(), sums[used, 1:4].tolist(), pts.tolist()))


def apply_held_forces(client_id: int, body: int, held: HeldForces) -> None:
    """applyExternalForce once per entry of ``held`` (world frame)."""
    for link, f, pt in held:
        p.applyExternalForce(body, link, f, pt, p.WORLD_FRAME, physicsClientId=client_id)


def apply_link_forces(client_id: int, body: int, forces: LinkForces) -> None:
    """``hold_link_forces`` then ``apply_held_forces``: one push per link, this step only."""
    apply_held_forces(client_id, body, hold_link_forces(forces))
