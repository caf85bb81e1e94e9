"""Property-based fuzzing of the scenario loader: any text, bytes or mutated scenario yields a
Scenario or a ScenarioError (one line), never another exception, a traceback or a hang."""

import copy
import datetime

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rolling_drake.errors import ScenarioError
from rolling_drake.scenarios import BuiltinScenarioNames, LoadScenario, Scenario
from rolling_drake.scenarios.loader import BUILTIN_DIR

BUILTIN_TEXTS = {n: (BUILTIN_DIR / f"{n}.yaml").read_text() for n in BuiltinScenarioNames()}
BUILTIN_DATA = {n: yaml.safe_load(t) for n, t in BUILTIN_TEXTS.items()}
FUZZ = settings(
    max_examples=60,
    deadline=datetime.timedelta(seconds=5),  # a load takes milliseconds: 5 s means a hang
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize=True,
)

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(min_value=10**300, max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e308, -1e-320, 2**63, "1e-6", ".nan", "", "sphere", "../x"]),
    st.text(max_size=12),
)
junk = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6),
        st.dictionaries(st.one_of(st.text(max_size=8), st.integers()), inner, max_size=4),
    ),
    max_leaves=20,
)


def load_returns_scenario_or_scenario_error(**kwargs) -> None:
    try:
        scenario = LoadScenario(**kwargs)
    except ScenarioError as e:
        assert "\n" not in str(e), str(e)
        return
    assert isinstance(scenario, Scenario)
    scenario.state_and_input_sizes()  # a loaded scenario is consistent enough to size


def paths(node, prefix=()):
    """Every path (tuple of keys / indices) into a nested structure."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from paths(v, prefix + (i,))


@st.composite
def mutated_scenarios(draw):
    name = draw(st.sampled_from(sorted(BUILTIN_DATA)))
    data = copy.deepcopy(BUILTIN_DATA[name])
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(list(paths(data))))
        if not path:
            continue
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "delete", "add_key", "wrap"]))
        key = path[-1]
        if action == "replace":
            parent[key] = draw(junk)
        elif action == "delete":
            del parent[key]
        elif action == "wrap":
            parent[key] = [parent[key]] if draw(st.booleans()) else {"x": parent[key]}
        elif isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=10))] = draw(junk)
        else:
            parent.append(draw(junk))
    return data


@FUZZ
@given(mutated_scenarios())
def test_mutated_builtin_scenarios_load_or_raise_scenario_error(data):
    load_returns_scenario_or_scenario_error(data=yaml.safe_dump(data, allow_unicode=True))


@FUZZ
@given(st.text(max_size=300))
def test_arbitrary_text_loads_or_raises_scenario_error(text):
    load_returns_scenario_or_scenario_error(data=text)


@FUZZ
@given(st.binary(max_size=300))
def test_arbitrary_bytes_load_or_raise_scenario_error(blob):
    load_returns_scenario_or_scenario_error(data=blob)


@FUZZ
@given(
    st.sampled_from(sorted(BUILTIN_TEXTS)),
    st.integers(0, 10**6),
    st.text(alphabet="[]{}:,-&*!?|>'\"#%@` \n\t.0123456789aex", min_size=1, max_size=8),
)
def test_yaml_with_punctuation_spliced_in_loads_or_raises_scenario_error(name, at, piece):
    text = BUILTIN_TEXTS[name]
    at %= len(text) + 1
    load_returns_scenario_or_scenario_error(data=text[:at] + piece + text[at:])
