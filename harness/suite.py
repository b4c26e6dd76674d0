"""Scenario suites: safe YAML with line numbers, a pydantic v2 schema, all errors at once.

A suite names the robot, the task (the bottle's goal set), the optimizer, the features, named
situation splits (a split may derive from another and override parts of it, as Fig. 8 of the
paper needs), the experiments (which split trains, validates, tests) and the methods.
Every problem is reported as ``FILE:LINE:COL: message``; nothing runs while any remains.
"""

from __future__ import annotations

import copy
import difflib
import inspect
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import SimpleNamespace
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from harness.errors import HarnessError, SuiteError

MAX_EXPANDED_NODES = 200_000  # an alias-expansion bomb is refused before anything walks it
MAX_FILE_BYTES = 5_000_000


def robot_names() -> tuple[str, ...]:
    """The robots a suite may name: one data file each in ``harness/world/robots/`` (read without
    importing the robot model, so validation stays fast)."""
    folder = resources.files("harness.world") / "robots"
    return tuple(sorted(f.name[:-5] for f in folder.iterdir() if f.name.endswith(".yaml")))


ROBOTS = robot_names()


# ---------------------------------------------------------------------------------------------
# Schema
# ---------------------------------------------------------------------------------------------
class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _range(lo_min: float | None = None):
    """A closed interval [lo, hi] written as a two-element list."""

    def check(v: tuple[float, float]) -> tuple[float, float]:
        lo, hi = v
        if hi < lo:
            raise ValueError(f"empty range [{lo}, {hi}]: the upper bound is below the lower bound")
        if lo_min is not None and lo < lo_min:
            raise ValueError(f"range [{lo}, {hi}] must not go below {lo_min}")
        return v

    return check


class TableSpec(Strict):
    """The table as a box: full edge lengths and the centre, metres, in the robot's base frame."""

    size: tuple[float, float, float] = (0.8, 1.2, 0.2)
    position: tuple[float, float, float] = (0.75, 0.0, 0.1)

    @field_validator("size")
    @classmethod
    def _positive(cls, v):
        if min(v) <= 0:
            raise ValueError("table size must be positive in every axis")
        return v


class StartSpec(Strict):
    """Start configuration: ``nominal`` (the robot's default when omitted) plus a uniform
    per-joint perturbation of at most ``perturbation`` radians, clipped to the joint limits."""

    nominal: list[float] | None = None
    perturbation: float = Field(0.2, ge=0.0, le=3.2)


class TargetSpec(Strict):
    """The bottle: a vertical cylinder standing on the table; its centre's x and y are drawn
    uniformly from the ranges. The default region is where the Panda reaches at least 75 % of a
    ring of 16 side grasps on an empty table (``python tools/reachability_map.py``; docs/design.md §13)."""

    x: tuple[float, float] = (0.40, 0.52)
    y: tuple[float, float] = (-0.25, 0.25)
    radius: float = Field(0.03, gt=0.0, le=0.1)
    height: float = Field(0.2, gt=0.0, le=0.5)

    _x = field_validator("x")(_range())
    _y = field_validator("y")(_range())


class ClutterSpec(Strict):
    """Clutter around the target: ``count`` objects (uniform integer in the range) of the given
    ``types``, footprint edge/diameter in ``size``, height in ``height``, centres at a horizontal
    distance ``distance`` from the target's axis, at least ``min_clearance`` from the target and
    from each other, and inside the table top.

    The defaults come from the hand's geometry (docs/design.md §13): in the
    grasp frame the Panda's hand spans 0.04-0.13 m behind the grasp point and ±0.10 m across, its
    last link reaches 0.16 m back, so an object beside the bottle (centre 0.10-0.30 m from its
    axis) blocks the grasps that face it or puts itself in their wrist's and forearm's way, while
    the grasps from the other sides stay free, as the paper's boxes beside the bottle do; objects
    at least 0.1 m tall reach the hand's height (its lower edge is 0.07 m above the table)."""

    count: tuple[int, int] = (1, 3)
    types: list[Literal["box", "cylinder"]] = Field(default_factory=lambda: ["box", "cylinder"], min_length=1)
    size: tuple[float, float] = (0.04, 0.1)
    height: tuple[float, float] = (0.1, 0.3)
    distance: tuple[float, float] = (0.1, 0.3)
    min_clearance: float = Field(0.02, ge=0.0)

    _count = field_validator("count")(_range(lo_min=0))
    _size = field_validator("size")(_range(lo_min=1e-3))
    _height = field_validator("height")(_range(lo_min=1e-3))
    _distance = field_validator("distance")(_range(lo_min=0.0))


