"""Compiled building blocks shared by every numba kernel: primitive SDFs and chain kinematics.

The optimizer's obstacle kernel (:mod:`harness_plugins.optimizers.chomp_kernel`) and the minimal
features' distance kernel (:mod:`harness_plugins.features.sphere_distances`) both need, at every
body sphere of every waypoint, where the sphere is and how far it is from the scene. The formulas
live here once; :mod:`harness.world.scene` (vectorised numpy) and :mod:`harness.world.robot`
(pinocchio) stay the readable references the tests hold these functions to
(``tests/world/test_kernels.py``).

- :func:`box_sdf`, :func:`cylinder_sdf` -- the exact signed distance of one box / capped cylinder
  of a :class:`harness.world.scene.SceneArrays` and its world gradient (:func:`box_distance`: the
  distance alone), the same formulas and the same tie-breaking as
  :func:`harness.world.scene.box_sdf` / :func:`~harness.world.scene.cylinder_sdf` (inside a box
  the gradient is the normal of the deepest face, the first one on ties);
- :func:`forward_kinematics` -- world rotation, origin and axis of every joint of the serial
  revolute chain (:class:`harness.world.robot.KinematicChain`):
  T_k = T_parent(k) · placement[k] · Rot(axis[k], q_k);
- :func:`sphere_center` -- a body sphere's world centre from its joint's pose;
- :func:`frame_pose` -- the world pose of a frame fixed to a joint (the grasp frame: the optimizer's
  goal-set residual and the IK);
- :func:`sincos` -- a joint angle's sine and cosine in one libm call (the values of ``np.sin``
  and ``np.cos``), for the kinematics loops LLVM vectorises.

:func:`box_sdf` and :func:`forward_kinematics` are ``inline="always"``: numba pastes them into
the caller (LLVM, left to itself, calls both instead: measured 3 % slower iterations for the
kinematics). The others are ordinary compiled functions, which LLVM inlines into every caller all
the same (no call is left in the callers' machine code; same speed, same results): numba's own
inlining re-types and re-lowers the body at every call site, and the cylinder's four sites in the
obstacle kernel cost about 2.8 s of its compile (issue 19 item 4). :func:`box_distance` is the box's
distance alone for the sites that need no gradient (LLVM drops the gradient's arithmetic there).
Passing scalars instead of array views keeps the innermost loops free of allocations.
``cache=True`` as everywhere.
``error_model="numpy"``: a zero division gives inf/NaN instead of raising (the callers check for
non-finite results).

numba keys a cached function on its own source file alone, yet the machine code it caches
includes these functions: :func:`cache_depends_on` adds this module's file (and any other a caller
names) to what the callers' caches are checked against, so that an edit here, or a pull that
changes this file, recompiles them instead of loading code built from the old helpers.
"""

from __future__ import annotations

import os
import sys
import warnings

import numpy as np
from numba import njit
from numba.extending import intrinsic


def read_only(a, dtype=np.float64) -> np.ndarray:
    """``a`` as the arrays every kernel here receives: a C-contiguous, read-only copy of ``dtype``.

    One array type for every caller (the obstacle kernel, the collision check, the features), so
    each function compiles once (``tests/world/test_kernel_types.py``), and safe to share between
    checkers and runs, since nobody can write it.
    """
    out = np.array(a, dtype=dtype, order="C")
    out.setflags(write=False)
    return out


