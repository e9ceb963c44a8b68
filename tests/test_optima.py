"""optimal.optima: terrain ids, the cached and resumable split solver, the shipped optima."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import pytest

import optimal
from baselines.policies.optimal import OptimalPolicy
from baselines.rollout.episode import rollout
from optimal import bundle, cases, optima, store
from tfenv.cost import CostModel

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True)
def _fresh_memory(monkeypatch):
    """Each test starts with an empty in-process store (its solves are fakes or its own)."""
    monkeypatch.setattr(store, "_MEMORY", {})


# ---------------------------------------------------------------------- ids and bad input
def test_terrain_ids_round_trip():
    assert optima.terrain_id("test", 7) == "test-0007"
    assert optima.parse_terrain_id("test-0007") == ("test", 7)
    assert optima.parse_terrain_id("train-0042") == ("train", 42)
    assert optima.parse_terrain_id("paper-2") == ("paper", "paper-2")
    sc = optima.scenario_for("test-0007")
    assert sc.name == "paper-1"
    assert sc.terrain == optimal.optima.TerrainGenerator().sample("test", 7)
    assert sc.initial_altitude_ft == pytest.approx(float(sc.terrain.reference(0.0)))


@pytest.mark.parametrize("bad, words", [
    ("test-0100", "[0, 99]"), ("val-0001", "'train-NNNN'"), ("test-7", "4 digits"),
    ("paper-4", "paper-1"),
])
def test_bad_terrain_ids_name_the_range(bad, words):
    with pytest.raises(ValueError) as info:
        optima.parse_terrain_id(bad)
    assert words in str(info.value)


@pytest.mark.parametrize("split, n, start, words", [
    ("val", 3, 0, "unknown terrain split 'val'"), ("test", 101, 0, "[1, 100]"),
    ("test", 5, 98, "[1, 2]"), ("test", 1, 100, "[0, 99]"), ("test", 0, 0, "[1, 100]"),
    ("train", 1, -1, "[0, 9999]"),
])
def test_solve_split_rejects_bad_ranges(tmp_path, split, n, start, words):
    with pytest.raises(ValueError) as info:
        optima.solve_split(split, n, start, tmp_path)
    assert words in str(info.value)
    assert not (tmp_path / "optima.json").exists()


def test_cli_bad_input_is_one_line_exit_2(capsys, tmp_path):
    from baselines.cli import main

    assert main(["optima", "--split", "test", "--n", "101", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "[1, 100]" in err[0] and err[0].startswith("tfbench optima: error:")


# ---------------------------------------------------------------------- fingerprints
def test_source_fingerprint_ignores_comments_and_docstrings(tmp_path):
    a, b, c = tmp_path / "a.py", tmp_path / "b.py", tmp_path / "c.py"
    a.write_text('"""Module doc."""\n\ndef f(x):\n    """Doc."""\n    return 2 * x  # two\n')
    b.write_text('"""Another doc."""\n# a comment\n\ndef f(x):\n    return 2 * x\n')
    c.write_text('"""Module doc."""\n\ndef f(x):\n    """Doc."""\n    return 3 * x\n')
    assert optima.source_fingerprint(a) == optima.source_fingerprint(b)
    assert optima.source_fingerprint(a) != optima.source_fingerprint(c)


def test_problem_fingerprint_covers_model_cost_terrain_and_solver():
    names = {(p.parent.name, p.name) for p in optima.problem_sources()}
    for must in [("tfenv", "aircraft.py"), ("tfenv", "dynamics.py"), ("tfenv", "cost.py"),
                 ("tfenv", "terrain.py"), ("tfenv", "scenarios.py"), ("optimal", "solver.py"),
                 ("optimal", "problem.py"), ("optimal", "start.py"), ("optimal", "checks.py"),
                 ("optimal", "switching.py"), ("optimal", "multistart.py"),
                 ("optimal", "inverse_dynamics.py"), ("optimal", "spline.py")]:
        assert must in names
    for never in ["optima.py", "plots.py", "cli.py", "store.py", "bundle.py", "batch.py",
                  "cases.py", "resolve.py"]:
        assert ("optimal", never) not in names


def test_an_unused_definition_in_a_model_module_leaves_the_fingerprint(tmp_path, monkeypatch):
    # tfenv's model modules are hashed without the definitions no hashed source mentions: a new
    # helper there (tfenv.terrain.from_dem, parse_terrain_id) does not mark the optima stale
    import tfenv

    copy = tmp_path / "tfenv"
    shutil.copytree(Path(tfenv.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(tfenv, "__file__", str(copy / "__init__.py"))

    def fingerprint():
        cases.problem_fingerprint.cache_clear()
        return cases.problem_fingerprint()

    try:
        before = fingerprint()
        terrain = copy / "terrain.py"
        source = terrain.read_text()
        terrain.write_text(source + "\n\ndef from_dem(path):\n    return path\n")
        assert fingerprint() == before
        # a change to what the solver uses moves it
        terrain.write_text(source.replace("value + self.clearance_ft", "value + 2 * self.clearance_ft"))
        assert fingerprint() != before
    finally:
        cases.problem_fingerprint.cache_clear()


def test_solution_key_moves_with_phi_ell_terrain_and_code(monkeypatch):
    key = optima.solution_key("test-0003")
    assert optima.solution_key("test-0003") == key
    assert optima.solution_key(optima.scenario_for("test-0003"), CostModel()) == key
    assert optima.solution_key("test-0004") != key
    assert optima.solution_key("test-0003", CostModel(phi=0.4)) != key
    assert optima.solution_key("test-0003", CostModel(length_scale_ft=1.0)) != key
    assert optima.solution_key("test-0003", kind="smooth") != key
    monkeypatch.setattr(cases, "problem_fingerprint", lambda: "another solver")
    assert optima.solution_key("test-0003") != key


def test_solution_key_covers_every_field_of_the_cost_model_that_moves_j_star():
    # issue 25 row 17: the key hashed phi and ell only, so an optimum priced over the default
    # tolerance box was reused for terminal_tolerance_mach=0.005; every field of CostModel
    # either moves the key or is named as one that cannot move J* (the crash penalties)
    import dataclasses

    key = optima.solution_key("paper-1")
    for field in dataclasses.fields(CostModel):
        value = getattr(CostModel(), field.name)
        changed = CostModel(**{field.name: value * 0.5 if value else 0.5})
        moved = optima.solution_key("paper-1", changed) != key
        assert moved == (field.name not in cases.NOT_J_STAR_FIELDS), field.name
    assert optima.solution_key("paper-1", CostModel(terminal_tolerance_mach=0.005)) != key


def test_solution_key_is_the_scenarios_content_not_its_name():
    sc = optima.scenario_for("test-0003")
    key = optima.solution_key(sc)
    assert optima.solution_key(dataclasses.replace(sc, name="renamed")) == key
    assert optima.solution_key(dataclasses.replace(sc, initial_speed_fps=sc.initial_speed_fps + 1)) != key
    heavier = dataclasses.replace(sc.aircraft, weight_lb=sc.aircraft.weight_lb + 1.0)
    assert optima.solution_key(dataclasses.replace(sc, aircraft=heavier)) != key


# ---------------------------------------------------------------------- the shipped optima
def test_shipped_optima_match_the_installed_code():
    """Fails, naming the regeneration command, when the model, cost or solver moved J*."""
    try:
        optima.check_shipped()
    except optima.StaleOptimaError as exc:
        pytest.fail(str(exc))


def test_shipped_ids_are_the_contract_and_all_solved():
    ids = optima.shipped_ids()
    assert ids == (tuple(f"test-{i:04d}" for i in range(100)) + ("paper-1", "paper-2", "paper-3")
                   + tuple(f"extreme-test-{i:04d}" for i in range(100)))
    assert ids == optima.SHIPPED_IDS
    manifest = optima.check_shipped()
    failed = {t: s["message"] for t, s in manifest["summaries"].items() if not s["success"]}
    # beyond the flyability bounds the judge may refuse an optimum: shipped as refused, the
    # terrain's yardstick is its certified flight (tests/test_flights.py)
    assert all(t.startswith("extreme-test-") for t in failed), failed
    assert len(failed) <= 5
    assert manifest["phi"] == 0.5 and manifest["length_scale_ft"] == 30.0
    size = sum((optima.DATA_DIR / name).stat().st_size for name in (optima.MANIFEST_NAME,
                                                                    optima.ARRAYS_NAME))
    assert size < 4_500_000


def test_shipped_optimum_is_a_full_result():
    r = optima.shipped_optimum("test-0007")
    assert isinstance(r, optimal.OptimalResult) and r.success
    assert r.scenario == "paper-1" and r.phi == 0.5 and r.length_scale_ft == 30.0
    sc = optima.shipped_scenario("test-0007")
    assert r.x_ft[-1] == pytest.approx(sc.final_downrange_ft, abs=1.0)
    assert r.deviation_ft[0] == pytest.approx(0.0, abs=1.0)
    assert r.node_x_ft.dtype.kind == "f" and r.node_x_ft.size == r.node_deviation_ft.size
    assert optima.priced_cost(r) >= r.cost > 0
    with pytest.raises(ValueError, match="test-0099"):
        optima.shipped_optimum("test-0100")
    with pytest.raises(ValueError, match="test-0000"):
        optima.shipped_optimum("train-0001")


def _copy_bundle(tmp_path):
    for name in (optima.MANIFEST_NAME, optima.ARRAYS_NAME):
        shutil.copy(optima.DATA_DIR / name, tmp_path / name)
    return tmp_path


def test_stale_bundle_raises_with_the_regeneration_command(tmp_path):
    directory = _copy_bundle(tmp_path)
    assert optima.shipped_optimum("paper-1", directory).success
    manifest = json.loads((directory / optima.MANIFEST_NAME).read_text())
    manifest["problem_fingerprint"] = "0" * 64
    (directory / optima.MANIFEST_NAME).write_text(json.dumps(manifest))
    bundle._bundle.cache_clear()
    with pytest.raises(optima.StaleOptimaError) as info:
        optima.shipped_optimum("paper-1", directory)
    assert isinstance(info.value, ValueError)
    assert optima.REGENERATE_COMMAND in str(info.value)
    with pytest.raises(optima.StaleOptimaError, match="tfbench optima --ship"):
        optima.shipped_ids(tmp_path / "nowhere")


@pytest.mark.parametrize("terrain", ["test-0001", "test-0050", "paper-2"])
def test_resolving_a_shipped_optimum_agrees_within_0p1_percent(terrain):
    shipped = optima.shipped_optimum(terrain)
    fresh = optima.solve_optimum(optima.scenario_for(terrain))
    assert fresh.success, fresh.message
    assert abs(optima.priced_cost(fresh) - optima.priced_cost(shipped)) \
        <= 1e-3 * optima.priced_cost(shipped)


@pytest.mark.parametrize("terrain", ["test-0003", "paper-1"])
def test_optimal_policy_reflies_a_shipped_optimum_within_0p5_percent(terrain):
    shipped = optima.shipped_optimum(terrain)
    sc = optima.shipped_scenario(terrain)
    kwargs = {"scenario": sc.name} if terrain.startswith("paper") else \
        {"scenario": "paper-1", "terrain": sc.terrain}
    env = gym.make("TerrainFollow-v0", **kwargs)
    flight = rollout(env, OptimalPolicy(shipped, scenario=sc), seed=0)
    env.close()
    assert flight.event == "arrived"
    j_star = optima.priced_cost(shipped)
    assert abs(-flight.episode_return - j_star) <= 5e-3 * j_star
    assert flight.terminal_penalty == 0.0  # arrives inside the box
    assert shipped.brake.max() > 0.5  # the shipped J* is the relaxed (chattering) optimum


# ---------------------------------------------------------------------- caching and resuming
class _FakeSolver:
    """Returns shipped optima in place of solves; raises on the call numbered ``fail_at``."""

    def __init__(self, fail_at=None, exception=KeyboardInterrupt):
        self.calls = []
        self.fail_at = fail_at
        self.exception = exception

    def __call__(self, scenario, phi=None, length_scale_ft=None, cost_model=None):
        self.calls.append(scenario.terrain.name)
        if self.fail_at is not None and len(self.calls) == self.fail_at:
            raise self.exception("injected")
        index = int(scenario.terrain.name.split("-")[1])
        return optima.shipped_optimum(f"test-{index:04d}")


def test_an_interrupted_run_loses_nothing_and_resumes(tmp_path, monkeypatch):
    fake = _FakeSolver(fail_at=3)
    monkeypatch.setattr(store, "solve_optimum", fake)
    with pytest.raises(KeyboardInterrupt):
        optima.solve_split("test", 4, 0, tmp_path, jobs=1)
    saved = json.loads((tmp_path / "optima.json").read_text())
    assert [r["terrain"] for r in saved["records"]] == ["test-0000", "test-0001"]
    assert len(list((tmp_path / "solutions").glob("*.json"))) == 2
    assert not list((tmp_path / "solutions").glob(".tmp-*"))

    again = _FakeSolver()
    monkeypatch.setattr(store, "solve_optimum", again)
    records = optima.solve_split("test", 4, 0, tmp_path, jobs=1)
    assert len(again.calls) == 2  # only the two unfinished terrains are solved
    assert [r["cached"] for r in records] == [True, True, False, False]
    assert [r["terrain"] for r in records] == [f"test-{i:04d}" for i in range(4)]
    shipped = optima.shipped_optimum("test-0000")
    assert records[0]["cost"] == pytest.approx(shipped.cost, rel=1e-12)
    saved = json.loads((tmp_path / "optima.json").read_text())
    assert saved["completed"] == 4 and saved["succeeded"] == 4


def test_a_failed_solve_is_a_record_with_its_reason(tmp_path, monkeypatch):
    monkeypatch.setattr(store, "solve_optimum", _FakeSolver(fail_at=2, exception=RuntimeError))
    records = optima.solve_split("test", 3, 0, tmp_path, jobs=1)
    assert [r["success"] for r in records] == [True, False, True]
    assert "RuntimeError: injected" in records[1]["message"]
    for field in ("terrain", "success", "cost", "priced_cost", "time_of_flight_s",
                  "switch_points_ft", "solve_time_s", "iterations", "message"):
        assert all(field in r for r in records)
    saved = json.loads((tmp_path / "optima.json").read_text())
    assert len(saved["records"]) == 3 and saved["succeeded"] == 2


def test_each_out_dir_is_its_own_cache(tmp_path, monkeypatch):
    # an optimum this process holds is not "cached" in another --out: it is written there
    monkeypatch.setattr(store, "solve_optimum", _FakeSolver())
    optima.solve_split("test", 1, 4, tmp_path / "a", jobs=1)
    records = optima.solve_split("test", 1, 4, tmp_path / "b", jobs=1)
    assert not records[0]["cached"]
    assert len(list((tmp_path / "b" / "solutions").glob("test-0004.optimal.*.json"))) == 1


def test_a_stale_cache_entry_is_solved_again(tmp_path, monkeypatch):
    monkeypatch.setattr(store, "solve_optimum", _FakeSolver())
    optima.solve_split("test", 1, 5, tmp_path, jobs=1)
    monkeypatch.setattr(cases, "problem_fingerprint", lambda: "another solver")
    fake = _FakeSolver()
    monkeypatch.setattr(store, "solve_optimum", fake)
    records = optima.solve_split("test", 1, 5, tmp_path, jobs=1)
    assert fake.calls and not records[0]["cached"]


def _start_optima(tmp_path, start: int, n: int):
    """`tfbench optima` on test terrains [start, start + n) with 2 workers, in a session of its
    own: (the process, its command, its environment)."""
    command = [sys.executable, "-m", "baselines.cli", "optima", "--split", "test", "--start",
               str(start), "--n", str(n), "--jobs", "2", "--out", str(tmp_path), "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(command, env=env, cwd=REPO, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return proc, command, env


@pytest.mark.slow
def test_a_killed_parallel_run_resumes_from_its_cache(tmp_path):
    """The real thing: a spawned pool, SIGKILLed after its first solution, then rerun."""
    proc, command, env = _start_optima(tmp_path, start=10, n=3)
    def finished():  # complete cache entries (not the hidden temporary files of a write)
        return {p.name for p in (tmp_path / "solutions").glob("test-*.json")}

    deadline = time.monotonic() + 300
    while not finished() and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first = finished()
    assert first
    done = subprocess.run(command, env=env, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    saved = json.loads((tmp_path / "optima.json").read_text())
    assert saved["completed"] == 3 and saved["succeeded"] == 3
    cached = {r["terrain"] for r in saved["records"] if r["cached"]}
    assert {name.split(".")[0] for name in first} <= cached


def _children(pid: int) -> set[int]:
    """The pool workers among the processes whose parent is ``pid`` (from /proc)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
            cmdline = (stat.parent / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(text.rpartition(")")[2].split()[1])
        if ppid == pid and b"spawn_main" in cmdline:
            found.add(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table in /proc")
def test_killing_the_main_process_ends_its_workers(tmp_path):
    # issue 25 row 15: SIGKILL to the main process of `tfbench optima --n 4 --jobs 2` left the
    # worker processes solving on; they now end with their parent (optimal.batch._init_worker)
    proc, _, _ = _start_optima(tmp_path, start=20, n=4)
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 300
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            workers |= _children(proc.pid)
            time.sleep(0.2)
        assert len(workers) == 2
        time.sleep(3.0)  # let them import the solver and start solving
        os.kill(proc.pid, signal.SIGKILL)  # the main process only: its workers are orphaned
        proc.wait()
        deadline = time.monotonic() + 120
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not [w for w in workers if _alive(w)]
    finally:
        for w in workers:
            with contextlib.suppress(OSError):
                os.kill(w, signal.SIGKILL)
        with contextlib.suppress(OSError):
            os.killpg(proc.pid, signal.SIGKILL)
