"""The scenario schema: typed dataclasses that a scenario YAML file is loaded into.

One schema serves every `rolling-drake` command. A scenario file holds one scenario::

    name: sphere_equator_roll
    description: Fig 3.3, a unit sphere rolling along the equator of a radius-3 sphere.
    pair:
      object: {shape: sphere, radius: 1.0}      # [m]
      hand: {shape: sphere, radius: 3.0}        # [m]
      friction_model: pure_rolling              # rolling | pure_rolling
    q_start: [1.5707963267948966, 0.0, 1.5707963267948966, 0.0, 0.0]   # (u_o, v_o, u_h, v_h, psi)
    duration: 1.0                                # [s]
    omega_rel: [4.1887902047863905, 0.0]         # [rad/s] in {c_h}
    simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-10}

Loading goes in two passes: the raw YAML (safe loading only) is first checked against the
dataclasses below so that every problem is reported with its field path and line
("pair.object.a: ..."), then `pydrake.common.yaml.yaml_load_typed` builds the objects. This
module must not use `from __future__ import annotations`: yaml_load_typed reads the field types
from `dataclasses.fields`, which would then be strings.
"""

import dataclasses as dc
import math
import re
import types
import typing
from pathlib import Path
from typing import ClassVar

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_data, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from rolling_drake.errors import RollingDrakeError, ScenarioError

# Parameters of each shape, in the order the geometry constructor takes them [m].
SHAPE_PARAMETERS: dict[str, tuple[str, ...]] = {
    "sphere": ("radius",),
    "ellipsoid": ("a", "b", "c"),
    "plane": (),
    "torus": ("R", "r"),
    "elliptic_cylinder": ("a", "c"),
}
# Fields every shape accepts besides its parameters.
COMMON_SURFACE_FIELDS: tuple[str, ...] = ("shape", "inward", "rotation_rpy")
FRICTION_MODELS: dict[str, int] = {"pure_rolling": 2, "rolling": 3}  # -> number of omega values


class ScenarioNotFoundError(ScenarioError, FileNotFoundError):
    """A scenario file does not exist and no built-in scenario has that name."""


@dc.dataclass
class SurfaceSpec:
    """One body's surface. `shape` selects which parameters apply (see SHAPE_PARAMETERS);
    a parameter that does not belong to the shape is an error. Lengths in [m], angles in [rad].

    Attributes:
        shape: sphere | ellipsoid | plane | torus | elliptic_cylinder.
        radius: sphere radius.
        a, b, c: ellipsoid semi-axes (the orthogonal chart needs a == b); elliptic cylinder
            semi-axes a (along x) and c (along z).
        R, r: torus central-circle and tube radii.
        inward: use the inward normal (a dish or bowl) instead of the outward one.
        rotation_rpy: fixed roll-pitch-yaw rotation of the chart in the body frame.
    """

    REQUIRED_FIELDS: ClassVar[tuple[str, ...]] = ("shape",)

    shape: str = ""
    radius: float | None = None
    a: float | None = None
    b: float | None = None
    c: float | None = None
    R: float | None = None
    r: float | None = None
    inward: bool = False
    rotation_rpy: list[float] | None = None

    def make_surface(self, path: str = "surface"):
        """Builds the `rolling_drake.geometry` surface. Errors name `path` (e.g. pair.object)."""
        from rolling_drake import geometry

        constructors = {
            "sphere": geometry.Sphere,
            "ellipsoid": geometry.Ellipsoid,
            "plane": geometry.Plane,
            "torus": geometry.Torus,
            "elliptic_cylinder": geometry.EllipticCylinder,
        }
        if self.shape not in constructors:
            raise ScenarioError(f"{path}.shape: unknown shape {self.shape!r}")
        args = [getattr(self, name) for name in SHAPE_PARAMETERS[self.shape]]
        rpy = None if self.rotation_rpy is None else list(self.rotation_rpy)
        try:
            return constructors[self.shape](*args, inward=self.inward, rotation_rpy=rpy)
        except (RollingDrakeError, ValueError, TypeError) as e:
            raise ScenarioError(f"{path}: {e}") from e


