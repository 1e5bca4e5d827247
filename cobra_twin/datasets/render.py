"""Rectified stereo from the head camera, rendered with PyBullet's CPU renderer.

The render scene is not the physics scene: it lives in its own DIRECT client and replays
recorded link poses over a procedurally textured ground (sand-like or concrete-like, with
scattered rocks and a distant enclosure) so that a feature tracker finds corners, as it
would in the field. Cameras follow the D435i infrared pair (fields of view 87 deg x 58 deg,
50 mm baseline, rectified: both images share ``K``; the right camera sits 50 mm along +x of
the left optical frame). Images are grey (mono8), as on ``/camera/infra1/image_rect_raw``.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
import pybullet as p
from numpy.typing import NDArray

from cobra_twin.datasets.recording import (
    HEAD_FRAME,
    IMU_FRAME,
    LEFT_FRAME,
    RIGHT_FRAME,
    CameraCalibration,
    StaticTransform,
    StereoFrame,
)
from cobra_twin.errors import DatasetError

#: Resolutions the D435i infrared streams offer here (width, height).
RESOLUTIONS: dict[str, tuple[int, int]] = {"424x240": (424, 240), "848x480": (848, 480)}
_HFOV_DEG = 87.0  # D435i depth/infrared horizontal field of view (Intel datasheet)
_NEAR_M, _FAR_M = 0.01, 60.0
_GROUND_Z_M = 0.0  # the scene's ground surface (flat trials)
_LENS_RADIUS_M = 0.002  # D435i imager window, half height: below this the lens is covered
_BURIED_GREY = 14  # what a covered imager reads (dark, plus the read noise added later)
_TEXTURE_BLUR_TEXELS = {"sand": 1.5, "concrete": 1.5, "rock": 1.5, "wall": 2.0}
_ROCK_TEXEL_M = 0.0015  # rock texture resolution on the rock surface


# --- camera rig --------------------------------------------------------------------------------


class CameraRig(NamedTuple):
    """Head camera and IMU mounting, and the rectified intrinsics.

    Attributes
    ----------
    calibration : rectified stereo calibration (shared ``K``, baseline).
    T_head_left : (4, 4) pose of ``camera_infra1_optical_frame`` in ``head_link``.
    T_head_imu : (4, 4) pose of ``camera_imu_optical_frame`` in ``head_link``.
    """

    calibration: CameraCalibration
    T_head_left: NDArray[np.float64]
    T_head_imu: NDArray[np.float64]

    @property
    def T_left_right(self) -> NDArray[np.float64]:
        """(4, 4) pose of the right optical frame in the left one: +x by the baseline."""
        T = np.eye(4)
        T[0, 3] = self.calibration.baseline_m
        return T

    def tf_static(self) -> tuple[StaticTransform, ...]:
        """The three ``/tf_static`` entries the contract lists."""
        return (
            _static(HEAD_FRAME, LEFT_FRAME, self.T_head_left),
            _static(HEAD_FRAME, IMU_FRAME, self.T_head_imu),
            _static(LEFT_FRAME, RIGHT_FRAME, self.T_left_right),
        )


# optical frame (x right, y down, z forward) expressed in head_link (x forward, y left, z up)
R_HEAD_OPTICAL: NDArray[np.float64] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def d435i_rig(resolution: str = "424x240", head_half_length_m: float = 1.7 / 24) -> CameraRig:
    """The D435i in COBRA's head: lenses at the head's front face, looking forward.

    Parameters
    ----------
    resolution : ``"424x240"`` (default) or ``"848x480"``.
    head_half_length_m : distance from the head_link origin (module centre) to its front face.

    The left imager sits 25 mm left of the body axis and the right one 25 mm right; the IMU
    (BMI055 on the D435i board) sits near the left imager, offsets as on the board layout
    (a few mm), in the same optical orientation.
    """
    if resolution not in RESOLUTIONS:
        raise DatasetError(f"resolution {resolution!r} not offered; choose one of {sorted(RESOLUTIONS)}")
    width, height = RESOLUTIONS[resolution]
    f_px = 0.5 * width / math.tan(math.radians(_HFOV_DEG / 2.0))
    # Principal point of what ER_TINY_RENDERER draws (pixel centres at integer coordinates):
    # it samples pixel corners and flips rows, which puts the optical axis at column W/2 and
    # row H/2 - 1 (measured from the depth of a flat floor, tests/datasets/test_render.py).
    K = np.array([[f_px, 0.0, width / 2.0], [0.0, f_px, height / 2.0 - 1.0], [0.0, 0.0, 1.0]])
    baseline_m = 0.050
    T_head_left = np.eye(4)
    T_head_left[:3, :3] = R_HEAD_OPTICAL
    T_head_left[:3, 3] = (head_half_length_m + 0.004, baseline_m / 2.0, 0.0)
    T_left_imu = np.eye(4)
    T_left_imu[:3, 3] = (0.0057, 0.0052, -0.0117)  # optical-frame offset of the IMU die
    calib = CameraCalibration(width=width, height=height, K=K, baseline_m=baseline_m)
    return CameraRig(calib, T_head_left, T_head_left @ T_left_imu)


def _static(parent: str, child: str, T: NDArray[np.float64]) -> StaticTransform:
    q = rot_to_quat_xyzw(T[:3, :3])
    return StaticTransform(parent, child, tuple(float(v) for v in T[:3, 3]), tuple(float(v) for v in q))  # type: ignore[arg-type]


def rot_to_quat_xyzw(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """(3, 3) rotation -> (4,) unit quaternion (x, y, z, w), w >= 0 (via scipy)."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(R).as_quat()  # scipy's order is (x, y, z, w)
    return q if q[3] >= 0 else -q


