"""What every terrain of the twin shares: the ``Terrain`` protocol, the records a terrain
reads and returns (a link's shell, the forces it applies), and the level plane z = 0.

Its own module so that the terrains (``terrain``: rigid, slope, heightfield and the
registry; ``sand``) import it and not each other.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
import pybullet as p
from numpy.typing import ArrayLike, NDArray

from cobra_twin.errors import ConfigError

CONTACT_POINTS_PER_LINK = 4  # manifold points of a flat face on a plane (``terrain`` module doc)


class ShellGeometry(NamedTuple):
    """What a terrain needs to know of a link's shape (from the CobraSpec), metres."""

    length_m: float
    radius_m: float
    flat_cut_m: float
    profile_yz_m: NDArray[np.float64]  # (K, 2) cross-section, link (y, z)

    @property
    def flat_offset_m(self) -> float:
        """Distance of the flat underside from the link axis."""
        return self.radius_m - self.flat_cut_m


class LinkForces(NamedTuple):
    """Forces a terrain applies this step: point j gets force_n[j] at point_m[j] on link[j]."""

    link: NDArray[np.int64]  # (K,) link index 0..n-1 (0 = head = PyBullet base -1)
    point_m: NDArray[np.float64]  # (K, 3) world
    force_n: NDArray[np.float64]  # (K, 3) world


@runtime_checkable
class Terrain(Protocol):
    """A ground the twin can stand the robot on.

    The attributes are read-only properties so that frozen dataclasses satisfy the protocol.
    """

    @property
    def name(self) -> str: ...

    @property
    def mu(self) -> float: ...

    @property
    def has_drag(self) -> bool: ...

    def build(self, client_id: int, points_per_link: int = CONTACT_POINTS_PER_LINK) -> int:
        """Create the ground body in ``client_id``; return its body id.

        ``points_per_link``: PyBullet contact points a resting link makes with this ground
        (4 for the flat-bottomed shell, 1 for the crowned hull); per-link contact values
        are divided by it.
        """
        ...

    def height_at(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
        """Surface height (m, world z) at world (x, y); broadcasts."""
        ...

    def normal_at(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
        """Unit surface normal (..., 3) at world (x, y)."""
        ...

    def drag_forces(self, centre_m: NDArray[np.float64], R_world_link: NDArray[np.float64],
                    v_mps: NDArray[np.float64], w_radps: NDArray[np.float64],
                    shell: ShellGeometry) -> LinkForces | None:
        """Extra forces on the links this step (None when the terrain has none)."""
        ...

    def info(self) -> dict[str, Any]:
        """Name and parameters, for run metadata."""
        ...


def plane_body(client_id: int, quat_xyzw: tuple[float, float, float, float] = (0, 0, 0, 1)) -> int:
    """A static infinite plane through the origin, turned by ``quat_xyzw``; its body id."""
    shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client_id)
    body: int = p.createMultiBody(0.0, shape, -1, [0, 0, 0], list(quat_xyzw), physicsClientId=client_id)
    return body


def set_ground_contact(client_id: int, body: int, mu: float, k: float | None, d: float | None) -> None:
    """Friction ``mu`` and, when both are given, contact stiffness ``k`` (N/m) and damping
    ``d`` (N s/m) per contact point on ``body``; no restitution, rolling or spinning friction."""
    kwargs: dict[str, float] = {"lateralFriction": mu, "restitution": 0.0,
                                "rollingFriction": 0.0, "spinningFriction": 0.0}
    if k is not None and d is not None:
        kwargs["contactStiffness"] = k
        kwargs["contactDamping"] = d
    p.changeDynamics(body, -1, physicsClientId=client_id, **kwargs)


def check_positive(name: str, **values: float | None) -> None:
    """Check that every given value is finite and positive (None passes).

    Raises
    ------
    ConfigError naming the terrain ``name``, the parameter and its value.
    """
    for key, val in values.items():
        if val is not None and not (math.isfinite(val) and val > 0):
            raise ConfigError(f"terrain {name}: {key} must be a positive number, got {val}")


def flat_normal(x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
    """World +z (..., 3) at every broadcast (x, y)."""
    shape = np.broadcast(np.asarray(x_m), np.asarray(y_m)).shape
    out = np.zeros(shape + (3,))
    out[..., 2] = 1.0
    return out


class FlatGround:
    """The level plane z = 0 shared by rigid ground and sand: surface queries and the body."""

    def height_at(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
        return np.zeros(np.broadcast(np.asarray(x_m), np.asarray(y_m)).shape)

    def normal_at(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
        return flat_normal(x_m, y_m)

    @staticmethod
    def _build_plane(client_id: int, mu: float, stiffness_n_per_m: float | None,
                     damping_ns_per_m: float | None) -> int:
        body = plane_body(client_id)
        set_ground_contact(client_id, body, mu, stiffness_n_per_m, damping_ns_per_m)
        return body
