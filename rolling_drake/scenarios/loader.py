"""The scenario loader: LoadScenario (a file, a built-in name or a YAML string), DumpScenario and
the built-in names.

Loading goes in two passes: the raw YAML (safe loading only) is first checked against the
schema's dataclasses so that every problem is reported with its field path and line
("pair.object.a: ..."), then `pydrake.common.yaml.yaml_load_typed` builds the objects and
validation.py checks their values. Before either, the text itself is checked: a regular file
(not a directory, FIFO or device: `stat` before `open`, so a FIFO never blocks), UTF-8 text
without NUL bytes, at most MAX_SCENARIO_BYTES, with no duplicate mapping key, nesting at most
MAX_DEPTH deep and at most MAX_NODES nodes once YAML aliases are expanded (an alias bomb is
rejected while parsing, before anything is built).
"""

import os
import stat
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_data, yaml_load_typed

from rolling_drake.errors import ScenarioError, ScenarioNotFoundError
from rolling_drake.scenarios.schema import Scenario
from rolling_drake.scenarios.validation import (
    FieldContext,
    check_control_values,
    check_dynamic_values,
    check_hybrid,
    check_kind,
    check_schema,
    check_station,
    check_values,
    flatten_inertia_matrix,
    node_lines,
)

BUILTIN_DIR = Path(__file__).resolve().parent
# Bounds on a scenario's text: far above any real scenario (the built-ins have < 100 nodes and
# depth 4), far below what would take noticeable time or memory.
MAX_SCENARIO_BYTES = 2 * 1024 * 1024
MAX_DEPTH = 32
MAX_NODES = 100_000
_MERGE_TAG = "tag:yaml.org,2002:merge"
_STR_TAG = "tag:yaml.org,2002:str"


