"""Inverse kinematics of a frame pose by damped least squares (Levenberg-Marquardt), compiled.

The error is the 6-D twist ``log6(oMf^-1 · oMdes)`` of the current frame pose against the
target, the step ``dq = -J^T (J J^T + λ I)^-1 e`` with ``J = d e / d q = -Jlog6 · J_local`` (the pinocchio
"inverse geometry" recipe, Carpentier et al.), and joint limits are enforced by projection.
An attempt that stops improving gives up early, so unreachable targets cost little.

The loop runs as one numba kernel (:func:`_solve`) on the robot's kinematic chain
(:class:`harness.world.robot.KinematicChain`, the arrays the optimizer's kernels use): the
pinocchio loop it replaces (kept as the plain reference in ``tests/world/goalset_reference.py``)
made some fifteen Python-to-C++ calls per iteration, ~8 µs, where the arithmetic itself takes
under one. The logarithm and its Jacobian are pinocchio 4's formulas (``log3``, ``log6``,
``Jlog3``, ``Jlog6`` of ``pinocchio/src/spatial/log.hxx``, their Taylor branches and the
rotation's re-normalisation included), the frame Jacobian that of ``getFrameJacobian`` in the
``LOCAL`` frame; ``tests/world/test_ik_compiled.py`` holds every one of them, and every IK solve of
fig9_main's goal sets, to pinocchio's values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from harness.world import kernels as _kernels
from harness.world.kernels import cache_depends_on, forward_kinematics, frame_pose

_EPS = float(np.finfo(np.float64).eps)
# pinocchio's TaylorSeriesExpansion<double>::precision<k>(): eps^(1/(k+1))
_PREC2 = _EPS ** (1.0 / 3.0)
_PREC3 = _EPS ** (1.0 / 4.0)


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray
    error: float       # norm of the final 6-D pose error
    iterations: int
    success: bool


def solve_ik(robot, R_target: np.ndarray, p_target: np.ndarray, q0: np.ndarray, frame: str | None = None,
             tol: float = 1e-6, max_iterations: int = 150, damping: float = 1e-4,
             max_step: float = 0.5, stall_window: int = 15) -> IKResult:
    """Solve ``frame(q) = (R_target, p_target)`` from ``q0`` within the joint limits.

    Parameters
    ----------
    tol : float
        Success when the pose error (metres / radians, 6-D norm) is below this.
    damping : float
        λ of the damped least-squares step.
    max_step : float
        Largest joint change of one step, rad (keeps the linearisation honest far from the goal).
    stall_window : int
        Give up if the error has not shrunk by 1 % over this many iterations.
    """
    chain = robot.chain
    joint, placement = _frame_of(robot, frame)
    q = np.empty(robot.n_dof)
    err, iterations, success = _solve(
        np.asarray(q0, dtype=np.float64), robot.lower, robot.upper, chain.parent, chain.placement, chain.axis,
        joint, placement, np.ascontiguousarray(R_target, dtype=np.float64),
        np.ascontiguousarray(p_target, dtype=np.float64), float(tol), int(max_iterations), float(damping),
        float(max_step), int(stall_window), q)
    return IKResult(q, float(err), int(iterations), bool(success))


def _frame_of(robot, frame: str | None) -> tuple[int, np.ndarray]:
    """The chain index of the joint ``frame`` is fixed to and its (4,4) placement in that joint's
    frame: the chain's own for the grasp frame (every goal-set solve), else read from the model."""
    if frame is None or frame == robot.grasp_frame:
        return robot.chain.grasp_joint, robot.chain.grasp_placement
    f = robot.model.frames[robot._frame_id(frame, robot.name)]
    return int(f.parentJoint) - 1, np.ascontiguousarray(f.placement.homogeneous, dtype=np.float64)


# ---------------------------------------------------------------------------------------------
# The logarithm of SE(3) and its Jacobian (pinocchio 4, src/spatial/log.hxx)
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always", error_model="numpy")
def _theta_axis(i0, val, R):
    """pinocchio's ``internal::compute_theta_axis<i0>``: angle and unit axis from the diagonal
    entry ``i0`` (the rotation near π)."""
    i1 = (i0 + 1) % 3
    i2 = (i0 + 2) % 3
    s = math.sqrt(val + _EPS + _EPS * _EPS) * (1.0 if R[i2, i1] >= R[i1, i2] else -1.0)
    a = np.empty(3)
    a[i0] = s / 2.0
    a[i1] = 1.0 / (2.0 * s) * (R[i1, i0] + R[i0, i1])
    a[i2] = 1.0 / (2.0 * s) * (R[i2, i0] + R[i0, i2])
    w = 1.0 / (2.0 * s) * (R[i2, i1] - R[i1, i2])
    norm = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    angle = 2.0 * math.atan2(norm, w)
    return angle, a[0] / norm, a[1] / norm, a[2] / norm


