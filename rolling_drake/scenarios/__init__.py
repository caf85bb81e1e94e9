"""Scenarios: the typed YAML schema every `rolling-drake` command reads, and the built-ins.

A scenario is one YAML file (see `schema.py` and docs/scenarios.md for the fields). Built-in
scenarios are the `*.yaml` files of this package, loaded by name:
`LoadScenario("sphere_equator_roll")`.
The package is data: `schema.py` (the dataclasses), `loader.py` + `validation.py` (LoadScenario,
DumpScenario) and `builders.py` (the models a scenario describes, built on demand); importing
it loads none of planning, control, systems or diagrams.
"""

from rolling_drake.scenarios.constants import (
    COMMON_SURFACE_FIELDS,
    FRICTION_MODELS,
    SHAPE_PARAMETERS,
)
from rolling_drake.scenarios.loader import (
    BuiltinScenarioNames,
    ComposeYamlText,
    DumpScenario,
    LoadScenario,
    ReadYamlFile,
)
from rolling_drake.scenarios.schema import (
    OmegaTable,
    PairSpec,
    Scenario,
    ScenarioNotFoundError,
    SurfaceSpec,
)

__all__ = [
    "COMMON_SURFACE_FIELDS",
    "FRICTION_MODELS",
    "SHAPE_PARAMETERS",
    "BuiltinScenarioNames",
    "ComposeYamlText",
    "DumpScenario",
    "LoadScenario",
    "OmegaTable",
    "PairSpec",
    "ReadYamlFile",
    "Scenario",
    "ScenarioNotFoundError",
    "SurfaceSpec",
]
