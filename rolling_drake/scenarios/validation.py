"""The scenario validator: the raw YAML checked against the schema with field paths and line
numbers (first pass), then the typed Scenario's values (second pass). Used by loader.py; every
check raises ScenarioError naming the field and its line ("pair.object.a: ... (<data>, line 3)").
"""

import dataclasses as dc
import math
import re
import types
import typing

import numpy as np
import yaml
from pydrake.systems.analysis import GetIntegrationSchemes

from rolling_drake.errors import (
    ArmInputError,
    InconsistentInitialStateError,
    OptionsError,
    ScenarioError,
)
from rolling_drake.scenarios.constants import (
    COMMON_SURFACE_FIELDS,
    DYNAMIC_FIELDS,
    DYNAMICS_BACKENDS,
    FRICTION_MODELS,
    SHAPE_PARAMETERS,
)
from rolling_drake.scenarios.schema import InitialStateSpec, Scenario, SurfaceSpec

# ApplySimulatorConfig's schemes, but "cenic", which needs a MultibodyPlant named "plant".
INTEGRATION_SCHEMES: tuple[str, ...] = tuple(s for s in GetIntegrationSchemes() if s != "cenic")
# Principal moments may miss the triangle inequality I1 + I2 >= I3 by this much (relative to
# I3): a flat disk's I1 + I2 = I3 holds only to rounding.
TRIANGLE_RTOL = 1e-9


@dc.dataclass
class FieldContext:
    """Where the raw YAML came from and the line of each field path, for error messages."""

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


def _mapping_child(node, key: str):
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            if k.value == key:
                return v
    return None


def _is_number(x) -> bool:
    return (
        isinstance(x, float)
        or (isinstance(x, int) and not isinstance(x, bool) and _fits_float(x))
        or (isinstance(x, str) and _parses(float, x))
    )


def flatten_inertia_matrix(text: str, root, raw, ctx: FieldContext) -> str:
    """A nested 3x3 `object_inertia.inertia` becomes 9 row-major values, in `raw` and in the
    text handed to yaml_load_typed (whose schema has one `list[float]` field for both forms)."""
    block = raw.get("object_inertia") if isinstance(raw, dict) else None
    matrix = block.get("inertia") if isinstance(block, dict) else None
    if not (isinstance(matrix, list) and any(isinstance(row, list) for row in matrix)):
        return text
    path = "object_inertia.inertia"
    if len(matrix) != 3:
        raise ctx.error(path, f"{path}: a nested matrix needs 3 rows, got {len(matrix)}")
    for i, row in enumerate(matrix):
        if not isinstance(row, list) or len(row) != 3:
            raise ctx.error(
                f"{path}[{i}]", f"{path}[{i}]: expected a row of 3 numbers, got {_shown(row)}"
            )
        for j, x in enumerate(row):
            if not _is_number(x):
                raise ctx.error(
                    f"{path}[{i}]", f"{path}[{i}][{j}]: expected a number, got {_shown(x)}"
                )
    flat = [float(x) for row in matrix for x in row]
    block["inertia"] = flat
    node = _mapping_child(_mapping_child(root, "object_inertia"), "inertia")
    # repr() of a float always has a dot or an exponent sign that YAML 1.1 reads as a float.
    flow = "[" + ", ".join(repr(x) for x in flat) + "]"
    start, end = node.start_mark.index, node.end_mark.index
    replaced = text[start:end]
    # A block sequence ends at the next token: keep the line breaks (and comments) it spans.
    tail = replaced[len(replaced.rstrip()) :] if "\n" in replaced else ""
    return text[:start] + flow + tail + text[end:]