#: The fields of a sampled split that a split read from a situations file has no use for.
SAMPLING_FIELDS = ("seed", "derive_from", "table", "start", "target", "clutter")


class SplitSpec(Strict):
    """A named family of situations, sampled deterministically from ``seed``, or read as they are
    from a situations file (``situations_file``; see :mod:`harness.fixed_splits`).

    ``derive_from`` names another split whose fields this one inherits; the fields given here
    override the parent's (deep-merged), so a chain of splits can move further and further away.
    """

    count: int | None = Field(None, ge=1, le=100_000, description=(
        "situations in the split; required unless situations_file is given, where it takes the "
        "file's first count situations (all of them when omitted)"))
    seed: int | None = Field(None, ge=0, description="sampling seed; required unless situations_file is given")
    derive_from: str | None = None
    table: TableSpec = TableSpec()
    start: StartSpec = StartSpec()
    target: TargetSpec = TargetSpec()
    clutter: ClutterSpec = ClutterSpec()
    situations_file: str | None = Field(None, description=(
        "issue 18: a situations.json (written by `harness run` beside its results, or by `harness import "
        "robometrics`), relative to the suite file's folder; the split holds its situations and goal sets "
        "as given (no sampling, no IK, never redrawn, the same in every replication). seed, derive_from, "
        "table, start, target and clutter do not apply and are refused; no split may derive from it"))
    situations_split: str | None = Field(None, description=(
        "the split of situations_file to read (default: this split's own name)"))

    @model_validator(mode="after")
    def _sampled_or_fixed(self):
        if self.situations_file is None:
            missing = [f for f in ("count", "seed") if getattr(self, f) is None]
            if missing:
                raise ValueError(f"a sampled split needs {' and '.join(missing)} "
                                 "(or situations_file: to read fixed situations)")
            if self.situations_split is not None:
                raise ValueError("situations_split names a split of situations_file, which is not given")
        else:
            given = [f for f in SAMPLING_FIELDS if f in self.model_fields_set]
            if given:
                raise ValueError(f"a split read from situations_file is not sampled: {', '.join(given)} "
                                 "do not apply (remove them; no split may derive from a fixed split either)")
        return self

    @property
    def fixed(self) -> bool:
        """Read from a situations file rather than sampled."""
        return self.situations_file is not None


class GoalSetSpec(Strict):
    """Discretisation of the Workspace Goal Region of a side grasp (yaw about the bottle axis)."""

    yaw_samples: int = Field(16, ge=1, le=64)
    grasp_height: float = Field(0.0, description="grasp point height above the bottle's centre, m")
    ik_restarts: int = Field(6, ge=1, le=64)
    min_goals: int = Field(3, ge=1, le=64, description="a situation keeping fewer goals is redrawn")

    @model_validator(mode="after")
    def _min_goals_fit(self):
        if self.min_goals > self.yaw_samples:
            raise ValueError(f"min_goals ({self.min_goals}) exceeds yaw_samples ({self.yaw_samples})")
        return self


class TaskSpec(Strict):
    target: Literal["bottle"] = "bottle"
    goal_set: GoalSetSpec = GoalSetSpec()


class PluginRef(Strict):
    plugin: str
    params: dict[str, Any] = Field(default_factory=dict)


class FeaturesSpec(Strict):
    plugins: list[PluginRef] = Field(default_factory=lambda: [PluginRef(plugin="minimal")], min_length=1)
    columns: list[str] | None = Field(None, min_length=1, description="columns the learners use; all when omitted")
    domain_adaptation: bool = True