@njit(cache=True, error_model="numpy")
def _log3(R, w):
    """``log3(R)``: the rotation vector into ``w`` (3,), the angle θ ∈ [0, π] returned."""
    # renormalize_rotation_matrix: columns 0 and 1 normalised, 2 = 0 × 1, then 0 = 1 × 2
    n0 = math.sqrt(R[0, 0] * R[0, 0] + R[1, 0] * R[1, 0] + R[2, 0] * R[2, 0])
    n1 = math.sqrt(R[0, 1] * R[0, 1] + R[1, 1] * R[1, 1] + R[2, 1] * R[2, 1])
    Rn = np.empty((3, 3))
    for i in range(3):
        Rn[i, 0] = R[i, 0] / n0
        Rn[i, 1] = R[i, 1] / n1
    Rn[0, 2] = Rn[1, 0] * Rn[2, 1] - Rn[2, 0] * Rn[1, 1]
    Rn[1, 2] = Rn[2, 0] * Rn[0, 1] - Rn[0, 0] * Rn[2, 1]
    Rn[2, 2] = Rn[0, 0] * Rn[1, 1] - Rn[1, 0] * Rn[0, 1]
    Rn[0, 0] = Rn[1, 1] * Rn[2, 2] - Rn[2, 1] * Rn[1, 2]
    Rn[1, 0] = Rn[2, 1] * Rn[0, 2] - Rn[0, 1] * Rn[2, 2]
    Rn[2, 0] = Rn[0, 1] * Rn[1, 2] - Rn[1, 1] * Rn[0, 2]
    tr = Rn[0, 0] + Rn[1, 1] + Rn[2, 2]
    cos_value = (tr - 1.0) / 2.0
    # the singular branch, near θ = π
    v0 = 2.0 * Rn[0, 0] - tr + 1.0
    v1 = 2.0 * Rn[1, 1] - tr + 1.0
    v2 = 2.0 * Rn[2, 2] - tr + 1.0
    if v0 >= v1:
        i0 = 0 if v0 >= v2 else 2
    else:
        i0 = 1 if v1 >= v2 else 2
    theta_s, a0, a1, a2 = _theta_axis(i0, v0 if i0 == 0 else (v1 if i0 == 1 else v2), Rn)
    acos_expansion = math.sqrt(2.0 * (1.0 - cos_value) + _EPS * _EPS)
    if tr <= 3.0 - _PREC2:
        theta_n = math.acos(cos_value) if tr >= -1.0 + _PREC2 else math.pi - acos_expansion
    else:
        theta_n = acos_expansion
    u0 = 0.5 * (Rn[2, 1] - Rn[1, 2])
    u1 = 0.5 * (Rn[0, 2] - Rn[2, 0])
    u2 = 0.5 * (Rn[1, 0] - Rn[0, 1])
    if theta_n >= _PREC2:
        t = theta_n / math.sin(theta_n)
    else:
        n2 = u0 * u0 + u1 * u1 + u2 * u2
        t = 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
    if cos_value >= -1.0 + _PREC2:
        w[0], w[1], w[2] = t * u0, t * u1, t * u2
        return theta_n
    w[0], w[1], w[2] = theta_s * a0, theta_s * a1, theta_s * a2
    return theta_s