def check_kind(raw: dict, ctx: FieldContext) -> None:
    """Kinematic scenarios need q_start; dynamic-only fields need object_inertia."""
    if "object_inertia" in raw:
        if "planner" in raw:
            raise ctx.error(
                "planner",
                "planner: only for kinematic scenarios; a dynamic scenario plans with "
                "dynamic_planner",
            )
        initial = raw.get("initial") or {}
        if "q_start" not in raw and "q" not in initial:
            raise ctx.error(
                "initial" if "initial" in raw else "",
                "initial.q: missing (a dynamic scenario needs initial.q or q_start)",
            )
        return
    for name in DYNAMIC_FIELDS:
        if name in raw:
            raise ctx.error(
                name,
                f"{name}: only for dynamic scenarios; add object_inertia: {{mass, inertia}} "
                "(or remove the field)",
            )
    if "q_start" not in raw:
        raise ctx.error("", "q_start: missing required field")


def node_lines(node, path: str = "") -> dict[str, int]:
    """Maps each field path ("pair.object.radius", "q_start[2]") to its 1-based line."""
    out: dict[str, int] = {}
    if node is None:
        return out
    out.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            sub = f"{path}.{key.value}" if path else str(key.value)
            out[sub] = key.start_mark.line + 1
            for k, v in node_lines(value, sub).items():
                out.setdefault(k, v)
    elif isinstance(node, yaml.SequenceNode):
        for i, value in enumerate(node.value):
            out.update(node_lines(value, f"{path}[{i}]"))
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
    except (ValueError, OverflowError):
        return False


def _shown(x) -> str:
    """repr(x), cut short for messages (a junk value may be a 400-digit number)."""
    text = repr(x)
    return text if len(text) <= 60 else text[:57] + "..."


def _fits_float(x: int) -> bool:
    try:
        float(x)
        return True
    except OverflowError:  # an integer beyond 1.8e308
        return False


