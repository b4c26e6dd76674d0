"""Exact collision checks between the robot's link geometry and a scene (python-fcl).

Link geometry is the convex hull of each link's URDF collision mesh (``fcl.Convex``); the scene's
primitives are ``fcl.Box`` and ``fcl.Cylinder``. The sphere model of :mod:`harness.world.robot`
is what the optimizer sees; this module is the judge: it filters goal configurations and decides
whether a final trajectory is collision free.

Checks start with a broad phase in numpy: each link's bounding sphere against the scene's SDF (and
against the other links' bounding spheres for self-collision), so fcl only sees pairs that can touch.
"""

from __future__ import annotations

import itertools

import fcl
import numpy as np

from harness.world.meshes import link_hulls
from harness.world.scene import (
    Box, Cylinder, Scene, SceneArrays, arrays_signed_distance_and_gradient, primitives_to_arrays,
)

_REQ = fcl.CollisionRequest()


def _convex(vertices: np.ndarray, faces: np.ndarray) -> fcl.Convex:
    flat = np.hstack([np.full((len(faces), 1), 3), faces]).ravel().astype(np.int64)
    return fcl.Convex(np.ascontiguousarray(vertices, dtype=float), len(faces), flat)


def _primitive_object(p: Box | Cylinder) -> fcl.CollisionObject:
    geom = fcl.Box(*p.size) if isinstance(p, Box) else fcl.Cylinder(p.radius, p.height)
    return fcl.CollisionObject(geom, fcl.Transform(p.rotation, np.asarray(p.position, dtype=float)))