@njit(cache=True, error_model="numpy")
def _log6(R, p, out):
    """``log6(M)`` of M = (R, p) into ``out`` (6,): linear part first, then angular."""
    u0 = 0.5 * (R[2, 1] - R[1, 2])
    u1 = 0.5 * (R[0, 2] - R[2, 0])
    u2 = 0.5 * (R[1, 0] - R[0, 1])
    t2 = u0 * u0 + u1 * u1 + u2 * u2
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    w = np.empty(3)
    theta = _log3(R, w)
    if tr >= 3.0 - _PREC2:
        alpha = 1.0 - t2 / 12.0 - t2 * t2 / 720.0
        beta = 1.0 / 12.0 + t2 / 720.0
    else:
        st, ct = math.sin(theta), math.cos(theta)
        alpha = theta * st / (2.0 * (1.0 - ct))
        beta = 1.0 / (theta * theta) - st / (2.0 * theta * (1.0 - ct))
    wp = w[0] * p[0] + w[1] * p[1] + w[2] * p[2]
    c0 = w[1] * p[2] - w[2] * p[1]
    c1 = w[2] * p[0] - w[0] * p[2]
    c2 = w[0] * p[1] - w[1] * p[0]
    bw = beta * wp
    out[0] = alpha * p[0] - 0.5 * c0 + bw * w[0]
    out[1] = alpha * p[1] - 0.5 * c1 + bw * w[1]
    out[2] = alpha * p[2] - 0.5 * c2 + bw * w[2]
    out[3], out[4], out[5] = w[0], w[1], w[2]


@njit(cache=True, inline="always", error_model="numpy")
def _add_skew(M, v0, v1, v2):
    """pinocchio's ``addSkew(v, M)``: M += [v]×."""
    M[0, 1] -= v2
    M[0, 2] += v1
    M[1, 0] += v2
    M[1, 2] -= v0
    M[2, 0] -= v1
    M[2, 1] += v0


@njit(cache=True, error_model="numpy")
def _jlog6(R, p, J):
    """``Jlog6(M)`` of M = (R, p) into ``J`` (6,6): [[A, C·A], [0, A]], A = ``Jlog3``."""
    w = np.empty(3)
    t = _log3(R, w)
    st, ct = math.sin(t), math.cos(t)
    # Jlog3(t, w) into the top-left block
    if t < _PREC3:
        alpha = 1.0 / 12.0 + t * t / 720.0
        diag = 0.5 * (2.0 - t * t / 6.0)
    else:
        st_1mct = st / (1.0 - ct)
        alpha = 1.0 / (t * t) - st_1mct / (2.0 * t)
        diag = 0.5 * (t * st_1mct)
    A = np.empty((3, 3))
    for i in range(3):
        for k in range(3):
            A[i, k] = alpha * w[i] * w[k]
        A[i, i] += diag
    _add_skew(A, 0.5 * w[0], 0.5 * w[1], 0.5 * w[2])
    t2 = t * t
    if t < _PREC3:
        beta = 1.0 / 12.0 + t2 / 720.0
        beta_dot_over_theta = 1.0 / 360.0
    else:
        tinv = 1.0 / t
        t2inv = tinv * tinv
        inv_2_2ct = 1.0 / (2.0 * (1.0 - ct))
        beta = t2inv - st * tinv * inv_2_2ct
        beta_dot_over_theta = -2.0 * t2inv * t2inv + (1.0 + st * tinv) * t2inv * inv_2_2ct
    wTp = w[0] * p[0] + w[1] * p[1] + w[2] * p[2]
    k1 = beta_dot_over_theta * wTp
    k2 = t2 * beta_dot_over_theta + 2.0 * beta
    C = np.empty((3, 3))
    for i in range(3):
        v = k1 * w[i] - k2 * p[i]
        for k in range(3):
            C[i, k] = v * w[k] + beta * w[i] * p[k]
        C[i, i] += wTp * beta
    _add_skew(C, 0.5 * p[0], 0.5 * p[1], 0.5 * p[2])
    for i in range(3):
        for k in range(3):
            J[i, k] = A[i, k]
            J[i + 3, k + 3] = A[i, k]
            J[i + 3, k] = 0.0
            J[i, k + 3] = C[i, 0] * A[0, k] + C[i, 1] * A[1, k] + C[i, 2] * A[2, k]