def check_schema(schema, raw, path: str, ctx: FieldContext) -> None:
    """Checks raw YAML data against a schema type; raises ScenarioError naming the field."""
    label = path or "scenario"
    got = f"{type(raw).__name__} {_shown(raw)}"
    optional = [a for a in typing.get_args(schema) if a is not type(None)]
    if typing.get_origin(schema) in (typing.Union, types.UnionType):
        if raw is None:
            return
        (schema,) = optional
    if schema in (float, int, str, bool):
        ok = {
            # YAML 1.1 reads 1e-6 (no dot) as a string; like yaml_load_typed, accept it.
            float: (isinstance(raw, float) or (isinstance(raw, int) and _fits_float(raw)))
            and not isinstance(raw, bool)
            or (isinstance(raw, str) and _parses(float, raw)),
            int: (isinstance(raw, int) and not isinstance(raw, bool))
            or (isinstance(raw, str) and _parses(int, raw)),
            str: isinstance(raw, str),
            bool: isinstance(raw, bool),
        }[schema]
        if not ok:
            raise ctx.error(path, f"{label}: expected {_type_name(schema)}, got {got}")
        return
    if typing.get_origin(schema) is dict:
        if not isinstance(raw, dict):
            raise ctx.error(path, f"{label}: expected a mapping, got {got}")
        for key, value in raw.items():
            if not isinstance(value, int | float | str):
                raise ctx.error(
                    _join(path, str(key)),
                    f"{_join(path, str(key))}: expected a number, string or bool, "
                    f"got {_shown(value)}",
                )
        return
    if typing.get_origin(schema) is list:
        if not isinstance(raw, list):
            raise ctx.error(path, f"{label}: expected a list, got {got}")
        (item,) = typing.get_args(schema)
        for i, value in enumerate(raw):
            check_schema(item, value, f"{path}[{i}]", ctx)
        return
    # A structure: a dataclass of ours or one of Drake's config structs.
    if not isinstance(raw, dict):
        raise ctx.error(path, f"{label}: expected a mapping, got {got}")
    fields = _fields(schema)
    allowed = list(fields)
    if schema is SurfaceSpec:
        shape = raw.get("shape")
        if "shape" not in raw:
            raise ctx.error(path, f"{label}.shape: missing (one of {', '.join(SHAPE_PARAMETERS)})")
        if not isinstance(shape, str) or shape not in SHAPE_PARAMETERS:
            raise ctx.error(
                _join(path, "shape"),
                f"{label}.shape: unknown shape {_shown(shape)} "
                f"(one of {', '.join(SHAPE_PARAMETERS)})",
            )
        allowed = list(SHAPE_PARAMETERS[shape]) + list(COMMON_SURFACE_FIELDS)
        for name in raw:
            if name in fields and name not in allowed:
                raise ctx.error(
                    _join(path, str(name)),
                    f"{_join(path, str(name))}: field {name!r} does not belong to shape "
                    f"{_shown(shape)} (allowed: {', '.join(allowed)})",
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
        check_schema(fields[name], value, _join(path, name), ctx)


def check_values(s: Scenario, ctx: FieldContext) -> None:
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
            if value is None or not (math.isfinite(value) and value > 0):
                raise ctx.error(
                    f"{path}.{name}", f"{path}.{name}: must be positive and finite, got {value}"
                )
        if spec.rotation_rpy is not None:
            finite_vector(f"{path}.rotation_rpy", spec.rotation_rpy, 3)
    check_simulator(s, ctx)
    if s.pair.friction_model not in FRICTION_MODELS:
        raise ctx.error(
            "pair.friction_model",
            f"pair.friction_model: unknown model {s.pair.friction_model!r} "
            f"(one of {', '.join(FRICTION_MODELS)})",
        )
    if s.q_start or not s.is_dynamic:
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


def check_simulator(s: Scenario, ctx: FieldContext) -> None:
    """Checks Drake's SimulatorConfig values, which ApplySimulatorConfig and the simulator
    would otherwise reject late (a RuntimeError, a SystemExit) or not at all (a hang)."""
    config = s.simulator
    if config.integration_scheme not in INTEGRATION_SCHEMES:
        raise ctx.error(
            "simulator.integration_scheme",
            f"simulator.integration_scheme: unknown scheme {config.integration_scheme!r} "
            f"(one of {', '.join(INTEGRATION_SCHEMES)})",
        )
    for name, lower, kind in (
        ("accuracy", 0.0, "positive"),
        ("max_step_size", 0.0, "positive"),
        ("target_realtime_rate", None, "non-negative"),
    ):
        value = getattr(config, name)
        ok = math.isfinite(value) and (value > 0 if lower is not None else value >= 0)
        if not ok:
            raise ctx.error(
                f"simulator.{name}", f"simulator.{name}: must be {kind} and finite, got {value}"
            )
    if not math.isfinite(config.start_time):
        raise ctx.error(
            "simulator.start_time", f"simulator.start_time: must be finite, got {config.start_time}"
        )


def check_dynamic_values(s: Scenario, ctx: FieldContext) -> None:
    """Checks a dynamic scenario's values: mass, inertia, gravity, friction, initial state and
    hand acceleration. Fills q_start from initial.q (or initial.q from q_start)."""

    def finite_vector(path: str, values, sizes: tuple[int, ...]) -> None:
        if len(values) not in sizes:
            expected = " or ".join(str(n) for n in sizes)
            raise ctx.error(path, f"{path}: expected {expected} values, got {len(values)}")
        for i, x in enumerate(values):
            if not math.isfinite(x):
                raise ctx.error(f"{path}[{i}]", f"{path}[{i}]: not finite ({x})")

    inertia = s.object_inertia
    mass = inertia.mass
    if not (math.isfinite(mass) and mass > 0):
        raise ctx.error(
            "object_inertia.mass", f"object_inertia.mass: must be positive and finite, got {mass}"
        )
    finite_vector("object_inertia.inertia", inertia.inertia, (3, 9))
    J = inertia.inertia_matrix()
    if not np.allclose(J, J.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(J).max()))):
        raise ctx.error(
            "object_inertia.inertia",
            f"object_inertia.inertia: the matrix must be symmetric, got {J.tolist()}",
        )
    eigenvalues = np.linalg.eigvalsh(J)  # ascending: I1 <= I2 <= I3
    rounded = [float(f"{e:.6g}") for e in eigenvalues]
    if eigenvalues.min() <= 0:
        raise ctx.error(
            "object_inertia.inertia",
            f"object_inertia.inertia: must be positive definite, eigenvalues {rounded}",
        )
    # A rigid body's principal moments satisfy I1 + I2 >= I3 (I1 + I2 - I3 = 2 int z^2 dm over
    # the body, with z along the axis of I3); equality is a flat body (a disk, a lamina).
    if eigenvalues[0] + eigenvalues[1] < eigenvalues[2] * (1.0 - TRIANGLE_RTOL):
        raise ctx.error(
            "object_inertia.inertia",
            f"object_inertia.inertia: principal moments {rounded} violate the triangle "
            "inequality I1 + I2 >= I3 (no rigid body has them; equality is a flat body)",
        )
    if s.gravity is not None:
        finite_vector("gravity", s.gravity, (3,))
    if s.friction is not None:
        for name in ("mu_s", "mu_spin"):
            value = getattr(s.friction, name)
            if not (math.isfinite(value) and value >= 0):
                raise ctx.error(
                    f"friction.{name}", f"friction.{name}: must be >= 0 and finite, got {value}"
                )
    if s.dynamics_backend is not None and s.dynamics_backend not in DYNAMICS_BACKENDS:
        raise ctx.error(
            "dynamics_backend",
            f"dynamics_backend: unknown backend {s.dynamics_backend!r} "
            f"(one of {', '.join(DYNAMICS_BACKENDS)})",
        )

    if s.dynamic_planner is not None:
        try:
            s.dynamic_planner.validate()  # the choices first: they set the sizes
            s.dynamic_planner.validate(*s.state_and_input_sizes())
        except OptionsError as e:
            raise ctx.error(e.field, str(e)) from e
    if s.goal is not None:
        for name, size in (("Phi_sh", 3), ("r_sh", 3), ("V_sh", 6)):
            finite_vector(f"goal.{name}", getattr(s.goal, name), (size,))
        if s.goal.q is not None:
            finite_vector("goal.q", s.goal.q, (5,))
    initial = s.initial if s.initial is not None else InitialStateSpec()
    for name, size in (("Phi_sh", 3), ("r_sh", 3), ("V_sh", 6)):
        finite_vector(f"initial.{name}", getattr(initial, name), (size,))
    n_omega = FRICTION_MODELS[s.pair.friction_model]
    finite_vector("initial.omega_rel", initial.omega_rel, (2, 3) if n_omega == 2 else (3,))
    if n_omega == 2 and len(initial.omega_rel) == 3 and initial.omega_rel[2] != 0.0:
        raise InconsistentInitialStateError(
            str(
                ctx.error(
                    "initial.omega_rel",
                    "initial.omega_rel: pure_rolling needs w_z = 0 (no spin, Eq 5.33), got "
                    f"w_z = {initial.omega_rel[2]}",
                )
            )
        )
    if initial.q is not None:
        finite_vector("initial.q", initial.q, (5,))
        if s.q_start and list(s.q_start) != list(initial.q):
            raise ctx.error(
                "initial.q", "initial.q: differs from q_start (give one, or the same values)"
            )
        s.q_start = list(initial.q)
    elif s.initial is not None:
        s.initial.q = list(s.q_start)
    if abs(initial.Phi_sh[1]) >= 0.5 * math.pi - 1e-6:
        raise ctx.error(
            "initial.Phi_sh",
            f"initial.Phi_sh: pitch beta = {initial.Phi_sh[1]} is at the roll-pitch-yaw "
            "singularity (|beta| must be < pi/2)",
        )

    spec = s.hand_acceleration
    if spec is not None:
        path = "hand_acceleration"
        has_table = spec.t is not None or spec.values is not None
        if spec.constant is not None and has_table:
            raise ctx.error(path, f"{path}: give constant or the table (t, values), not both")
        if spec.constant is not None:
            finite_vector(f"{path}.constant", spec.constant, (6,))
        if has_table:
            if spec.t is None or spec.values is None:
                missing = "t" if spec.t is None else "values"
                raise ctx.error(path, f"{path}.{missing}: missing (a table needs t and values)")
            if len(spec.t) < 2:
                raise ctx.error(f"{path}.t", f"{path}.t: needs at least two times")
            finite_vector(f"{path}.t", spec.t, (len(spec.t),))
            if any(t1 <= t0 for t0, t1 in zip(spec.t[:-1], spec.t[1:], strict=True)):
                raise ctx.error(f"{path}.t", f"{path}.t: times must be strictly increasing")
            if len(spec.values) != len(spec.t):
                raise ctx.error(
                    f"{path}.values",
                    f"{path}.values: {len(spec.values)} rows for {len(spec.t)} times",
                )
            for i, row in enumerate(spec.values):
                finite_vector(f"{path}.values[{i}]", row, (6,))