def _file_hash(path: str) -> str:
    import hashlib

    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def cache_depends_on(namespace: dict, *modules) -> None:
    """Make every ``cache=True`` dispatcher defined in ``namespace`` (a module's ``globals()``)
    recompile when the source file of any of ``modules`` changes, not only when its own does.

    Call it at the end of a module whose compiled functions call compiled code of other modules
    (inlined or linked, the callee's machine code is part of the caller's cache entry), naming
    those modules and the modules they in turn call into. numba checks a cache index against the
    stamp of the function's file (a hash of its source) that it took when the dispatcher was
    created; the stamp becomes that plus a hash of each dependency's source, so a changed
    dependency makes the index stale exactly as an edit of the caller's own file does
    (tests/world/test_kernel_cache.py).
    Without numba's cache internals (another numba version) the dispatchers are not cached at all
    rather than risk stale code.
    """
    from numba.core.caching import NullCache
    from numba.core.registry import CPUDispatcher

    stamps = tuple((os.path.basename(m.__file__), _file_hash(m.__file__)) for m in modules)
    name = namespace["__name__"]
    for obj in list(namespace.values()):
        if not isinstance(obj, CPUDispatcher) or obj.py_func.__module__ != name:
            continue
        cache_file = getattr(getattr(obj, "_cache", None), "_cache_file", None)
        if cache_file is None:  # cache=False, or numba's cache is laid out differently
            if getattr(obj, "_cache", None) is not None and not isinstance(obj._cache, NullCache):
                warnings.warn(f"{obj.__name__}: numba's cache has no index stamp here; not caching it",
                              RuntimeWarning, stacklevel=2)
                obj._cache = NullCache()
            continue
        own = getattr(obj, "_own_source_stamp", cache_file._source_stamp)  # a second call replaces, not nests
        obj._own_source_stamp = own
        cache_file._source_stamp = (own, stamps)


# the C library's sincos(x, &s, &c): glibc's computes both with the very code paths of its sin and
# cos (the same bits, tested in tests/world/test_kernels.py); elsewhere the two calls stand
HAVE_SINCOS = sys.platform.startswith("linux")


@intrinsic
def _libm_sincos(typingctx, x):
    """(sin x, cos x) by one call of the C library's ``sincos``."""
    from llvmlite import ir
    from numba.core import cgutils, types

    if x is not types.float64:
        return None
    sig = types.UniTuple(types.float64, 2)(types.float64)

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.VoidType(), [double, double.as_pointer(), double.as_pointer()]),
            "sincos")
        s, c = cgutils.alloca_once(builder, double), cgutils.alloca_once(builder, double)
        builder.call(fn, [args[0], s, c])
        return context.make_tuple(builder, signature.return_type, [builder.load(s), builder.load(c)])

    return sig, codegen


@njit(cache=True, inline="always", error_model="numpy")
def sincos(x):
    """``(np.sin(x), np.cos(x))`` of a float, the same values, in one libm call where there is one.

    LLVM fuses a sine and a cosine of one argument into ``sincos`` only in scalar code: in a loop
    it vectorises (the kinematics over all waypoints, :func:`~harness_plugins.optimizers.
    chomp_kernel.chain_poses`) each lane calls ``sin`` and ``cos`` apart, ~40 % more time in the
    trigonometry, which is a tenth of an obstacle-kernel call. An explicit call keeps it fused.
    """
    if HAVE_SINCOS:
        return _libm_sincos(x)
    return np.sin(x), np.cos(x)


@njit(cache=True, inline="always", error_model="numpy")
def _to_local(R, c, b, p0, p1, p2):
    """(p - c[b]) in the frame of primitive ``b``: R[b]ᵀ (p - c[b])."""
    x = p0 - c[b, 0]
    y = p1 - c[b, 1]
    z = p2 - c[b, 2]
    return (R[b, 0, 0] * x + R[b, 1, 0] * y + R[b, 2, 0] * z,
            R[b, 0, 1] * x + R[b, 1, 1] * y + R[b, 2, 1] * z,
            R[b, 0, 2] * x + R[b, 1, 2] * y + R[b, 2, 2] * z)


@njit(cache=True, inline="always", error_model="numpy")
def box_sdf(R, c, half, b, p0, p1, p2):
    """Exact SDF of box ``b`` at (p0, p1, p2) and its world gradient: (d, g0, g1, g2).

    Parameters
    ----------
    R, c, half : ndarray
        World-from-local rotations (nb,3,3), centres (nb,3) and half-extents (nb,3) of all boxes
        (``SceneArrays.box_rotation/box_position/box_half``); indexing them instead of slicing
        avoids creating array views in the innermost loop.
    b : int
        Which box.
    p0, p1, p2 : float
        The world point.
    """
    l0, l1, l2 = _to_local(R, c, b, p0, p1, p2)
    s0 = 1.0 if l0 >= 0.0 else -1.0
    s1 = 1.0 if l1 >= 0.0 else -1.0
    s2 = 1.0 if l2 >= 0.0 else -1.0
    q0 = abs(l0) - half[b, 0]
    q1 = abs(l1) - half[b, 1]
    q2 = abs(l2) - half[b, 2]
    o0 = max(q0, 0.0)
    o1 = max(q1, 0.0)
    o2 = max(q2, 0.0)
    dout = np.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    if dout > 0.0:
        g0 = s0 * o0 / dout
        g1 = s1 * o1 / dout
        g2 = s2 * o2 / dout
        d = dout
    else:
        # inside: the depth below the deepest face, the first one on ties (np.argmax in scene.py)
        g0 = g1 = g2 = 0.0
        if q0 >= q1 and q0 >= q2:
            g0 = s0
            d = q0
        elif q1 >= q2:
            g1 = s1
            d = q1
        else:
            g2 = s2
            d = q2
    return (d,
            R[b, 0, 0] * g0 + R[b, 0, 1] * g1 + R[b, 0, 2] * g2,
            R[b, 1, 0] * g0 + R[b, 1, 1] * g1 + R[b, 1, 2] * g2,
            R[b, 2, 0] * g0 + R[b, 2, 1] * g1 + R[b, 2, 2] * g2)


