"""Study files: the strict YAML of a batch study (see docs/batch.md) and LoadStudy.

    name: table_3_3_spheres
    base: sphere_on_sphere            # a built-in scenario name or a path (relative to the file)
    command: plan                     # plan | stabilize | simulate | experiment:<name>
    seed: 20240
    axes:                             # a Cartesian product unless `zip: true`
      random_goals: {count: 100, sampler: table_3_3}
      planner.initial_guess: [tsc_hand, tsc_object]
    repeat: 1
    summary: {group_by: [planner.initial_guess], metrics: [success, solve_time_s, cost]}

The text goes through the scenario loader's raw checks (size, depth, alias expansion, duplicate
keys: scenarios.ComposeYamlText); every other problem (an unknown field, a wrong type, an axis
naming no scenario field, an axis value the scenario rejects) is a one-line StudyError naming
the field and its line.
"""

import dataclasses as dc
import hashlib
import re
import typing
from pathlib import Path

import yaml

from rolling_drake.errors import RollingDrakeError, ScenarioError

BUILTIN_STUDY_DIR = Path(__file__).resolve().parent / "studies"
COMMANDS = ("plan", "stabilize", "simulate")
# What a study summarizes when its `summary.metrics` is not given.
DEFAULT_METRICS = {
    "plan": ["success", "solve_time_s", "cost", "final_error"],
    "stabilize": ["success", "final_error_closed_loop", "final_error_open_loop"],
    "simulate": ["success", "wall_time_s"],
    "experiment": ["success", "wall_time_s"],
}


class StudyError(RollingDrakeError, ValueError):
    """A study file is malformed: unknown field, wrong type, bad axis (names the field)."""


@dc.dataclass
class SummarySpec:
    """What summary.json/summary.md tabulate: `metrics` (record fields) grouped by the values
    of the axes in `group_by`."""

    group_by: list[str] = dc.field(default_factory=list)
    metrics: list[str] = dc.field(default_factory=list)


@dc.dataclass
class StudyHeader:
    """The study's fields but `axes` (checked by scenarios.validation.check_schema)."""

    name: str = ""
    description: str = ""
    base: str = ""
    command: str = ""
    seed: int = 0
    zip: bool = False
    repeat: int = 1
    summary: SummarySpec = dc.field(default_factory=SummarySpec)


@dc.dataclass
class Axis:
    """One axis: a dotted scenario field and its values, or a generator (`random_goals`,
    `random_perturbations`) and its settings."""

    name: str
    values: list = dc.field(default_factory=list)
    generator: dict | None = None


@dc.dataclass
class Study:
    """A loaded study. `base_scenario` is the validated base Scenario, `base_yaml` its full
    YAML (DumpScenario), `text_hash` the sha256 of the file's text (what --resume compares)."""

    name: str
    base: str
    command: str
    seed: int
    axes: list[Axis]
    zip: bool
    repeat: int
    summary: SummarySpec
    description: str
    base_scenario: object
    base_yaml: str
    text_hash: str
    source: str

    @property
    def experiment(self) -> str | None:
        """The experiment's name of an `experiment:<name>` study, else None."""
        return self.command.split(":", 1)[1] if self.command.startswith("experiment:") else None

    @property
    def metrics(self) -> list[str]:
        kind = "experiment" if self.experiment else self.command
        return list(self.summary.metrics) or list(DEFAULT_METRICS[kind])


def BuiltinStudyNames() -> list[str]:
    """Names of the built-in studies (rolling_drake/batch/studies/*.yaml)."""
    return sorted(p.stem for p in BUILTIN_STUDY_DIR.glob("*.yaml"))


def LoadStudy(name_or_path: str | Path | None = None, *, data: str | None = None) -> Study:
    """Loads and checks a study: a file, a built-in study name, or YAML text (exactly one).

    Raises:
        StudyError: a one-line message naming the field (and line) for any problem; a missing
            file or unknown built-in names the built-ins.
    """
    from rolling_drake.scenarios import ReadYamlFile

    if (name_or_path is None) == (data is None):
        raise ValueError("LoadStudy: give exactly one of name_or_path and data")
    if data is not None:
        return _load_text(data, "<data>", Path.cwd())
    path = Path(name_or_path)
    if not path.exists() and path.suffix not in (".yaml", ".yml") and len(path.parts) == 1:
        builtin = BUILTIN_STUDY_DIR / f"{path.name}.yaml"
        if not builtin.is_file():
            raise StudyError(
                f"{name_or_path}: no such study file or built-in study "
                f"(built-ins: {', '.join(BuiltinStudyNames())})"
            )
        path = builtin
    if not path.exists():
        raise StudyError(f"{name_or_path}: no such study file")
    try:
        text = ReadYamlFile(path)
    except ScenarioError as e:
        raise StudyError(str(e)) from e
    return _load_text(text, str(path), path.resolve().parent)


