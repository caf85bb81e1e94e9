"""Scenarios: the typed YAML schema every `rolling-drake` command reads, and the built-ins.

A scenario is one YAML file (see `schema.py` and the README for the fields). Built-in scenarios
are the `*.yaml` files of this package, loaded by name: `LoadScenario("sphere_equator_roll")`.
"""

from rolling_drake.scenarios.schema import (
    COMMON_SURFACE_FIELDS,
    FRICTION_MODELS,
    SHAPE_PARAMETERS,
    BuiltinScenarioNames,
    DumpScenario,
    LoadScenario,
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
    "DumpScenario",
    "LoadScenario",
    "OmegaTable",
    "PairSpec",
    "Scenario",
    "ScenarioNotFoundError",
    "SurfaceSpec",
]
