"""What a solution answers: case ids and their scenarios, the problem fingerprint, the key.

A *case* is a paper case (``paper-1`` .. ``paper-3``) or a terrain of a frozen split
(``test-0007``, the id format of :func:`tfenv.generator.terrain_id`) flown from the
:data:`TERRAIN_START` start. Every optimum the package stores is filed under
:func:`solution_key`: a hash of what moves J* and nothing else,

- the scenario by content (the terrain's fingerprint, the start and terminal state, the packed
  aircraft), not by name;
- every field of the cost model that prices the optimum (:func:`pricing_fields`: phi, ell,
  the terminal tolerances, weight, quadratic range and bound; not the crash penalties, which an
  arrival never pays);
- the kind of optimum (:data:`KINDS`: the relaxed yardstick or the smooth one);
- :func:`problem_fingerprint`, a hash of the sources that define the problem and its solver.

The fingerprint hashes Python sources by their syntax tree (comments, docstrings and layout do
not move it). In the model's modules of :mod:`tfenv` a top-level function or class that no
hashed source mentions is left out: it cannot move J* (a new helper of the environment in
``tfenv/terrain.py`` leaves the shipped optima valid); everything else there counts.
"""

from __future__ import annotations

import ast
import collections
import dataclasses
import functools
import hashlib
import json
import re
from pathlib import Path

import numpy as np

from tfenv.cost import CostModel
from tfenv.generator import TerrainGenerator, generated_terrain, parse_generated_id, terrain_id
from tfenv.scenarios import PAPER_CASES, Scenario, get_scenario

__all__ = ["TERRAIN_START", "KINDS", "NOT_J_STAR_FIELDS", "terrain_id", "parse_terrain_id",
           "scenario_for", "pricing_fields", "solution_key", "case_label",
           "source_fingerprint", "problem_sources", "problem_fingerprint"]

#: The start flown on procedural terrains (TerrainFollowRandom-v0 and the evaluation's test set).
TERRAIN_START = "paper-1"
#: The kinds of optimum the store keeps: ``optimal`` (the relaxed optimum by multi-start, the
#: yardstick J*: :func:`optimal.multistart.solve_optimum`) and ``smooth`` (no chattering brake:
#: :func:`optimal.multistart.solve_smooth_optimum`).
KINDS = ("optimal", "smooth")
#: Fields of :class:`tfenv.cost.CostModel` that do not move J*: the crash penalties (an optimum
#: arrives; the solver never reads them). Every other field is part of :func:`solution_key`.
NOT_J_STAR_FIELDS = ("crash_penalty", "crash_penalty_per_distance", "crash_reference_speed_fps",
                     "crash_reference_deviation")
#: Version of the key's layout (bump when :func:`solution_key` hashes other things).
KEY_FORMAT = 2

#: tfenv modules that define the problem (model, cost and terminal set, terrains, scenarios).
_TFENV_SOURCES = ("aircraft.py", "dynamics.py", "cost.py", "terrain.py", "generator.py", "scenarios.py")
#: optimal modules that do not define J* (every other optimal/*.py counts as the solver).
#: flights.py: a certified flight is re-flown in the environment where it is used
#: (:func:`optimal.flights.certified_cost`), so no fingerprint is needed to keep it true.
_NOT_PROBLEM = ("__init__.py", "cli.py", "plots.py", "optima.py", "result.py",
                "cases.py", "bundle.py", "store.py", "batch.py", "resolve.py", "flights.py")


# ---------------------------------------------------------------------- cases
def parse_terrain_id(terrain: str) -> tuple[str, int | str]:
    """``("test", 7)`` for ``test-0007``, ``("paper", "paper-1")`` for ``paper-1``.

    The terrain ids are :func:`tfenv.generator.parse_generated_id`'s, a difficulty's terrains
    included (``extreme-test-0007`` is ``("extreme-test", 7)``); this adds the paper cases.

    Raises
    ------
    ValueError
        Not an id, an unknown split or an index outside the split (the message names the range).
    """
    if terrain in PAPER_CASES:
        return "paper", terrain
    try:
        difficulty, split, index = parse_generated_id(terrain)
        return (split if difficulty is None else f"{difficulty}-{split}"), index
    except ValueError as exc:
        if "index" in str(exc):
            raise
        raise ValueError(f"{exc}; or one of {', '.join(PAPER_CASES)}") from None


def check_range(split: str, start: int, n: int) -> int:
    """Validate terrains [start, start + n) of ``split``; return the split's size."""
    size = TerrainGenerator().split_size(split)  # ValueError for an unknown split
    if not 0 <= start < size:
        raise ValueError(f"terrain index must be in [0, {size - 1}] for split {split!r}, got {start}")
    if not 1 <= n <= size - start:
        raise ValueError(f"the number of terrains must be in [1, {size - start}] for split {split!r} "
                         f"from index {start} (the split has {size}), got {n}")
    return size


def scenario_for(terrain: str) -> Scenario:
    """The scenario an id names: a paper case, or the ``paper-1`` start on a split's terrain
    (``test-0007``, or a difficulty's: ``extreme-test-0007``)."""
    split, index = parse_terrain_id(terrain)
    if split == "paper":
        return get_scenario(index)
    return get_scenario(TERRAIN_START, terrain=generated_terrain(terrain))


