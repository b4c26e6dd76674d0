"""Pictures of the robot, the goals and the scene (the paper's Figs. 4 and 7), offscreen.

pybullet's TinyRenderer (``p.ER_TINY_RENDERER``) rasterises on the CPU in a ``p.DIRECT`` client,
so the pictures need neither a display nor a GPU and are identical on every machine. Each picture
is one private physics client: the table, the bottle and the clutter become pybullet bodies built
from the :class:`harness.world.scene.Box` / ``Cylinder`` primitives, and the robot's URDF is loaded
once per configuration to show (start, chosen goal, best goal, or every goal), tinted through
``changeVisualShape``. TinyRenderer has no alpha blending, so the ghosted waypoints of a
trajectory are composited here: the scene is rendered with and without the ghost robots and the
ghost pixels are blended over the ghost-free image (a ghost hidden behind a solid body stays
hidden; a solid body behind a ghost shows through it). Robots drawn over one another are set
0.1 mm apart along the viewing direction (:data:`LAYER_SHIFT`) so that coincident links do not
z-fight: the later configuration covers the earlier one.

This module only draws: :func:`build_bodies` puts a situation and robot configurations into a
pybullet client, :func:`render_scene` returns the arrays (RGB and pybullet's segmentation mask) of
one picture. What a picture shows is decided by :mod:`harness.report.pictures` (which also makes
the report's pictures, ``report_images``), and ``harness render`` is
:mod:`harness.report.render_cli`; both import this module, never the other way round.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Rgba = tuple[float, float, float, float]

MIN_WIDTH, MIN_HEIGHT = 640, 480

# Colours (RGBA in [0, 1]). Goals use a green -> yellow -> red ramp of their final cost, so the
# chosen goal and the trajectory's ghosts are blue to stand apart from it.
TABLE_RGBA: Rgba = (0.62, 0.47, 0.33, 1.0)
TARGET_RGBA: Rgba = (0.98, 0.55, 0.05, 1.0)
OBSTACLE_RGBA: Rgba = (0.40, 0.42, 0.47, 1.0)
FLOOR_RGBA: Rgba = (0.90, 0.90, 0.88, 1.0)
BEST_RGBA: Rgba = (0.10, 0.75, 0.20, 1.0)
WORST_RGBA: Rgba = (0.90, 0.12, 0.10, 1.0)
CHOSEN_RGBA: Rgba = (0.15, 0.45, 1.00, 1.0)
UNCOLOURED_RGBA: Rgba = (0.62, 0.62, 0.62, 1.0)
NATURAL_RGBA: Rgba = (0.96, 0.96, 0.96, 1.0)  # legend swatch of an untinted robot (its own colours)
GHOST_RGBA: Rgba = (0.45, 0.70, 1.00, 0.40)  # alpha = opacity of the composited ghosts

TINT_STRENGTH = 0.65  # share of the tint in a tinted link's colour; the rest keeps the link's shading
N_GHOSTS = 4
LAYER_SHIFT = 1e-4  # m, depth step between overlaid robots, against z-fighting (see build_bodies)


@dataclass(frozen=True)
class Camera:
    """A pinhole camera for ``p.computeViewMatrix`` / ``p.computeProjectionMatrixFOV``.

    ``eye`` and ``target`` are in the world frame (the robot's base frame, metres), ``up`` is the
    world direction that appears upward, ``fov_deg`` the vertical field of view in degrees and
    ``near``/``far`` the clipping distances in metres.
    """

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_deg: float = 45.0
    near: float = 0.05
    far: float = 10.0

    def view_matrix(self) -> list[float]:
        import pybullet as p

        return list(p.computeViewMatrix(self.eye, self.target, self.up))

    def projection_matrix(self, width: int, height: int) -> list[float]:
        import pybullet as p

        return list(p.computeProjectionMatrixFOV(self.fov_deg, width / height, self.near, self.far))


DEFAULT_CAMERA = Camera(eye=(1.37, -2.07, 1.68), target=(0.45, 0.0, 0.32), fov_deg=40.0)
"""The fixed camera of every picture: beyond the table's front-right corner, 2.65 m from the point
(0.45, 0, 0.32) it looks at (the bottle's sampling area), 31 degrees above it and 66 degrees to the
robot's right of its forward (+x) axis, with a 40 degree vertical field of view. At 4:3 it frames
the suite's default table (0.8 x 1.2 x 0.2 m centred at (0.75, 0, 0.1)) whole, with a margin, and
the arm's reach above it up to 1.15 m."""


@dataclass(frozen=True)
class BodyIds:
    """pybullet body ids of one picture (its segmentation mask holds these, -1 = background).

    A fresh client numbers bodies 0, 1, 2, ... in creation order, which is: the scene primitives
    in ``Scene.primitives`` order (table, target, obstacle_0, ...), the floor, one robot per
    configuration in the order given, then the ghosts.
    """

    primitives: dict[str, int]
    floor: int
    robots: tuple[int, ...]
    ghosts: tuple[int, ...]


def body_ids(situation, n_configurations: int, n_ghosts: int = 0) -> BodyIds:
    """The :class:`BodyIds` :func:`render_scene` assigns, without rendering anything."""
    names = [prim.name for prim in _primitives(situation)]
    k = len(names)
    return BodyIds(
        primitives={name: i for i, name in enumerate(names)},
        floor=k,
        robots=tuple(range(k + 1, k + 1 + n_configurations)),
        ghosts=tuple(range(k + 1 + n_configurations, k + 1 + n_configurations + n_ghosts)),
    )


def ghost_waypoints(trajectory: np.ndarray | None, n: int = N_GHOSTS) -> np.ndarray:
    """``n`` evenly spaced waypoints of a (T, dof) trajectory after its start, the last one included.

    The start is drawn solid already; the last waypoint shows where the optimizer ended, which for
    Goal Set CHOMP need not be the goal it started towards.
    """
    if trajectory is None:
        return np.zeros((0, 0))
    traj = np.asarray(trajectory, dtype=float)
    if traj.ndim != 2 or len(traj) < 2 or n <= 0:
        return traj[:0]
    picks = np.unique(np.round(np.linspace(0, len(traj) - 1, n + 1)[1:]).astype(int))
    return traj[picks]


def cost_colours(costs: Sequence[float]) -> list[Rgba]:
    """Green (lowest cost) through yellow to red (highest); grey where the cost is not finite."""
    c = np.asarray(costs, dtype=float)
    ok = np.isfinite(c)
    out: list[Rgba] = []
    if not ok.any():
        return [UNCOLOURED_RGBA] * len(c)
    lo, hi = float(c[ok].min()), float(c[ok].max())
    yellow = np.array([0.95, 0.80, 0.10, 1.0])
    for v, good in zip(c, ok):
        if not good:
            out.append(UNCOLOURED_RGBA)
            continue
        t = 0.0 if hi <= lo else (float(v) - lo) / (hi - lo)
        if t <= 0.5:
            a, b, s = np.array(BEST_RGBA), yellow, t / 0.5
        else:
            a, b, s = yellow, np.array(WORST_RGBA), (t - 0.5) / 0.5
        out.append(tuple(float(x) for x in (1 - s) * a + s * b))  # type: ignore[arg-type]
    return out


# ---------------------------------------------------------------------------------------------
# Building the pybullet world
# ---------------------------------------------------------------------------------------------
def _primitives(situation) -> tuple:
    scene = situation.scene() if hasattr(situation, "scene") and callable(situation.scene) else situation
    return tuple(scene.primitives)


def _primitive_body(p, client: int, prim, rgba: Rgba) -> int:
    from harness.world.scene import Box, Cylinder

    if isinstance(prim, Box):
        half = [0.5 * float(s) for s in prim.size]
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=client)
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    elif isinstance(prim, Cylinder):
        # pybullet's cylinders run along their local z axis, as the Scene's do
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=float(prim.radius), length=float(prim.height),
                                  rgbaColor=rgba, physicsClientId=client)
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=float(prim.radius), height=float(prim.height),
                                     physicsClientId=client)
    else:
        raise TypeError(f"cannot render scene primitive {prim!r}: only Box and Cylinder are known")
    return p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                             basePosition=[float(x) for x in prim.position],
                             baseOrientation=[float(x) for x in prim.orientation], physicsClientId=client)


