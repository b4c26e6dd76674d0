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
    fid = robot._grasp_fid if frame is None else robot.model.getFrameId(frame)
    oMdes = pin.SE3(np.asarray(R_target, dtype=float), np.asarray(p_target, dtype=float))
    lower, upper = robot.lower, robot.upper
    # np.minimum(np.maximum(.)) is np.clip without its wrapper's overhead (same values)
    q = np.minimum(np.maximum(np.asarray(q0, dtype=float), lower), upper)
    history: list[float] = []
    damped = damping * np.eye(6)
    err_norm = np.inf
    for it in range(max_iterations):
        pin.computeJointJacobians(model, data, q)   # also does the forward kinematics
        fMd = pin.updateFramePlacement(model, data, fid).actInv(oMdes)
        err = pin.log6(fMd).vector
        err_norm = math.sqrt(err @ err)             # np.linalg.norm's own formula
        if err_norm < tol:
            return IKResult(q, err_norm, it, True)
        history.append(err_norm)
        if len(history) > stall_window and err_norm > 0.99 * history[-stall_window - 1]:
            break
        # Jn = -d err / d q (the sign convention of pinocchio's inverse-geometry example);
        # dq = -J^T (J J^T + λI)^-1 e with J = -Jn, every product the same as with J itself
        Jn = pin.Jlog6(fMd.inverse()) @ pin.getFrameJacobian(model, data, fid, LOCAL)
        A = Jn @ Jn.T
        A += damped                                 # + λI
        dq = Jn.T @ _solve(A, err)
        step = np.abs(dq).max()
        if step > max_step:
            dq *= max_step / step
        q = np.minimum(np.maximum(q + dq, lower), upper)
    return IKResult(q, err_norm, len(history), False)
