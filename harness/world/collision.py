"""Exact collision checks between the robot's link geometry and a scene (python-fcl).

Link geometry is the convex hull of each link's URDF collision mesh (``fcl.Convex``); the scene's
primitives are ``fcl.Box`` and ``fcl.Cylinder``. The sphere model of :mod:`harness.world.robot`
is what the optimizer sees; this module is the judge: it filters goal configurations and decides
whether a final trajectory is collision free.

Broad phase (compiled, :mod:`harness.world.cull`; the numpy original is
:mod:`harness.world.collision_reference`): the link's collision spheres grown by a
per-link margin contain the link's hull (the margin is the largest distance of a hull point outside
the spheres, measured on the hull's vertices and dense surface samples, plus 2 mm). A link whose
grown spheres clear every primitive (exact SDF) or every sphere of another link cannot touch it, so
fcl's narrow phase only sees pairs that can.

Allowed contact (:mod:`harness.world.contact`): queries take ``allow_target_contact`` — per
configuration, whether the robot's ``allowed_target_contact`` links (hand, fingers) may touch the
target there. A goal configuration allows it; a trajectory allows it during its final approach only
(:meth:`CollisionChecker.trajectory_collision_free`).
"""

from __future__ import annotations

import functools
import itertools
import threading

import fcl
import numpy as np

from harness.world import cull
from harness.world.contact import DEFAULT_APPROACH_FRACTION, in_approach
from harness.world.kernels import read_only
from harness.world.meshes import link_hulls
from harness.world.scene import Box, Cylinder, Scene, box_sdf, cylinder_sdf

_REQ = fcl.CollisionRequest()
MARGIN_SAFETY = 0.002


def _convex(vertices: np.ndarray, faces: np.ndarray) -> fcl.Convex:
    flat = np.hstack([np.full((len(faces), 1), 3), faces]).ravel().astype(np.int64)
    return fcl.Convex(np.ascontiguousarray(vertices, dtype=float), len(faces), flat)