def _load_text(text: str, source: str, folder: Path) -> Study:
    from rolling_drake.scenarios import ComposeYamlText
    from rolling_drake.scenarios.validation import FieldContext, check_schema, node_lines

    try:
        root = ComposeYamlText(text, source)
    except ScenarioError as e:
        raise StudyError(str(e)) from e
    if not isinstance(root, yaml.MappingNode):
        raise StudyError(f"{source}: a study is a mapping of fields (name, base, command, axes)")
    raw = yaml.safe_load(text)
    ctx = FieldContext(source=source, lines=node_lines(root))
    header = {k: v for k, v in raw.items() if k != "axes"}
    try:
        check_schema(StudyHeader, header, "", ctx)
    except ScenarioError as e:
        raise StudyError(re.sub(r"^scenario:", "study:", str(e))) from e
    for required in ("name", "base", "command"):
        if not header.get(required):
            raise StudyError(f"{required}: a study needs a `{required}` ({source})")
    summary = SummarySpec(**header.pop("summary", {}) or {})
    h = StudyHeader(**header, summary=summary)
    if h.repeat < 1:
        raise _error(ctx, "repeat", f"repeat: at least 1, got {h.repeat}")
    command = _check_command(h.command, ctx)
    base_scenario, base_yaml = _load_base(h.base, folder, ctx)
    axes = _check_axes(raw.get("axes"), base_yaml, ctx)
    if h.zip and len({_axis_length(a) for a in axes}) > 1:
        lengths = ", ".join(f"{a.name} {_axis_length(a)}" for a in axes)
        raise _error(ctx, "zip", f"zip: true needs axes of one length, got {lengths}")
    names = {a.name for a in axes}
    for i, g in enumerate(summary.group_by):
        if g not in names:
            raise _error(
                ctx,
                f"summary.group_by[{i}]",
                f"summary.group_by[{i}]: {g!r} is not an axis (axes: {', '.join(sorted(names))})",
            )
    return Study(
        name=h.name,
        base=h.base,
        command=command,
        seed=h.seed,
        axes=axes,
        zip=h.zip,
        repeat=h.repeat,
        summary=summary,
        description=h.description,
        base_scenario=base_scenario,
        base_yaml=base_yaml,
        text_hash=hashlib.sha256(text.encode()).hexdigest(),
        source=source,
    )


def _error(ctx, path: str, message: str) -> StudyError:
    return StudyError(str(ctx.error(path, message)))


def _check_command(command: str, ctx) -> str:
    if command in COMMANDS:
        return command
    if command.startswith("experiment:"):
        from rolling_drake.experiments.definitions import EXPERIMENTS

        name = command.split(":", 1)[1]
        if name in EXPERIMENTS:
            return command
        raise _error(
            ctx,
            "command",
            f"command: unknown experiment {name!r} (one of {', '.join(sorted(EXPERIMENTS))})",
        )
    raise _error(
        ctx,
        "command",
        f"command: expected one of {', '.join(COMMANDS)} or experiment:<name>, got {command!r}",
    )


def _load_base(base: str, folder: Path, ctx):
    from rolling_drake.scenarios import DumpScenario, LoadScenario

    candidate = Path(base)
    if not candidate.is_absolute() and (folder / candidate).is_file():
        candidate = folder / candidate
    try:
        scenario = LoadScenario(candidate if candidate.is_file() else base)
    except ScenarioError as e:
        raise _error(ctx, "base", f"base: {e}") from e
    return scenario, DumpScenario(scenario)


GENERATORS = {
    # name: (required settings, optional settings with defaults)
    "random_goals": ({"count": int}, {"sampler": (str, "table_3_3"), "seed": (int, None)}),
    "random_perturbations": (
        {"count": int, "norm": float},
        {"seed": (int, None), "dimension": (int, 5)},
    ),
}
SAMPLERS = ("table_3_3",)