# --- procedural textures -----------------------------------------------------------------------


def _pink_noise(rng: np.random.Generator, n: int, exponent: float) -> NDArray[np.float64]:
    """Periodic (tileable) noise with a 1/f^exponent spectrum, zero mean, unit std, (n, n)."""
    f = np.fft.fftfreq(n)
    r = np.hypot(*np.meshgrid(f, f))
    r[0, 0] = 1.0
    spec = (rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n))) / r**exponent
    spec[0, 0] = 0.0
    img = np.real(np.fft.ifft2(spec))
    result: NDArray[np.float64] = (img - img.mean()) / img.std()
    return result


def _speckles(rng: np.random.Generator, n: int, count: int, r_px: tuple[int, int]) -> NDArray[np.float64]:
    """Small round grains of random sign (aggregate, pebbles), (n, n) in [-1, 1]."""
    out = np.zeros((n, n), np.float64)
    for _ in range(count):
        c = rng.integers(0, n, 2)
        rad = int(rng.integers(r_px[0], r_px[1] + 1))
        cv2.circle(out, (int(c[0]), int(c[1])), rad, float(rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.0)), -1)
    return out


def make_texture(kind: str, seed: int, size_px: int = 1024) -> NDArray[np.uint8]:
    """A tileable RGB texture, (size_px, size_px, 3) uint8.

    ``kind``: ``sand`` (fine grain, wind ripples, tan), ``concrete`` (grey, aggregate
    speckles, a few cracks), ``rock`` (dark, high contrast) or ``wall`` (painted blocks).
    """
    rng = np.random.default_rng(seed)
    n = size_px
    if kind == "sand":
        y = np.arange(n)[:, None] * np.ones((1, n))
        warp = 12.0 * _pink_noise(rng, n, 1.8)
        ripples = np.sin(2 * np.pi * (y + warp) / (n / 24))
        # grains are finer than a pixel's footprint: little texel-scale noise (it would only
        # give corners that the steep floor parallax makes unmatchable)
        g = 0.5 * _pink_noise(rng, n, 1.2) + 0.25 * ripples + 0.1 * rng.normal(size=(n, n))
        g += 0.3 * _speckles(rng, n, 800, (1, 3))
        base, tint, contrast = 150.0, (1.0, 0.86, 0.62), 45.0
    elif kind == "concrete":
        g = 0.6 * _pink_noise(rng, n, 1.3) + 0.1 * rng.normal(size=(n, n)) + 0.4 * _speckles(rng, n, 1500, (1, 4))
        for _ in range(3):  # cracks: random walks drawn dark
            pts = np.cumsum(rng.normal(0, 8, size=(60, 2)), axis=0) + rng.integers(0, n, 2)
            cv2.polylines(g, [np.mod(pts, n).astype(np.int32)], False, -2.0, 1)
        base, tint, contrast = 135.0, (1.0, 1.0, 0.97), 40.0
    elif kind == "rock":
        g = 0.7 * _pink_noise(rng, n, 1.0) + 0.5 * rng.normal(size=(n, n)) + _speckles(rng, n, 800, (1, 5))
        base, tint, contrast = 95.0, (1.0, 0.92, 0.85), 55.0
    elif kind == "wall":
        # stretched once over a whole wall (never tiled: repeats would fool a stereo matcher);
        # content coarser than a pixel's footprint at wall range, so it does not alias
        g = np.asarray(cv2.GaussianBlur(_pink_noise(rng, n, 1.0), (0, 0), 3.0), np.float64) * 0.6
        for _ in range(220):  # posters, boxes, pipes, rocks: flat tones with sharp edges
            x0, y0 = rng.integers(0, n - 40, 2)
            w, h = rng.integers(12, 120, 2)
            cv2.rectangle(g, (int(x0), int(y0)), (int(x0 + w), int(y0 + h)), float(rng.uniform(-2.0, 2.0)), -1)
        base, tint, contrast = 120.0, (0.95, 1.0, 1.0), 40.0
    else:
        raise DatasetError(f"texture kind {kind!r} unknown; use sand, concrete, rock or wall")
    # The CPU renderer samples textures without mip-mapping: detail finer than a pixel's
    # footprint aliases differently in the two cameras and gives corners that match
    # nowhere. Band-limit every texture (a lens blurs as much anyway).
    g = np.asarray(cv2.GaussianBlur(g, (0, 0), _TEXTURE_BLUR_TEXELS[kind]), np.float64)  # float64 in, out
    g = g / max(float(g.std()), 1e-9)
    grey = base + contrast * g
    rgb = np.stack([grey * t for t in tint], axis=-1)
    return np.clip(rgb, 0, 255).astype(np.uint8)


