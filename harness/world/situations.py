"""Situations: a start configuration, the bottle on the table, and clutter (paper §3, docs/design.md §2).

A split of a suite (:class:`harness.suite.SplitSpec`) defines a distribution of situations;
:func:`sample_situations` draws them deterministically: situation ``i`` of a split uses its own
generator seeded by ``SeedSequence([spec.seed, i])``, so growing ``count`` keeps the earlier
situations unchanged. A situation serialises to canonical JSON (the experience cache keys on it)
and has a fixed-length descriptor for the nearest-neighbour baseline.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np

from harness.errors import SceneError
from harness.world.scene import Box, Cylinder, Scene

IDENTITY = (0.0, 0.0, 0.0, 1.0)
MAX_PLACEMENT_TRIES = 500     # per clutter object
MAX_START_TRIES = 200
MAX_CLUTTER_DRAWS = 20        # clutter redrawn when it leaves no collision-free start (a fixed start)
DESCRIPTOR_SECTORS = 8        # clutter summary: nearest obstacle per yaw sector around the bottle
DESCRIPTOR_FAR = 0.5          # sector distance when the sector is empty, m


def _floats(v) -> tuple[float, ...]:
    return tuple(float(x) for x in v)


def _prim_to_dict(p: Box | Cylinder) -> dict:
    if isinstance(p, Box):
        return {"type": "box", "size": list(_floats(p.size)), "position": list(_floats(p.position)),
                "orientation": list(_floats(p.orientation))}
    return {"type": "cylinder", "radius": float(p.radius), "height": float(p.height),
            "position": list(_floats(p.position)), "orientation": list(_floats(p.orientation))}


def _prim_from_dict(d: dict, default_type: str | None = None) -> Box | Cylinder:
    kind = d.get("type", default_type)
    orientation = _floats(d.get("orientation", IDENTITY))
    if kind == "box":
        return Box(_floats(d["size"]), _floats(d["position"]), orientation)
    if kind == "cylinder":
        return Cylinder(float(d["radius"]), float(d["height"]), _floats(d["position"]), orientation)
    raise ValueError(f"unknown primitive type {kind!r} (expected 'box' or 'cylinder')")


def _canonical(x):
    """Floats rounded to 1e-12 (and -0.0 made 0.0), recursively, so the JSON is platform-stable."""
    if isinstance(x, float):
        r = round(x, 12)
        return 0.0 if r == 0.0 else r
    if isinstance(x, dict):
        return {k: _canonical(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_canonical(v) for v in x]
    return x


@dataclass(frozen=True)
class Situation:
    """One planning problem of a split: where the robot starts and what stands on the table."""

    split: str
    index: int
    robot: str
    start: tuple[float, ...]
    table: Box
    target: Cylinder
    obstacles: tuple[Box | Cylinder, ...] = ()

    @property
    def situation_id(self) -> str:
        return f"{self.split}/{self.index}"

    def scene(self) -> Scene:
        return Scene(table=self.table, target=self.target, obstacles=tuple(self.obstacles))

    def to_dict(self) -> dict:
        """The ``harness inspect --situation`` JSON without ``goals`` (metres, radians, base frame)."""
        target = _prim_to_dict(self.target)
        del target["type"]
        return {
            "split": self.split,
            "index": int(self.index),
            "robot": self.robot,
            "start": list(_floats(self.start)),
            "target": target,
            "table": _prim_to_dict(self.table),
            "obstacles": [_prim_to_dict(o) for o in self.obstacles],
        }

    @classmethod
    def from_dict(cls, d: dict) -> Situation:
        return cls(
            split=str(d.get("split", "")),
            index=int(d.get("index", 0)),
            robot=str(d["robot"]),
            start=_floats(d["start"]),
            table=_prim_from_dict(d["table"], "box"),
            target=_prim_from_dict(d["target"], "cylinder"),
            obstacles=tuple(_prim_from_dict(o) for o in d.get("obstacles", [])),
        )

    def canonical_json(self) -> str:
        """Sorted-key JSON of the geometry, the robot and the start (not the split or index)."""
        d = self.to_dict()
        del d["split"], d["index"]
        return json.dumps(_canonical(d), sort_keys=True, separators=(",", ":"))

    def key(self) -> str:
        """SHA-256 (hex) of :meth:`canonical_json`.

        Kept on the instance after the first call (the fields are frozen, so the key cannot go
        stale): every run spec of the situation's goals asks for it, and the JSON and hash cost
        ~0.1 ms each time, ~0.9 s of the driver's CPU in fig9_main."""
        cached = self.__dict__.get("_key")
        if cached is None:
            cached = hashlib.sha256(self.canonical_json().encode()).hexdigest()
            object.__setattr__(self, "_key", cached)  # not a field: eq, hash and repr never see it
        return cached

    def descriptor(self) -> np.ndarray:
        """Fixed-length situation vector for nearest-neighbour methods:
        start (n), target x, y (2), clutter count (1), and for each of 8 yaw sectors around the
        bottle the horizontal distance from its axis to the nearest obstacle surface there
        (obstacle footprints as their bounding circles; 0.5 m when the sector is empty)."""
        tx, ty = self.target.position[:2]
        sectors = np.full(DESCRIPTOR_SECTORS, DESCRIPTOR_FAR)
        width = 2.0 * np.pi / DESCRIPTOR_SECTORS
        for o in self.obstacles:
            dx, dy = o.position[0] - tx, o.position[1] - ty
            k = int(np.mod(np.arctan2(dy, dx), 2.0 * np.pi) // width) % DESCRIPTOR_SECTORS
            sectors[k] = min(sectors[k], max(0.0, float(np.hypot(dx, dy)) - _footprint_radius(o)))
        return np.concatenate([np.asarray(self.start, dtype=float), [tx, ty, len(self.obstacles)], sectors])


def _footprint_radius(p: Box | Cylinder) -> float:
    """Radius of the horizontal bounding circle of an upright primitive."""
    return float(np.hypot(p.size[0], p.size[1]) / 2.0) if isinstance(p, Box) else float(p.radius)


# -------------------------------------------------------------------------------------------------
# Sampling
# -------------------------------------------------------------------------------------------------
def _table_top(table: Box) -> tuple[float, float, float, float, float]:
    """(x_lo, x_hi, y_lo, y_hi, z_top) of an axis-aligned table box."""
    (sx, sy, sz), (px, py, pz) = table.size, table.position
    return px - sx / 2, px + sx / 2, py - sy / 2, py + sy / 2, pz + sz / 2


def check_split(split_name: str, spec, robot) -> None:
    """Raise :class:`SceneError` naming the split for parameters no situation can satisfy."""
    where = f"split {split_name!r}"
    if spec.count < 0:
        raise SceneError(f"{where}: count must not be negative, got {spec.count}")
    table = Box(_floats(spec.table.size), _floats(spec.table.position))
    if min(table.size) <= 0:
        raise SceneError(f"{where}: the table size must be positive, got {list(table.size)}")
    x_lo, x_hi, y_lo, y_hi, _ = _table_top(table)
    t = spec.target
    for axis, (lo, hi) in (("x", t.x), ("y", t.y)):
        if hi < lo:
            raise SceneError(f"{where}: the target {axis} range [{lo}, {hi}] is empty")
    if t.radius <= 0 or t.height <= 0:
        raise SceneError(f"{where}: the target radius and height must be positive")
    if t.x[0] - t.radius < x_lo or t.x[1] + t.radius > x_hi or t.y[0] - t.radius < y_lo or t.y[1] + t.radius > y_hi:
        raise SceneError(
            f"{where}: the target region x {list(t.x)}, y {list(t.y)} (bottle radius {t.radius}) is not "
            f"inside the table top x [{x_lo:g}, {x_hi:g}], y [{y_lo:g}, {y_hi:g}]: the bottle would stand "
            f"off the table"
        )
    c = spec.clutter
    for name in ("count", "size", "height", "distance"):
        lo, hi = getattr(c, name)
        if hi < lo:
            raise SceneError(f"{where}: the clutter {name} range [{lo}, {hi}] is empty")
        if lo < 0:
            raise SceneError(f"{where}: the clutter {name} range [{lo}, {hi}] must not be negative")
    if c.count[1] > 0 and not c.types:
        raise SceneError(f"{where}: clutter is requested but no clutter types are given")
    if c.min_clearance < 0:
        raise SceneError(f"{where}: clutter min_clearance must not be negative")
    nominal = spec.start.nominal
    if nominal is not None and len(nominal) != robot.n_dof:
        raise SceneError(f"{where}: start.nominal has {len(nominal)} values, the {robot.name} has {robot.n_dof} joints")
    if spec.start.perturbation < 0:
        raise SceneError(f"{where}: start.perturbation must not be negative")


def _sample_clutter(split_name: str, index: int, spec, table: Box, target: Cylinder,
                    rng: np.random.Generator) -> tuple[Box | Cylinder, ...]:
    from scipy.spatial.transform import Rotation  # here, not at the top: `harness validate` samples nothing

    c = spec.clutter
    x_lo, x_hi, y_lo, y_hi, z_top = _table_top(table)
    tx, ty = target.position[:2]
    n = int(rng.integers(c.count[0], c.count[1] + 1))
    placed: list[Box | Cylinder] = []
    for j in range(n):
        kind = c.types[int(rng.integers(len(c.types)))]
        height = float(rng.uniform(*c.height))
        if kind == "box":
            sx, sy = (float(v) for v in rng.uniform(*c.size, size=2))
            yaw = float(rng.uniform(0.0, np.pi))
            orientation = _floats(Rotation.from_euler("z", yaw).as_quat())
            foot = float(np.hypot(sx, sy) / 2.0)
        else:
            radius = float(rng.uniform(*c.size)) / 2.0
            foot = radius
        for _ in range(MAX_PLACEMENT_TRIES):
            d = float(rng.uniform(*c.distance))
            ang = float(rng.uniform(0.0, 2.0 * np.pi))
            x, y = tx + d * np.cos(ang), ty + d * np.sin(ang)
            if not (x_lo + foot <= x <= x_hi - foot and y_lo + foot <= y <= y_hi - foot):
                continue
            if d - foot - target.radius < c.min_clearance:
                continue
            if any(np.hypot(x - o.position[0], y - o.position[1]) - foot - _footprint_radius(o) < c.min_clearance
                   for o in placed):
                continue
            pos = (float(x), float(y), z_top + height / 2.0)
            placed.append(Box((sx, sy, height), pos, orientation) if kind == "box" else Cylinder(radius, height, pos))
            break
        else:
            raise SceneError(
                f"split {split_name!r}, situation {index}: could not place clutter object {j + 1} of {n} "
                f"({kind}, footprint radius {foot:.3f} m) at distance {list(c.distance)} from the target with "
                f"min_clearance {c.min_clearance} inside the table top after {MAX_PLACEMENT_TRIES} tries; "
                f"widen clutter.distance, lower clutter.count or clutter.min_clearance"
            )
    return tuple(placed)


def _sample_start(split_name: str, index: int, spec, robot, scene: Scene, rng: np.random.Generator):
    from harness.world.collision import CollisionChecker

    nominal = np.asarray(spec.start.nominal if spec.start.nominal is not None else robot.nominal, dtype=float)
    checker = CollisionChecker(robot, scene)
    p = float(spec.start.perturbation)
    for _ in range(MAX_START_TRIES if p > 0 else 1):   # no perturbation: one start to try
        q = robot.clip(nominal + rng.uniform(-p, p, size=robot.n_dof))
        if not checker.in_collision(q):
            return tuple(float(v) for v in q)
    raise SceneError(
        f"split {split_name!r}, situation {index}: no collision-free start within {p} rad of the nominal "
        f"configuration after {MAX_START_TRIES} tries; change start.nominal or start.perturbation"
    )


def sample_situation(split_name: str, spec, robot, index: int, attempt: int = 0) -> Situation:
    """Situation ``index`` of a split (its generator: ``SeedSequence([spec.seed, index])``).

    ``attempt > 0`` draws a replacement for a situation the caller rejected (too few usable goals,
    see :mod:`harness.worlds`) from ``SeedSequence([spec.seed, index, attempt])``.
    """
    entropy = [int(spec.seed), int(index)] + ([int(attempt)] if attempt else [])
    rng = np.random.default_rng(np.random.SeedSequence(entropy))
    table = Box(_floats(spec.table.size), _floats(spec.table.position))
    z_top = _table_top(table)[4]
    t = spec.target
    x, y = float(rng.uniform(*t.x)), float(rng.uniform(*t.y))
    target = Cylinder(float(t.radius), float(t.height), (x, y, z_top + float(t.height) / 2.0))
    # clutter may stand where every start the split allows collides (with ``perturbation: 0`` there
    # is only one): then the clutter is drawn again from the same generator, so a situation whose
    # first draw works is exactly what it always was
    for draw in range(MAX_CLUTTER_DRAWS):
        obstacles = _sample_clutter(split_name, index, spec, table, target, rng)
        scene = Scene(table, target, obstacles)
        try:
            start = _sample_start(split_name, index, spec, robot, scene, rng)
        except SceneError as exc:
            if draw == MAX_CLUTTER_DRAWS - 1:
                raise SceneError(f"{exc} (clutter drawn {MAX_CLUTTER_DRAWS} times)") from None
            continue
        return Situation(split_name, index, robot.name, start, table, target, obstacles)
    raise AssertionError("unreachable")


def sample_situations(split_name: str, spec, robot) -> list[Situation]:
    """The ``spec.count`` situations of a split, deterministic by ``spec.seed``.

    Raises
    ------
    SceneError
        For parameters no situation can satisfy (the message names the split).
    """
    check_split(split_name, spec, robot)
    return [sample_situation(split_name, spec, robot, i) for i in range(spec.count)]