@dc.dataclass
class PairSpec:
    """The rolling pair: the object o rolls on the hand h (Ch. 3's objects 1 and 2).

    Attributes:
        object: the rolling object's surface.
        hand: the hand's (base's) surface.
        friction_model: pure_rolling (omega_z = 0, omega_rel has 2 values (wx, wy)) or
            rolling (free spin, omega_rel has 3 values (wx, wy, wz)).
    """

    REQUIRED_FIELDS: ClassVar[tuple[str, ...]] = ("object", "hand")

    object: SurfaceSpec = dc.field(default_factory=SurfaceSpec)
    hand: SurfaceSpec = dc.field(default_factory=SurfaceSpec)
    friction_model: str = "pure_rolling"


@dc.dataclass
class OmegaTable:
    """A tabulated relative angular velocity, interpolated piecewise linearly (first-order
    hold) and held at its last value after the last time.

    Attributes:
        t: strictly increasing times [s], at least two.
        values: one omega_rel row per time [rad/s], each of the friction model's length.
    """

    REQUIRED_FIELDS: ClassVar[tuple[str, ...]] = ("t", "values")

    t: list[float] = dc.field(default_factory=list)
    values: list[list[float]] = dc.field(default_factory=list)


def _default_simulator_config() -> SimulatorConfig:
    # Dormand-Prince RK5 with a tight error tolerance: the kinematics is smooth and cheap.
    return SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-10)


@dc.dataclass
class Scenario:
    """Everything a run needs. Later issues add fields (planner, controller, dynamics).

    Attributes:
        name: the scenario's name (defaults to the file's stem).
        description: one line saying what the scenario shows.
        pair: the two surfaces and the friction model.
        q_start: initial contact coordinates (u_o, v_o, u_h, v_h, psi) [rad or m, per chart].
        q_goal: optional goal contact coordinates (plotted as stars; used by planners).
        duration: simulated time [s].
        omega_rel: constant angular velocity of o relative to h in {c_h} [rad/s].
        omega_rel_table: or a tabulated omega_rel (give at most one of the two).
        simulator: Drake's SimulatorConfig, applied with ApplySimulatorConfig.
    """

    REQUIRED_FIELDS: ClassVar[tuple[str, ...]] = ("pair", "q_start")

    name: str = ""
    description: str = ""
    pair: PairSpec = dc.field(default_factory=PairSpec)
    q_start: list[float] = dc.field(default_factory=list)
    q_goal: list[float] | None = None
    duration: float = 1.0
    omega_rel: list[float] | None = None
    omega_rel_table: OmegaTable | None = None
    simulator: SimulatorConfig = dc.field(default_factory=_default_simulator_config)

    @property
    def omega_size(self) -> int:
        """Number of omega_rel values the friction model takes (2 or 3)."""
        return FRICTION_MODELS[self.pair.friction_model]

    def has_omega(self) -> bool:
        """True when the scenario prescribes omega_rel (constant or tabulated)."""
        return self.omega_rel is not None or self.omega_rel_table is not None

    def omega_at(self, t: float) -> np.ndarray:
        """The prescribed omega_rel at time t, of the friction model's length [rad/s]."""
        if self.omega_rel is not None:
            return np.array(self.omega_rel, dtype=float)
        if self.omega_rel_table is not None:
            times = np.asarray(self.omega_rel_table.t, dtype=float)
            values = np.asarray(self.omega_rel_table.values, dtype=float)
            return np.array([np.interp(t, times, values[:, i]) for i in range(values.shape[1])])
        raise ScenarioError(
            f"omega_rel: scenario {self.name!r} prescribes no relative angular velocity "
            "(give omega_rel or omega_rel_table)"
        )

    def omega_rel3_at(self, t: float) -> np.ndarray:
        """omega_rel at time t padded to (wx, wy, wz), wz = 0 for pure rolling [rad/s]."""
        w = self.omega_at(t)
        return np.concatenate([w, np.zeros(3 - w.size)])

    def make_pair(self):
        """Builds the `rolling_drake.kinematics.RollingPair` of this scenario."""
        from rolling_drake.kinematics import RollingPair

        obj = self.pair.object.make_surface("pair.object")
        hand = self.pair.hand.make_surface("pair.hand")
        try:
            return RollingPair(object=obj, hand=hand)
        except (RollingDrakeError, ValueError, TypeError) as e:
            raise ScenarioError(f"pair: {e}") from e