# --- scene ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SceneConfig:
    """What the render scene holds besides the robot.

    Attributes
    ----------
    ground_texture : texture kind of the ground (``sand`` or ``concrete``).
    tile_m : ground texture repeat, m (1024 px per tile: 2 mm texels at 2 m).
    rocks_per_m2 : density of small rocks (2-6 cm) near the path (gravel: a camera 5 cm above
        the floor sees the floor so obliquely that its texture alone matches poorly between
        the two views; rocks and walls give the stereo features).
    boulders_per_m2 : density of larger rocks (8-25 cm).
    band_m : rocks lie within this distance of the head's path.
    keepout_m : boulders lie at least this far (plus their radius) from any link centre the
        robot visits, so that the body never passes through a boulder the physics does not
        know; pebbles (<= 3 cm, half buried) may lie under the shells, as gravel does.
    margin_m : how far around the recorded path the ground extends before the walls.
    enclosure : put textured walls (lab walls, crater rim) around the area, so the upper
        half of the image has features too.
    seed : textures and rock layout.
    """

    ground_texture: str = "concrete"
    tile_m: float = 2.0
    rocks_per_m2: float = 20.0
    boulders_per_m2: float = 1.0
    band_m: float = 3.0
    keepout_m: float = 0.1
    margin_m: float = 4.0
    enclosure: bool = True
    seed: int = 0

    @classmethod
    def for_terrain(cls, terrain: str, seed: int) -> SceneConfig:
        """Sand-like ground for ``sand``, concrete-like for everything else."""
        return cls(ground_texture="sand" if terrain == "sand" else "concrete", seed=seed)


class RenderedPair(NamedTuple):
    """Left/right mono8 images (H, W) and the left camera's metric depth (H, W), m."""

    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    depth_left_m: NDArray[np.float32]


def _icosphere(subdivide: bool = True) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """Unit icosahedron (12 vertices, 20 triangles), or subdivided once (42, 80)."""
    t = (1.0 + 5**0.5) / 2.0
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
         (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5),
         (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(x, float) / np.linalg.norm(x) for x in v]
    if not subdivide:
        return np.array(verts), np.array(f, np.int32)
    mid: dict[tuple[int, int], int] = {}

    def midpoint(a: int, b: int) -> int:
        key = (min(a, b), max(a, b))
        if key not in mid:
            m = verts[a] + verts[b]
            verts.append(m / np.linalg.norm(m))
            mid[key] = len(verts) - 1
        return mid[key]

    faces = []
    for a, b, c in f:
        ab, bc, ca = midpoint(a, b), midpoint(b, c), midpoint(c, a)
        faces += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
    return np.array(verts), np.array(faces, np.int32)


