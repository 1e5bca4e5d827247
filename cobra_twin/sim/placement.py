"""Where the robot starts: its head pose for a given posture on a given terrain.

Snake gaits start lying on the surface: the head frame's z along the surface normal at
the start point, its x along the projection of the requested heading, lifted so that the
lowest point of any shell sits ``clearance_m`` above the surface.

Latched postures (hex-ring) start standing: the ring plane vertical and containing the
downhill direction, resting on one side. On a 10 deg slope a regular hexagon at rest does
not tip (it would need more than 30 deg), and the paper says the ring is set going by
shifting its centre of mass. The twin does the equivalent once, at release: ``tip`` turns
the resting ring about its downhill corner until its centre of mass is ``tip_margin_rad``
past that corner (a ring that has just been nudged over, at rest); ``rest`` leaves it
standing on its side.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import SimulationError
from cobra_twin.model.kinematics import link_centres, link_poses
from cobra_twin.model.spec import CobraSpec
from cobra_twin.model.urdf import shell_vertices
from cobra_twin.sim.terrain import Terrain


def surface_frame(normal: NDArray[np.float64], heading_rad: float = 0.0) -> NDArray[np.float64]:
    """(3, 3) rotation whose z is ``normal`` and whose x is the heading projected on the surface."""
    n = normal / np.linalg.norm(normal)
    h = np.array([math.cos(heading_rad), math.sin(heading_rad), 0.0])
    x = h - (h @ n) * n
    if np.linalg.norm(x) < 1e-9:
        raise SimulationError("the surface is vertical along the heading; pick another start")
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(n, x), n])


def shell_points(spec: CobraSpec, T_world_link: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n_modules * V, 3) world positions of every shell vertex."""
    v = shell_vertices(spec)  # about the link centre
    centres = link_centres(spec, T_world_link)
    R = T_world_link[:, :3, :3]
    result: NDArray[np.float64] = (centres[:, None, :] + np.einsum("lij,vj->lvi", R, v)).reshape(-1, 3)
    return result


def _lift_onto(points: NDArray[np.float64], terrain: Terrain, clearance_m: float) -> float:
    gap = points[:, 2] - terrain.height_at(points[:, 0], points[:, 1])
    return clearance_m - float(gap.min())


def snake_start(spec: CobraSpec, q0: NDArray[np.float64], terrain: Terrain,
                xy_m: tuple[float, float], heading_rad: float, clearance_m: float) -> NDArray[np.float64]:
    """(4, 4) head pose: posture ``q0`` lying on the surface at ``xy_m``."""
    T = np.eye(4)
    x0, y0 = xy_m
    T[:3, :3] = surface_frame(terrain.normal_at(x0, y0), heading_rad)
    T[:3, 3] = [x0, y0, float(terrain.height_at(x0, y0))]
    for _ in range(3):  # a heightfield's height varies along the body: iterate the lift
        pts = shell_points(spec, link_poses(spec, q0, T))
        dz = _lift_onto(pts, terrain, clearance_m)
        T[2, 3] += dz
        if abs(dz) < 1e-6:
            break
    return T


def _ring_in_plane(spec: CobraSpec, q0: NDArray[np.float64]) -> NDArray[np.float64]:
    """(4, 4) head pose putting the ring's plane on the x-z plane (head at the origin)."""
    T_links = link_poses(spec, q0)
    c = link_centres(spec, T_links)
    _, _, vt = np.linalg.svd(c - c.mean(axis=0))
    n = vt[2]
    if n @ T_links[0, :3, 1] < 0:
        n = -n
    # rotation taking n to +y, keeping the head's x as close to +x as possible
    x = T_links[0, :3, 0] - (T_links[0, :3, 0] @ n) * n
    x /= np.linalg.norm(x)
    R_ring = np.column_stack([x, n, np.cross(x, n)])  # ring axes in head coordinates
    T = np.eye(4)
    T[:3, :3] = R_ring.T
    return T


