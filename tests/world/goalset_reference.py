"""The goal-set construction as it was before issue 19's speed-ups (commit c91956e), kept verbatim as
the plain reference the fast path is held to (tests/world/test_goalset_fast.py: the same goal sets)
and timed against (benchmarks/test_goalset_bench.py: the speed-up as a ratio from one run).

Only the pieces the fast path replaced live here (the IK loop, the per-seed collision reasons, the
per-yaw flips, the two passes); the pure geometry both share (the grasp region, its poses, the
random seeds) comes from :mod:`harness.world.goalset`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from harness.world.collision import CollisionChecker
from harness.world.goalset import (
    IK_MAX_ITERATIONS,
    IK_STALL_WINDOW,
    IK_TOL,
    RESIDUAL_TOL,
    Goal,
    GoalSet,
    _grasp_geometry,
    _nearest_solved,
    _reason_of,
    grasp_region_for,
    random_seeds,
    yaw_samples,
)
from harness.world.ik import IKResult

LOCAL = pin.ReferenceFrame.LOCAL


def solve_ik(robot, R_target, p_target, q0, frame=None, tol=1e-6, max_iterations=150, damping=1e-4,
             max_step=0.5, stall_window=15) -> IKResult:
    model, data = robot.model, robot.data
    fid = robot._grasp_fid if frame is None else robot.model.getFrameId(frame)
    oMdes = pin.SE3(np.asarray(R_target, dtype=float), np.asarray(p_target, dtype=float))
    q = np.clip(np.asarray(q0, dtype=float), robot.lower, robot.upper)
    history: list[float] = []
    eye6 = np.eye(6)
    err_norm = np.inf
    for it in range(max_iterations):
        pin.computeJointJacobians(model, data, q)   # also does the forward kinematics
        oMf = pin.updateFramePlacement(model, data, fid)
        fMd = oMf.actInv(oMdes)
        err = pin.log6(fMd).vector
        err_norm = float(np.linalg.norm(err))
        if err_norm < tol:
            return IKResult(q, err_norm, it, True)
        history.append(err_norm)
        if len(history) > stall_window and err_norm > 0.99 * history[-stall_window - 1]:
            break
        J = -pin.Jlog6(fMd.inverse()) @ pin.getFrameJacobian(model, data, fid, LOCAL)
        dq = -J.T @ np.linalg.solve(J @ J.T + damping * eye6, err)
        step = np.abs(dq).max()
        if step > max_step:
            dq *= max_step / step
        q = np.clip(q + dq, robot.lower, robot.upper)
    return IKResult(q, err_norm, len(history), False)


def _collision_reason(checker, q):
    if not checker.in_collision(q, allow_target_contact=True):
        return None
    hit = checker.colliding_objects(q, allow_target_contact=True)
    if hit:
        return _reason_of(hit)
    if checker.self_collisions(q):
        return "self_collision"
    return None


def admissible_flips(robot, region, checker, yaw):
    geo = _grasp_geometry(robot, region.frame)
    reason = None
    flips = []
    for flip in (False, True):
        R, p = region.pose(yaw, flip=flip)
        if not geo.within_reach(R, p):
            continue
        hit = checker.links_colliding_objects(geo.link_poses(R, p), allow_target_contact=True)
        if hit:
            reason = reason or _reason_of(hit)
            continue
        flips.append(flip)
    return flips, reason


def solve_goal(robot, region, checker, yaw, seeds, flips=(False, True)):
    reason = None
    for q0 in seeds:
        R0, _ = robot.frame_pose(q0, region.frame)
        for flip in sorted(flips, key=lambda f: f != bool(R0[2, 0] < 0.0)):
            R, p = region.pose(yaw, flip=flip)
            res = solve_ik(robot, R, p, q0, frame=region.frame, tol=IK_TOL,
                           max_iterations=IK_MAX_ITERATIONS, stall_window=IK_STALL_WINDOW)
            if not res.success or np.linalg.norm(region.residual(robot, res.q)) >= RESIDUAL_TOL:
                continue
            why = _collision_reason(checker, res.q)
            if why is None:
                return res.q, None
            reason = reason or why
    return None, reason


def build_goal_set(robot, scene, start, n_yaw=16, grasp_height=0.0, ik_restarts=6, seed=0) -> GoalSet:
    if ik_restarts < 1:
        raise ValueError(f"ik_restarts must be at least 1, got {ik_restarts}")
    region = grasp_region_for(scene, grasp_height, robot)
    checker = CollisionChecker(robot, scene)
    yaws = yaw_samples(n_yaw)
    first = [np.asarray(start, dtype=float), robot.nominal][:ik_restarts]
    solved: dict[int, np.ndarray] = {}
    pending: dict[int, tuple[list[bool], str | None]] = {}
    dropped: dict[int, str] = {}
    for k, yaw in enumerate(yaws):
        flips, reason = admissible_flips(robot, region, checker, float(yaw))
        if not flips:
            dropped[k] = reason or "unreachable"
            continue
        q, why = solve_goal(robot, region, checker, float(yaw), first, flips)
        if q is not None:
            solved[k] = q
        else:
            pending[k] = (flips, reason or why)
    for k, (flips, reason) in pending.items():
        seeds = _nearest_solved(solved, k, n_yaw) + list(random_seeds(robot, k, ik_restarts - 2, seed))
        q, why = solve_goal(robot, region, checker, float(yaws[k]), seeds, flips)
        if q is not None:
            solved[k] = q
        else:
            dropped[k] = reason or why or "unreachable"
    goals = [Goal(k, float(yaws[k]), solved[k]) for k in sorted(solved)]
    free = np.zeros(n_yaw, dtype=bool)
    free[list(solved)] = True
    return GoalSet(region=region, n_yaw=n_yaw, goals=goals, free=free, dropped=dict(sorted(dropped.items())))