# ---------------------------------------------------------------------------------------------
# The damped least-squares loop
# ---------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _solve(q0, lower, upper, parent, placement, axis, joint, fplacement, Rd, pd, tol, max_iterations,
           damping, max_step, stall_window, q):
    """The IK loop of :func:`solve_ik` from ``q0`` into ``q``; returns (error, iterations, success)."""
    n = q.shape[0]
    for k in range(n):
        q[k] = min(max(q0[k], lower[k]), upper[k])
    Rw = np.empty((n, 3, 3))
    ow = np.empty((1, n, 3))
    zw = np.empty((1, n, 3))
    Rf = np.empty((3, 3))
    pf = np.empty(3)
    R = np.empty((3, 3))
    p = np.empty(3)
    Ri = np.empty((3, 3))
    pinv = np.empty(3)
    err = np.empty(6)
    Jl = np.empty((6, 6))
    Jf = np.empty((6, n))
    Jn = np.empty((6, n))
    A = np.empty((6, 6))
    L = np.empty((6, 6))
    x = np.empty(6)
    dq = np.empty(n)
    history = np.empty(max(max_iterations, 1))
    err_norm = np.inf
    for it in range(max_iterations):
        forward_kinematics(q, parent, placement, axis, Rw, ow, zw, 0)
        # the frame's pose oMf = oMi · iMf, then fMd = oMf^-1 · oMdes
        frame_pose(Rw, ow, 0, joint, fplacement, Rf, pf)
        for i in range(3):
            for k in range(3):
                R[i, k] = Rf[0, i] * Rd[0, k] + Rf[1, i] * Rd[1, k] + Rf[2, i] * Rd[2, k]
            p[i] = Rf[0, i] * (pd[0] - pf[0]) + Rf[1, i] * (pd[1] - pf[1]) + Rf[2, i] * (pd[2] - pf[2])
        _log6(R, p, err)
        err_norm = math.sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2] + err[3] * err[3]
                             + err[4] * err[4] + err[5] * err[5])
        if err_norm < tol:
            return err_norm, it, True
        history[it] = err_norm
        if it >= stall_window and err_norm > 0.99 * history[it - stall_window]:
            return err_norm, it + 1, False
        # Jn = Jlog6(fMd^-1) · J_local(frame) (= -d err / d q)
        for i in range(3):
            for k in range(3):
                Ri[i, k] = R[k, i]
        for i in range(3):
            pinv[i] = -(R[0, i] * p[0] + R[1, i] * p[1] + R[2, i] * p[2])
        _jlog6(Ri, pinv, Jl)
        # the joints that move the frame are the chain from its joint down to the base (as in the
        # optimizer's grasp_residual_jacobian); the others' columns are zero
        for k in range(n):
            for i in range(6):
                Jf[i, k] = 0.0
        k = joint
        while k >= 0:
            z0, z1, z2 = zw[0, k, 0], zw[0, k, 1], zw[0, k, 2]
            r0, r1, r2 = pf[0] - ow[0, k, 0], pf[1] - ow[0, k, 1], pf[2] - ow[0, k, 2]
            v0, v1, v2 = z1 * r2 - z2 * r1, z2 * r0 - z0 * r2, z0 * r1 - z1 * r0
            for i in range(3):
                Jf[i, k] = Rf[0, i] * v0 + Rf[1, i] * v1 + Rf[2, i] * v2
                Jf[i + 3, k] = Rf[0, i] * z0 + Rf[1, i] * z1 + Rf[2, i] * z2
            k = parent[k]
        for i in range(6):
            for k in range(n):
                s = 0.0
                for m in range(6):
                    s += Jl[i, m] * Jf[m, k]
                Jn[i, k] = s
        # A = Jn Jnᵀ + λI, solved by Cholesky (A is positive definite for λ > 0)
        for i in range(6):
            for k in range(i + 1):
                s = 0.0
                for m in range(n):
                    s += Jn[i, m] * Jn[k, m]
                A[i, k] = s
            A[i, i] += damping
        for i in range(6):
            for k in range(i + 1):
                s = A[i, k]
                for m in range(k):
                    s -= L[i, m] * L[k, m]
                L[i, k] = math.sqrt(s) if i == k else s / L[k, k]
        for i in range(6):
            s = err[i]
            for m in range(i):
                s -= L[i, m] * x[m]
            x[i] = s / L[i, i]
        for i in range(5, -1, -1):
            s = x[i]
            for m in range(i + 1, 6):
                s -= L[m, i] * x[m]
            x[i] = s / L[i, i]
        step = 0.0
        for k in range(n):
            s = 0.0
            for i in range(6):
                s += Jn[i, k] * x[i]
            dq[k] = s
            step = max(step, abs(s))
        if step > max_step:
            scale = max_step / step
            for k in range(n):
                dq[k] *= scale
        for k in range(n):
            q[k] = min(max(q[k] + dq[k], lower[k]), upper[k])
    return err_norm, max_iterations, False


cache_depends_on(globals(), _kernels)
