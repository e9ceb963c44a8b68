"""The shipped optima: the store's read-only layer in ``optimal/data/``.

The package ships the optima of ``test-0000`` .. ``test-0099``, of the three paper cases and of
``extreme-test-0000`` .. ``extreme-test-0099`` (:data:`SHIPPED_IDS`, the environment's defaults)
as ``optima.json`` (settings, the :func:`optimal.cases.problem_fingerprint`, each id's
:func:`optimal.cases.solution_key` and scalar summary) and ``optima.npz`` (the exact parameters
in float64, the arrays thinned to every :data:`ARRAY_STRIDE`-th point in float32).
:func:`shipped_optimum` returns one as an :class:`optimal.OptimalResult` without a solver run,
after checking that the installed sources still hash to the stored fingerprint and that the id's
terrain still has the stored key; otherwise it raises :class:`StaleOptimaError`, which names
:data:`REGENERATE_COMMAND`. :func:`shipped_id_of_key` is how :mod:`optimal.store` finds a
shipped optimum by key.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
from pathlib import Path

import numpy as np

from optimal.cases import TERRAIN_START, problem_fingerprint, scenario_for, solution_key
from optimal.multistart import SOLVE_OPTIONS
from optimal.result import ARRAY_FIELDS, PARAMETER_FIELDS, SCALAR_FIELDS, OptimalResult, _atomic_write
from tfenv.cost import CostModel
from tfenv.generator import terrain_id
from tfenv.scenarios import PAPER_CASES, Scenario

__all__ = ["REGENERATE_COMMAND", "SHIPPED_IDS", "StaleOptimaError", "DATA_DIR", "write_bundle",
           "check_shipped", "shipped_ids", "shipped_scenario", "shipped_optimum",
           "shipped_id_of_key"]

#: The one command that regenerates the shipped optima (named by :class:`StaleOptimaError`).
REGENERATE_COMMAND = "tfbench optima --ship"
#: Terrains of the test split whose optima the package ships.
SHIPPED_TEST_TERRAINS = 100
#: Terrains of the extreme tier's test split whose optima the package ships (the ``extreme``
#: track's; an optimum that its judge did not accept is shipped as such, with ``success``
#: False: that terrain's yardstick is its certified flight, :mod:`optimal.flights`).
SHIPPED_EXTREME_TERRAINS = 100
SHIPPED_IDS = (tuple(terrain_id("test", i) for i in range(SHIPPED_TEST_TERRAINS)) + PAPER_CASES
               + tuple(f"extreme-{terrain_id('test', i)}" for i in range(SHIPPED_EXTREME_TERRAINS)))
DATA_DIR = Path(__file__).resolve().parent / "data"
MANIFEST_NAME, ARRAYS_NAME = "optima.json", "optima.npz"
#: 2: the manifest holds each id's solution key (``keys``).
BUNDLE_FORMAT = 2
#: Every ARRAY_STRIDE-th point of the 25 ft output grid is shipped (float32): the arrays are
#: for plots and summaries; the re-flight reads the exact parameters (float64).
ARRAY_STRIDE = 8
#: Arrays the shipped bundle does not store: they follow from the others and the scenario.
DERIVED_ARRAYS = ("mach", "reference_altitude_ft", "ground_ft", "deviation_ft")


class StaleOptimaError(ValueError):
    """The shipped optima do not match the installed model, cost, terrain or solver sources."""


def _coarse_indices(n: int) -> np.ndarray:
    idx = np.arange(0, n, ARRAY_STRIDE)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def write_bundle(results: dict, directory=DATA_DIR, merge: bool = False) -> tuple[Path, Path]:
    """Write ``optima.json`` (fingerprint, settings, keys, scalar summaries) and ``optima.npz``.

    ``results`` maps ids to :class:`OptimalResult` solved with the environment's cost model;
    the exact parameters are stored as float64, the arrays every :data:`ARRAY_STRIDE`-th point
    as float32, without :data:`DERIVED_ARRAYS`. ``merge=True`` keeps the ids of the bundle
    already in ``directory`` that ``results`` does not replace, as stored (it must match the
    installed code: :func:`check_shipped`), so a tier's optima can be added without solving the
    others again.
    """
    directory = Path(directory)
    arrays, summaries, keys, ids = {}, {}, {}, []
    if merge:
        manifest = check_shipped(directory)
        _, stored = _bundle(str(directory))
        ids = [t for t in manifest["ids"] if t not in results]
        summaries = {t: manifest["summaries"][t] for t in ids}
        keys = {t: manifest["keys"][t] for t in ids}
        arrays = {name: value for name, value in stored.items() if name.split("/")[0] in ids}
    for terrain, result in results.items():
        summary = result.summary()
        summary.pop("piecewise_linear", None)
        summaries[terrain] = summary
        keys[terrain] = solution_key(terrain)
        ids.append(terrain)
        for name in PARAMETER_FIELDS:
            if name in result.parameters:
                arrays[f"{terrain}/{name}"] = np.asarray(result.parameters[name], dtype=np.float64)
        keep = _coarse_indices(len(result.arrays["x_ft"]))
        for name in ARRAY_FIELDS:
            if name not in DERIVED_ARRAYS:
                arrays[f"{terrain}/{name}"] = np.asarray(result.arrays[name])[keep].astype(np.float32)
    manifest = {
        "format": BUNDLE_FORMAT, "problem_fingerprint": problem_fingerprint(),
        "regenerate": REGENERATE_COMMAND, "phi": CostModel.phi,
        "length_scale_ft": CostModel.length_scale_ft, "start_on_procedural_terrain": TERRAIN_START,
        "solve_options": SOLVE_OPTIONS, "array_stride": ARRAY_STRIDE, "ids": ids,
        "keys": keys, "summaries": summaries,
    }
    npz_path, json_path = directory / ARRAYS_NAME, directory / MANIFEST_NAME
    _atomic_write(str(npz_path), lambda handle: np.savez_compressed(handle, **arrays), binary=True)
    text = json.dumps(manifest, indent=0, sort_keys=True) + "\n"
    _atomic_write(str(json_path), lambda handle: handle.write(text), binary=False)
    for path in (npz_path, json_path):  # package data: readable by all (mkstemp makes 0600)
        os.chmod(path, 0o644)
    _bundle.cache_clear()
    return json_path, npz_path


@functools.lru_cache(maxsize=2)
def _bundle(directory: str) -> tuple[dict, dict]:
    directory = Path(directory)
    json_path, npz_path = directory / MANIFEST_NAME, directory / ARRAYS_NAME
    if not (json_path.exists() and npz_path.exists()):
        raise StaleOptimaError(f"no shipped optima in {directory} ({MANIFEST_NAME}, {ARRAYS_NAME}); "
                               f"generate them with `{REGENERATE_COMMAND}`")
    manifest = json.loads(json_path.read_text(encoding="utf-8"))
    with np.load(npz_path, allow_pickle=False) as data:
        arrays = {name: np.array(data[name]) for name in data.files}
    return manifest, arrays


def check_shipped(directory=DATA_DIR) -> dict:
    """The shipped manifest, after checking it against the installed sources.

    Raises
    ------
    StaleOptimaError
        The data are missing, of another format, or were solved with other problem sources
        (the message names :data:`REGENERATE_COMMAND`).
    """
    manifest, _ = _bundle(str(directory))
    if manifest.get("format") != BUNDLE_FORMAT:
        raise StaleOptimaError(f"the shipped optima in {directory} have format {manifest.get('format')}, "
                               f"this code reads {BUNDLE_FORMAT}; regenerate them with "
                               f"`{REGENERATE_COMMAND}`")
    stored, current = manifest.get("problem_fingerprint"), problem_fingerprint()
    if stored != current:
        raise StaleOptimaError(
            f"the shipped optima in {directory} were solved with other model, cost, terrain or "
            f"solver sources (fingerprint {str(stored)[:12]}, installed code {current[:12]}): "
            f"their J* may be wrong; regenerate them with `{REGENERATE_COMMAND}`")
    return manifest


def shipped_ids(directory=DATA_DIR) -> tuple[str, ...]:
    """The ids of the shipped optima (:data:`SHIPPED_IDS`: the test split's first 100, the paper
    cases, the extreme tier's first 100 test terrains)."""
    return tuple(check_shipped(directory)["ids"])


def shipped_id_of_key(key: str, directory=DATA_DIR) -> str | None:
    """The shipped id whose optimum has solution key ``key``, or None.

    Raises
    ------
    StaleOptimaError
        As :func:`check_shipped`.
    """
    manifest = check_shipped(directory)
    return {k: terrain for terrain, k in manifest["keys"].items()}.get(key)


def shipped_scenario(terrain: str) -> Scenario:
    """The scenario a shipped optimum was solved for (give it to
    :class:`baselines.optimal_policy.OptimalPolicy`)."""
    return scenario_for(terrain)


def shipped_optimum(terrain: str, directory=DATA_DIR) -> OptimalResult:
    """The shipped optimum of ``terrain`` (an id of :func:`shipped_ids`), without a solver run.

    Its ``scenario`` field is the case name (``paper-1`` on test terrains, as a fresh solve's);
    fly it with ``OptimalPolicy(result, scenario=shipped_scenario(terrain))``.

    Raises
    ------
    StaleOptimaError
        The shipped data do not match the installed code (:func:`check_shipped`), or the id's
        scenario is not the one solved (another terrain generator).
    ValueError
        ``terrain`` is not a shipped id.
    """
    manifest = check_shipped(directory)
    if terrain not in manifest["ids"]:
        raise ValueError(f"no shipped optimum for {terrain!r}: shipped are {SHIPPED_IDS[0]} .. "
                         f"{SHIPPED_IDS[SHIPPED_TEST_TERRAINS - 1]}, {', '.join(PAPER_CASES)} and "
                         f"{SHIPPED_IDS[-SHIPPED_EXTREME_TERRAINS]} .. {SHIPPED_IDS[-1]}")
    if manifest["keys"].get(terrain) != solution_key(terrain):
        raise StaleOptimaError(f"the shipped optimum of {terrain} was solved for another scenario "
                               f"or cost (its key differs): regenerate them with `{REGENERATE_COMMAND}`")
    _, stored = _bundle(str(directory))
    summary = dict(manifest["summaries"][terrain])
    parameters = {name: stored[f"{terrain}/{name}"].copy() for name in PARAMETER_FIELDS
                  if f"{terrain}/{name}" in stored}
    arrays = {name: stored[f"{terrain}/{name}"].astype(np.float64) for name in ARRAY_FIELDS
              if name not in DERIVED_ARRAYS}
    sc = scenario_for(terrain)
    x = arrays["x_ft"]
    arrays["mach"] = arrays["speed_fps"] / sc.aircraft.speed_of_sound_fps
    arrays["reference_altitude_ft"] = np.asarray(sc.terrain.reference(x), dtype=float)
    arrays["ground_ft"] = np.asarray(sc.terrain.ground(x), dtype=float)
    arrays["deviation_ft"] = arrays["altitude_ft"] - arrays["reference_altitude_ft"]
    fields = {name: summary[name] for name in SCALAR_FIELDS if name in summary}
    known = {f.name for f in dataclasses.fields(OptimalResult)}
    fields = {k: v for k, v in fields.items() if k in known}
    return OptimalResult(**fields, arrays=arrays, parameters=parameters, piecewise_linear=None)
