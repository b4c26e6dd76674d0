"""Scene SDF against python-fcl distances and finite differences; the obstacle potential."""

import fcl
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from harness.world.potential import obstacle_potential, obstacle_potential_grad
from harness.world.scene import Box, Cylinder, Scene


def make_scene():
    rng = np.random.default_rng(0)
    q1 = tuple(Rotation.from_rotvec(rng.normal(size=3)).as_quat())
    q2 = tuple(Rotation.from_rotvec([0.0, 0.0, 0.7]).as_quat())
    return Scene(
        table=Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1)),
        target=Cylinder(0.03, 0.2, (0.55, 0.05, 0.3)),
        obstacles=(Box((0.06, 0.1, 0.2), (0.6, -0.2, 0.3), q1), Cylinder(0.04, 0.25, (0.45, 0.25, 0.33), q2)),
    )


def fcl_distance(prim, point):
    geom = fcl.Box(*prim.size) if isinstance(prim, Box) else fcl.Cylinder(prim.radius, prim.height)
    obj = fcl.CollisionObject(geom, fcl.Transform(prim.rotation, np.asarray(prim.position)))
    pt = fcl.CollisionObject(fcl.Sphere(1e-9), fcl.Transform(np.asarray(point)))
    req = fcl.DistanceRequest(enable_signed_distance=True)
    return fcl.distance(obj, pt, req, fcl.DistanceResult())


def test_primitives_named():
    names = [p.name for p in make_scene().primitives]
    assert names == ["table", "target", "obstacle_0", "obstacle_1"]


def test_sdf_matches_fcl_outside():
    scene = make_scene()
    rng = np.random.default_rng(1)
    pts = rng.uniform([0.2, -0.5, 0.0], [1.3, 0.5, 0.7], size=(400, 3))
    d = scene.signed_distance(pts)
    ref = np.array([min(fcl_distance(p, x) for p in scene.primitives) for x in pts])
    outside = ref > 1e-4
    assert outside.sum() > 300
    assert np.allclose(d[outside], ref[outside], atol=1e-3)
    assert np.all(d[~outside] <= 1e-3)


@pytest.mark.parametrize("k", range(4))
def test_sdf_inside_each_primitive_is_negative_depth(k):
    prim = make_scene().primitives[k]
    single = Scene(table=prim, target=Cylinder(0.01, 0.01, (9.0, 9.0, 9.0)))
    R = prim.rotation
    half = 0.5 * np.array(prim.size) if isinstance(prim, Box) else np.array([prim.radius, prim.radius, prim.height / 2])
    local = np.random.default_rng(k).uniform(-0.9, 0.9, size=(200, 3)) * half
    if isinstance(prim, Cylinder):
        local = local[np.hypot(local[:, 0], local[:, 1]) < 0.9 * prim.radius]
        depth = np.minimum(prim.radius - np.hypot(local[:, 0], local[:, 1]), half[2] - np.abs(local[:, 2]))
    else:
        depth = (half - np.abs(local)).min(axis=1)
    pts = local @ R.T + np.asarray(prim.position)
    assert np.allclose(single.signed_distance(pts), -depth, atol=1e-12)


def test_sdf_gradient_finite_differences():
    scene = make_scene()
    rng = np.random.default_rng(2)
    pts = rng.uniform([0.2, -0.5, 0.0], [1.3, 0.5, 0.7], size=(300, 3))
    _, g = scene.signed_distance_and_gradient(pts)
    h = 1e-6
    gn = np.stack([(scene.signed_distance(pts + h * e) - scene.signed_distance(pts - h * e)) / (2 * h)
                   for e in np.eye(3)], axis=1)
    # away from the SDF's kinks (medial axes, ties between primitives) the two agree
    ok = np.abs(np.linalg.norm(gn, axis=1) - 1.0) < 1e-4
    assert ok.mean() > 0.9
    assert np.allclose(g[ok], gn[ok], atol=1e-5)
    assert np.allclose(np.linalg.norm(g, axis=1), 1.0)


def test_include_target():
    scene = make_scene()
    centre = np.array([[0.55, 0.05, 0.3]])
    assert scene.signed_distance(centre)[0] == pytest.approx(-0.03)
    assert scene.signed_distance(centre, include_target=False)[0] > 0.0
    a = scene.arrays(include_target=False)
    assert a.cyl_radius.shape == (1,) and a.box_half.shape == (2, 3)
    assert scene.arrays().cyl_radius.shape == (2,)


def test_potential_continuous_and_differentiable():
    eps = 0.05
    for d0 in (0.0, eps):
        lo, hi = d0 - 1e-9, d0 + 1e-9
        assert obstacle_potential(lo, eps) == pytest.approx(obstacle_potential(hi, eps), abs=1e-8)
        assert obstacle_potential_grad(lo, eps) == pytest.approx(obstacle_potential_grad(hi, eps), abs=1e-6)
    assert obstacle_potential(0.0, eps) == pytest.approx(eps / 2)
    assert obstacle_potential(1.0, eps) == 0.0
    d = np.linspace(-0.1, 0.1, 401)
    h = 1e-7
    num = (obstacle_potential(d + h, eps) - obstacle_potential(d - h, eps)) / (2 * h)
    assert np.allclose(num, obstacle_potential_grad(d, eps), atol=1e-5)
    with pytest.raises(ValueError):
        obstacle_potential(0.0, 0.0)