def _joint_map(p, client: int, body: int, robot) -> tuple[list[int], dict[int, float]]:
    """pybullet joint index of each of the robot's joints, and the locked joints' values."""
    by_name = {}
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        info = p.getJointInfo(body, j, physicsClientId=client)
        by_name[info[1].decode()] = (j, info[2], info[9], info[8])  # index, type, upper, lower
    missing = [n for n in robot.joint_names if n not in by_name]
    if missing:
        raise ValueError(f"{robot.urdf_path} has no joints {missing}")
    active = [by_name[n][0] for n in robot.joint_names]
    # The world model locks the remaining joints (the Panda's fingers) at the data file's values;
    # a movable joint it does not name is shown at its upper limit (fingers open).
    locked_spec = dict((getattr(robot, "spec", None) or {}).get("locked_joints") or {})
    locked = {}
    for name, (j, jtype, upper, lower) in by_name.items():
        if name in robot.joint_names or jtype == p.JOINT_FIXED:
            continue
        locked[j] = float(locked_spec.get(name, upper if upper > lower else 0.0))
    return active, locked


def _tint(p, client: int, body: int, rgba: Rgba, strength: float = TINT_STRENGTH) -> None:
    tint = np.asarray(rgba, dtype=float)
    for shape in p.getVisualShapeData(body, physicsClientId=client):
        if shape[1] == -1:
            # the fixed base is the same in every configuration: it keeps its own colour, so that
            # the tints mark only what moves
            continue
        base = np.asarray(shape[7], dtype=float)
        colour = (1.0 - strength) * base + strength * tint
        colour[3] = 1.0  # opacity is composited afterwards; TinyRenderer ignores alpha
        p.changeVisualShape(body, shape[1], rgbaColor=colour.tolist(), physicsClientId=client)