def _rock_mesh(rng: np.random.Generator, centres: NDArray[np.float64], radii: NDArray[np.float64],
               fine: bool) -> tuple[list[list[float]], list[int], list[list[float]], list[list[float]]]:
    """One mesh holding many lumpy, half-buried rocks (vertices, indices, uvs, normals).

    ``fine``: 80 facets per rock (boulders) instead of 20 (pebbles, a few pixels wide).
    """
    unit, faces = _icosphere(fine)
    verts, idx, uvs, normals = [], [], [], []
    for k, (c, r) in enumerate(zip(centres, radii)):
        lumps = 1.0 + 0.25 * rng.normal(size=int(unit.shape[0])).clip(-2, 2)
        scale = r * np.array([1.0, rng.uniform(0.6, 1.0), rng.uniform(0.6, 1.0)])
        pts = unit * lumps[:, None] * scale + c
        verts.append(pts)
        normals.append(unit)
        tiles = 2 * np.pi * r / (1024 * _ROCK_TEXEL_M)  # texture repeats around the rock
        uvs.append(np.c_[np.arctan2(unit[:, 1], unit[:, 0]) / (2 * np.pi) + 0.5, unit[:, 2] * 0.5 + 0.5] * tiles)
        idx.append(faces + k * unit.shape[0])
    return (np.concatenate(verts).tolist(), np.concatenate(idx).ravel().tolist(),
            np.concatenate(uvs).tolist(), np.concatenate(normals).tolist())