def _check_generator(name: str, spec, ctx) -> dict:
    path = f"axes.{name}"
    if not isinstance(spec, dict):
        raise _error(ctx, path, f"{path}: a generator takes a mapping of settings, got {spec!r}")
    required, optional = GENERATORS[name]
    out = {}
    for key in spec:
        if key not in required and key not in optional:
            known = ", ".join([*required, *optional])
            raise _error(ctx, f"{path}.{key}", f"{path}.{key}: unknown field (known: {known})")
    for key in required:
        if key not in spec:
            raise _error(ctx, path, f"{path}.{key}: required")
    for key, (_, default) in optional.items():
        out[key] = default
    for key, value in spec.items():
        kind = required.get(key) or optional[key][0]
        ok = isinstance(value, kind) and not isinstance(value, bool)
        if kind is float:
            ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not ok:
            want = {int: "an integer", float: "a number", str: "a string"}[kind]
            raise _error(ctx, f"{path}.{key}", f"{path}.{key}: expected {want}, got {value!r}")
        out[key] = value
    if out["count"] < 1:
        raise _error(ctx, f"{path}.count", f"{path}.count: at least 1, got {out['count']}")
    if name == "random_goals" and out["sampler"] not in SAMPLERS:
        raise _error(
            ctx,
            f"{path}.sampler",
            f"{path}.sampler: unknown sampler {out['sampler']!r} (one of {', '.join(SAMPLERS)})",
        )
    if name == "random_perturbations" and not out["norm"] > 0:
        raise _error(ctx, f"{path}.norm", f"{path}.norm: positive, got {out['norm']}")
    return out


def _check_axes(raw_axes, base_yaml: str, ctx) -> list[Axis]:
    if raw_axes is None:
        return []
    if not isinstance(raw_axes, dict):
        raise _error(ctx, "axes", f"axes: expected a mapping of field paths, got {raw_axes!r}")
    full = yaml.safe_load(base_yaml)
    axes = []
    for name, values in raw_axes.items():
        path = f"axes.{name}"
        if name in GENERATORS:
            axes.append(Axis(name, generator=_check_generator(name, values, ctx)))
            continue
        problem = scenario_path_problem(full, name)
        if problem:
            raise _error(ctx, path, f"{path}: {problem}")
        if not isinstance(values, list) or not values:
            raise _error(ctx, path, f"{path}: expected a non-empty list of values, got {values!r}")
        for i, value in enumerate(values):
            _check_value(full, name, value, f"{path}[{i}]", ctx)
        axes.append(Axis(name, values=list(values)))
    return axes


def _check_value(full: dict, name: str, value, path: str, ctx) -> None:
    """The base with this one axis value is a valid scenario."""
    import copy

    from rolling_drake.scenarios import LoadScenario

    data = copy.deepcopy(full)
    set_path(data, name, copy.deepcopy(value))
    try:
        LoadScenario(data=yaml.safe_dump(data, sort_keys=False))
    except ScenarioError as e:
        message = str(e).rsplit(" (<data>", 1)[0]
        raise _error(ctx, path, f"{path}: {value!r} makes an invalid scenario: {message}") from e


def _axis_length(axis: Axis) -> int:
    return axis.generator["count"] if axis.generator is not None else len(axis.values)


def _field_types(schema) -> dict[str, typing.Any] | None:
    if dc.is_dataclass(schema):
        return typing.get_type_hints(schema)
    if hasattr(schema, "__fields__"):  # Drake's bound config structs
        return {f.name: f.type for f in schema.__fields__}
    return None


def _unwrap(kind):
    args = [a for a in typing.get_args(kind) if a is not type(None)]
    return args[0] if typing.get_origin(kind) in (typing.Union, type(int | None)) else kind


def scenario_path_problem(full: dict, dotted: str) -> str | None:
    """Why `dotted` names no field of the Scenario schema (None when it does). `full` is the
    base's full YAML as data; below a free mapping (planner.solver_options) any key is a
    field."""
    from rolling_drake.scenarios import Scenario

    schema = Scenario
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        fields = _field_types(schema)
        where = ".".join(parts[:i]) or "the scenario"
        if fields is None:
            if typing.get_origin(schema) is dict:
                return None if i == len(parts) - 1 else f"{where} holds plain values"
            return f"{where} is a value, it has no field {part!r}"
        if part not in fields:
            return f"no such scenario field ({where} has no {part!r})"
        schema = _unwrap(fields[part])
    return None


def set_path(data: dict, dotted: str, value) -> None:
    """Sets data[a][b][c] = value for dotted "a.b.c", creating the missing mappings."""
    *parents, last = dotted.split(".")
    node = data
    for part in parents:
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    node[last] = value