# ----------------------------------------------------------------------------------------------
# Loading.

BUILTIN_DIR = Path(__file__).resolve().parent


def BuiltinScenarioNames() -> list[str]:
    """Names of the built-in scenarios (the *.yaml files of this package)."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.yaml"))


def LoadScenario(name_or_path: str | Path | None = None, *, data: str | None = None) -> Scenario:
    """Loads a scenario from a YAML file, a built-in name, or a YAML string.

    Args:
        name_or_path: a path to a YAML file holding one scenario, or the name of a built-in
            scenario (a file `rolling_drake/scenarios/<name>.yaml`).
        data: a YAML string instead (exactly one of the two).

    Returns:
        The validated Scenario.

    Raises:
        ScenarioNotFoundError: no such file and no such built-in.
        ScenarioError: malformed YAML, unknown field, wrong type or bad value; the message
            names the field path (e.g. "pair.object.radius: ...") and the line.
    """
    if (name_or_path is None) == (data is None):
        raise ValueError("LoadScenario: give exactly one of name_or_path and data")
    if data is not None:
        return _load_text(data, source="<data>", default_name="")
    path = _resolve(name_or_path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read scenario file: {e.strerror}") from e
    return _load_text(text, source=str(path), default_name=path.stem)


def DumpScenario(scenario: Scenario, filename: str | Path | None = None) -> str:
    """Writes the scenario as YAML (yaml_dump_typed); loading it back gives an equal scenario.

    Args:
        scenario: the scenario.
        filename: if given, also write the YAML there.

    Returns:
        The YAML text.
    """
    text = yaml_dump_typed(scenario, schema=Scenario)
    if filename is not None:
        Path(filename).write_text(text)
    return text


def _resolve(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    if path.is_file():
        return path
    looks_like_path = path.suffix in (".yaml", ".yml") or len(path.parts) > 1
    if not looks_like_path and (BUILTIN_DIR / f"{path.name}.yaml").is_file():
        return BUILTIN_DIR / f"{path.name}.yaml"
    if looks_like_path:
        raise ScenarioNotFoundError(f"{name_or_path}: no such scenario file")
    raise ScenarioNotFoundError(
        f"{name_or_path}: no such scenario file or built-in scenario "
        f"(built-ins: {', '.join(BuiltinScenarioNames())})"
    )


def _load_text(text: str, *, source: str, default_name: str) -> Scenario:
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        raw = yaml_load_data(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
        where = f"{source}, line {mark.line + 1}" if mark is not None else source
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ScenarioError(f"malformed YAML ({where}): {problem}") from e
    lines = _node_lines(root)
    context = _Context(source=source, lines=lines)
    if raw is None:
        raise ScenarioError(f"{source}: the scenario file is empty")
    _check_schema(Scenario, raw, "", context)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except (RuntimeError, ValueError, TypeError) as e:  # backstop: the check above should catch
        raise ScenarioError(f"{source}: {e}") from e
    if not scenario.name:
        scenario.name = default_name
    _check_values(scenario, context)
    return scenario


@dc.dataclass
class _Context:
    source: str
    lines: dict[str, int]

    def error(self, path: str, message: str) -> ScenarioError:
        # The line of the field, else of its nearest enclosing field.
        p = path
        while p and p not in self.lines:
            p = re.sub(r"(\.?[^.\[\]]+|\[\d+\])$", "", p, count=1)
        line = self.lines.get(p)
        where = f"{self.source}, line {line}" if line is not None else self.source
        return ScenarioError(f"{message} ({where})")


def _node_lines(node, path: str = "") -> dict[str, int]:
    """Maps each field path ("pair.object.radius", "q_start[2]") to its 1-based line."""
    out: dict[str, int] = {}
    if node is None:
        return out
    out.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            sub = f"{path}.{key.value}" if path else str(key.value)
            out[sub] = key.start_mark.line + 1
            for k, v in _node_lines(value, sub).items():
                out.setdefault(k, v)
    elif isinstance(node, yaml.SequenceNode):
        for i, value in enumerate(node.value):
            out.update(_node_lines(value, f"{path}[{i}]"))
    return out


def _fields(schema) -> dict[str, typing.Any]:
    if dc.is_dataclass(schema):
        return {f.name: f.type for f in dc.fields(schema)}
    return {f.name: f.type for f in schema.__fields__}  # Drake's bound config structs


def _type_name(schema) -> str:
    names = {float: "a number", int: "an integer", str: "a string", bool: "true or false"}
    if schema in names:
        return names[schema]
    if typing.get_origin(schema) is list:
        return "a list"
    return "a mapping"


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _parses(kind, text: str) -> bool:
    try:
        kind(text)
        return True
    except ValueError:
        return False


def _check_schema(schema, raw, path: str, ctx: _Context) -> None:
    """Checks raw YAML data against a schema type; raises ScenarioError naming the field."""
    label = path or "scenario"
    optional = [a for a in typing.get_args(schema) if a is not type(None)]
    if typing.get_origin(schema) in (typing.Union, types.UnionType):
        if raw is None:
            return
        (schema,) = optional
    if schema in (float, int, str, bool):
        ok = {
            # YAML 1.1 reads 1e-6 (no dot) as a string; like yaml_load_typed, accept it.
            float: (isinstance(raw, int | float) and not isinstance(raw, bool))
            or (isinstance(raw, str) and _parses(float, raw)),
            int: (isinstance(raw, int) and not isinstance(raw, bool))
            or (isinstance(raw, str) and _parses(int, raw)),
            str: isinstance(raw, str),
            bool: isinstance(raw, bool),
        }[schema]
        if not ok:
            raise ctx.error(
                path, f"{label}: expected {_type_name(schema)}, got {type(raw).__name__} {raw!r}"
            )
        return
    if typing.get_origin(schema) is list:
        if not isinstance(raw, list):
            raise ctx.error(path, f"{label}: expected a list, got {type(raw).__name__} {raw!r}")
        (item,) = typing.get_args(schema)
        for i, value in enumerate(raw):
            _check_schema(item, value, f"{path}[{i}]", ctx)
        return
    # A structure: a dataclass of ours or one of Drake's config structs.
    if not isinstance(raw, dict):
        raise ctx.error(path, f"{label}: expected a mapping, got {type(raw).__name__} {raw!r}")
    fields = _fields(schema)
    allowed = list(fields)
    if schema is SurfaceSpec:
        shape = raw.get("shape")
        if "shape" not in raw:
            raise ctx.error(path, f"{label}.shape: missing (one of {', '.join(SHAPE_PARAMETERS)})")
        if shape not in SHAPE_PARAMETERS:
            raise ctx.error(
                _join(path, "shape"),
                f"{label}.shape: unknown shape {shape!r} (one of {', '.join(SHAPE_PARAMETERS)})",
            )
        allowed = list(SHAPE_PARAMETERS[shape]) + list(COMMON_SURFACE_FIELDS)
        for name in raw:
            if name in fields and name not in allowed:
                raise ctx.error(
                    _join(path, str(name)),
                    f"{_join(path, str(name))}: field {name!r} does not belong to shape "
                    f"{shape!r} (allowed: {', '.join(allowed)})",
                )
        for name in SHAPE_PARAMETERS[shape]:
            if name not in raw:
                raise ctx.error(path, f"{_join(path, name)}: missing (shape {shape!r} needs it)")
    for name in raw:
        if name not in allowed:
            raise ctx.error(
                _join(path, str(name)),
                f"{_join(path, str(name))}: unknown field (allowed: {', '.join(allowed)})",
            )
    for name in getattr(schema, "REQUIRED_FIELDS", ()):
        if name not in raw:
            raise ctx.error(path, f"{_join(path, name)}: missing required field")
    for name, value in raw.items():
        _check_schema(fields[name], value, _join(path, name), ctx)


def _check_values(s: Scenario, ctx: _Context) -> None:
    """Checks values the types cannot express (lengths, signs, consistency)."""

    def finite_vector(path: str, values, size: int | None = None) -> None:
        if size is not None and len(values) != size:
            raise ctx.error(path, f"{path}: expected {size} values, got {len(values)}")
        for i, x in enumerate(values):
            if not math.isfinite(x):
                raise ctx.error(f"{path}[{i}]", f"{path}[{i}]: not finite ({x})")

    for which in ("object", "hand"):
        spec: SurfaceSpec = getattr(s.pair, which)
        path = f"pair.{which}"
        for name in SHAPE_PARAMETERS[spec.shape]:
            value = getattr(spec, name)
            if not (math.isfinite(value) and value > 0):
                raise ctx.error(
                    f"{path}.{name}", f"{path}.{name}: must be positive and finite, got {value}"
                )
        if spec.rotation_rpy is not None:
            finite_vector(f"{path}.rotation_rpy", spec.rotation_rpy, 3)
    if s.pair.friction_model not in FRICTION_MODELS:
        raise ctx.error(
            "pair.friction_model",
            f"pair.friction_model: unknown model {s.pair.friction_model!r} "
            f"(one of {', '.join(FRICTION_MODELS)})",
        )
    finite_vector("q_start", s.q_start, 5)
    if s.q_goal is not None:
        finite_vector("q_goal", s.q_goal, 5)
    if not (math.isfinite(s.duration) and s.duration > 0):
        raise ctx.error("duration", f"duration: must be positive and finite, got {s.duration}")
    n = FRICTION_MODELS[s.pair.friction_model]
    what = "(wx, wy)" if n == 2 else "(wx, wy, wz)"
    if s.omega_rel is not None and s.omega_rel_table is not None:
        raise ctx.error("omega_rel_table", "omega_rel_table: give omega_rel or the table, not both")
    if s.omega_rel is not None and len(s.omega_rel) != n:
        raise ctx.error(
            "omega_rel",
            f"omega_rel: friction_model {s.pair.friction_model} takes {n} values {what}, "
            f"got {len(s.omega_rel)}",
        )
    if s.omega_rel is not None:
        finite_vector("omega_rel", s.omega_rel)
    table = s.omega_rel_table
    if table is not None:
        path = "omega_rel_table"
        if len(table.t) < 2:
            raise ctx.error(f"{path}.t", f"{path}.t: needs at least two times")
        finite_vector(f"{path}.t", table.t)
        if any(t1 <= t0 for t0, t1 in zip(table.t[:-1], table.t[1:], strict=True)):
            raise ctx.error(f"{path}.t", f"{path}.t: times must be strictly increasing")
        if len(table.values) != len(table.t):
            raise ctx.error(
                f"{path}.values",
                f"{path}.values: {len(table.values)} rows for {len(table.t)} times",
            )
        for i, row in enumerate(table.values):
            if len(row) != n:
                raise ctx.error(
                    f"{path}.values[{i}]",
                    f"{path}.values[{i}]: friction_model {s.pair.friction_model} takes {n} "
                    f"values {what}, got {len(row)}",
                )
            finite_vector(f"{path}.values[{i}]", row)