class RenderScene:
    """A DIRECT PyBullet client holding the textured ground, rocks, walls and robot links.

    Use as a context manager; it disconnects and removes its texture files on exit.

    Parameters
    ----------
    rig : camera rig (intrinsics, mounting).
    config : scene content.
    path_xy_m : (N, 2) world positions the head visits (rocks and ground cover their extent).
    link_radius_m, link_length_m : robot shell cylinders drawn at the replayed link poses.
    keepout_xy_m : (K, 2) world positions the links visit (no rock there); the path if None.
    """

    def __init__(self, rig: CameraRig, config: SceneConfig, path_xy_m: NDArray[np.float64],
                 link_radius_m: float, link_length_m: float, n_links: int,
                 keepout_xy_m: NDArray[np.float64] | None = None) -> None:
        self.rig, self.config = rig, config
        self._tmp = tempfile.TemporaryDirectory(prefix="cobra_render_")
        self.client = p.connect(p.DIRECT)
        path = np.asarray(path_xy_m, float).reshape(-1, 2)
        keep = path if keepout_xy_m is None else np.asarray(keepout_xy_m, float).reshape(-1, 2)
        try:
            self._build(path, keep, link_radius_m, link_length_m, n_links)
        except p.error as err:
            self.close()
            raise DatasetError(f"render scene: PyBullet failed to build the scene: {err}") from err
        K = rig.calibration.K
        w, h = rig.calibration.width, rig.calibration.height
        fov_v = math.degrees(2.0 * math.atan(0.5 * h / K[1, 1]))
        self._proj = p.computeProjectionMatrixFOV(fov_v, w / h, _NEAR_M, _FAR_M, physicsClientId=self.client)

    def __enter__(self) -> RenderScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1
        self._tmp.cleanup()

    def _texture(self, kind: str, seed: int) -> int:
        path = os.path.join(self._tmp.name, f"{kind}_{seed}.png")
        cv2.imwrite(path, cv2.cvtColor(make_texture(kind, seed), cv2.COLOR_RGB2BGR))
        result: int = p.loadTexture(path, physicsClientId=self.client)
        return result

    def _mesh_body(self, verts: list[list[float]], idx: list[int], uvs: list[list[float]],
                   normals: list[list[float]], texture: int) -> int:
        cid = self.client
        vis = p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=idx, uvs=uvs, normals=normals,
                                  physicsClientId=cid)
        body = p.createMultiBody(0, -1, vis, physicsClientId=cid)
        p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=cid)
        result: int = body
        return result

    def _build(self, path_xy: NDArray[np.float64], keepout_xy: NDArray[np.float64], radius: float, length: float,
               n_links: int) -> None:
        from scipy.spatial import cKDTree

        cfg, cid = self.config, self.client
        rng = np.random.default_rng(cfg.seed)
        lo = path_xy.min(axis=0) - cfg.margin_m
        hi = path_xy.max(axis=0) + cfg.margin_m
        # ground: one quad, texture repeated every tile_m
        big_lo, big_hi = lo - 30.0, hi + 30.0
        quad = [[big_lo[0], big_lo[1], 0.0], [big_hi[0], big_lo[1], 0.0], [big_hi[0], big_hi[1], 0.0],
                [big_lo[0], big_hi[1], 0.0]]
        uv = [[x / cfg.tile_m, y / cfg.tile_m] for x, y, _ in quad]
        self._mesh_body(quad, [0, 1, 2, 0, 2, 3], uv, [[0, 0, 1]] * 4,
                        self._texture(cfg.ground_texture, cfg.seed))
        # rocks near the path, kept off where the robot's links go
        area = float(np.prod(hi - lo))
        near_path, keepout = cKDTree(path_xy), cKDTree(keepout_xy)
        rock_tex = self._texture("rock", cfg.seed + 1)
        for density, r_range, fine in ((cfg.rocks_per_m2, (0.01, 0.03), False),
                                       (cfg.boulders_per_m2, (0.04, 0.125), True)):
            n = int(rng.poisson(density * area))
            if n == 0:
                continue
            xy = rng.uniform(lo, hi, size=(n, 2))
            radii = rng.uniform(*r_range, size=len(xy))
            ok = near_path.query(xy)[0] < cfg.band_m
            if fine:  # boulders stay clear of the body; pebbles may lie under it (gravel)
                ok &= keepout.query(xy)[0] > cfg.keepout_m + radii
            xy, radii = xy[ok], radii[ok]
            centres = np.c_[xy, -0.15 * radii]  # mostly above ground: a visible bump
            for chunk in range(0, len(xy), 300):  # bounded mesh size per body
                sl = slice(chunk, chunk + 300)
                self._mesh_body(*_rock_mesh(rng, centres[sl], radii[sl], fine), rock_tex)
        if cfg.enclosure:
            self._walls(lo - 2.0, hi + 2.0)
        self._links = self._robot(radius, length, n_links)

    def _walls(self, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> None:
        height = 3.0
        corners = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
        for k in range(4):
            (x0, y0), (x1, y1) = corners[k], corners[(k + 1) % 4]
            span = math.hypot(x1 - x0, y1 - y0)
            verts = [[x0, y0, 0.0], [x1, y1, 0.0], [x1, y1, height], [x0, y0, height]]
            uv: list[list[float]] = [[0, 0], [1, 0], [1, 1], [0, 1]]
            nrm = [-(y1 - y0) / span, (x1 - x0) / span, 0.0]  # inward for counter-clockwise corners
            texture = self._texture("wall", self.config.seed + 10 + k)
            self._mesh_body(verts, [0, 1, 2, 0, 2, 3, 0, 2, 1, 0, 3, 2], uv, [nrm] * 4, texture)

    def _robot(self, radius: float, length: float, n_links: int) -> list[int]:
        cid = self.client
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=length,
                                  visualFrameOrientation=p.getQuaternionFromEuler([0, math.pi / 2, 0]),
                                  rgbaColor=[0.85, 0.85, 0.8, 1.0], physicsClientId=cid)
        # the head is not drawn: the camera sits at its front face
        return [p.createMultiBody(0, -1, vis, basePosition=[0, 0, -10], physicsClientId=cid)
                for _ in range(n_links - 1)]

    def render(self, T_world_head: NDArray[np.float64], link_pos_m: NDArray[np.float64] | None = None,
               link_quat_xyzw: NDArray[np.float64] | None = None) -> RenderedPair:
        """Render the pair seen from ``T_world_head`` (4, 4) with the links at the given poses.

        ``link_pos_m`` (L, 3) / ``link_quat_xyzw`` (L, 4) are the centres of the shell
        cylinders of links 1..L (the head is skipped).
        """
        cid = self.client
        if link_pos_m is not None and link_quat_xyzw is not None:
            for body, pos, quat in zip(self._links, link_pos_m, link_quat_xyzw):
                p.resetBasePositionAndOrientation(body, pos.tolist(), quat.tolist(), physicsClientId=cid)
        T_left = T_world_head @ self.rig.T_head_left
        T_right = T_left @ self.rig.T_left_right
        left, zbuf = self._shot(T_left)
        right, _ = self._shot(T_right)
        depth = (_FAR_M * _NEAR_M / (_FAR_M - (_FAR_M - _NEAR_M) * zbuf)).astype(np.float32)
        return RenderedPair(left, right, depth)

    def _shot(self, T_world_cam: NDArray[np.float64]) -> tuple[NDArray[np.uint8], NDArray[np.float64]]:
        """Grey image and raw OpenGL depth buffer (H, W) of one camera at ``T_world_cam``."""
        cid = self.client
        eye = T_world_cam[:3, 3]
        w, h = self.rig.calibration.width, self.rig.calibration.height
        if eye[2] < _GROUND_Z_M + _LENS_RADIUS_M:
            # The lens is in the ground (the head ploughs into sand): a real imager sees grains
            # pressed on its window, dark and featureless. The CPU renderer would instead cull
            # the ground's back face and show the white background.
            return np.full((h, w), _BURIED_GREY, np.uint8), np.zeros((h, w))
        view = p.computeViewMatrix(eye.tolist(), (eye + T_world_cam[:3, 2]).tolist(), (-T_world_cam[:3, 1]).tolist(),
                                   physicsClientId=cid)
        _, _, rgba, zbuf, _ = p.getCameraImage(w, h, view, self._proj, renderer=p.ER_TINY_RENDERER, shadow=0,
                                               flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=cid)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3]
        grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
        return np.asarray(grey, np.uint8), np.asarray(zbuf, dtype=np.float64).reshape(h, w)


