"""Table-top scenes: a table (box), the target bottle (cylinder) and clutter, with an exact SDF.

CHOMP's obstacle term needs the signed distance and its gradient at every body sphere of every
waypoint (Zucker et al. 2013, §III-B; docs/design.md §5). Each primitive's SDF is the exact analytic one
(Quilez's box and capped-cylinder distances); the scene's SDF is the minimum over primitives, which
is the exact distance to the union everywhere outside it (inside overlapping primitives it is the
depth in the deepest single primitive). Everything is vectorised over points and primitives.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

IDENTITY_QUAT = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Box:
    """A box: full edge lengths ``size``, centre ``position``, orientation quaternion (x, y, z, w)."""

    size: tuple[float, float, float]
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = IDENTITY_QUAT
    name: str = "box"

    @property
    def rotation(self) -> np.ndarray:
        from scipy.spatial.transform import Rotation  # here: scipy.spatial costs 0.3 s to import (issue 19)

        return Rotation.from_quat(self.orientation).as_matrix()


@dataclass(frozen=True)
class Cylinder:
    """A finite cylinder along its local z axis: ``radius``, full ``height``, centre ``position``."""

    radius: float
    height: float
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = IDENTITY_QUAT
    name: str = "cylinder"

    @property
    def rotation(self) -> np.ndarray:
        from scipy.spatial.transform import Rotation  # here: scipy.spatial costs 0.3 s to import (issue 19)

        return Rotation.from_quat(self.orientation).as_matrix()


@dataclass(frozen=True)
class SceneArrays:
    """The scene's primitives as arrays (world-from-local rotations), for compiled kernels."""

    box_rotation: np.ndarray      # (nb,3,3)
    box_position: np.ndarray      # (nb,3)
    box_half: np.ndarray          # (nb,3)
    cyl_rotation: np.ndarray      # (nc,3,3)
    cyl_position: np.ndarray      # (nc,3)
    cyl_radius: np.ndarray        # (nc,)
    cyl_half_height: np.ndarray   # (nc,)


def box_sdf(rot, pos, half, points, gradient: bool = True):
    """Signed distance (nb,N) and world gradient (nb,N,3) of boxes at points (N,3)
    (only the distance if not ``gradient``)."""
    local = (points[None, :, :] - pos[:, None, :]) @ rot             # rows: R^T (p - c)
    q = np.abs(local) - half[:, None, :]
    outside = np.maximum(q, 0.0)
    dout = np.sqrt(np.einsum("bni,bni->bn", outside, outside))
    qmax = q.max(axis=2)
    d = dout + np.minimum(qmax, 0.0)
    if not gradient:
        return d
    sgn = np.where(local >= 0.0, 1.0, -1.0)
    g_out = sgn * outside / np.where(dout > 0.0, dout, 1.0)[..., None]
    face = np.argmax(q, axis=2)
    g_in = np.zeros_like(local)
    np.put_along_axis(g_in, face[..., None], np.take_along_axis(sgn, face[..., None], axis=2), axis=2)
    g_local = np.where((dout > 0.0)[..., None], g_out, g_in)
    return d, g_local @ rot.transpose(0, 2, 1)


def cylinder_sdf(rot, pos, radius, half_height, points, gradient: bool = True):
    """Signed distance (nc,N) and world gradient (nc,N,3) of capped cylinders (local z axis)
    (only the distance if not ``gradient``)."""
    local = (points[None, :, :] - pos[:, None, :]) @ rot
    rho = np.hypot(local[..., 0], local[..., 1])
    if not gradient:
        q0 = rho - radius[:, None]
        q1 = np.abs(local[..., 2]) - half_height[:, None]
        return np.hypot(np.maximum(q0, 0.0), np.maximum(q1, 0.0)) + np.minimum(np.maximum(q0, q1), 0.0)
    # on the axis the radial direction is undefined; any horizontal unit vector is a subgradient
    safe = rho > 1e-12
    u = np.where(safe[..., None], local[..., :2] / np.where(safe, rho, 1.0)[..., None], np.array([1.0, 0.0]))
    sz = np.where(local[..., 2] >= 0.0, 1.0, -1.0)
    q0 = rho - radius[:, None]
    q1 = np.abs(local[..., 2]) - half_height[:, None]
    o0, o1 = np.maximum(q0, 0.0), np.maximum(q1, 0.0)
    dout = np.hypot(o0, o1)
    d = dout + np.minimum(np.maximum(q0, q1), 0.0)
    inv = 1.0 / np.where(dout > 0.0, dout, 1.0)
    side = q0 >= q1
    g_r = np.where(dout > 0.0, o0 * inv, np.where(side, 1.0, 0.0))
    g_z = np.where(dout > 0.0, o1 * inv, np.where(side, 0.0, 1.0)) * sz
    g_local = np.concatenate([g_r[..., None] * u, g_z[..., None]], axis=2)
    return d, g_local @ rot.transpose(0, 2, 1)


