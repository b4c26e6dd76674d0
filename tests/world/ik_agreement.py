"""What "the same goal sets" means since the IK loop is compiled (:mod:`harness.world.ik`): the
pinocchio reference (tests/world/goalset_reference.py) and the kernel compute the same formulas in
a different order of floating-point operations, so they agree on every decision (success, the
iteration it stops at, the kept yaws and the reasons for the dropped ones) and on the
configurations to ``Q_TOL``; not bit for bit. A 7-joint arm reaching a 6-D pose has a line of
solutions, and IK does not pull a rounding difference back along it: fig9_main's goal
configurations differ from pinocchio's by at most ~2e-12 rad."""

from __future__ import annotations

import numpy as np

Q_TOL = 1e-9


def same_bits(a, b) -> bool:
    """Bitwise equality of two float arrays (signed zeros and NaN payloads included)."""
    a, b = np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def close(a, b, tol: float = Q_TOL) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= tol))


def solve_problems(res, ref) -> list[str]:
    """How one IK solve differs from the reference's (empty: they agree)."""
    problems = []
    if (res.success, res.iterations) != (ref.success, ref.iterations):
        problems.append(f"verdict/iterations {(res.success, res.iterations)} != {(ref.success, ref.iterations)}")
    if not close(res.q, ref.q):
        problems.append(f"q differs by {np.abs(np.asarray(res.q) - ref.q).max():.3g}")
    if not abs(res.error - ref.error) <= 1e-12 + 1e-9 * abs(ref.error):
        problems.append(f"error {res.error!r} != {ref.error!r}")
    return problems


def goal_set_problems(a, b) -> list[str]:
    """How goal set ``a`` differs from ``b`` (empty: the same goal sets)."""
    problems = []
    if a.dropped != b.dropped:
        problems.append(f"dropped {a.dropped} != {b.dropped}")
    if [g.yaw_index for g in a.goals] != [g.yaw_index for g in b.goals]:
        problems.append("kept yaws differ")
    elif not all(close(g.q, h.q) for g, h in zip(a.goals, b.goals)):
        problems.append("configurations differ")
    if not np.array_equal(a.free, b.free):
        problems.append("free differs")
    return problems