@njit(cache=True, error_model="numpy")
def box_distance(R, c, half, b, p0, p1, p2):
    """The distance of :func:`box_sdf` alone, from the same arithmetic (numba pastes box_sdf in
    here once; LLVM drops the unused gradient and inlines this small function at the callers'
    distance-only sites, so those sites are not compiled again each)."""
    return box_sdf(R, c, half, b, p0, p1, p2)[0]


@njit(cache=True, error_model="numpy")
def cylinder_sdf(R, c, radius, half_height, b, p0, p1, p2):
    """Exact SDF of capped cylinder ``b`` (axis = local z) at (p0, p1, p2) and its world gradient.

    ``R, c`` (nc,3,3), (nc,3), ``radius, half_height`` (nc,) as in ``SceneArrays``. On the axis the
    radial direction is undefined; local +x is used (any horizontal unit vector is a subgradient).
    Returns (d, g0, g1, g2).
    """
    l0, l1, l2 = _to_local(R, c, b, p0, p1, p2)
    rho = np.sqrt(l0 * l0 + l1 * l1)
    if rho > 1e-12:
        u0 = l0 / rho
        u1 = l1 / rho
    else:
        u0 = 1.0
        u1 = 0.0
    sz = 1.0 if l2 >= 0.0 else -1.0
    q0 = rho - radius[b]
    q1 = abs(l2) - half_height[b]
    o0 = max(q0, 0.0)
    o1 = max(q1, 0.0)
    dout = np.sqrt(o0 * o0 + o1 * o1)
    if dout > 0.0:
        gr = o0 / dout
        gz = o1 / dout * sz
        d = dout
    elif q0 >= q1:
        gr = 1.0
        gz = 0.0
        d = q0
    else:
        gr = 0.0
        gz = sz
        d = q1
    g0 = gr * u0
    g1 = gr * u1
    return (d,
            R[b, 0, 0] * g0 + R[b, 0, 1] * g1 + R[b, 0, 2] * gz,
            R[b, 1, 0] * g0 + R[b, 1, 1] * g1 + R[b, 1, 2] * gz,
            R[b, 2, 0] * g0 + R[b, 2, 1] * g1 + R[b, 2, 2] * gz)