def _collide(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    return fcl.collide(a, b, _REQ, fcl.CollisionResult()) > 0


class RobotGeometry:
    """fcl objects of a robot's link hulls, posed by :meth:`update`."""

    def __init__(self, robot):
        self.robot = robot
        hulls = link_hulls(robot.urdf_path)
        missing = [l for l in robot.collision_links if l not in hulls]
        if missing:
            raise ValueError(f"{robot.name}: links without collision meshes: {missing}")
        self.links = list(robot.collision_links)
        self.objects = [fcl.CollisionObject(_convex(hulls[l].vertices, hulls[l].faces)) for l in self.links]
        # bounding sphere of each hull, about its vertex centroid (broad phase)
        self.bound_center = np.array([hulls[l].vertices.mean(0) for l in self.links])
        self.bound_radius = np.array([
            np.linalg.norm(hulls[l].vertices - c, axis=1).max() for l, c in zip(self.links, self.bound_center)
        ])
        ignore = robot.self_collision_ignore
        self.self_pairs = [
            (i, j) for i, j in itertools.combinations(range(len(self.links)), 2)
            if tuple(sorted((self.links[i], self.links[j]))) not in ignore
        ]
        self._fids = [robot.model.getFrameId(l) for l in self.links]

    def poses(self, q) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (L,3,3) and positions (L,3) of the collision links."""
        import pinocchio as pin

        r = self.robot
        r._fk(q)
        R = np.empty((len(self.links), 3, 3))
        p = np.empty((len(self.links), 3))
        for k, fid in enumerate(self._fids):
            M = pin.updateFramePlacement(r.model, r.data, fid)
            R[k], p[k] = M.rotation, M.translation
        return R, p

    def update(self, R: np.ndarray, p: np.ndarray, which=None) -> np.ndarray:
        """Pose the fcl objects (only ``which`` if given); returns world bounding-sphere centres."""
        for k in range(len(self.links)) if which is None else which:
            self.objects[k].setTransform(fcl.Transform(R[k], p[k]))
        return np.einsum("lij,lj->li", R, self.bound_center) + p

    def self_contacts(self, q, pairs=None) -> list[tuple[str, str]]:
        """Link pairs (all non-ignored pairs, or ``pairs``) whose hulls intersect at ``q``."""
        R, p = self.poses(q)
        centers = self.update(R, p)
        pairs = self.self_pairs if pairs is None else pairs
        out = []
        for i, j in pairs:
            if np.linalg.norm(centers[i] - centers[j]) > self.bound_radius[i] + self.bound_radius[j]:
                continue
            if _collide(self.objects[i], self.objects[j]):
                out.append((self.links[i], self.links[j]))
        return out

    def all_pairs(self) -> list[tuple[int, int]]:
        return list(itertools.combinations(range(len(self.links)), 2))


class CollisionChecker:
    """Collision and distance queries of ``robot`` in ``scene`` (python-fcl, exact hull geometry).

    Parameters
    ----------
    robot : harness.world.robot.Robot
    scene : harness.world.scene.Scene
    """

    def __init__(self, robot, scene: Scene):
        self.robot = robot
        self.scene = scene
        self.geometry = RobotGeometry(robot)
        self.prims = list(scene.primitives)
        self.names = [p.name for p in self.prims]
        self.scene_objects = [_primitive_object(p) for p in self.prims]
        self._target = self.names.index("target")
        self._arrays = [primitives_to_arrays([p]) for p in self.prims]

    # --------------------------------------------------------------------- internals
    def _near(self, centers: np.ndarray, include_target: bool, margin: float = 0.0) -> list[tuple[int, int]]:
        """(link, primitive) pairs whose bounding sphere comes within ``margin`` of the primitive."""
        g = self.geometry
        pairs = []
        for k in range(len(self.prims)):
            if k == self._target and not include_target:
                continue
            d = _primitive_sdf(self._arrays[k], centers)
            for l in np.nonzero(d <= g.bound_radius + margin)[0]:
                pairs.append((int(l), k))
        return pairs

    def _contacts(self, q, include_target=True, first=False) -> tuple[set[int], bool]:
        g = self.geometry
        R, p = g.poses(q)
        centers = np.einsum("lij,lj->li", R, g.bound_center) + p
        pairs = self._near(centers, include_target)
        g.update(R, p, sorted({l for l, _ in pairs}))
        hit: set[int] = set()
        for l, k in pairs:
            if k in hit:
                continue
            if _collide(g.objects[l], self.scene_objects[k]):
                hit.add(k)
                if first:
                    break
        return hit, bool(hit)

    # --------------------------------------------------------------------- queries
    def colliding_objects(self, q) -> list[str]:
        """Names of the scene primitives (``table``, ``target``, ``obstacle_i``) any link touches."""
        hit, _ = self._contacts(q)
        return [self.names[k] for k in sorted(hit)]

    def self_collisions(self, q) -> list[tuple[str, str]]:
        """Non-ignored link pairs in contact at ``q``."""
        return self.geometry.self_contacts(q)

    def in_collision(self, q, include_target: bool = True, self_collision: bool = True) -> bool:
        """True if any link touches the scene (the target only if ``include_target``) or, with
        ``self_collision``, a non-ignored pair of links touch."""
        if self._contacts(q, include_target, first=True)[1]:
            return True
        return bool(self_collision and self.geometry.self_contacts(q))

    def min_distance(self, q, include_target: bool = True) -> float:
        """Smallest signed distance between any link hull and any scene primitive, m
        (negative: penetration depth, as fcl's signed distance reports it)."""
        g = self.geometry
        R, p = g.poses(q)
        g.update(R, p)
        req = fcl.DistanceRequest(enable_signed_distance=True)
        best = np.inf
        for k, obj in enumerate(self.scene_objects):
            if k == self._target and not include_target:
                continue
            for lo in g.objects:
                best = min(best, fcl.distance(lo, obj, req, fcl.DistanceResult()))
        return float(best)

    def trajectory_collision_free(self, trajectory, max_step: float = 0.02, include_target: bool = True,
                                  self_collision: bool = True) -> bool:
        """True if the piecewise-linear joint path through ``trajectory`` (T,n) is collision free,
        checked at configurations no more than ``max_step`` rad apart in any joint."""
        for q in densify(trajectory, max_step):
            if self.in_collision(q, include_target, self_collision):
                return False
        return True


def densify(trajectory, max_step: float) -> np.ndarray:
    """Waypoints of ``trajectory`` (T,n) with linear interpolation so consecutive rows differ by
    at most ``max_step`` in every joint (the original rows are kept)."""
    traj = np.atleast_2d(np.asarray(trajectory, dtype=float))
    if max_step <= 0:
        raise ValueError("max_step must be positive")
    rows = [traj[:1]]
    for a, b in zip(traj[:-1], traj[1:]):
        m = max(1, int(np.ceil(np.abs(b - a).max() / max_step)))
        t = np.arange(1, m + 1)[:, None] / m
        rows.append(a + t * (b - a))
    return np.vstack(rows)


def _primitive_sdf(arr: SceneArrays, points: np.ndarray) -> np.ndarray:
    """Signed distance of the single primitive held in ``arr`` at points (N,3)."""
    return arrays_signed_distance_and_gradient(arr, points)[0]
