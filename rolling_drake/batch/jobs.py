"""A study's jobs: the axes expanded (Cartesian product, or zipped), the values applied to the
base scenario, each job's seed and id; and the samplers of the generator axes.

Job i (in expansion order, repeats innermost) gets the seed SeedSequence(study.seed).spawn(n)[i]
(n = the number of jobs), the scheme of experiments.trial_draws, so the same study gives the
same jobs anywhere. Its id is the first 16 hex digits of sha256(command, scenario YAML, and the
repeat index when > 0): a job is the same job in any study that runs the same command on the
same scenario.
"""

from __future__ import annotations

import copy
import dataclasses as dc
import hashlib
import itertools
import math

import numpy as np
import yaml

from rolling_drake.batch.study import Study, StudyError, set_path
from rolling_drake.errors import ScenarioError

# Table 3.3/3.4's start and goal box (benchmarks/kinematic_planning.py): start
# (pi/2, 0, pi/2, 0, 0), goals uniform in (0, -pi, 0, -pi, -pi) < q_goal < (pi, pi, pi, pi, pi).
TABLE_3_3_START = (math.pi / 2, 0.0, math.pi / 2, 0.0, 0.0)
TABLE_3_3_LOW = (0.0, -math.pi, 0.0, -math.pi, -math.pi)
TABLE_3_3_HIGH = (math.pi,) * 5


def table_3_3_goals(count: int, seed: int) -> np.ndarray:
    """Table 3.3's random goals, (count, 5): numpy default_rng(seed) uniform in the box."""
    rng = np.random.default_rng(seed)
    return rng.uniform(np.array(TABLE_3_3_LOW), np.array(TABLE_3_3_HIGH), size=(count, 5))


def random_perturbations(count: int, norm: float, dimension: int, seed: int) -> np.ndarray:
    """count perturbations of Euclidean norm `norm`, directions uniform on the unit sphere of
    R^dimension (normalized Gaussians from default_rng(seed)), (count, dimension)."""
    x = np.random.default_rng(seed).standard_normal((count, dimension))
    return norm * x / np.linalg.norm(x, axis=1, keepdims=True)


@dc.dataclass
class Job:
    """One job: what a worker receives (command, scenario YAML, seed) and what the index
    records about it (index, id, axes values)."""

    index: int
    id: str
    command: str
    scenario_yaml: str
    axes: dict
    seed: dict  # {"entropy": study seed, "spawn_key": [index]}

    def payload(self) -> dict:
        """The plain data sent to a worker."""
        return {
            "id": self.id,
            "command": self.command,
            "scenario_yaml": self.scenario_yaml,
            "seed": self.seed,
        }


def job_id(command: str, scenario_yaml: str, repeat_index: int = 0) -> str:
    text = f"{command}\n{scenario_yaml}" + (f"\nrepeat {repeat_index}" if repeat_index else "")
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def axis_points(study: Study, axis) -> list[tuple[object, dict]]:
    """(recorded value, {field path: value}) for each point of an axis."""
    if axis.generator is None:
        return [(v, {axis.name: v}) for v in axis.values]
    g = axis.generator
    seed = study.seed if g["seed"] is None else g["seed"]
    if axis.name == "random_goals":
        goals = table_3_3_goals(g["count"], seed)
        start = [float(x) for x in TABLE_3_3_START]
        return [
            (i, {"q_start": start, "q_goal": [float(x) for x in q]}) for i, q in enumerate(goals)
        ]
    eps = random_perturbations(g["count"], g["norm"], g["dimension"], seed)
    return [(i, {"perturbation": [float(x) for x in e]}) for i, e in enumerate(eps)]


def expand_jobs(study: Study) -> list[Job]:
    """The study's jobs in order. The first job of each combination of listed axis values is
    validated here by LoadScenario(data=...) (a generator's values are vectors the worker's
    LoadScenario checks: an invalid one is that job's failure, not the study's).

    Raises:
        StudyError: an axis value the scenario rejects (names the axis and the value), or two
            jobs that are the same job.
    """
    from rolling_drake.scenarios import LoadScenario

    points = [axis_points(study, a) for a in study.axes]
    combos = list(zip(*points, strict=True)) if study.zip else list(itertools.product(*points))
    base = yaml.safe_load(study.base_yaml)
    n = len(combos) * study.repeat
    children = np.random.SeedSequence(study.seed).spawn(n)
    jobs, seen, checked = [], {}, set()
    for c, combo in enumerate(combos):
        data = copy.deepcopy(base)
        recorded = {}
        for axis, (value, fields) in zip(study.axes, combo, strict=True):
            recorded[axis.name] = value
            for path, v in fields.items():
                set_path(data, path, copy.deepcopy(v))
        text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
        listed = tuple(repr(recorded[a.name]) for a in study.axes if a.generator is None)
        if listed not in checked:
            checked.add(listed)
            try:
                LoadScenario(data=text)
            except ScenarioError as e:
                shown = ", ".join(f"{k} = {v!r}" for k, v in recorded.items())
                raise StudyError(f"axes: the job with {shown} is not a valid scenario: {e}") from e
        for r in range(study.repeat):
            index = c * study.repeat + r
            jid = job_id(study.command, text, r)
            if jid in seen:
                raise StudyError(
                    f"axes: jobs {seen[jid]} and {index} are the same job (same command and "
                    "scenario): an axis repeats a value (use `repeat` for repeated runs)"
                )
            seen[jid] = index
            child = children[index]
            seed = {"entropy": int(child.entropy), "spawn_key": [int(k) for k in child.spawn_key]}
            axes = dict(recorded) | ({"repeat": r} if study.repeat > 1 else {})
            jobs.append(Job(index, jid, study.command, text, axes, seed))
    return jobs