def _collide(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    return fcl.collide(a, b, _REQ, fcl.CollisionResult()) > 0


@functools.lru_cache(maxsize=8)
def _sphere_margins(robot) -> np.ndarray:
    """Per collision link: how far the hull reaches outside the link's spheres, plus a safety."""
    hulls = link_hulls(robot.urdf_path)
    rng = np.random.default_rng(0)
    links = np.array(robot.sphere_link)
    out = []
    for link in robot.collision_links:
        h = hulls[link]
        pts = np.vstack([h.vertices, h.surface_samples(20000, rng)])
        m = links == link
        if not m.any():
            raise ValueError(f"{robot.name}: collision link {link!r} has no spheres")
        gap = np.linalg.norm(pts[:, None, :] - robot.sphere_center_local[m][None], axis=2) - robot.sphere_radius[m]
        out.append(max(0.0, float(gap.min(axis=1).max())) + MARGIN_SAFETY)
    return np.array(out)


class RobotGeometry:
    """fcl objects of a robot's link hulls, and the sphere bounds of the broad phase."""

    def __init__(self, robot):
        self.robot = robot
        hulls = link_hulls(robot.urdf_path)
        missing = [l for l in robot.collision_links if l not in hulls]
        if missing:
            raise ValueError(f"{robot.name}: links without collision meshes: {missing}")
        self.links = list(robot.collision_links)
        self.objects = [fcl.CollisionObject(_convex(hulls[l].vertices, hulls[l].faces)) for l in self.links]
        index = {l: k for k, l in enumerate(self.links)}
        # spheres grouped by link (stable), so per-link reductions are one np.minimum.reduceat
        keep = sorted((i for i, l in enumerate(robot.sphere_link) if l in index), key=lambda i: index[robot.sphere_link[i]])
        self.sphere_link = np.array([index[robot.sphere_link[i]] for i in keep])   # (S,) link index
        self.sphere_local = robot.sphere_center_local[keep]
        self.sphere_bound = robot.sphere_radius[keep] + _sphere_margins(robot)[self.sphere_link]
        self.link_start = np.searchsorted(self.sphere_link, np.arange(len(self.links)))
        self.allowed_links = np.array([l in set(robot.allowed_target_contact) for l in self.links], dtype=bool)
        ignore = robot.self_collision_ignore
        self.self_pairs = [
            (i, j) for i, j in itertools.combinations(range(len(self.links)), 2)
            if tuple(sorted((self.links[i], self.links[j]))) not in ignore
        ]
        frames = [robot.model.frames[robot.model.getFrameId(l)] for l in self.links]
        self._link_joint = np.array([f.parentJoint - 1 for f in frames])   # -1: fixed to the base
        self._link_place = np.stack([f.placement.homogeneous for f in frames])
        self.motion_bound = self._motion_bound(self.sphere_link, self.sphere_local)
        # one ball per link around its grown spheres: the self-collision cull's first, coarse level
        self.link_ball_local = np.array([self.sphere_local[self.sphere_link == k].mean(axis=0)
                                         for k in range(len(self.links))])
        self.link_ball_radius = np.array([
            np.max(np.linalg.norm(self.sphere_local[self.sphere_link == k] - self.link_ball_local[k], axis=1)
                   + self.sphere_bound[self.sphere_link == k]) for k in range(len(self.links))])
        self.link_ball_motion = self._motion_bound(np.arange(len(self.links)), self.link_ball_local)
        # the compiled kernels' views: one dtype and layout each (one numba specialisation)
        c = lambda a, dtype=np.float64: np.ascontiguousarray(a, dtype=dtype)
        ch = robot.chain
        self._chain = (c(ch.parent, np.int64), c(ch.placement), c(ch.axis))
        self._k_link_joint, self._k_link_place = c(self._link_joint, np.int64), c(self._link_place)
        self._k_sphere_link, self._k_sphere_local = c(self.sphere_link, np.int64), c(self.sphere_local)
        self._k_link_start = c(np.append(self.link_start, len(self.sphere_link)), np.int64)

    def _motion_bound(self, link, local) -> np.ndarray:
        """(n, P) ρ[k, p], an upper bound on the distance of point p (``local`` (P,3) in the frame of
        collision link ``link`` (P,)) from joint k's origin in any configuration (0 where joint k
        does not move it).

        Along a straight joint-space segment Δq the point's path is at most Σ_k |Δq_k| ρ[k, p]
        long (ẋ = Σ_k q̇_k ω_k × (x - o_k)); the bound is the triangle inequality over the chain's
        fixed offsets from joint k down to the point's link."""
        ch = self.robot.chain
        place = self._link_place[link]
        in_joint = np.einsum("sij,sj->si", place[:, :3, :3], local) + place[:, :3, 3]
        rho = np.zeros((len(ch.parent), len(link)))
        for s, j in enumerate(self._link_joint[link]):
            reach = float(np.linalg.norm(in_joint[s]))
            k = int(j)
            while k >= 0:
                rho[k, s] = reach
                reach += float(np.linalg.norm(ch.placement[k][:3, 3]))
                k = int(ch.parent[k])
        return rho

    def poses(self, Q) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (T,L,3,3) and positions (T,L,3) of the collision links for every row of
        ``Q`` (T,n), from the chain arrays (vectorised over rows; agrees with pinocchio)."""
        ch = self.robot.chain
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        n_t = len(Q)
        joint = np.empty((ch.parent.size + 1, n_t, 4, 4))
        joint[0] = np.eye(4)                            # slot 0: the base
        for i in range(ch.parent.size):
            a = ch.axis[i]
            K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            s, c = np.sin(Q[:, i])[:, None, None], np.cos(Q[:, i])[:, None, None]
            rot = np.zeros((n_t, 4, 4))
            rot[:, :3, :3] = np.eye(3) + s * K + (1.0 - c) * (K @ K)
            rot[:, 3, 3] = 1.0
            joint[i + 1] = joint[ch.parent[i] + 1] @ ch.placement[i] @ rot
        M = (joint[self._link_joint + 1] @ self._link_place[:, None]).transpose(1, 0, 2, 3)
        return M[..., :3, :3], M[..., :3, 3]

    def frames(self, Q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Link rotations (T,L,3,3), positions (T,L,3) and grown-sphere centres (T,S,3) for every
        row of ``Q`` (T,n): :meth:`poses` and :meth:`sphere_centers` in one compiled pass
        (:func:`harness.world.cull.link_frames`)."""
        Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=np.float64)
        T, L, S = len(Q), len(self.links), len(self.sphere_link)
        R, P, X = np.empty((T, L, 3, 3)), np.empty((T, L, 3)), np.empty((T, S, 3))
        cull.link_frames(Q, *self._chain, self._k_link_joint, self._k_link_place, self._k_sphere_link,
                         self._k_sphere_local, R, P, X)
        return R, P, X

    def sphere_centers(self, R: np.ndarray, P: np.ndarray) -> np.ndarray:
        """World centres (T,S,3) of the broad-phase spheres from link poses (T,L,...)."""
        return np.einsum("tsij,sj->tsi", R[:, self.sphere_link], self.sphere_local) + P[:, self.sphere_link]

    def place(self, R: np.ndarray, P: np.ndarray, which) -> None:
        """Pose the fcl objects of the links ``which`` (R (L,3,3), P (L,3) of one configuration)."""
        for k in which:
            self.objects[k].setTransform(fcl.Transform(R[k], P[k]))


