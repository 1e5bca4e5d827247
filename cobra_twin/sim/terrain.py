"""Terrains of the twin as values: rigid ground, sand, planar slopes and heightfields.

Every terrain builds its ground body in a given PyBullet client, says how high the surface
is at (x, y), and may push on the robot's links each step (sand's granular drag).

Friction. PyBullet has one Coulomb coefficient per contact (static = kinetic; the pair's
coefficient is the product of the two bodies' values; the robot's links are set to 1.0,
times the per-link spread, so the ground's ``mu`` is the pair's coefficient). The paper's
simulator ("Simulations") uses a smooth stick-slip law with mu_s 0.7, mu_k 0.5 and
v_crit 1e-3 m/s: at any slip faster than 1 mm/s it is at mu_k. The default ``mu`` is the
kinetic 0.5: the sliding parts of a gait (which set the mechanical power and the slip)
slide at mu_k in the paper's law, and PyBullet's solver holds a sticking contact up to
mu N anyway. This underestimates the stick limit by 0.2 N per N of load; pass mu=0.7 for
the other bound.

Contact compliance. The paper's ground is a Hunt-Crossley compliance, k_n 1e4 N/m and
d_n 1e3 N s/m, one force per link-ground pair. PyBullet applies ``contactStiffness`` /
``contactDamping`` per contact POINT, and a link has one to four points (corner, edge or
its flat underside on a plane). The rigid terrains apply the paper's values per point:
a link on a corner gets exactly the paper's contact, one lying flat is up to 4x stiffer.
Dividing by four instead (the paper's values for a flat-lying link) leaves a link resting
on an edge a quarter as stiff and lets sidewinding sink 5 mm on average (11 mm peaks) into
"rigid" ground; per point it is under 1 mm (3.5 mm peaks), and the peak normal force per
link in the paper's sidewinding (219 N) is met within 20 %. Sand, whose support is an area
law, divides its per-link stiffness by the contact points of a flat-lying link
(``points_per_link``), see ``sand``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import pybullet as p
from numpy.typing import ArrayLike, NDArray

from cobra_twin.errors import ConfigError, SimulationError
from cobra_twin.sim.ground import (
    CONTACT_POINTS_PER_LINK,
    FlatGround,
    LinkForces,
    ShellGeometry,
    Terrain,
    check_positive,
    flat_normal,
    plane_body,
    set_ground_contact,
)
from cobra_twin.sim.sand import SandTerrain

# the shared records stay importable from here, where callers have always found them
__all__ = ["CONTACT_POINTS_PER_LINK", "TERRAINS", "FlatGround", "HeightfieldTerrain", "LinkForces",
           "RigidTerrain", "SandTerrain", "ShellGeometry", "SlopeTerrain", "Terrain", "make_terrain"]


@dataclass(frozen=True)
class RigidTerrain(FlatGround):
    """Level, stiff ground (the paper's contact law, per PyBullet contact point).

    ``stiffness_n_per_m`` / ``damping_ns_per_m`` are per contact point (the paper's k_n,
    d_n); None for both gives PyBullet's default hard (ERP-based) contact.
    """

    mu: float = 0.5
    stiffness_n_per_m: float | None = 1.0e4
    damping_ns_per_m: float | None = 1.0e3
    name: str = "rigid"
    has_drag: bool = False

    def __post_init__(self) -> None:
        check_positive(self.name, mu=self.mu, stiffness_n_per_m=self.stiffness_n_per_m,
                        damping_ns_per_m=self.damping_ns_per_m)
        if (self.stiffness_n_per_m is None) != (self.damping_ns_per_m is None):
            raise ConfigError("terrain rigid: give both stiffness_n_per_m and damping_ns_per_m, or neither")

    def _point_kd(self, points_per_link: int = CONTACT_POINTS_PER_LINK) -> tuple[float | None, float | None]:
        # per contact point whatever the collision shape (module doc): points_per_link unused
        return self.stiffness_n_per_m, self.damping_ns_per_m

    def build(self, client_id: int, points_per_link: int = CONTACT_POINTS_PER_LINK) -> int:
        return self._build_plane(client_id, self.mu, *self._point_kd(points_per_link))


    def drag_forces(self, centre_m: NDArray[np.float64], R_world_link: NDArray[np.float64],
                    v_mps: NDArray[np.float64], w_radps: NDArray[np.float64],
                    shell: ShellGeometry) -> LinkForces | None:
        return None

    def info(self) -> dict[str, Any]:
        return {"terrain": self.name, "mu": self.mu, "stiffness_n_per_m": self.stiffness_n_per_m,
                "damping_ns_per_m": self.damping_ns_per_m}


@dataclass(frozen=True)
class SlopeTerrain:
    """A rigid plane inclined by ``angle_deg``, descending toward world +x (z = -x tan a)."""

    angle_deg: float = 10.0
    mu: float = 0.5
    stiffness_n_per_m: float | None = 1.0e4
    damping_ns_per_m: float | None = 1.0e3
    name: str = "slope"
    has_drag: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.angle_deg) and -80.0 < self.angle_deg < 80.0):
            raise ConfigError(f"terrain slope: angle_deg is {self.angle_deg}; use a value in (-80, 80)")
        RigidTerrain(self.mu, self.stiffness_n_per_m, self.damping_ns_per_m)  # same checks

    @property
    def angle_rad(self) -> float:
        return math.radians(self.angle_deg)

    def build(self, client_id: int, points_per_link: int = CONTACT_POINTS_PER_LINK) -> int:
        a = self.angle_rad
        quat = (0.0, math.sin(a / 2.0), 0.0, math.cos(a / 2.0))  # rotate the plane about +y
        body = plane_body(client_id, quat)
        kd = RigidTerrain(self.mu, self.stiffness_n_per_m, self.damping_ns_per_m)._point_kd(points_per_link)
        set_ground_contact(client_id, body, self.mu, *kd)
        return body

    def height_at(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
        x = np.asarray(x_m, dtype=np.float64)
        h: NDArray[np.float64] = -np.tan(self.angle_rad) * np.broadcast_to(x, np.broadcast(x, np.asarray(y_m)).shape)
        return h

    def normal_at(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
        a = self.angle_rad
        out = flat_normal(x_m, y_m)
        out[..., 0] = math.sin(a)
        out[..., 2] = math.cos(a)
        return out

    def drag_forces(self, centre_m: NDArray[np.float64], R_world_link: NDArray[np.float64],
                    v_mps: NDArray[np.float64], w_radps: NDArray[np.float64],
                    shell: ShellGeometry) -> LinkForces | None:
        return None

    def info(self) -> dict[str, Any]:
        return {"terrain": self.name, "angle_deg": self.angle_deg, "mu": self.mu,
                "stiffness_n_per_m": self.stiffness_n_per_m, "damping_ns_per_m": self.damping_ns_per_m}


@dataclass(frozen=True)
class HeightfieldTerrain:
    """Rigid ground from an elevation grid (a field site's map).

    ``heights_m[iy, ix]`` is the height of grid point (x0 + ix cell, y0 + iy cell); by
    default the grid is centred on the world origin. Between grid points the surface is
    Bullet's triangulation (diagonal from (ix+1, iy) to (ix, iy+1), checked
    against PyBullet ray casts in the tests), and ``height_at``
    interpolates on the same triangles. Outside the grid ``height_at`` clamps to the edge.
    """

    heights_m: Any = None
    cell_m: float = 0.1
    origin_xy_m: tuple[float, float] | None = None
    mu: float = 0.5
    stiffness_n_per_m: float | None = 1.0e4
    damping_ns_per_m: float | None = 1.0e3
    name: str = "heightfield"
    has_drag: bool = False
    _grid: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.heights_m is None:
            raise ConfigError("terrain heightfield: pass heights_m, a 2-D array of heights in m")
        grid = np.array(self.heights_m, dtype=np.float64)
        if grid.ndim != 2 or min(grid.shape) < 2 or not np.all(np.isfinite(grid)):
            raise ConfigError(
                f"terrain heightfield: heights_m must be a finite 2-D array of at least 2x2, got shape {grid.shape}"
            )
        check_positive(self.name, cell_m=self.cell_m)
        RigidTerrain(self.mu, self.stiffness_n_per_m, self.damping_ns_per_m)
        grid.setflags(write=False)
        object.__setattr__(self, "_grid", grid)

    @property
    def origin(self) -> tuple[float, float]:
        if self.origin_xy_m is not None:
            return (float(self.origin_xy_m[0]), float(self.origin_xy_m[1]))
        ny, nx = self._grid.shape
        return (-(nx - 1) * self.cell_m / 2.0, -(ny - 1) * self.cell_m / 2.0)

    def build(self, client_id: int, points_per_link: int = CONTACT_POINTS_PER_LINK) -> int:
        grid = self._grid
        ny, nx = grid.shape
        try:
            shape = p.createCollisionShape(
                p.GEOM_HEIGHTFIELD, meshScale=[self.cell_m, self.cell_m, 1.0],
                heightfieldData=grid.ravel().tolist(), numHeightfieldRows=nx,
                numHeightfieldColumns=ny, physicsClientId=client_id)
        except p.error as err:
            raise SimulationError(f"PyBullet refused the {ny}x{nx} heightfield: {err}") from err
        x0, y0 = self.origin
        # Bullet centres the field on its bounding box: shift it so grid (0,0) lands at (x0,y0)
        pos = [x0 + (nx - 1) * self.cell_m / 2.0, y0 + (ny - 1) * self.cell_m / 2.0,
               (float(grid.min()) + float(grid.max())) / 2.0]
        body: int = p.createMultiBody(0.0, shape, -1, pos, [0, 0, 0, 1], physicsClientId=client_id)
        kd = RigidTerrain(self.mu, self.stiffness_n_per_m, self.damping_ns_per_m)._point_kd(points_per_link)
        set_ground_contact(client_id, body, self.mu, *kd)
        return body

    def _cell(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64],
                                                           NDArray[np.float64], NDArray[np.float64]]:
        ny, nx = self._grid.shape
        x0, y0 = self.origin
        gx = np.clip((np.asarray(x_m, dtype=np.float64) - x0) / self.cell_m, 0.0, nx - 1.0)
        gy = np.clip((np.asarray(y_m, dtype=np.float64) - y0) / self.cell_m, 0.0, ny - 1.0)
        ix = np.minimum(np.floor(gx).astype(np.int64), nx - 2)
        iy = np.minimum(np.floor(gy).astype(np.int64), ny - 2)
        return ix, iy, gx - ix, gy - iy

    def height_at(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
        ix, iy, fx, fy = self._cell(x_m, y_m)
        g = self._grid
        h00, h10 = g[iy, ix], g[iy, ix + 1]
        h01, h11 = g[iy + 1, ix], g[iy + 1, ix + 1]
        lower = fx + fy < 1.0  # triangle (0,0)-(1,0)-(0,1), else (1,1)-(0,1)-(1,0)
        return np.where(lower, h00 + fx * (h10 - h00) + fy * (h01 - h00),
                        h11 + (1.0 - fx) * (h01 - h11) + (1.0 - fy) * (h10 - h11))

    def normal_at(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
        ix, iy, fx, fy = self._cell(x_m, y_m)
        g = self._grid
        h00, h10 = g[iy, ix], g[iy, ix + 1]
        h01, h11 = g[iy + 1, ix], g[iy + 1, ix + 1]
        lower = fx + fy < 1.0
        dhdx = np.where(lower, h10 - h00, h11 - h01) / self.cell_m
        dhdy = np.where(lower, h01 - h00, h11 - h10) / self.cell_m
        n = np.stack([-dhdx, -dhdy, np.ones_like(dhdx)], axis=-1)
        unit: NDArray[np.float64] = n / np.linalg.norm(n, axis=-1, keepdims=True)
        return unit

    def drag_forces(self, centre_m: NDArray[np.float64], R_world_link: NDArray[np.float64],
                    v_mps: NDArray[np.float64], w_radps: NDArray[np.float64],
                    shell: ShellGeometry) -> LinkForces | None:
        return None

    def info(self) -> dict[str, Any]:
        ny, nx = self._grid.shape
        return {"terrain": self.name, "grid": f"{ny}x{nx}", "cell_m": self.cell_m, "mu": self.mu,
                "h_min_m": float(self._grid.min()), "h_max_m": float(self._grid.max())}


TERRAINS: dict[str, Callable[..., Terrain]] = {
    "rigid": RigidTerrain,
    "sand": SandTerrain,
    "slope": SlopeTerrain,
    "heightfield": HeightfieldTerrain,
}


def make_terrain(name: str, **params: Any) -> Terrain:
    """Build a terrain by registry name (``rigid``, ``sand``, ``slope``, ``heightfield``).

    Raises
    ------
    ConfigError for an unknown name or parameter.
    """
    if name not in TERRAINS:
        raise ConfigError(f"unknown terrain {name!r}; choose one of {sorted(TERRAINS)}")
    try:
        return TERRAINS[name](**params)
    except TypeError as err:
        raise ConfigError(f"terrain {name!r}: bad parameters {sorted(params)}: {err}") from err