def _robot_body(p, client: int, robot, q, rgba: Rgba | None, base=(0.0, 0.0, 0.0)) -> int:
    body = p.loadURDF(robot.urdf_path, basePosition=[float(x) for x in base], useFixedBase=True,
                      flags=p.URDF_USE_MATERIAL_COLORS_FROM_MTL | p.URDF_ENABLE_CACHED_GRAPHICS_SHAPES,
                      physicsClientId=client)
    set_configuration(p, client, body, robot, q)
    if rgba is not None:
        _tint(p, client, body, rgba)
    return body


def set_configuration(p, client: int, body: int, robot, q) -> None:
    """Put a loaded robot body at configuration ``q`` (the world model's joints; fingers open)."""
    q = np.asarray(q, dtype=float).ravel()
    if q.shape != (robot.n_dof,):
        raise ValueError(f"a {robot.name} configuration has {robot.n_dof} values, got {q.size}")
    active, locked = _joint_map(p, client, body, robot)
    for j, v in zip(active, q):
        p.resetJointState(body, j, float(v), physicsClientId=client)
    for j, v in locked.items():
        p.resetJointState(body, j, v, physicsClientId=client)


def get_configuration(p, client: int, body: int, robot) -> np.ndarray:
    """The world model's joints of a loaded robot body, (n,)."""
    active, _ = _joint_map(p, client, body, robot)
    return np.array([p.getJointState(body, j, physicsClientId=client)[0] for j in active])


def build_bodies(p, client: int, situation, robot, configurations: Sequence[tuple[np.ndarray, Rgba | None]],
                 ghosts: np.ndarray | None = None, camera: Camera = DEFAULT_CAMERA) -> BodyIds:
    """Create the scene, the floor, the robots and the ghosts in ``client``; return their ids."""
    colours = {"table": TABLE_RGBA, "target": TARGET_RGBA}
    prims = _primitives(situation)
    ids = {prim.name: _primitive_body(p, client, prim, colours.get(prim.name, OBSTACLE_RGBA))
           for prim in prims}
    # a thin floor under everything: depth cue and a shadow catcher, not part of the Scene
    fvis = p.createVisualShape(p.GEOM_BOX, halfExtents=[4.0, 4.0, 0.005], rgbaColor=FLOOR_RGBA,
                               physicsClientId=client)
    floor = p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=fvis, basePosition=[0.5, 0.0, -0.0051],
                              physicsClientId=client)
    # Links of two configurations often coincide (the base, the same first joints, a trajectory's
    # last waypoint on its goal); identical depths would z-fight into speckles. Each configuration
    # is moved LAYER_SHIFT further towards the camera than the one before, along the viewing
    # direction (invisible in the picture, under 2 mm for a whole goal set), so a later one covers
    # an earlier one; the ghosts are moved away from the camera, behind every solid robot.
    towards = np.asarray(camera.eye, dtype=float) - np.asarray(camera.target, dtype=float)
    towards /= np.linalg.norm(towards)
    robots = tuple(_robot_body(p, client, robot, q, rgba, LAYER_SHIFT * i * towards)
                   for i, (q, rgba) in enumerate(configurations))
    ghost_ids = tuple(_robot_body(p, client, robot, q, GHOST_RGBA, -2.5 * LAYER_SHIFT * towards)
                      for q in (ghosts if ghosts is not None else []))
    got = BodyIds(primitives=ids, floor=floor, robots=robots, ghosts=ghost_ids)
    expected = body_ids(situation, len(robots), len(ghost_ids))
    if got != expected:  # body_ids() documents the numbering; never let it drift silently
        raise RuntimeError(f"pybullet numbered the bodies {got}, expected {expected}")
    return got