def _hull_2d(pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """Convex hull (H, 2), counter-clockwise in (x, z), Andrew's monotone chain."""
    P = sorted(map(tuple, np.round(pts, 9)))
    def cross(o: tuple[float, ...], a: tuple[float, ...], b: tuple[float, ...]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    lower: list[tuple[float, ...]] = []
    for q in P:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list[tuple[float, ...]] = []
    for q in reversed(P):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.asarray(lower[:-1] + upper[:-1], dtype=np.float64)


def _rot_y(a: float) -> NDArray[np.float64]:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def ring_start(spec: CobraSpec, q0: NDArray[np.float64], terrain: Terrain,
               xy_m: tuple[float, float], release: str, tip_margin_rad: float,
               clearance_m: float) -> NDArray[np.float64]:
    """(4, 4) head pose of a latched ring standing on the surface at ``xy_m`` (see module doc)."""
    x0, y0 = xy_m
    R_s = surface_frame(terrain.normal_at(x0, y0), 0.0)  # x: downhill on a slope
    T0 = _ring_in_plane(spec, q0)  # in the surface frame: ring in the x'-z' plane
    pts = shell_points(spec, link_poses(spec, q0, T0))
    masses = np.asarray(spec.module_masses_kg)
    com = (link_centres(spec, link_poses(spec, q0, T0)) * masses[:, None]).sum(0) / masses.sum()
    xz = pts[:, [0, 2]] - com[[0, 2]]
    # stand on the longest edge of the ring's convex hull (a hexagon's side: two modules'
    # flat undersides); among equal edges the one facing down in the folded pose
    hull = _hull_2d(xz)
    best_key, psi = None, 0.0
    for i in range(len(hull)):
        e = hull[(i + 1) % len(hull)] - hull[i]
        length = float(np.hypot(e[0], e[1]))
        n_out = np.array([e[1], -e[0]]) / max(length, 1e-12)  # hull is CCW: outward normal
        key = (round(length, 4), -round(float(n_out[1]), 4))
        if best_key is None or key > best_key:
            best_key, psi = key, math.atan2(n_out[1], n_out[0])
    a = psi + math.pi / 2.0  # R_y(a) turns the edge normal to -z
    R_turn = _rot_y(a)
    T1 = np.eye(4)
    T1[:3, :3] = R_turn @ T0[:3, :3]
    T1[:3, 3] = R_turn @ (T0[:3, 3] - com)  # centre of mass at the origin
    pts = shell_points(spec, link_poses(spec, q0, T1))
    zmin = pts[:, 2].min()
    if release == "tip":
        bottom = pts[pts[:, 2] < zmin + 1e-4]
        pivot = bottom[np.argmax(bottom[:, 0])]
        # gravity in the surface frame (downhill component along +x')
        g = R_s.T @ np.array([0.0, 0.0, -1.0])
        slope = math.atan2(g[0], -g[2])
        r = -pivot  # com (origin) relative to the pivot
        phi = math.atan2(-r[0], r[2]) - slope + tip_margin_rad
        R_tip = _rot_y(phi)
        T1[:3, :3] = R_tip @ T1[:3, :3]
        T1[:3, 3] = R_tip @ (T1[:3, 3] - pivot) + pivot
        pts = shell_points(spec, link_poses(spec, q0, T1))
        zmin = pts[:, 2].min()
    elif release != "rest":
        raise SimulationError(f"unknown hex release {release!r}; use 'tip' or 'rest'")
    T1[2, 3] += clearance_m - zmin
    # surface frame -> world, standing at (x0, y0) on the surface
    T = np.eye(4)
    T[:3, :3] = R_s @ T1[:3, :3]
    T[:3, 3] = R_s @ T1[:3, 3] + np.array([x0, y0, float(terrain.height_at(x0, y0))])
    # an uneven surface (heightfield) may rise into the ring away from the start point
    dz = _lift_onto(shell_points(spec, link_poses(spec, q0, T)), terrain, clearance_m)
    T[2, 3] += max(dz, 0.0)
    return T


def shell_penetration_m(spec: CobraSpec, T_world_link: NDArray[np.float64],
                        terrain: Terrain) -> NDArray[np.float64]:
    """(..., n_modules) depth (m) of each link's lowest shell vertex below the surface.

    Positive: that much of the shell is below the terrain surface (sinkage into sand,
    contact compliance on rigid ground); negative: the link is clear by that much.
    """
    T = np.asarray(T_world_link, dtype=np.float64)
    lead = T.shape[:-3]
    v = shell_vertices(spec)
    centres = link_centres(spec, T)
    pts = centres[..., None, :] + np.einsum("...lij,vj->...lvi", T[..., :3, :3], v)
    h = terrain.height_at(pts[..., 0], pts[..., 1])
    result: NDArray[np.float64] = (h - pts[..., 2]).max(axis=-1).reshape(lead + (spec.n_modules,))
    return result