# ---------------------------------------------------------------------- the key
def pricing_fields(cost_model: CostModel | None = None) -> dict:
    """The fields of ``cost_model`` that move J* (all but :data:`NOT_J_STAR_FIELDS`)."""
    cm = cost_model or CostModel()
    return {f.name: float(getattr(cm, f.name)) for f in dataclasses.fields(CostModel)
            if f.name not in NOT_J_STAR_FIELDS}


def _scenario_fields(scenario: Scenario) -> list:
    """The scenario by content: terrain fingerprint, start and terminal state, packed aircraft."""
    aircraft = hashlib.sha256()
    for part in scenario.model_arrays():
        aircraft.update(np.ascontiguousarray(part, dtype=np.float64).tobytes())
    return [scenario.terrain.fingerprint(), float(scenario.initial_altitude_ft),
            float(scenario.initial_speed_fps), float(scenario.initial_flight_path_deg),
            float(scenario.final_speed_fps), float(scenario.final_flight_path_deg),
            aircraft.hexdigest()]


def solution_key(case: Scenario | str, cost_model: CostModel | None = None,
                 kind: str = "optimal") -> str:
    """The key of the optimum of ``case`` (a :class:`Scenario` or an id) under ``cost_model``.

    Raises
    ------
    ValueError
        An unknown ``kind`` (:data:`KINDS`) or a bad id.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    scenario = scenario_for(case) if isinstance(case, str) else case
    text = json.dumps([KEY_FORMAT, kind, _scenario_fields(scenario), pricing_fields(cost_model),
                       problem_fingerprint()], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def case_label(scenario: Scenario) -> str:
    """A readable file-name label of a scenario: its terrain's name (``test-0007``) for the
    procedural start, else the scenario's name (``paper-2``); the key tells them apart."""
    name = scenario.terrain.name if scenario.name == TERRAIN_START else scenario.name
    if scenario.terrain.name == "paper":
        name = scenario.name
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)) or "case"


# ---------------------------------------------------------------------- the fingerprint
def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return tree


def _stable_dump(node) -> str:
    """A dump of an AST that skips empty fields and positions (stable across Python versions)."""
    if isinstance(node, ast.AST):
        parts = []
        for name in node._fields:
            value = getattr(node, name, None)
            if value is None or value == []:
                continue
            parts.append(f"{name}={_stable_dump(value)}")
        return f"{type(node).__name__}({','.join(parts)})"
    if isinstance(node, list):
        return "[" + ",".join(_stable_dump(v) for v in node) + "]"
    return repr(node)


def _tree(path) -> ast.Module:
    return _strip_docstrings(ast.parse(Path(path).read_text(encoding="utf-8")))


def source_fingerprint(path) -> str:
    """SHA-256 of a Python file's code: comments, blank lines, layout and docstrings ignored."""
    return hashlib.sha256(_stable_dump(_tree(path)).encode()).hexdigest()


def _mentions(node) -> collections.Counter:
    """How often each name is mentioned under ``node`` (names, attributes, imported names)."""
    counts = collections.Counter()
    for n in ast.walk(node):
        if isinstance(n, ast.Name):
            counts[n.id] += 1
        elif isinstance(n, ast.Attribute):
            counts[n.attr] += 1
        elif isinstance(n, ast.alias):
            counts[n.name.rpartition(".")[2]] += 1
    return counts


def _without_unmentioned(tree: ast.Module, mentions: collections.Counter) -> ast.Module:
    """``tree`` less its top-level functions and classes that ``mentions`` counts only inside
    themselves (no hashed source uses them)."""
    kept = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) \
                and mentions[node.name] - _mentions(node)[node.name] <= 0:
            continue
        kept.append(node)
    tree.body = kept
    return tree


def problem_sources() -> list[Path]:
    """The files :func:`problem_fingerprint` hashes."""
    import tfenv

    tfenv_dir = Path(tfenv.__file__).resolve().parent
    optimal_dir = Path(__file__).resolve().parent
    files = [tfenv_dir / name for name in _TFENV_SOURCES]
    files += sorted(tfenv_dir.glob("data/*.json"))
    files += sorted(p for p in optimal_dir.glob("*.py") if p.name not in _NOT_PROBLEM)
    return files


@functools.lru_cache(maxsize=1)
def problem_fingerprint() -> str:
    """SHA-256 of what defines the optimum: model, cost, terrains, scenarios, solver, multi-start.

    Python sources are hashed by their syntax tree (:func:`source_fingerprint`: a comment or
    docstring does not move it), the model's tfenv modules without the definitions no hashed
    source mentions (the module docstring); data files by their parsed JSON.
    """
    paths = problem_sources()
    trees = {path: _tree(path) for path in paths if path.suffix == ".py"}
    mentions = sum((_mentions(tree) for tree in trees.values()), collections.Counter())
    digest = hashlib.sha256()
    for path in paths:
        digest.update(path.name.encode())
        if path.suffix == ".json":
            data = json.loads(path.read_text(encoding="utf-8"))
            digest.update(json.dumps(data, sort_keys=True).encode())
            continue
        tree = trees[path]
        if path.parent.name == "tfenv":
            tree = _without_unmentioned(tree, mentions)
        digest.update(hashlib.sha256(_stable_dump(tree).encode()).hexdigest().encode())
    return digest.hexdigest()
