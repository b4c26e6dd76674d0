"""The arc-length weighted obstacle functional on waypoints, and its exact gradient (docs/design.md §5).

Zucker et al. (IJRR 2013, eq. 14) integrate the workspace cost c of every body point b along the
path it sweeps, f_obs = Σ_b ∫ c(x_b) ‖ẋ_b‖ dt, so that moving fast through an obstacle does not
make it cheaper. On waypoints x_b[0..T-1] we use the trapezoid-consistent discretisation

    f_obs = Σ_t Σ_b c_t w_t,     w_t = ½ ‖x[b(t)] - x[a(t)]‖,   a(t) = max(t-1, 0), b(t) = min(t+1, T-1),

w_t being ‖ẋ_b‖ dt at waypoint t with central differences (one-sided at the ends), and differentiate
it exactly. With u_t = (x[b(t)] - x[a(t)]) / (2 w_t) the unit tangent, the chain rule gives the
workspace force on x_t

    F_t = w_t ∇c_t + ½ Σ_{s: b(s)=t} c_s u_s - ½ Σ_{s: a(s)=t} c_s u_s,

which at an interior waypoint is F_t = w_t ∇c_t - ½(c_{t+1} - c_{t-1}) ū_t - c̄_t w_t κ_t with
ū, c̄ the neighbours' means and κ_t = (u_{t+1} - u_{t-1}) / (2 w_t) the discrete curvature: as
dt -> 0 this is the functional gradient ‖ẋ‖ [(I - x̂'x̂'ᵀ) ∇c - c κ] of docs/design.md §5 times dt. Being
the exact gradient of what is minimised, it passes a finite-difference check and makes the cost
decrease for small enough steps. The waypoint gradient is Σ_b J_bᵀ F_b.

This module is the plain version used by the reference implementation and the 2-D toy; the numba
kernel computes the same quantity in the κ form.
"""

from __future__ import annotations

import numpy as np

# below this length (metres) a body point counts as not moving: no tangent, no weight
TANGENT_EPS = 1e-12


def segment_weights(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """w (T, S) and unit tangents u (T, S, D) of body-point paths X (T, S, D)."""
    T = X.shape[0]
    idx = np.arange(T)
    chord = X[np.minimum(idx + 1, T - 1)] - X[np.maximum(idx - 1, 0)]
    length = np.linalg.norm(chord, axis=-1)
    w = 0.5 * length
    u = np.where((length > TANGENT_EPS)[..., None], chord / np.maximum(length, TANGENT_EPS)[..., None], 0.0)
    return w, u


def arc_length_cost_and_forces(c: np.ndarray, grad_c: np.ndarray, X: np.ndarray) -> tuple[float, np.ndarray]:
    """f_obs and the workspace forces ∂f_obs/∂X (T, S, D) (see the module docstring).

    Parameters
    ----------
    c : (T, S) array
        Obstacle potential of every body point at every waypoint.
    grad_c : (T, S, D) array
        Its workspace gradient ∇c = c'(d) ∇sdf.
    X : (T, S, D) array
        Body-point positions.
    """
    T = X.shape[0]
    w, u = segment_weights(X)
    f = float(np.sum(c * w))
    F = w[..., None] * grad_c
    half = 0.5 * c[..., None] * u
    for s in range(T):
        F[min(s + 1, T - 1)] += half[s]
        F[max(s - 1, 0)] -= half[s]
    return f, F
