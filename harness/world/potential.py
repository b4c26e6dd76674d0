"""CHOMP's obstacle potential c(d) of a body sphere (Zucker et al., IJRR 2013, eq. 21; docs/design.md §5).

``d = sdf(centre) - radius`` is the sphere's signed clearance and ``eps`` the distance from which
obstacles start to cost::

    c(d) = -d + eps/2           d < 0
         = (d - eps)^2 / (2 eps)  0 <= d <= eps
         = 0                    d > eps

c is continuous with a continuous first derivative (-1 at d = 0, 0 at d = eps).
"""

from __future__ import annotations

import numpy as np


def obstacle_potential(d, eps: float) -> np.ndarray:
    """c(d) for an array of clearances ``d`` (see the module docstring)."""
    if eps <= 0:
        raise ValueError(f"the clearance eps must be positive, got {eps}")
    d = np.asarray(d, dtype=float)
    return np.where(d < 0.0, -d + 0.5 * eps, np.where(d <= eps, (d - eps) ** 2 / (2.0 * eps), 0.0))


def obstacle_potential_grad(d, eps: float) -> np.ndarray:
    """dc/dd for an array of clearances ``d``."""
    if eps <= 0:
        raise ValueError(f"the clearance eps must be positive, got {eps}")
    d = np.asarray(d, dtype=float)
    return np.where(d < 0.0, -1.0, np.where(d <= eps, (d - eps) / eps, 0.0))