def robot_geometry(robot) -> RobotGeometry:
    """The robot's :class:`RobotGeometry`, built once per robot and thread: its fcl hulls take
    ~5 ms to build (``fcl.Convex``, ~0.5-0.9 ms a link), a checker is built per scene, and the
    shared objects are safe to share within a thread because every query poses the links it tests
    first (:meth:`RobotGeometry.place`, ``setTransform``); two threads (a dask worker running runs
    side by side) would pose each other's links between posing and testing, so each has its own."""
    return _robot_geometry(robot, threading.get_ident())


@functools.lru_cache(maxsize=8)
def _robot_geometry(robot, thread: int) -> RobotGeometry:
    return RobotGeometry(robot)


def _primitive_object(p: Box | Cylinder, rotation: np.ndarray | None = None) -> fcl.CollisionObject:
    """The fcl object of a scene primitive; ``rotation``: its ``p.rotation`` if already at hand."""
    geom = fcl.Box(*p.size) if isinstance(p, Box) else fcl.Cylinder(p.radius, p.height)
    return fcl.CollisionObject(geom, fcl.Transform(p.rotation if rotation is None else np.array(rotation),
                                                   np.asarray(p.position, dtype=float)))


@functools.lru_cache(maxsize=32)
def _pair_tables(g: RobotGeometry, pairs: tuple | None) -> dict:
    """A :class:`CollisionChecker`'s robot-side attributes for link ``pairs`` (indices into
    ``g.links``; ``None``: every pair the robot does not ignore): the self-collision broad phase's
    sphere pairs, the culling's reach bounds, and the compiled kernels' robot arguments, all
    read-only."""
    pairs = tuple(g.self_pairs if pairs is None else pairs)
    # sphere pairs of each link pair, flattened, for the self-collision broad phase
    si, sj, owner = [], [], []
    for n, (a, b) in enumerate(pairs):
        ia, ib = np.nonzero(g.sphere_link == a)[0], np.nonzero(g.sphere_link == b)[0]
        si.append(np.repeat(ia, len(ib)))
        sj.append(np.tile(ib, len(ia)))
        owner.append(np.full(len(ia) * len(ib), n))
    cat = lambda x: np.concatenate(x) if x else np.zeros(0, dtype=int)
    t = {"_pairs": pairs}
    t["_si"], t["_sj"], t["_owner"] = cat(si), cat(sj), cat(owner)
    t["_pair_start"] = np.searchsorted(t["_owner"], np.arange(len(pairs)))
    t["_bound_ij"] = g.sphere_bound[t["_si"]] + g.sphere_bound[t["_sj"]]
    # joints that move one link of a pair relative to the other: the joints above their common
    # ancestor move both rigidly and leave their distance alone
    ch = g.robot.chain

    def ancestors(joint: int) -> set[int]:
        out = set()
        while joint >= 0:
            out.add(joint)
            joint = int(ch.parent[joint])
        return out

    anc = [ancestors(int(j)) for j in g._link_joint]
    t["_pair_joints"] = np.array([[k in (anc[a] ^ anc[b]) for k in range(len(ch.parent))]
                                  for a, b in pairs], dtype=float).reshape(len(pairs), -1)
    rho = g.motion_bound
    t["_sphere_pair_reach"] = t["_pair_joints"][t["_owner"]] * (rho[:, t["_si"]] + rho[:, t["_sj"]]).T
    t["_pair_index"] = np.array(pairs, dtype=int).reshape(-1, 2)
    t["_pair_end"] = np.append(t["_pair_start"][1:], len(t["_si"]))
    # any point of a link's ball is at most ρ(ball centre) + ball radius from each joint's origin
    ball_reach = g.link_ball_motion + g.link_ball_radius[None, :]
    t["_ball_pair_reach"] = t["_pair_joints"] * (ball_reach[:, t["_pair_index"][:, 0]]
                                                 + ball_reach[:, t["_pair_index"][:, 1]]).T
    for v in t.values():        # shared by every checker of this robot: nobody may write them
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    # the compiled broad phase's robot arguments (harness.world.cull), one dtype and layout each
    f, i = read_only, lambda a: read_only(a, np.int64)
    t["_k_pairs"] = (i(t["_pair_index"][:, 0]), i(t["_pair_index"][:, 1]), f(g.link_ball_local),
                     f(g.link_ball_radius))
    t["_k_sphere_pairs"] = (i(t["_pair_start"]), i(t["_pair_end"]), i(t["_si"]), i(t["_sj"]), f(t["_bound_ij"]))
    t["_k_reach"] = (f(t["_ball_pair_reach"]), f(t["_sphere_pair_reach"]), f(t["_pair_joints"]),
                     f(g.motion_bound + g.sphere_bound[None, :]))
    t["_k_allowed_links"] = read_only(g.allowed_links, np.bool_)
    t["_k_allowed_spheres"] = read_only(g.allowed_links[g.sphere_link], np.bool_)
    t["_k_bound"], t["_k_motion"] = f(g.sphere_bound), f(g.motion_bound)
    return t


