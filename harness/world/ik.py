"""Inverse kinematics of a frame pose by damped least squares (Levenberg-Marquardt) on pinocchio.

The error is the 6-D twist ``log6(oMf^-1 · oMdes)`` of the current frame pose against the
target, the step ``dq = -J^T (J J^T + λ I)^-1 e`` with ``J = d e / d q = -Jlog6 · J_local`` (the pinocchio
"inverse geometry" recipe, Carpentier et al.), and joint limits are enforced by projection.
An attempt that stops improving gives up early, so unreachable targets cost little.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

LOCAL = pin.ReferenceFrame.LOCAL
# bound once: the loop below runs ~20 times per solve and ~1,000 solves per goal set stage's
# situation batch, where each global and attribute lookup is a measurable part of an iteration
_joint_jacobians, _frame_placement, _frame_jacobian = pin.computeJointJacobians, pin.updateFramePlacement, pin.getFrameJacobian
_log6, _jlog6 = pin.log6, pin.Jlog6
# np.dot rather than the matmul gufunc for the three small products: the same BLAS calls (gemm, syrk
# for X Xᵀ, gemv; bit-identical on every iteration of the fig9_main goal sets and on 10^5 random
# inputs) without the ufunc machinery's setup, which costs more than the 6x7 products themselves
_dot, _add, _absolute, _maximum, _minimum = np.dot, np.add, np.absolute, np.maximum, np.minimum
_largest = np.maximum.reduce
try:  # np.clip's ufunc without its Python wrapper: min(max(x, lo), hi) elementwise, NaN kept, the
    # same values as np.minimum(np.maximum(x, lo), hi) in one call instead of two
    from numpy._core.umath import clip as _clip
except ImportError:  # a numpy that moved it: the public function (the same ufunc underneath)
    _clip = np.clip

try:  # np.linalg.solve's own gufunc (the same LAPACK gesv, the same values) without the wrapper's
    # per-call type checks and error-state switch, which cost more than the 6x6 solve itself;
    # A = J Jᵀ + λI is positive definite (λ > 0), so the wrapper's singular-matrix error cannot arise
    from numpy.linalg._umath_linalg import solve1 as _solve
except ImportError:  # a numpy that moved it: the public wrapper
    _solve = np.linalg.solve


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
    model, data = robot.model, robot.data
    fid = robot._grasp_fid if frame is None else model.getFrameId(frame)
    oMdes = pin.SE3(np.asarray(R_target, dtype=float), np.asarray(p_target, dtype=float))
    lower, upper = robot.lower, robot.upper
    # np.minimum(np.maximum(.)) is np.clip without its wrapper's overhead (same values); a fresh
    # array, updated in place below and returned
    q = _minimum(_maximum(np.asarray(q0, dtype=float), lower), upper)
    history: list[float] = []
    damped = damping * np.eye(6)
    # the iteration's arrays, written in place (out=): the same ufuncs and BLAS calls as the
    # allocating expressions, without an allocation each
    Jn, A, dq, size = np.empty((6, q.shape[0])), np.empty((6, 6)), np.empty(q.shape[0]), np.empty(q.shape[0])
    JnT = Jn.T
    err_norm = math.inf
    for it in range(max_iterations):
        _joint_jacobians(model, data, q)            # also does the forward kinematics
        fMd = _frame_placement(model, data, fid).actInv(oMdes)
        err = _log6(fMd).vector
        err_norm = math.sqrt(err.dot(err))          # np.linalg.norm's own formula (the same dot)
        if err_norm < tol:
            return IKResult(q, err_norm, it, True)
        history.append(err_norm)
        if it >= stall_window and err_norm > 0.99 * history[-stall_window - 1]:
            break
        # Jn = -d err / d q (the sign convention of pinocchio's inverse-geometry example);
        # dq = -J^T (J J^T + λI)^-1 e with J = -Jn, every product the same as with J itself
        _dot(_jlog6(fMd.inverse()), _frame_jacobian(model, data, fid, LOCAL), out=Jn)
        _dot(Jn, JnT, out=A)                        # numpy's syrk path for X Xᵀ, as Jn @ Jn.T
        A += damped                                 # + λI
        _dot(JnT, _solve(A, err), out=dq)
        # np.abs(dq).max() without ndarray.max's Python wrapper (the same reduction)
        step = _largest(_absolute(dq, out=size))
        if step > max_step:
            dq *= max_step / step
        _clip(_add(q, dq, out=q), lower, upper, out=q)
    return IKResult(q, err_norm, len(history), False)