def BuiltinScenarioNames() -> list[str]:
    """Names of the built-in scenarios (the *.yaml files of this package)."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.yaml"))


def LoadScenario(
    name_or_path: str | Path | None = None, *, data: str | bytes | None = None
) -> Scenario:
    """Loads a scenario from a YAML file, a built-in name, or a YAML string.

    Args:
        name_or_path: a path to a YAML file holding one scenario, or the name of a built-in
            scenario (a file `rolling_drake/scenarios/<name>.yaml`).
        data: a YAML string (or UTF-8 bytes) instead (exactly one of the two).

    Returns:
        The validated Scenario.

    Raises:
        ScenarioNotFoundError: no such file and no such built-in.
        ScenarioError: not a regular file, not UTF-8 text, too large or too deeply nested,
            malformed YAML, a duplicate key, unknown field, wrong type or bad value; the
            message is one line naming the field path (e.g. "pair.object.radius: ...") and
            the line.
    """
    if (name_or_path is None) == (data is None):
        raise ValueError("LoadScenario: give exactly one of name_or_path and data")
    if data is not None:
        if isinstance(data, bytes):
            data = _decode(data, "<data>")
        if not isinstance(data, str):
            raise ScenarioError(f"data: expected YAML text (a str), got {type(data).__name__}")
        return _load_text(data, source="<data>", default_name="")
    path = _resolve(name_or_path)
    return _load_text(_read(path), source=str(path), default_name=path.stem)


def DumpScenario(scenario: Scenario, filename: str | Path | None = None) -> str:
    """Writes the scenario as YAML (yaml_dump_typed); loading it back gives an equal scenario.

    Args:
        scenario: the scenario.
        filename: if given, also write the YAML there.

    Returns:
        The YAML text.
    """
    text = yaml_dump_typed(scenario, schema=Scenario)
    if scenario.stabilize is not None and scenario.stabilize.command_limits is None:
        # yaml_dump_typed leaves out None, which would load back as the default limits.
        text = text.replace("\nstabilize:\n", "\nstabilize:\n  command_limits: null\n", 1)
    if filename is not None:
        Path(filename).write_text(text)
    return text


def ReadYamlFile(path: str | Path) -> str:
    """The text of a YAML file under LoadScenario's rules (a regular file, `stat` before `open`,
    UTF-8 without NUL bytes, at most MAX_SCENARIO_BYTES); for other strict YAML formats (batch
    studies). Raises ScenarioError naming the path."""
    return _read(Path(path))


def ComposeYamlText(text: str, source: str):
    """LoadScenario's raw-text checks (size, depth, alias expansion, every mapping key a name
    given once), then the composed root node (None for an empty document); for other strict
    YAML formats (batch studies). Raises ScenarioError naming the field path and line."""
    try:
        _check_size_and_depth(text, source)
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        if root is not None:
            _check_keys(root, "", source, set())
    except yaml.YAMLError as e:
        raise _yaml_error(e, source) from e
    return root


def _resolve(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    if path.is_file():
        return path
    looks_like_path = path.suffix in (".yaml", ".yml") or len(path.parts) > 1
    if not looks_like_path and (BUILTIN_DIR / f"{path.name}.yaml").is_file():
        return BUILTIN_DIR / f"{path.name}.yaml"
    if os.path.lexists(path):  # a directory, FIFO, device...: _read names what it is
        return path
    if looks_like_path:
        raise ScenarioNotFoundError(f"{name_or_path}: no such scenario file")
    raise ScenarioNotFoundError(
        f"{name_or_path}: no such scenario file or built-in scenario "
        f"(built-ins: {', '.join(BuiltinScenarioNames())})"
    )


def _read(path: Path) -> str:
    """The file's text; `stat` first, so that only a regular file is ever opened."""
    try:
        info = os.stat(path)
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read scenario file: {e.strerror}") from e
    if not stat.S_ISREG(info.st_mode):
        kinds = (
            (stat.S_ISDIR, "a directory"),
            (stat.S_ISFIFO, "a FIFO (named pipe)"),
            (stat.S_ISCHR, "a character device"),
            (stat.S_ISBLK, "a block device"),
            (stat.S_ISSOCK, "a socket"),
        )
        kind = next((name for test, name in kinds if test(info.st_mode)), "not a regular file")
        raise ScenarioError(f"{path}: is {kind}, not a scenario file (give a YAML file)")
    if info.st_size > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            f"{path}: {info.st_size} bytes, larger than a scenario file can be "
            f"({MAX_SCENARIO_BYTES} bytes)"
        )
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_SCENARIO_BYTES + 1)
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read scenario file: {e.strerror}") from e
    return _decode(raw, str(path))


def _decode(raw: bytes, source: str) -> str:
    if len(raw) > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            f"{source}: larger than a scenario file can be ({MAX_SCENARIO_BYTES} bytes)"
        )
    if b"\0" in raw:
        raise ScenarioError(f"{source}: a binary file (it holds NUL bytes), not YAML text")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise ScenarioError(
            f"{source}: not UTF-8 text (byte 0x{raw[e.start]:02x} at offset {e.start}, line {line})"
        ) from e


def _yaml_error(e: yaml.YAMLError, source: str) -> ScenarioError:
    mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
    where = f"{source}, line {mark.line + 1}" if mark is not None else source
    problem = getattr(e, "problem", None) or str(e).splitlines()[0]
    return ScenarioError(f"malformed YAML ({where}): {problem}")