def arrays_signed_distance_and_gradient(arr: SceneArrays, points) -> tuple[np.ndarray, np.ndarray]:
    """SDF of the union of the primitives in ``arr`` at ``points`` (N,3): d (N,), grad (N,3)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    ds, gs = [], []
    if len(arr.box_half):
        d, g = box_sdf(arr.box_rotation, arr.box_position, arr.box_half, points)
        ds.append(d)
        gs.append(g)
    if len(arr.cyl_radius):
        d, g = cylinder_sdf(arr.cyl_rotation, arr.cyl_position, arr.cyl_radius, arr.cyl_half_height, points)
        ds.append(d)
        gs.append(g)
    if not ds:
        return np.full(len(points), np.inf), np.zeros((len(points), 3))
    d = np.concatenate(ds, axis=0)
    g = np.concatenate(gs, axis=0)
    k = np.argmin(d, axis=0)
    idx = np.arange(len(points))
    return d[k, idx], g[k, idx]


@dataclass(frozen=True)
class Scene:
    """A table, the target bottle and clutter obstacles (world frame = the robot's base frame)."""

    table: Box
    target: Cylinder
    obstacles: tuple[Box | Cylinder, ...] = ()

    @functools.cached_property
    def primitives(self) -> tuple[Box | Cylinder, ...]:
        """``(table, target, *obstacles)`` named ``table``, ``target``, ``obstacle_0``, ..."""
        return (
            dataclasses.replace(self.table, name="table"),
            dataclasses.replace(self.target, name="target"),
            *(dataclasses.replace(o, name=f"obstacle_{i}") for i, o in enumerate(self.obstacles)),
        )

    def arrays(self, include_target: bool = True) -> SceneArrays:
        """The primitives as :class:`SceneArrays` (the target among the cylinders if included)."""
        return self._arrays_with_target if include_target else self._arrays_without_target

    @functools.cached_property
    def _arrays_with_target(self) -> SceneArrays:
        return primitives_to_arrays([p for p in self.primitives])

    @functools.cached_property
    def _arrays_without_target(self) -> SceneArrays:
        return primitives_to_arrays([p for p in self.primitives if p.name != "target"])

    def signed_distance(self, points, include_target: bool = True) -> np.ndarray:
        """Exact signed distance of the union at ``points`` (N,3) -> (N,), negative inside."""
        return self.signed_distance_and_gradient(points, include_target)[0]

    def signed_distance_and_gradient(self, points, include_target: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (N,) and its gradient (N,3) at ``points`` (N,3)."""
        return arrays_signed_distance_and_gradient(self.arrays(include_target), points)


def primitives_to_arrays(prims) -> SceneArrays:
    """Pack boxes and cylinders (in order) into :class:`SceneArrays`."""
    boxes = [p for p in prims if isinstance(p, Box)]
    cyls = [p for p in prims if isinstance(p, Cylinder)]
    rot = lambda ps: np.array([p.rotation for p in ps]).reshape(-1, 3, 3)
    return SceneArrays(
        box_rotation=rot(boxes),
        box_position=np.array([p.position for p in boxes], dtype=float).reshape(-1, 3),
        box_half=0.5 * np.array([p.size for p in boxes], dtype=float).reshape(-1, 3),
        cyl_rotation=rot(cyls),
        cyl_position=np.array([p.position for p in cyls], dtype=float).reshape(-1, 3),
        cyl_radius=np.array([p.radius for p in cyls], dtype=float),
        cyl_half_height=0.5 * np.array([p.height for p in cyls], dtype=float),
    )
