"""The goal set of the bottle task: a side grasp's Workspace Goal Region, discretised in yaw.

Paper §3 (the bottle can be grasped from any side) and docs/design.md §5 (Goal Set CHOMP's constraint
h(ξ[n]) = 0). The grasp frame sits on the bottle axis at the grasp height, its approach axis
(grasp-frame z) horizontal and pointing at the axis, its fingers closing horizontally; the yaw
ψ of the approach about the vertical bottle axis is free. For sample k of K, ψ_k = 2πk/K, and

    z(ψ) = (cos ψ, sin ψ, 0)        approach, towards the axis
    x    = e_z                      (or -e_z: the hand turned over is the same grasp)
    y    = z × x                    finger closing direction, horizontal

The region's residual is h(q) = [p(q) - c; z(q)·e_z; y(q)·e_z] ∈ R^5, zero exactly on the region.
Each sample's goal configuration comes from damped least-squares IK (:mod:`harness.world.ik`)
with deterministic restarts; goals that are unreachable or collide (python-fcl) are dropped with
the reason recorded. At a goal the links that close around the bottle may touch it
(:mod:`harness.world.contact`); every other contact drops the goal.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from harness.errors import SceneError
from harness.world.collision import CollisionChecker
from harness.world.ik import solve_ik

E_Z = np.array([0.0, 0.0, 1.0])
RESIDUAL_TOL = 1e-4
IK_TOL = 1e-6
# a goal set runs up to K x restarts x 2 solves: give up early on attempts that stall (measured on
# the Fig. 9 splits: the same goals as 150 iterations / 15-step stall window at ~60 % of the time)
IK_MAX_ITERATIONS = 80
IK_STALL_WINDOW = 8


def yaw_samples(n_yaw: int) -> np.ndarray:
    """ψ_k = 2πk/K, k = 0..K-1."""
    if n_yaw < 1:
        raise ValueError(f"the goal set needs at least one yaw sample, got {n_yaw}")
    return 2.0 * np.pi * np.arange(n_yaw) / n_yaw


@dataclass(frozen=True)
class GraspRegion:
    """Workspace Goal Region of a side grasp; yaw about the (vertical) bottle axis free.

    Attributes
    ----------
    center : (3,) array
        Grasp point on the bottle axis (world frame).
    frame : str
        The robot frame constrained to the region (the robot's grasp frame).
    """

    center: np.ndarray
    frame: str

    def pose(self, yaw: float, flip: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Grasp-frame target pose (R (3,3), p (3,)) at ``yaw``; ``flip`` turns the hand over
        (x = -e_z), which satisfies the same residual."""
        c, s = np.cos(yaw), np.sin(yaw)
        z = np.array([c, s, 0.0])
        x = -E_Z if flip else E_Z
        y = np.cross(z, x)
        return np.column_stack([x, y, z]), np.asarray(self.center, dtype=float).copy()

    def residual(self, robot, q) -> np.ndarray:
        """h(q) = [p - c (3); z·e_z; y·e_z], (5,)."""
        R, p = robot.frame_pose(q, self.frame)
        return np.concatenate([p - self.center, [R[2, 2], R[2, 1]]])

    def jacobian(self, robot, q) -> np.ndarray:
        """dh/dq, (5,n): rows J_v, and (a × e_z)ᵀ J_ω for a = z, y (since da/dq = ω × a)."""
        R, _ = robot.frame_pose(q, self.frame)
        J = robot.frame_jacobian(q, self.frame)
        Jw = J[3:]
        return np.vstack([J[:3], np.cross(R[:, 2], E_Z) @ Jw, np.cross(R[:, 1], E_Z) @ Jw])

    def yaw_of(self, robot, q) -> float:
        """Yaw ψ ∈ [0, 2π) of the approach direction at ``q`` (its horizontal part)."""
        R, _ = robot.frame_pose(q, self.frame)
        return float(np.mod(np.arctan2(R[1, 2], R[0, 2]), 2.0 * np.pi))


def grasp_region_for(situation_or_scene, grasp_height: float, robot) -> GraspRegion:
    """The grasp region of a situation's (or scene's) target: on its axis, ``grasp_height`` above
    its centre. Accepts a Situation, a Scene, or a situation dict (``Situation.to_dict``)."""
    target = situation_or_scene["target"] if isinstance(situation_or_scene, dict) else situation_or_scene.target
    if isinstance(target, dict):
        position, orientation = target["position"], target.get("orientation", (0.0, 0.0, 0.0, 1.0))
    else:
        position, orientation = target.position, target.orientation
    axis = _axis_of(np.asarray(orientation, dtype=float).tobytes())
    return GraspRegion(center=np.asarray(position, dtype=float) + grasp_height * axis, frame=robot.grasp_frame)


@functools.lru_cache(maxsize=256)
def _axis_of(quaternion: bytes) -> np.ndarray:
    """The local z axis in the world of the (x, y, z, w) quaternion with these bytes (scipy's
    matrix column, computed once per orientation: the targets stand upright, and a Rotation costs
    ~0.1 ms in a driver that reads every situation's goal set). Keyed on the bytes, so 0.0 and
    -0.0 stay apart; read-only, as it is shared."""
    from scipy.spatial.transform import Rotation

    axis = Rotation.from_quat(np.frombuffer(quaternion, dtype=float)).as_matrix()[:, 2].copy()
    axis.setflags(write=False)
    return axis


@dataclass(frozen=True)
class Goal:
    yaw_index: int
    yaw: float
    q: np.ndarray


@dataclass
class GoalSet:
    """The kept goals of one situation (``yaw_index`` ascending) and why the others were dropped."""

    region: GraspRegion
    n_yaw: int
    goals: list[Goal]
    free: np.ndarray                       # bool (n_yaw,), collision-free IK exists at that yaw
    dropped: dict[int, str] = field(default_factory=dict)

    @property
    def yaws(self) -> np.ndarray:
        return yaw_samples(self.n_yaw)

    def configurations(self) -> np.ndarray:
        """Goal configurations stacked, (G, n)."""
        return np.array([g.q for g in self.goals])


def _reason_of(hit: list[str]) -> str:
    # the table and the clutter before the target: those are the reasons a user can act on
    return f"collision:{min(hit, key=lambda n: (n == 'target', n))}"


def _collision_reason(checker: CollisionChecker, q) -> str | None:
    """Why a colliding goal configuration ``q`` collides: the scene primitive a link touches (the
    hand and fingers may touch the target they grasp, harness.world.contact), else
    ``self_collision``."""
    hit = checker.colliding_objects(q, allow_target_contact=True)
    if hit:
        return _reason_of(hit)
    if checker.self_collisions(q):
        return "self_collision"
    return None


def random_seeds(robot, yaw_index: int, n: int, seed: int) -> np.ndarray:
    """``n`` uniform configurations within the joint limits from SeedSequence((seed, yaw_index))."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(yaw_index)]))
    return rng.uniform(robot.lower, robot.upper, size=(max(0, n), robot.n_dof))


@functools.lru_cache(maxsize=16)
def _grasp_geometry(robot, frame: str) -> _GraspGeometry:
    return _GraspGeometry(robot, frame)


class _GraspGeometry:
    """What the grasp pose alone decides, before any IK: the poses of the links rigidly attached
    to the grasp frame (hand, fingers, last link) and a reach bound of the grasp joint."""

    def __init__(self, robot, frame: str):
        m = robot.model
        f = m.frames[m.getFrameId(frame)]
        joint = f.parentJoint
        inv_grasp = np.linalg.inv(f.placement.homogeneous)
        self.rigid = {}
        for link in robot.collision_links:
            lf = m.frames[m.getFrameId(link)]
            if lf.parentJoint == joint:
                self.rigid[link] = inv_grasp @ lf.placement.homogeneous     # link in the grasp frame
        self._rigid_stack = np.stack(list(self.rigid.values())) if self.rigid else np.zeros((0, 4, 4))
        self.joint_in_grasp = inv_grasp                                      # grasp joint frame in the grasp frame
        ch = robot.chain
        # joint 1's origin does not move; every later offset adds at most its length
        self.anchor = ch.placement[0][:3, 3].copy()
        self.reach = float(sum(np.linalg.norm(ch.placement[i][:3, 3]) for i in range(1, joint)))

    def link_poses(self, R: np.ndarray, p: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        out = {}
        for link, M in self.rigid.items():
            TM = T @ M                       # once per link (the same product the pose is cut from)
            out[link] = (TM[:3, :3], TM[:3, 3])
        return out

    def link_poses_many(self, R: np.ndarray, p: np.ndarray) -> list[dict[str, tuple[np.ndarray, np.ndarray]]]:
        """:meth:`link_poses` of many grasp poses, R (n,3,3) and p (n,3), in one stacked product
        (numpy's matmul over the stack: the same 4x4 products, bit for bit, as one at a time)."""
        T = np.zeros((len(R), 4, 4))
        T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = R, p, 1.0     # np.eye(4) with R and p written in
        TM = T[:, None] @ self._rigid_stack[None]                 # (n, links, 4, 4)
        links = list(self.rigid)
        return [{link: (TM[i, l, :3, :3], TM[i, l, :3, 3]) for l, link in enumerate(links)} for i in range(len(R))]

    def within_reach(self, R: np.ndarray, p: np.ndarray) -> bool:
        origin = R @ self.joint_in_grasp[:3, 3] + p
        return bool(np.linalg.norm(origin - self.anchor) <= self.reach + 1e-9)


def grasp_poses(region: GraspRegion, yaws) -> list[dict[bool, tuple[np.ndarray, np.ndarray]]]:
    """Per yaw, ``{flip: region.pose(yaw, flip)}`` for both hand orientations, computed once and
    shared by the orientation test and every IK seed. The same values as :meth:`GraspRegion.pose`
    (the same scalar cos/sin per yaw, the same elementwise cross product, one call for all yaws)."""
    c = np.array([np.cos(float(yaw)) for yaw in yaws])
    s = np.array([np.sin(float(yaw)) for yaw in yaws])
    z = np.stack([c, s, np.zeros_like(c)], axis=1)                         # (K,3) approach axes
    out: list[dict] = [{} for _ in range(len(z))]
    for flip in (False, True):
        x = np.broadcast_to(-E_Z if flip else E_Z, z.shape)
        R = np.stack([x, np.cross(z, x), z], axis=2)                         # columns x, y, z
        for k in range(len(z)):
            out[k][flip] = (R[k], np.asarray(region.center, dtype=float).copy())
    return out


class YawFlips:
    """Which hand orientations (``flip``) are worth solving IK for at one yaw, decided per
    orientation when IK first asks for it. Both orientations satisfy h; one whose hand and fingers
    already hit the scene at the grasp pose (python-fcl), or whose wrist is beyond the arm's
    reach, is ruled out before any IK. A yaw solved from its first seed in its preferred
    orientation never pays for the test of the other.

    Parameters
    ----------
    robot, region, checker
        The world model, the grasp region and the scene's collision checker.
    poses : dict
        ``{flip: (R, p)}``, the yaw's :func:`grasp_poses`.
    hands : dict, optional
        The yaw's :func:`hand_placements` (a goal set works them out for all its yaws at once);
        without it they are worked out for this yaw when IK first asks (the same answers).
    """

    def __init__(self, robot, region: GraspRegion, checker: CollisionChecker,
                 poses: dict[bool, tuple[np.ndarray, np.ndarray]], hands: dict | None = None):
        self.robot, self.region, self.checker, self.poses = robot, region, checker, poses
        self._hands = hands
        self._hit: dict[bool, list[str] | None] = {}   # flip -> scene objects the hand hits, None: out of reach

    def _test(self, flip: bool) -> list[str] | None:
        if flip not in self._hit:
            if self._hands is None:
                self._hands = hand_placements(self.robot, self.region, self.checker, [self.poses])[0]
            hand = self._hands.get(flip)     # None: the wrist is beyond the arm's reach
            self._hit[flip] = None if hand is None else self.checker.links_colliding_objects(
                hand[0], allow_target_contact=True, candidates=hand[1])
        return self._hit[flip]

    def admissible(self, flip: bool) -> bool:
        return self._test(flip) == []

    def any(self) -> bool:
        return self.admissible(False) or self.admissible(True)

    def reason(self) -> str | None:
        """The hand's collision that rules an orientation out (the unturned hand's first), if any."""
        for flip in (False, True):
            hit = self._test(flip)
            if hit:
                return _reason_of(hit)
        return None


def hand_placements(robot, region: GraspRegion, checker: CollisionChecker,
                    poses: list[dict[bool, tuple[np.ndarray, np.ndarray]]]) -> list[dict[bool, tuple]]:
    """Per yaw of ``poses`` (:func:`grasp_poses`), ``{flip: (link poses, candidates)}`` for each
    hand orientation within the arm's reach: the poses of the links rigidly attached to the grasp
    frame and the scene primitives their grown spheres reach
    (:meth:`~harness.world.collision.CollisionChecker.links_candidates`), the broad phase of
    every yaw and orientation in one SDF evaluation instead of one per orientation tested
    (bit-identical candidates); python-fcl still runs only for the orientations IK asks about."""
    geo = _grasp_geometry(robot, region.frame)
    keys = [(k, flip) for k, yaw_poses in enumerate(poses) for flip in (False, True)
            if geo.within_reach(*yaw_poses[flip])]
    placements = (geo.link_poses_many(np.array([poses[k][flip][0] for k, flip in keys]),
                                      np.array([poses[k][flip][1] for k, flip in keys])) if keys else [])
    out: list[dict[bool, tuple]] = [{} for _ in poses]
    for (k, flip), links, near in zip(keys, placements, checker.links_candidates(placements)):
        out[k][flip] = (links, near)
    return out


def admissible_flips(robot, region: GraspRegion, checker: CollisionChecker,
                     poses: dict[bool, tuple[np.ndarray, np.ndarray]]) -> tuple[list[bool], str | None]:
    """The admissible hand orientations at one yaw (:class:`YawFlips`, both tested) and the reason
    for the others."""
    flips = YawFlips(robot, region, checker, poses)
    return [f for f in (False, True) if flips.admissible(f)], flips.reason()


def flip_orders(robot, region: GraspRegion, seeds) -> list[tuple[bool, bool]]:
    """Per seed, the hand orientations in the order IK tries them: first the one the seed's grasp
    frame is nearer to (its x axis pointing down: flipped)."""
    out = []
    for q0 in seeds:
        R0, _ = robot.frame_pose(q0, region.frame)
        near = bool(R0[2, 0] < 0.0)
        out.append((near, not near))
    return out


def solve_goal(robot, region: GraspRegion, checker: CollisionChecker,
               poses: dict[bool, tuple[np.ndarray, np.ndarray]], seeds, flips: YawFlips,
               orders: list[tuple[bool, bool]] | None = None) -> tuple[np.ndarray | None, list[np.ndarray]]:
    """A collision-free IK solution at one yaw (``poses``, its :func:`grasp_poses`) from the first
    seed that gives one (each seed's admissible orientations in its :func:`flip_orders`), and the
    colliding solutions met before it, in order: their reasons (:func:`first_collision_reason`)
    are worked out only if the yaw ends up dropped."""
    colliding = []
    for q0, order in zip(seeds, orders if orders is not None else flip_orders(robot, region, seeds)):
        for flip in order:
            if not flips.admissible(flip):
                continue
            R, p = poses[flip]
            res = solve_ik(robot, R, p, q0, frame=region.frame, tol=IK_TOL,
                           max_iterations=IK_MAX_ITERATIONS, stall_window=IK_STALL_WINDOW)
            if not res.success or np.linalg.norm(region.residual(robot, res.q)) >= RESIDUAL_TOL:
                continue
            # a goal: the hand and fingers may touch the target they grasp (harness.world.contact)
            if not checker.in_collision(res.q, allow_target_contact=True):
                return res.q, colliding
            colliding.append(res.q)
    return None, colliding


def first_collision_reason(checker: CollisionChecker, colliding) -> str | None:
    """The reason of the first of ``colliding`` (goal configurations in collision) that names one."""
    for q in colliding:
        why = _collision_reason(checker, q)
        if why is not None:
            return why
    return None


def _nearest_solved(solved: dict[int, np.ndarray], k: int, n_yaw: int) -> list[np.ndarray]:
    """Solutions of the nearest solved yaw samples on either side of ``k`` (yaw wraps around)."""
    out = []
    for step in (-1, 1):
        for d in range(1, n_yaw):
            j = (k + step * d) % n_yaw
            if j in solved:
                if not any(q is solved[j] for q in out):
                    out.append(solved[j])
                break
    return out


def build_goal_set(robot, scene, start, n_yaw: int = 16, grasp_height: float = 0.0,
                   ik_restarts: int = 6, seed: int = 0) -> GoalSet:
    """Discretise the side-grasp region of ``scene.target`` into ``n_yaw`` yaws and solve IK.

    IK seeds per yaw, in order, stopping at the first collision-free solution: the start and the
    robot's nominal configuration (first pass over all yaws); then the solutions of the nearest
    solved yaws on either side, and ``ik_restarts - 2`` uniform random configurations seeded by
    ``SeedSequence((seed, yaw_index))`` (second pass). Neighbour seeds keep goals of adjacent
    yaws in the same IK branch as far as they can be.

    Parameters
    ----------
    robot, scene
        The world model.
    start : (n,) array
        The situation's start configuration (the first IK seed, so goals stay near it).
    n_yaw : int
        K, the number of yaw samples ψ_k = 2πk/K.
    grasp_height : float
        Grasp point above the bottle's centre, m.
    ik_restarts : int
        Seeds per yaw besides the neighbours': start, nominal, then random ones.
    seed : int
        Seed of the random restarts.
    """
    if ik_restarts < 1:
        raise ValueError(f"ik_restarts must be at least 1, got {ik_restarts}")
    region = grasp_region_for(scene, grasp_height, robot)
    checker = CollisionChecker(robot, scene)
    yaws = yaw_samples(n_yaw)
    first = [np.asarray(start, dtype=float), robot.nominal][:ik_restarts]
    first_orders = flip_orders(robot, region, first)
    poses = grasp_poses(region, yaws)
    hands = hand_placements(robot, region, checker, poses)
    flips = [YawFlips(robot, region, checker, poses[k], hands[k]) for k in range(n_yaw)]
    solved: dict[int, np.ndarray] = {}
    pending: dict[int, list[np.ndarray]] = {}      # yaw -> its colliding solutions so far
    dropped: dict[int, str] = {}
    for k in range(n_yaw):
        q, colliding = solve_goal(robot, region, checker, poses[k], first, flips[k], first_orders)
        if q is not None:
            solved[k] = q
        elif not flips[k].any():                   # no IK ran: both orientations ruled out
            dropped[k] = flips[k].reason() or "unreachable"
        else:
            pending[k] = colliding
    for k, colliding in pending.items():
        seeds = _nearest_solved(solved, k, n_yaw) + list(random_seeds(robot, k, ik_restarts - 2, seed))
        q, more = solve_goal(robot, region, checker, poses[k], seeds, flips[k])
        if q is not None:
            solved[k] = q
        else:   # the hand's own collision first, then the first colliding solution's
            dropped[k] = flips[k].reason() or first_collision_reason(checker, colliding + more) or "unreachable"
    goals = [Goal(k, float(yaws[k]), solved[k]) for k in sorted(solved)]
    free = np.zeros(n_yaw, dtype=bool)
    free[list(solved)] = True
    return GoalSet(region=region, n_yaw=n_yaw, goals=goals, free=free, dropped=dict(sorted(dropped.items())))


def require_goals(goal_set: GoalSet, situation) -> GoalSet:
    """Raise :class:`SceneError` naming the split and situation if every goal was dropped."""
    if not goal_set.goals:
        reasons: dict[str, int] = {}
        for r in goal_set.dropped.values():
            reasons[r] = reasons.get(r, 0) + 1
        detail = ", ".join(f"{n} {r}" for r, n in sorted(reasons.items()))
        raise SceneError(
            f"split {situation.split!r}, situation {situation.index}: every one of the {goal_set.n_yaw} "
            f"goals was dropped ({detail}); move the target or the clutter, or loosen the split's ranges"
        )
    return goal_set