def _check_size_and_depth(text: str, source: str) -> None:
    """Walks the YAML events (the parser keeps its own stack: no recursion) and rejects text
    nested deeper than MAX_DEPTH, or of more than MAX_NODES nodes with every alias expanded
    (an alias counts as the whole node it names: a billion-laughs bomb is caught after a few
    lines, before anything is composed)."""
    if len(text) > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            f"{source}: larger than a scenario file can be ({MAX_SCENARIO_BYTES} bytes)"
        )
    sizes: dict[str, int] = {}  # anchor -> expanded node count
    open_nodes: list[list] = [[None, 0]]  # [anchor, expanded node count so far]

    def add(count: int, event) -> None:
        open_nodes[-1][1] += count
        if open_nodes[-1][1] > MAX_NODES:
            raise ScenarioError(
                f"{source}, line {event.start_mark.line + 1}: more than {MAX_NODES} YAML nodes "
                "once aliases are expanded (an alias bomb?)"
            )

    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.CollectionStartEvent):
            open_nodes.append([event.anchor, 1])
            if len(open_nodes) - 1 > MAX_DEPTH:
                raise ScenarioError(
                    f"{source}, line {event.start_mark.line + 1}: nested more than {MAX_DEPTH} "
                    "levels deep"
                )
        elif isinstance(event, yaml.CollectionEndEvent):
            anchor, count = open_nodes.pop()
            if anchor is not None:
                sizes[anchor] = count
            add(count, event)
        elif isinstance(event, yaml.ScalarEvent):
            if event.anchor is not None:
                sizes[event.anchor] = 1
            add(1, event)
        elif isinstance(event, yaml.AliasEvent):
            add(sizes.get(event.anchor, 1), event)


def _check_keys(node, path: str, source: str, seen: set) -> None:
    """Every mapping key is a name (a string) and appears once in its mapping."""
    if id(node) in seen:  # an alias: checked where it was defined
        return
    seen.add(id(node))
    if isinstance(node, yaml.MappingNode):
        first_line: dict[str, int] = {}
        for key, value in node.value:
            line = key.start_mark.line + 1
            if key.tag == _MERGE_TAG:  # `<<: *anchor` merges a mapping (Drake's templates)
                _check_keys(value, path, source, seen)
                continue
            if not (isinstance(key, yaml.ScalarNode) and key.tag == _STR_TAG):
                shown = key.value if isinstance(key, yaml.ScalarNode) else "a collection"
                raise ScenarioError(
                    f"{path or 'scenario'}: a mapping key must be a field name, got {shown!r} "
                    f"({source}, line {line})"
                )
            sub = f"{path}.{key.value}" if path else key.value
            if key.value in first_line:
                raise ScenarioError(
                    f"{sub}: duplicate key (first given on line {first_line[key.value]}; "
                    f"YAML would keep only the last) ({source}, line {line})"
                )
            first_line[key.value] = line
            _check_keys(value, sub, source, seen)
    elif isinstance(node, yaml.SequenceNode):
        for i, value in enumerate(node.value):
            _check_keys(value, f"{path}[{i}]", source, seen)


def _load_text(text: str, *, source: str, default_name: str) -> Scenario:
    try:
        _check_size_and_depth(text, source)
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        if root is not None:
            _check_keys(root, "", source, set())
        raw = yaml_load_data(text) if isinstance(root, yaml.MappingNode) else None
    except yaml.YAMLError as e:
        raise _yaml_error(e, source) from e
    if root is None:
        raise ScenarioError(f"{source}: the scenario file is empty")
    lines = node_lines(root)
    context = FieldContext(source=source, lines=lines)
    if raw is None:
        kind = "a list" if isinstance(root, yaml.SequenceNode) else f"the value {root.value!r}"
        raise context.error("", f"scenario: expected a mapping of fields, got {kind}")
    text = flatten_inertia_matrix(text, root, raw, context)
    check_schema(Scenario, raw, "", context)
    check_kind(raw, context)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except (RuntimeError, ValueError, TypeError, OverflowError) as e:  # backstop
        raise ScenarioError(f"{source}: {str(e).splitlines()[0] if str(e) else e!r}") from e
    if not scenario.name:
        scenario.name = default_name
    check_values(scenario, context)
    if scenario.is_dynamic:
        check_dynamic_values(scenario, context)
    check_control_values(scenario, context)
    check_station(scenario, context)
    check_hybrid(scenario, context)
    return scenario