# ---------------------------------------------------------------------------------------------
# Rendering
# ---------------------------------------------------------------------------------------------
def _snapshot(p, client: int, width: int, height: int, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    _, _, rgba, _, seg = p.getCameraImage(
        width, height, viewMatrix=camera.view_matrix(),
        projectionMatrix=camera.projection_matrix(width, height),
        renderer=p.ER_TINY_RENDERER, shadow=0, lightDirection=[1.0, -0.6, 2.0], physicsClientId=client,
    )
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()
    return rgb, np.asarray(seg, dtype=np.int64).reshape(height, width)


def render_scene(situation, robot, configurations: Sequence[tuple[np.ndarray, Rgba | None]],
                 ghost_trajectory: np.ndarray | None = None, width: int = 960, height: int = 720,
                 camera: Camera = DEFAULT_CAMERA, n_ghosts: int = N_GHOSTS) -> tuple[np.ndarray, np.ndarray]:
    """Render a situation with the robot in each of ``configurations``.

    Parameters
    ----------
    situation : harness.world.situations.Situation (or a Scene)
        Its table, target and clutter are drawn.
    robot : harness.world.robot.Robot
        Its URDF is drawn once per configuration, with the base fixed at the origin.
    configurations : list of (q (n,), rgba or None)
        Configurations to draw solid; ``rgba`` tints the robot, ``None`` keeps its own colours.
    ghost_trajectory : (T, n) array, optional
        :data:`N_GHOSTS` (``n_ghosts``) waypoints (:func:`ghost_waypoints`) are drawn semi-transparent.
    width, height : int
        Image size in pixels.
    camera : Camera
        Defaults to the fixed :data:`DEFAULT_CAMERA`.

    Returns
    -------
    rgb : (height, width, 3) uint8
    segmentation : (height, width) int
        pybullet's segmentation mask: the body id (see :func:`body_ids`) of the front-most body
        at each pixel, ghosts included; -1 where only the background is seen.
    """
    import pybullet as p

    if width < 1 or height < 1:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    ghosts = ghost_waypoints(ghost_trajectory, n_ghosts)
    client = p.connect(p.DIRECT)
    if client < 0:
        raise RuntimeError("pybullet could not start a DIRECT client")
    try:
        ids = build_bodies(p, client, situation, robot, configurations, ghosts if len(ghosts) else None,
                          camera)
        rgb, seg = _snapshot(p, client, width, height, camera)
        if ids.ghosts:
            mask = np.isin(seg, ids.ghosts)
            for body in ids.ghosts:
                p.removeBody(body, physicsClientId=client)
            solid, _ = _snapshot(p, client, width, height, camera)
            alpha = GHOST_RGBA[3]
            blended = (1.0 - alpha) * solid[mask].astype(float) + alpha * rgb[mask].astype(float)
            solid[mask] = np.clip(np.round(blended), 0, 255).astype(np.uint8)
            rgb = solid
    finally:
        p.disconnect(physicsClientId=client)
    return rgb, seg


def to_png(rgb: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 image."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(rgb, dtype=np.uint8)).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def annotate(rgb: np.ndarray, title: str, legend: Sequence[tuple[str, Rgba | None]] = (),
             notes: Sequence[str] = ()) -> np.ndarray:
    """Write a title, a colour legend and notes into the top-left corner of a rendered image."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(np.asarray(rgb, dtype=np.uint8))
    draw = ImageDraw.Draw(img)
    size = max(12, img.height // 40)
    font = ImageFont.load_default(size=size)
    x, y, pad = size, size // 2, size // 3
    draw.text((x, y), title, fill=(20, 20, 20), font=font)
    y += int(1.5 * size)
    for label, rgba in legend:
        if rgba is not None:
            fill = tuple(round(255 * c) for c in rgba[:3])
            draw.rectangle([x, y + pad // 2, x + size - pad, y + size - pad // 2], fill=fill,
                           outline=(40, 40, 40))
        draw.text((x + size + pad, y), label, fill=(30, 30, 30), font=font)
        y += int(1.3 * size)
    for note in notes:
        draw.text((x, y), note, fill=(150, 30, 20), font=font)
        y += int(1.3 * size)
    return np.asarray(img)