def replay_scene(rig: CameraRig, config: SceneConfig, T_world_head: NDArray[np.float64],
                 link_pos_m: NDArray[np.float64] | None, link_radius_m: float, link_length_m: float) -> RenderScene:
    """The scene for replaying a trial: rocks near the head's path (F, 4, 4), none where the
    links (F, L, 3) go. Same inputs, same scene (the renderer of a trial and its checks)."""
    path = T_world_head[:, :2, 3]
    keep = path if link_pos_m is None else np.concatenate([path, link_pos_m[:, :, :2].reshape(-1, 2)])
    n_links = 1 + (0 if link_pos_m is None else link_pos_m.shape[1])
    return RenderScene(rig, config, path, link_radius_m, link_length_m, n_links, keepout_xy_m=keep)


def stereo_frames(rig: CameraRig, config: SceneConfig, t_ns: NDArray[np.int64],
                  T_world_head: NDArray[np.float64], link_pos_m: NDArray[np.float64] | None,
                  link_quat_xyzw: NDArray[np.float64] | None, link_radius_m: float, link_length_m: float,
                  noise_std: float = 1.5, seed: int = 0) -> Iterator[StereoFrame]:
    """Lazily render one :class:`StereoFrame` per stamp (the scene lives while iterating).

    Parameters
    ----------
    t_ns : (F,) int64 frame stamps.
    T_world_head : (F, 4, 4) true head poses at the frame instants.
    link_pos_m, link_quat_xyzw : (F, L, 3) / (F, L, 4) shell centres of links 1..L, or None.
    noise_std : image read noise, grey levels (uint8 clipping applies).
    seed : read-noise seed.
    """
    rng = np.random.default_rng(seed)
    with replay_scene(rig, config, T_world_head, link_pos_m, link_radius_m, link_length_m) as scene:
        for i, t in enumerate(t_ns):
            pair = scene.render(T_world_head[i], None if link_pos_m is None else link_pos_m[i],
                                None if link_quat_xyzw is None else link_quat_xyzw[i])
            yield StereoFrame(int(t), _noisy(pair.left, rng, noise_std), _noisy(pair.right, rng, noise_std))


def _noisy(img: NDArray[np.uint8], rng: np.random.Generator, std: float) -> NDArray[np.uint8]:
    if std <= 0:
        return img
    noise = rng.standard_normal(img.shape, dtype=np.float32) * np.float32(std)
    return np.clip(img + noise, 0, 255).astype(np.uint8)