def check_hybrid(s: Scenario, ctx: FieldContext) -> None:
    """Checks `hybrid` with its own validate(); it needs a dynamic scenario or the station."""
    if s.hybrid is None:
        return
    try:
        s.hybrid.validate()
    except OptionsError as e:
        raise ctx.error(e.field, str(e)) from e
    if s.hybrid.enabled and s.object_inertia is None and s.station is None:
        raise ctx.error(
            "hybrid.enabled",
            "hybrid.enabled: contact modes need a dynamic scenario (object_inertia) or a station",
        )
    if s.hybrid.plate_size is not None and (s.station is not None or s.pair.hand.shape != "plane"):
        raise ctx.error(
            "hybrid.plate_size",
            "hybrid.plate_size: only for a plane hand outside the station (the station's plate "
            "is station.arm's)",
        )


def check_station(s: Scenario, ctx: FieldContext) -> None:
    """Checks `station` with its own validate() and that the pair is the station's: an
    ellipsoid of revolution (a = b) on a plane."""
    if s.station is None:
        return
    try:
        s.station.validate()
    except OptionsError as e:
        raise ctx.error(e.field, str(e)) from e
    except ArmInputError as e:
        field = str(e).split(":", 1)[0]
        raise ctx.error(field, str(e)) from e
    obj, hand = s.pair.object, s.pair.hand
    if obj.shape != "ellipsoid" or obj.a != obj.b:
        raise ctx.error(
            "pair.object",
            "pair.object: the station's object must be an ellipsoid of revolution (a = b), "
            f"got {obj.shape}",
        )
    if hand.shape != "plane":
        raise ctx.error("pair.hand", f"pair.hand: the station's hand is a plane, got {hand.shape}")


def check_control_values(s: Scenario, ctx: FieldContext) -> None:
    """Checks `planner`, `stabilize` and `perturbation` against the plant's sizes (n states,
    m inputs; see Scenario.state_and_input_sizes) with the options' own validate()."""
    n, m = s.state_and_input_sizes()
    try:
        if s.planner is not None:
            s.planner.validate()
        if s.stabilize is not None:
            s.stabilize.validate(n, m)
    except OptionsError as e:
        raise ctx.error(e.field, str(e)) from e
    if s.stabilize is not None and not s.stabilize.feedback:
        raise ctx.error(
            "stabilize.feedback",
            "stabilize.feedback: must be true (stabilize always runs the open loop as well)",
        )
    if s.perturbation is not None:
        if len(s.perturbation) != n:
            raise ctx.error(
                "perturbation",
                f"perturbation: needs one value per state ({n}), got {len(s.perturbation)}",
            )
        for i, x in enumerate(s.perturbation):
            if not math.isfinite(x):
                raise ctx.error(f"perturbation[{i}]", f"perturbation[{i}]: not finite ({x})")