@njit(cache=True, inline="always", error_model="numpy")
def forward_kinematics(q, parent, placement, axis, Rw, ow, zw, t):
    """World rotation ``Rw`` (n,3,3), origin ``ow[t]`` (n,3) and axis ``zw[t]`` (n,3) of every joint at q.

    ``parent`` (n,) int (-1 = the base; parents precede children), ``placement`` (n,3,4) the joint
    placement in its parent's frame, ``axis`` (n,3) the unit joint axis in the joint frame, as in
    :class:`harness.world.robot.KinematicChain`. ``ow``/``zw`` carry a waypoint index ``t`` so that
    callers can keep the origins and axes of a whole trajectory; ``Rw`` is overwritten.
    """
    n = q.shape[0]
    for k in range(n):
        j = parent[k]
        # M = R_parent @ placement rotation (kept in Rw[k] until the joint rotation is applied),
        # o = R_parent @ placement translation + o_parent
        for i in range(3):
            if j < 0:
                for m in range(3):
                    Rw[k, i, m] = placement[k, i, m]
                ow[t, k, i] = placement[k, i, 3]
            else:
                for m in range(3):
                    Rw[k, i, m] = (Rw[j, i, 0] * placement[k, 0, m] + Rw[j, i, 1] * placement[k, 1, m]
                                   + Rw[j, i, 2] * placement[k, 2, m])
                ow[t, k, i] = (Rw[j, i, 0] * placement[k, 0, 3] + Rw[j, i, 1] * placement[k, 1, 3]
                               + Rw[j, i, 2] * placement[k, 2, 3] + ow[t, j, i])
        a0, a1, a2 = axis[k, 0], axis[k, 1], axis[k, 2]
        ct = np.cos(q[k])
        st = np.sin(q[k])
        if a0 == 0.0 and a1 == 0.0:
            # the usual case (URDF revolute joints about their z axis): R = M Rz(±q), z = ±M e_z
            st = st * a2
            for i in range(3):
                m0, m1 = Rw[k, i, 0], Rw[k, i, 1]
                Rw[k, i, 0] = m0 * ct + m1 * st
                Rw[k, i, 1] = m1 * ct - m0 * st
                zw[t, k, i] = Rw[k, i, 2] * a2
            continue
        vt = 1.0 - ct
        # Rodrigues: rotation by q about the joint axis, in the joint frame
        r00 = ct + a0 * a0 * vt
        r01 = a0 * a1 * vt - a2 * st
        r02 = a0 * a2 * vt + a1 * st
        r10 = a1 * a0 * vt + a2 * st
        r11 = ct + a1 * a1 * vt
        r12 = a1 * a2 * vt - a0 * st
        r20 = a2 * a0 * vt - a1 * st
        r21 = a2 * a1 * vt + a0 * st
        r22 = ct + a2 * a2 * vt
        for i in range(3):
            m0, m1, m2 = Rw[k, i, 0], Rw[k, i, 1], Rw[k, i, 2]
            Rw[k, i, 0] = m0 * r00 + m1 * r10 + m2 * r20
            Rw[k, i, 1] = m0 * r01 + m1 * r11 + m2 * r21
            Rw[k, i, 2] = m0 * r02 + m1 * r12 + m2 * r22
            zw[t, k, i] = m0 * a0 + m1 * a1 + m2 * a2


@njit(cache=True, inline="always", error_model="numpy")
def sphere_center(Rw, ow, t, j, offset, s):
    """World centre (x, y, z) of body sphere ``s`` with offset ``offset[s]`` in the frame of joint ``j``.

    ``Rw``/``ow`` as written by :func:`forward_kinematics`; ``j < 0`` (fixed to the base) gives the
    offset itself, the base frame being the world frame.
    """
    if j < 0:
        return offset[s, 0], offset[s, 1], offset[s, 2]
    return (Rw[j, 0, 0] * offset[s, 0] + Rw[j, 0, 1] * offset[s, 1] + Rw[j, 0, 2] * offset[s, 2] + ow[t, j, 0],
            Rw[j, 1, 0] * offset[s, 0] + Rw[j, 1, 1] * offset[s, 1] + Rw[j, 1, 2] * offset[s, 2] + ow[t, j, 1],
            Rw[j, 2, 0] * offset[s, 0] + Rw[j, 2, 1] * offset[s, 1] + Rw[j, 2, 2] * offset[s, 2] + ow[t, j, 2])


@njit(cache=True, inline="always", error_model="numpy")
def frame_pose(Rw, ow, t, j, placement, R, p):
    """World rotation into ``R`` (3,3) and origin into ``p`` (3,) of a frame fixed to joint ``j``
    (``j >= 0``) at ``placement`` (4,4) in that joint's frame: R = Rw[j] · placement[:3, :3],
    p = Rw[j] · placement[:3, 3] + ow[t, j] (``Rw``/``ow`` as written by :func:`forward_kinematics`)."""
    for i in range(3):
        for k in range(3):
            R[i, k] = Rw[j, i, 0] * placement[0, k] + Rw[j, i, 1] * placement[1, k] + Rw[j, i, 2] * placement[2, k]
        p[i] = (Rw[j, i, 0] * placement[0, 3] + Rw[j, i, 1] * placement[1, 3]
                + Rw[j, i, 2] * placement[2, 3] + ow[t, j, i])