class MethodSpec(Strict):
    """A learner (with its variants) or a baseline (no variants)."""

    learner: str
    variants: list[Literal["vanilla", "data_efficient"]] | None = None
    params: dict[str, Any] = Field(default_factory=dict)


class ExperimentSpec(Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    train: str
    validation: str | None = None
    test: str
    methods: list[MethodSpec] | None = Field(None, description="overrides the suite's methods")
    columns: list[str] | None = Field(None, min_length=1, description="feature columns for this experiment")
    goal_counts: list[Annotated[int, Field(ge=1)]] | None = Field(None, min_length=1,
                                                                  description="Fig. 9 right: goals considered")
    similarity: float | None = Field(None, description="Fig. 8: how different train is from test (x axis)")


class ExecutionSpec(Strict):
    timeout_s: float = Field(120.0, gt=0.0, description="per optimizer run")
    retries: int = Field(1, ge=0, le=5, description="retries of a run whose worker died")


class ReportSpec(Strict):
    bootstrap: int = Field(1000, ge=0, le=100_000)
    seed: int = Field(0, ge=0)
    figures: bool = True
    polar_situation: int = Field(0, ge=0, description="test situation index of the Fig. 4 polar plot")
    render: bool = True


class Suite(Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    robot: Literal[ROBOTS] = Field("panda", description="a robot data file in harness/world/robots/")  # type: ignore[valid-type]
    task: TaskSpec = TaskSpec()
    optimizer: PluginRef = PluginRef(plugin="goalset_chomp")
    features: FeaturesSpec = FeaturesSpec()
    splits: dict[str, SplitSpec] = Field(min_length=1)
    experiments: list[ExperimentSpec] = Field(min_length=1)
    methods: list[MethodSpec] = Field(default_factory=list)
    execution: ExecutionSpec = ExecutionSpec()
    report: ReportSpec = ReportSpec()
    replications: int = Field(1, ge=1, le=100, description=(
        "issue 15: run the pipeline N times, every split redrawn from seeds derived from its own "
        "(replication 0 uses the suite's seeds; see harness/pipeline.py replication_seed); a split read "
        "from a situations_file is not redrawn: it is the same in every replication"))

    @model_validator(mode="after")
    def _experiments_have_methods(self):
        for exp in self.experiments:
            if not (exp.methods or self.methods):
                raise ValueError(f"experiment {exp.name!r} has no methods and the suite lists none")
        return self

    def methods_of(self, experiment: ExperimentSpec) -> list[MethodSpec]:
        return list(experiment.methods or self.methods)

    def used_splits(self) -> list[str]:
        names: list[str] = []
        for exp in self.experiments:
            for s in (exp.train, exp.validation, exp.test):
                if s is not None and s not in names:
                    names.append(s)
        return names


def json_schema() -> dict[str, Any]:
    """The suite format as JSON Schema (``harness schema``)."""
    return Suite.model_json_schema()


# ---------------------------------------------------------------------------------------------
# Safe YAML with positions
# ---------------------------------------------------------------------------------------------
Path_ = tuple[Any, ...]


class _Loader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys (every ``!!python/...`` tag is already refused)."""

    def construct_mapping(self, node, deep=False):
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first defined on line {seen[key].line + 1})",
                    key_node.start_mark,
                )
            seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


def _expanded_size(node, memo: dict[int, int]) -> int:
    """Node count after alias expansion, computed on the shared graph (linear time)."""
    key = id(node)
    if key in memo:
        return memo[key]
    memo[key] = 1  # cycles (recursive aliases) count once
    if isinstance(node, yaml.MappingNode):
        size = 1 + sum(_expanded_size(k, memo) + _expanded_size(v, memo) for k, v in node.value)
    elif isinstance(node, yaml.SequenceNode):
        size = 1 + sum(_expanded_size(v, memo) for v in node.value)
    else:
        size = 1
    memo[key] = size
    return size


def _positions(node, path: Path_, out: dict[Path_, tuple[int, int]]) -> None:
    out.setdefault(path, (node.start_mark.line + 1, node.start_mark.column + 1))
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(k)
            out.setdefault(path + (key, "__key__"), (k.start_mark.line + 1, k.start_mark.column + 1))
            _positions(v, path + (key,), out)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            _positions(v, path + (i,), out)


@dataclass
class LoadedYaml:
    data: Any
    positions: dict[Path_, tuple[int, int]]
    path: str

    def where(self, loc: Path_) -> str:
        """``FILE:LINE:COL`` of the deepest part of ``loc`` present in the file (its key, when a key)."""
        loc = tuple(loc)
        for n in range(len(loc), -1, -1):
            if loc[:n] in self.positions:
                line, col = self.positions.get(loc[:n] + ("__key__",), self.positions[loc[:n]])
                return f"{self.path}:{line}:{col}"
        return f"{self.path}:1:1"


def load_yaml(path: str | Path) -> LoadedYaml:
    """Read YAML safely, keeping line numbers; raise :class:`SuiteError` on any problem."""
    path = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise SuiteError([f"{path}: cannot read suite: {exc.strerror or exc}"]) from None
    if len(raw) > MAX_FILE_BYTES:
        raise SuiteError([f"{path}:1:1: suite file is larger than {MAX_FILE_BYTES} bytes"])
    text = raw.decode("utf-8", errors="replace")
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            raise SuiteError([f"{path}:1:1: the suite file is empty"])
        size = _expanded_size(node, {})
        if size > MAX_EXPANDED_NODES:
            raise SuiteError(
                [f"{path}:1:1: YAML expands to more than {MAX_EXPANDED_NODES} nodes through aliases; refused"]
            )
        data = loader.construct_document(node)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else f"{path}:1:1"
        msg = " ".join(str(x) for x in (exc.context, exc.problem) if x)
        raise SuiteError([f"{where}: {msg}"]) from None
    except yaml.YAMLError as exc:
        raise SuiteError([f"{path}:1:1: {exc}"]) from None
    finally:
        loader.dispose()
    positions: dict[Path_, tuple[int, int]] = {}
    _positions(node, (), positions)
    return LoadedYaml(data, positions, path)


# ---------------------------------------------------------------------------------------------
# Derived splits and validation
# ---------------------------------------------------------------------------------------------
def _deep_merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _resolve_splits(doc: LoadedYaml, problems: list[str]) -> dict[str, Any]:
    """Deep-merge every split with the chain of splits it derives from (raw dicts)."""
    splits = doc.data.get("splits") if isinstance(doc.data, dict) else None
    if not isinstance(splits, dict):
        return {}
    resolved: dict[str, Any] = {}

    def resolve(name: str, chain: tuple[str, ...]) -> Any:
        if name in resolved:
            return resolved[name]
        raw = splits[name]
        if not isinstance(raw, dict):
            return raw
        parent = raw.get("derive_from")
        if parent is None:
            resolved[name] = raw
            return raw
        if parent not in splits:
            problems.append(
                f"{doc.where(('splits', name, 'derive_from'))}: split {name!r} derives from "
                f"{parent!r}, which is not a split of this suite (splits: {', '.join(splits)})"
            )
            resolved[name] = raw
            return raw
        if parent in chain + (name,):
            problems.append(
                f"{doc.where(('splits', name, 'derive_from'))}: split {name!r} derives from itself "
                f"through {' -> '.join(chain + (name, parent))}"
            )
            resolved[name] = raw
            return raw
        base = resolve(parent, chain + (name,))
        merged = _deep_merge(base, raw) if isinstance(base, dict) else raw
        resolved[name] = merged
        return merged

    for name in splits:
        resolve(name, ())
    return resolved


def _format_loc(loc: tuple) -> str:
    return ".".join(str(x) for x in loc) or "(top level)"


def parse_suite(doc: LoadedYaml, plugins=None) -> Suite:
    """Validate a loaded document; collect every problem, then raise them together.

    Schema problems and cross-references (splits, experiment names; with ``plugins``, every plugin
    name, every parameter against its plugin's signature, learner variants and feature columns) are
    checked in the same pass, on the document as written, so one run of ``harness validate`` lists
    them all.
    """
    problems: list[str] = []
    if not isinstance(doc.data, dict):
        raise SuiteError([f"{doc.path}:1:1: a suite is a mapping (name:, splits:, experiments:, ...)"])
    data = dict(doc.data)
    merged = _resolve_splits(doc, problems)
    if merged:
        data["splits"] = merged
    suite: Suite | None = None
    try:
        suite = Suite.model_validate(data)
    except ValidationError as exc:
        for err in exc.errors():
            loc = tuple(err["loc"])
            # pydantic appends validator names (e.g. "function-after[...]") to locations
            loc = tuple(x for x in loc if not (isinstance(x, str) and "[" in x))
            msg = err["msg"]
            if err["type"] == "extra_forbidden":
                msg = f"unknown key {loc[-1]!r}"
            problems.append(f"{doc.where(loc)}: {_format_loc(loc)}: {msg}")
    problems.extend(_cross_check(data, doc))
    if plugins is not None:
        problems.extend(_plugin_check(data, doc, plugins))
    if suite is not None:
        problems.extend(_split_check(suite, doc))
        suite = _read_fixed_splits(suite, doc, problems)
    if problems:
        raise SuiteError(sorted(set(problems), key=_sort_key))
    assert suite is not None
    return suite


def _sort_key(problem: str) -> tuple:
    parts = problem.split(":")
    try:
        return (int(parts[1]), int(parts[2]), problem)
    except (IndexError, ValueError):
        return (0, 0, problem)


# The raw document may be malformed anywhere (its schema problems are reported separately), so the
# cross-checks below read it defensively and check only what has the right shape.
def _mapping(x: Any) -> dict:
    return x if isinstance(x, dict) else {}


def _listed(x: Any) -> list[tuple[int, Any]]:
    return list(enumerate(x)) if isinstance(x, list) else []


def _experiments(data: dict) -> list[tuple[int, dict]]:
    return [(j, e) for j, e in _listed(data.get("experiments")) if isinstance(e, dict)]


def _cross_check(data: dict, doc: LoadedYaml) -> list[str]:
    problems: list[str] = []
    splits = _mapping(data.get("splits"))
    names: list[Any] = []
    for i, exp in _experiments(data):
        for role in ("train", "validation", "test"):
            name = exp.get(role)
            if isinstance(name, str) and splits and name not in splits:
                problems.append(
                    f"{doc.where(('experiments', i, role))}: experiment {exp.get('name')!r} uses split {name!r} "
                    f"as {role}, but the suite has no such split (splits: {', '.join(map(str, splits))})"
                )
        name = exp.get("name")
        if isinstance(name, str) and name in names:
            problems.append(f"{doc.where(('experiments', i, 'name'))}: experiment name {name!r} is used twice")
        names.append(name)
    return problems


def _n_dof(robot: str) -> int:
    """The robot's joint count, read from its data file without loading the model (fast)."""
    spec = yaml.safe_load((resources.files("harness.world") / "robots" / f"{robot}.yaml").read_text())
    return len(spec["nominal"])


def _split_check(suite: Suite, doc: LoadedYaml) -> list[str]:
    """What the situation sampler would refuse (a bottle off the table, a start of the wrong length),
    for every split an experiment uses."""
    from harness.errors import SceneError
    from harness.world.situations import check_split

    robot = SimpleNamespace(name=suite.robot, n_dof=_n_dof(suite.robot))
    problems = []
    for name in suite.used_splits():
        if name not in suite.splits or suite.splits[name].fixed:
            continue  # reported by _cross_check; checked by _read_fixed_splits
        try:
            check_split(name, suite.splits[name], robot)
        except SceneError as exc:
            problems.append(f"{doc.where(('splits', name))}: {exc}")
    return problems


def _read_fixed_splits(suite: Suite, doc: LoadedYaml, problems: list[str]) -> Suite:
    """Every split read from a situations file, checked as :func:`harness.fixed_splits.read_fixed`
    checks it when the worlds are built; the suite returned names each file by its absolute path
    and gives each such split its ``count``."""
    from harness.fixed_splits import FixedSplitProblem, read_fixed

    base = Path(doc.path).resolve().parent
    splits = dict(suite.splits)
    for name, split in suite.splits.items():
        if not split.fixed:
            continue
        split = split.model_copy(update={"situations_file": str(base / split.situations_file)})
        try:
            fixed = read_fixed(name, split, suite.robot, _n_dof(suite.robot), suite.task.goal_set)
        except FixedSplitProblem as exc:
            problems.append(f"{doc.where(('splits', name, exc.key))}: {exc}")
            continue
        splits[name] = split.model_copy(update={"count": len(fixed)})
    return suite.model_copy(update={"splits": splits})


def _accepted_parameters(factory: Any) -> tuple[list[str], list[str]] | None:
    """(keyword parameters, those without a default) of a plugin factory; ``None`` when it takes
    ``**kwargs`` or has no signature to read (then anything goes until it runs)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return None
    names, required = [], []
    for p in sig.parameters.values():
        if p.kind is inspect.Parameter.VAR_KEYWORD:
            return None
        if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY):
            names.append(p.name)
            if p.default is inspect.Parameter.empty:
                required.append(p.name)
    return names, required


def _value_problems(doc: LoadedYaml, loc: tuple, what: str, factory: Any, params: Any,
                    instance: Any = None) -> list[str]:
    """The plugin's own check of its parameter values (``check_params``, harness.api), at the line of
    the parameter its message names (else at the plugin's name)."""
    from harness.api import check_plugin_params

    params = params if isinstance(params, dict) else {}
    try:
        check_plugin_params(instance if instance is not None else factory(**params))
    except Exception as exc:  # noqa: BLE001 - a third-party check may raise anything
        message = str(exc)
        named = [k for k in params if re.search(rf"(?<![\w.]){re.escape(str(k))}(?![\w])", message)]
        where = doc.where(loc + (("params", named[0]) if named else ("plugin",)))
        return [f"{where}: {what}: {message}"]
    return []


def _parameter_problems(doc: LoadedYaml, loc: tuple, what: str, factory: Any, params: Any,
                        supplied_by_core: tuple[str, ...] = ()) -> list[str]:
    """Every parameter the suite gives ``factory`` must be one it accepts (with "did you mean")."""
    if not isinstance(params, dict):
        params = {}
    accepted = _accepted_parameters(factory)
    if accepted is None:
        return []
    names, required = accepted
    valid = [n for n in names if n not in supplied_by_core]
    problems = []
    for key in params:
        where = doc.where(loc + ("params", key))
        if key in supplied_by_core:
            problems.append(f"{where}: {what}: parameter {key!r} is set by the harness, not in params "
                            "(name the variants under `variants:`)")
        elif key not in names:
            close = difflib.get_close_matches(str(key), valid, n=1, cutoff=0.5)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            problems.append(f"{where}: {what} has no parameter {key!r}.{hint} "
                            f"Its parameters: {', '.join(valid) or '(none)'}")
    missing = [n for n in required if n not in params and n not in supplied_by_core]
    if missing:
        problems.append(f"{doc.where(loc)}: {what} needs the parameter(s) {', '.join(missing)} in params")
    return problems


def _plugin_check(data: dict, doc: LoadedYaml, plugins) -> list[str]:
    """Plugin names, parameters, learner variants and feature columns against the installed plugins."""
    from harness.api import learner_variants, reserved_column
    from harness.features import plugin_columns

    problems: list[str] = []

    def entry(kind: str, name: Any, loc: tuple):
        if not isinstance(name, str):
            return None  # a schema problem
        try:
            return plugins.get(kind, name)
        except HarnessError as exc:
            problems.append(f"{doc.where(loc)}: {exc}")
            return None

    # optimizer
    opt = data.get("optimizer", {"plugin": Suite.model_fields["optimizer"].default.plugin})
    if isinstance(opt, dict):
        e = entry("optimizers", opt.get("plugin"), ("optimizer", "plugin"))
        if e is not None:
            found = _parameter_problems(doc, ("optimizer",), f"optimizer {e.name!r}", e.factory,
                                        opt.get("params"))
            problems += found
            if not found:
                problems += _value_problems(doc, ("optimizer",), f"optimizer {e.name!r}", e.factory,
                                            opt.get("params"))

    # features and their columns
    feats = data.get("features", {})
    feats = feats if isinstance(feats, dict) else {}
    refs = feats.get("plugins", [{"plugin": "minimal"}])
    instances: list[tuple[str, Any]] = []
    complete = isinstance(refs, list)
    for i, ref in _listed(refs):
        loc = ("features", "plugins", i)
        e = entry("features", ref.get("plugin") if isinstance(ref, dict) else None, loc + ("plugin",))
        if e is None:
            complete = False
            continue
        found = _parameter_problems(doc, loc, f"feature plugin {e.name!r}", e.factory, ref.get("params"))
        problems += found
        if found:
            complete = False
            continue
        try:
            instances.append((e.name, e.factory(**_mapping(ref.get("params")))))
            plugin_columns(instances)
        except Exception as exc:  # noqa: BLE001 - a third-party constructor may raise anything
            problems.append(f"{doc.where(loc + ('plugin',))}: feature plugin {e.name!r}: {exc}")
            instances.pop()
            complete = False
            continue
        problems += _value_problems(doc, loc, f"feature plugin {e.name!r}", e.factory, ref.get("params"),
                                    instance=instances[-1][1])
    declared = [c for _, f in instances for c in f.columns]
    column_lists = [(("features", "columns"), feats.get("columns"))]
    column_lists += [(("experiments", j, "columns"), exp.get("columns")) for j, exp in _experiments(data)]
    for loc, columns in column_lists:
        seen: set[str] = set()
        for k, col in _listed(columns):
            if not isinstance(col, str):
                continue
            where = doc.where(loc + (k,))
            if col in seen:
                problems.append(f"{where}: column {col!r} is listed twice")
                continue
            seen.add(col)
            if reserved_column(col):
                problems.append(f"{where}: column {col!r} is not a feature column: outcomes and identity "
                                "columns can never be learner inputs")
            elif complete and col not in declared:
                close = difflib.get_close_matches(col, declared, n=1, cutoff=0.5)
                hint = f" Did you mean {close[0]!r}?" if close else ""
                problems.append(f"{where}: no feature plugin of this suite declares the column {col!r}.{hint} "
                                f"Feature columns: {', '.join(declared) or '(none)'}")

    # learners: names, variants, parameters
    methods = [(("methods", i), m) for i, m in _listed(data.get("methods"))]
    methods += [(("experiments", j, "methods", i), m) for j, exp in _experiments(data)
                for i, m in _listed(exp.get("methods"))]
    for loc, m in methods:
        if not isinstance(m, dict):
            continue
        e = entry("learners", m.get("learner"), loc + ("learner",))
        if e is None:
            continue
        what = f"learner {e.name!r}"
        declared_variants = learner_variants(e.factory)
        for k, v in _listed(m.get("variants")):
            if v not in declared_variants:
                has = ("none: it is a baseline; remove `variants`" if declared_variants == (None,)
                       else ", ".join(map(str, declared_variants)))
                problems.append(f"{doc.where(loc + ('variants', k))}: {what} has no variant {v!r}; its variants: {has}")
        problems += _parameter_problems(doc, loc, what, e.factory, m.get("params"), supplied_by_core=("variant",))
    return problems


def load_suite(path: str | Path, plugins=None) -> Suite:
    """Load and validate a suite file. ``plugins`` (a PluginManager) also checks plugin names."""
    return parse_suite(load_yaml(path), plugins)