@functools.lru_cache(maxsize=32)
def _link_group(g: RobotGeometry, links: tuple[str, ...]) -> tuple:
    """What :meth:`CollisionChecker.links_colliding_objects` needs of a set of ``links`` (asked
    for the same few links, the hand and fingers at every grasp pose): their link indices, the
    owner (position in ``links``) of each of their spheres, the spheres' local centres and grown
    radii, one sphere mask per link, and whether each may touch the target."""
    ks = [g.links.index(link) for link in links]
    sel = [np.nonzero(g.sphere_link == k)[0] for k in ks]
    owner = np.concatenate([np.full(len(s), i) for i, s in enumerate(sel)])
    idx = np.concatenate(sel)
    out = (ks, owner, g.sphere_local[idx], g.sphere_bound[idx], [owner == i for i in range(len(ks))],
           [bool(g.allowed_links[k]) for k in ks])
    for a in (out[1], out[2], out[3], *out[4]):
        a.setflags(write=False)
    return out


class CollisionChecker:
    """Collision and distance queries of ``robot`` in ``scene`` (python-fcl, exact hull geometry).

    Parameters
    ----------
    robot : harness.world.robot.Robot
    scene : harness.world.scene.Scene
    self_pairs : list of (str, str), optional
        Link pairs checked for self-collision; default: every pair the robot does not ignore.
    """

    def __init__(self, robot, scene: Scene, self_pairs=None):
        self.robot = robot
        self.scene = scene
        g = self.geometry = robot_geometry(robot)
        self.prims = list(scene.primitives)
        self.names = [p.name for p in self.prims]
        self._target = self.names.index("target")
        boxes = [k for k, p in enumerate(self.prims) if isinstance(p, Box)]
        cyls = [k for k, p in enumerate(self.prims) if isinstance(p, Cylinder)]
        # the scene's own arrays (boxes, then cylinders, each in primitive order: what packing the
        # boxes and the cylinders apart gives), cached on the scene; their rotations serve the fcl
        # objects too, so each primitive's quaternion is turned into a matrix once
        arrays = scene.arrays(include_target=True)
        self._box_arrays = self._cyl_arrays = arrays
        rotation = {k: arrays.box_rotation[i] for i, k in enumerate(boxes)}
        rotation.update({k: arrays.cyl_rotation[i] for i, k in enumerate(cyls)})
        self.scene_objects = [_primitive_object(p, rotation[k]) for k, p in enumerate(self.prims)]
        self._prim_order = np.array(boxes + cyls)        # row of _prim_distances -> primitive index
        if self_pairs is None:
            pairs = None
        else:
            idx = {l: k for k, l in enumerate(g.links)}
            pairs = tuple(tuple(sorted((idx[a], idx[b]))) for a, b in self_pairs)
        # what depends on the robot and the checked link pairs alone (most of a checker's
        # arrays), built once and shared: a checker is built per scene, per goal set and per
        # drawn situation
        self.__dict__.update(_pair_tables(g, pairs))
        # the compiled broad phase's scene arguments (harness.world.cull), read-only like every
        # array the kernels get here and like the obstacle kernel's (chomp_kernel.kernel_arguments):
        # one numba type, so the SDF helpers of harness.world.kernels compile once for both
        a, b = self._box_arrays, self._cyl_arrays
        self._k_scene = tuple(map(read_only, (
            a.box_rotation, a.box_position, a.box_half, np.linalg.norm(a.box_half, axis=1), b.cyl_rotation,
            b.cyl_position, b.cyl_radius, b.cyl_half_height, np.hypot(b.cyl_radius, b.cyl_half_height))))
        self._k_prim_of = read_only(self._prim_order, np.int64)
        self._k_target_row = int(np.nonzero(self._prim_order == self._target)[0][0])

    # --------------------------------------------------------------------- broad phase
    def _prim_distances(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of every primitive (rows, in primitive order) at ``points`` (N,3)."""
        rows = []
        a, b = self._box_arrays, self._cyl_arrays
        if len(a.box_half):
            rows.append(box_sdf(a.box_rotation, a.box_position, a.box_half, points, gradient=False))
        if len(b.cyl_radius):
            rows.append(cylinder_sdf(b.cyl_rotation, b.cyl_position, b.cyl_radius, b.cyl_half_height, points,
                                     gradient=False))
        d = np.concatenate(rows, axis=0)
        out = np.empty_like(d)
        out[self._prim_order] = d
        return out

    def _broad(self, Q, include_target: bool, self_collision: bool, allow_target_contact=False):
        """Link poses and candidate pairs for rows of Q: scene (P,T,L) and self (T,pairs).

        ``allow_target_contact`` (bool, or (T,) bool per row): rows where the allowed links' contact
        with the target is no collision, so those pairs are never candidates. A (primitive, link)
        is a candidate where one of the link's grown spheres reaches the primitive (exact SDF), a
        link pair where two of their grown spheres overlap (:func:`harness.world.cull.broad_phase`;
        ``harness.world.collision_reference`` has the numpy original)."""
        g = self.geometry
        R, P, X = g.frames(Q)
        T = len(X)
        allow = np.ascontiguousarray(np.broadcast_to(np.asarray(allow_target_contact, dtype=bool), (T,)))
        near_scene = np.empty((len(self.prims), T, len(g.links)), dtype=np.bool_)
        near_self = np.empty((T, len(self._pairs)), dtype=np.bool_)
        cull.broad_phase(X, self._k_bound, g._k_sphere_link, *self._k_scene, self._k_prim_of, self._target,
                         bool(include_target), allow, self._k_allowed_links, R, P, self._k_pairs[2],
                         self._k_pairs[3], self._k_pairs[0], self._k_pairs[1], *self._k_sphere_pairs,
                         bool(self_collision and len(self._si)), near_scene, near_self)
        return R, P, near_scene, near_self

    def _narrow(self, R, P, near_scene, near_self, first: bool) -> tuple[list[int], list[tuple[str, str]]]:
        """fcl on the candidates of one configuration: hit primitive indices, hit link pairs."""
        g = self.geometry
        ks, ls = np.nonzero(near_scene)
        pairs = [self._pairs[n] for n in np.nonzero(near_self)[0]]
        needed = set(ls.tolist()) | {i for pr in pairs for i in pr}
        g.place(R, P, sorted(needed))
        hits: list[int] = []
        for k, l in zip(ks, ls):
            if k in hits:
                continue
            if _collide(g.objects[l], self.scene_objects[k]):
                hits.append(int(k))
                if first:
                    return hits, []
        self_hits = []
        for i, j in pairs:
            if _collide(g.objects[i], g.objects[j]):
                self_hits.append((g.links[i], g.links[j]))
                if first:
                    break
        return hits, self_hits

    # --------------------------------------------------------------------- queries
    def colliding_objects(self, q, allow_target_contact: bool = False) -> list[str]:
        """Names of the scene primitives (``table``, ``target``, ``obstacle_i``) any link touches
        (the allowed links' contact with the target left out if ``allow_target_contact``)."""
        R, P, ns, nself = self._broad(q, True, False, allow_target_contact)
        hits, _ = self._narrow(R[0], P[0], ns[:, 0], nself[0], first=False)
        return [self.names[k] for k in sorted(hits)]

    def self_collisions(self, q) -> list[tuple[str, str]]:
        """Non-ignored link pairs in contact at ``q``."""
        R, P, ns, nself = self._broad(q, True, True)
        return self._narrow(R[0], P[0], np.zeros_like(ns[:, 0]), nself[0], first=False)[1]

    def in_collision(self, q, include_target: bool = True, self_collision: bool = True,
                     allow_target_contact: bool = False) -> bool:
        """True if any link touches the scene (the target only if ``include_target``; not by the
        allowed links if ``allow_target_contact``, as at a goal) or, with ``self_collision``, a
        non-ignored pair of links touch."""
        return self.first_collision(np.atleast_2d(q), include_target, self_collision, allow_target_contact) == 0

    def first_collision(self, configurations, include_target: bool = True, self_collision: bool = True,
                        allow_target_contact=False) -> int:
        """Index of the first colliding row of ``configurations`` (T,n), or -1 if none collides.
        ``allow_target_contact``: bool or (T,) bool, the rows where the allowed links may touch the
        target."""
        R, P, ns, nself = self._broad(configurations, include_target, self_collision, allow_target_contact)
        for t in np.nonzero(ns.any(axis=(0, 2)) | nself.any(axis=1))[0]:
            hits, self_hits = self._narrow(R[t], P[t], ns[:, t], nself[t], first=True)
            if hits or self_hits:
                return int(t)
        return -1

    def links_candidates(self, placements: list[dict[str, tuple[np.ndarray, np.ndarray]]]) -> list[np.ndarray]:
        """The broad phase of :meth:`links_colliding_objects` for many ``placements`` at once (each
        a dict link -> world (R, p), all of the same links in the same order): per placement, a
        (prims, links) bool array, which scene primitives each link's grown spheres reach.

        One SDF evaluation for all of them (a goal set asks for the hand at every yaw and both
        orientations), row by row the same arithmetic as one placement at a time."""
        if not placements:
            return []
        ks, owner, local, bound, _, _ = _link_group(self.geometry, tuple(placements[0]))
        M, S = len(placements), len(owner)
        R = np.array([[np.asarray(v[0], dtype=float) for v in lp.values()] for lp in placements])   # (M, L, 3, 3)
        P = np.array([[np.asarray(v[1], dtype=float) for v in lp.values()] for lp in placements])   # (M, L, 3)
        pts = (np.einsum("sij,sj->si", R[:, owner].reshape(M * S, 3, 3), np.tile(local, (M, 1)))
               + P[:, owner].reshape(M * S, 3))
        near = (self._prim_distances(pts) - np.tile(bound, M) <= 0.0).reshape(len(self.prims), M, S)
        # any sphere of each link (the spheres come grouped by link, in link order)
        starts = np.searchsorted(owner, np.arange(len(ks)))
        per_link = np.logical_or.reduceat(near, starts, axis=2)                      # (prims, M, links)
        return [per_link[:, m] for m in range(M)]

    def links_colliding_objects(self, link_poses: dict[str, tuple[np.ndarray, np.ndarray]],
                                allow_target_contact: bool = False, candidates: np.ndarray | None = None) -> list[str]:
        """Scene primitives touched by some of the links placed at given world poses (R, p), e.g.
        the hand at a grasp pose before any IK is solved (the allowed links' contact with the
        target left out if ``allow_target_contact``). ``candidates``: this placement's
        :meth:`links_candidates`, if already computed."""
        g = self.geometry
        ks, _, _, _, _, allowed = _link_group(g, tuple(link_poses))
        if candidates is None:
            candidates = self.links_candidates([link_poses])[0]
        hits: set[int] = set()
        for i, (k, (R, p)) in enumerate(zip(ks, link_poses.values())):
            cand = [j for j in np.nonzero(candidates[:, i])[0] if j not in hits
                    and not (allow_target_contact and j == self._target and allowed[i])]
            if not cand:
                continue
            g.objects[k].setTransform(fcl.Transform(np.asarray(R, dtype=float), np.asarray(p, dtype=float)))
            hits.update(int(j) for j in cand if _collide(g.objects[k], self.scene_objects[j]))
        return [self.names[j] for j in sorted(hits)]

    def trajectory_collision_free(self, trajectory, max_step: float = 0.02, include_target: bool = True,
                                  self_collision: bool = True,
                                  approach_fraction: float | None = DEFAULT_APPROACH_FRACTION) -> bool:
        """True if the piecewise-linear joint path through ``trajectory`` (T,n) is collision free,
        checked at configurations no more than ``max_step`` rad apart in any joint.

        The allowed links may touch the target during the final ``approach_fraction`` of the
        trajectory's normalised time (:mod:`harness.world.contact`); ``None`` allows it nowhere."""
        return self.trajectory_first_contact(trajectory, max_step, include_target, self_collision,
                                             approach_fraction)[0] is None

    def trajectory_first_contact(self, trajectory, max_step: float = 0.02, include_target: bool = True,
                                 self_collision: bool = True,
                                 approach_fraction: float | None = DEFAULT_APPROACH_FRACTION
                                 ) -> tuple[float | None, list[str]]:
        """The first forbidden contact along ``trajectory`` (see :meth:`trajectory_collision_free`):
        its normalised time τ and what it touches (scene primitive names, ``self:a/b`` for link
        pairs), or ``(None, [])`` if the path is collision free."""
        dense, tau = self._uncleared_rows(trajectory, max_step, include_target, self_collision, approach_fraction)
        if not len(dense):
            return None, []
        allow = False if approach_fraction is None else in_approach(tau, approach_fraction)
        row = self.first_collision(dense, include_target, self_collision, allow)
        if row < 0:
            return None, []
        allow_row = bool(np.broadcast_to(allow, tau.shape)[row])
        what = [n for n in self.colliding_objects(dense[row], allow_row) if include_target or n != "target"]
        if self_collision:
            what += [f"self:{a}/{b}" for a, b in self.self_collisions(dense[row])]
        return float(tau[row]), what

    def _uncleared_rows(self, trajectory, max_step: float, include_target: bool, self_collision: bool,
                        approach_fraction: float | None) -> tuple[np.ndarray, np.ndarray]:
        """The rows of ``densify(trajectory, max_step)`` (and their τ) that lie on segments the
        sphere model cannot clear; the other segments provably touch nothing.

        A segment [ξ_t, ξ_t+1] is cleared when, for every broad-phase sphere (grown to contain its
        link's hull) and every primitive it may not touch, the clearances c_t, c_t+1 at both ends
        are positive and c_t + c_t+1 exceeds the bound D on how far the sphere's centre travels
        along the segment (:meth:`RobotGeometry._motion_bound`): the SDF is 1-Lipschitz, so the
        clearance anywhere on the segment is at least (c_t + c_t+1 - D) / 2 > 0. The same holds for
        self-collision pairs, with the motion of one link relative to the other
        (:meth:`_self_pairs_cleared`). Every densified row of a cleared segment would
        pass the check, so the verdict and the first contact are those of the full dense check.
        (Compiled: :func:`harness.world.cull.scene_segments`; the numpy original is
        ``harness.world.collision_reference``.)"""
        g = self.geometry
        traj = np.ascontiguousarray(np.atleast_2d(trajectory), dtype=np.float64)
        if max_step <= 0:
            raise ValueError("max_step must be positive")
        n_seg = len(traj) - 1
        if n_seg < 1:
            return traj.copy(), np.ones(len(traj))
        R, P, X = g.frames(traj)
        dq = np.abs(np.diff(traj, axis=0))
        if approach_fraction is None:
            both = np.zeros(n_seg, dtype=np.bool_)
        else:
            inside = in_approach(np.arange(len(traj)) / n_seg, approach_fraction)
            both = np.ascontiguousarray(inside[:-1] & inside[1:])
        cleared = np.empty(n_seg, dtype=np.bool_)
        cull.scene_segments(X, dq, self._k_motion, self._k_bound, *self._k_scene, self._k_target_row,
                            bool(include_target), both, self._k_allowed_spheres, cleared)
        if self_collision and len(self._si) and cleared.any():
            cleared &= self._self_pairs_cleared(R, P, X, dq, cleared)
        return _densified(traj, max_step, np.nonzero(~cleared)[0])

    def _self_pairs_cleared(self, R, P, X, dq, wanted) -> np.ndarray:
        """(T-1,) whether no self-collision pair can touch anywhere on each ``wanted`` segment
        (the segments the scene test cleared; the others come out False).

        First each link pair as two balls around its links' grown spheres, then by their grown
        sphere pairs, both against the relative motion of the two links
        (:func:`harness.world.cull.self_segments`). A link pair whose grown spheres overlap (links
        next to each other at the wrist do in every configuration) is then cleared by the exact
        distance d of its two hulls (python-fcl) against ``moves``, how far any point of either
        hull can travel relative to the other along a segment (a hull point lies in one of its
        link's grown spheres, so it is at most ρ + bound from each joint's origin): along the path
        from a row with d > 0 the distance stays positive while the summed moves stay below d, so
        one distance clears a run of segments; a run it cannot reach is cleared by the distances
        at both its ends, d_t + d_e > the run's summed moves (one segment: d_t + d_t+1 > moves_t)."""
        T = len(X)
        n_pairs = len(self._pairs)
        ok = np.empty((T - 1, n_pairs), dtype=np.bool_)
        moves = np.zeros((T - 1, n_pairs))
        a, b, ball_local, ball_radius = self._k_pairs
        ball_reach, sphere_reach, pair_joints, hull_reach = self._k_reach
        cull.self_segments(R, P, X, dq, np.ascontiguousarray(wanted), a, b, ball_local, ball_radius, ball_reach,
                           *self._k_sphere_pairs, sphere_reach, pair_joints, hull_reach,
                           self.geometry._k_link_start, ok, moves)
        todo = wanted[:, None] & ~ok
        for n in np.nonzero(todo.any(axis=0))[0]:
            ok[:, n] |= self._hull_cleared(n, R, P, todo[:, n], moves[:, n])
        return ok.all(axis=1)

    def _hull_cleared(self, n: int, R, P, todo, moves) -> np.ndarray:
        """(T-1,) the ``todo`` segments link pair ``n`` provably does not touch on, from the exact
        distances of its hulls at as few rows as the bound of :meth:`_self_pairs_cleared` needs."""
        g = self.geometry
        i, j = self._pairs[n]
        oi, oj = g.objects[i], g.objects[j]
        req = fcl.DistanceRequest()
        dist: dict[int, float] = {}

        def at(t: int) -> float:
            if t not in dist:
                oi.setTransform(fcl.Transform(R[t, i], P[t, i]))
                oj.setTransform(fcl.Transform(R[t, j], P[t, j]))
                dist[t] = fcl.distance(oi, oj, req, fcl.DistanceResult())
            return dist[t]

        out = np.zeros(len(todo), dtype=bool)
        t = 0
        while t < len(todo):
            if not todo[t]:
                t += 1
                continue
            d = at(t)
            if d > 0.0:
                # one distance clears the segments ahead while their summed moves stay below it
                travelled, e = 0.0, t
                while e < len(todo) and todo[e] and travelled + moves[e] < d:
                    travelled += moves[e]
                    e += 1
                # two distances d, d' at the ends of a run of segments clear it while the moves
                # sum to less than d + d' (a point s along has d - s > 0 or d' - (moves - s) > 0).
                # The far end is guessed about as far from contact as this one: the wrist's hulls
                # stay a few cm apart while a segment moves them ~1.5 cm, so one new distance per
                # two or three segments instead of one per segment; a wrong guess costs one call
                far, span = e, travelled
                while far < len(todo) and todo[far] and span + moves[far] < 2.0 * d:
                    span += moves[far]
                    far += 1
                if far > max(e, t + 1) and at(far) > 0.0 and d + dist[far] > span:
                    out[t:far] = True
                    t = far
                    continue
                if e > t:
                    out[t:e] = True
                    t = e
                    continue
                out[t] = at(t + 1) > 0.0 and d + dist[t + 1] > moves[t]
            t += 1
        return out

    def min_distance(self, q, include_target: bool = True) -> float:
        """Smallest signed distance between any link hull and any scene primitive, m
        (negative: penetration depth, as fcl's signed distance reports it)."""
        g = self.geometry
        R, P = g.poses(q)
        g.place(R[0], P[0], range(len(g.links)))
        req = fcl.DistanceRequest(enable_signed_distance=True)
        best = np.inf
        for k, obj in enumerate(self.scene_objects):
            if k == self._target and not include_target:
                continue
            for lo in g.objects:
                best = min(best, fcl.distance(lo, obj, req, fcl.DistanceResult()))
        return float(best)


def densify(trajectory, max_step: float, return_times: bool = False):
    """Waypoints of ``trajectory`` (T,n) with linear interpolation so consecutive rows differ by
    at most ``max_step`` in every joint (the original rows are kept). With ``return_times`` also
    each row's normalised time τ ∈ [0, 1] (waypoint t of T at t / (T - 1), interpolated rows
    between)."""
    traj = np.atleast_2d(np.asarray(trajectory, dtype=float))
    if max_step <= 0:
        raise ValueError("max_step must be positive")
    if len(traj) < 2:
        dense, tau = traj.copy(), np.ones(len(traj))
    else:
        dense, tau = _densified(traj, max_step, range(len(traj) - 1))
    return (dense, tau) if return_times else dense


def _densified(traj: np.ndarray, max_step: float, segments) -> tuple[np.ndarray, np.ndarray]:
    """The densified rows of the chosen ``segments`` (ascending indices k of [ξ_k, ξ_k+1]) of a
    trajectory with at least two rows, and their τ: what :func:`densify` makes for those segments,
    each segment's first row included unless the segment before it was chosen too."""
    n_seg = len(traj) - 1
    rows, times = [], []
    last = -1
    for k in segments:
        a, b = traj[k], traj[k + 1]
        m = max(1, int(np.ceil(np.abs(b - a).max() / max_step)))
        if last != k:
            rows.append(a[None])
            times.append([k / n_seg])
        t = np.arange(1, m)[:, None] / m
        rows.append(a + t * (b - a))
        rows.append(b[None])            # exactly, not a + 1·(b - a)
        times.append((k + np.arange(1, m + 1) / m) / n_seg)
        last = k + 1
    if not rows:
        return np.zeros((0, traj.shape[1])), np.zeros(0)
    return np.vstack(rows), np.concatenate(times)
