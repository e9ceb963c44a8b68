"""The self-invalidating Numba cache of tfenv._jit."""

import subprocess
import sys
from pathlib import Path

import pytest

import tfenv._jit as jit


def test_cached_kernels_are_dropped_when_a_kernel_source_changes(tmp_path):
    root = tmp_path
    for pkg in ("tfenv", "optimal"):
        (root / pkg / "__pycache__").mkdir(parents=True)
        (root / pkg / "kernels.py").write_text("x = 1\n")
        (root / pkg / "__pycache__" / "kernels.f-1.py311.nbi").write_text("index")
        (root / pkg / "__pycache__" / "kernels.f-1.py311.1.nbc").write_text("code")
    tfenv, optimal = root / "tfenv", root / "optimal"

    def check():  # as on import of tfenv and on the first kernel of the package downstream
        jit._drop_stale_cache(tfenv, tfenv=tfenv)
        jit._drop_stale_cache(optimal, tfenv=tfenv)

    check()  # no stamp yet: everything cached is dropped, the stamps written
    assert not list(root.glob("*/__pycache__/*.nb[ic]"))
    assert (tfenv / "__pycache__" / jit._STAMP).exists()
    assert (optimal / "__pycache__" / jit._STAMP).exists()
    (optimal / "__pycache__" / "kernels.f-1.py311.nbi").write_text("index")
    (tfenv / "__pycache__" / "kernels.f-1.py311.nbi").write_text("index")
    check()  # unchanged sources: the cache stays
    assert (optimal / "__pycache__" / "kernels.f-1.py311.nbi").exists()
    (optimal / "kernels.py").write_text("x = 3\n")
    check()  # a changed kernel downstream: its package's cache is dropped, tfenv's stays
    assert not (optimal / "__pycache__" / "kernels.f-1.py311.nbi").exists()
    assert (tfenv / "__pycache__" / "kernels.f-1.py311.nbi").exists()
    (optimal / "__pycache__" / "kernels.f-1.py311.nbi").write_text("index")
    (tfenv / "kernels.py").write_text("x = 2\n")
    check()  # a changed callee in tfenv: dropped in both packages
    assert not list(root.glob("*/__pycache__/*.nb[ic]"))


def test_the_package_of_a_kernel_is_checked_on_its_first_decoration(monkeypatch):
    seen = []
    monkeypatch.setattr(jit, "_checked", set())
    monkeypatch.setattr(jit, "_drop_stale_cache", seen.append)

    def kernel(x):
        return x + 1.0

    jit.njit(cache=False)(kernel)
    jit.njit(kernel, cache=False)
    assert seen == [Path(__file__).resolve().parent]
    assert '"optimal"' not in Path(jit.__file__).read_text()  # tfenv names no package downstream


def test_kernels_run_as_plain_python_with_the_jit_disabled():
    code = ("import numpy as np, gymnasium as gym, tfenv; env = gym.make('TerrainFollow-v0'); "
            "env.reset(seed=0); print(env.step(np.array([0.0, 1.0], np.float32))[1])")
    env = {"NUMBA_DISABLE_JIT": "1", "PATH": "/usr/bin:/bin"}
    plain = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env=env, check=True, cwd=Path(__file__).parent)
    compiled = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              check=True, cwd=Path(__file__).parent)
    assert float(plain.stdout) == pytest.approx(float(compiled.stdout), rel=1e-12)


_THREADS_PROBE = """
import numpy as np, numba, torch
{imports}
torch.set_num_threads(1)
(torch.randn(256, 256) @ torch.randn(256, 256)).sum()  # starts PyTorch's OpenMP pool

@numba.njit(parallel=True)
def bump(x):
    for i in numba.prange(x.shape[0]):
        x[i] += 1.0

bump(np.zeros(1000))
print(torch.get_num_threads(), numba.threading_layer())
"""


def _probe_threads(imports: str, **env) -> tuple[int, str]:
    import os

    pytest.importorskip("torch")
    environ = {**os.environ, "NUMBA_NUM_THREADS": "2", **env}
    environ.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", _THREADS_PROBE.format(imports=imports)],
                         capture_output=True, text=True, env=environ, timeout=240)
    if out.returncode != 0:
        pytest.skip(f"the probe could not run here: {out.stderr.strip().splitlines()[-1:]}")
    threads, layer = out.stdout.split()
    return int(threads), layer


def test_parallel_kernels_leave_torch_threads_alone():
    """With tfenv imported, a Numba parallel launch does not change torch's thread count."""
    threads, layer = _probe_threads("import tfenv")
    assert layer != "omp"
    assert threads == 1, f"torch went to {threads} threads after a Numba kernel on {layer}"


def test_the_openmp_layer_is_what_moves_torch_threads():
    """The cause the layer choice avoids: on OpenMP a parallel launch sets torch's count too."""
    threads, layer = _probe_threads("", NUMBA_THREADING_LAYER="omp")
    if layer != "omp":
        pytest.skip(f"Numba's OpenMP layer is not available here ({layer})")
    assert threads == 2


_PARALLEL_PROBE = """
import numpy as np, numba, tfenv
from tfenv.vector import TerrainFollowVectorEnv
for parallel in (False, True):  # the serial kernel first: its cache entry was the shared one
    env = TerrainFollowVectorEnv(num_envs=4, parallel=parallel)
    env.reset(seed=0)
    env.step(np.zeros((4, 2), np.float32))
print(numba.threading_layer())
"""


def test_the_parallel_and_serial_kernels_of_one_source_are_cached_apart():
    """Numba's disk cache keys a kernel by module, name, first line, signature and bytecode, not
    by ``parallel``: :func:`tfenv._jit.njit` names the parallel compilation apart, so that the
    batched env's parallel step is not the serial loop loaded from the cache."""
    from tfenv import batch

    serial, parallel = batch.batch_step.py_func, batch.batch_step_parallel.py_func
    assert serial.__qualname__ != parallel.__qualname__
    assert parallel.__code__ is serial.__code__  # the same source, so the same numbers
    import os

    environ = {**os.environ, "NUMBA_NUM_THREADS": "2"}
    environ.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", _PARALLEL_PROBE], capture_output=True, text=True,
                         env=environ, timeout=600, cwd=Path(__file__).parent)
    assert out.returncode == 0, out.stderr[-2000:]
    # a parallel launch initializes the threading layer; the serial loop never does
    assert out.stdout.split()[-1] in {"tbb", "workqueue", "omp"}


_LAYER_PROBE = """
import numpy as np, numba, tfenv, tfenv._jit as jit

@numba.njit(parallel=True)
def bump(x):
    for i in numba.prange(x.shape[0]):
        x[i] += 1.0

bump(np.zeros(1000))
print(jit.TBB_LIBRARY, numba.threading_layer())
"""


def _probe_layer(**env) -> tuple[str, str]:
    import os

    environ = {**os.environ, "NUMBA_NUM_THREADS": "2", **env}
    environ.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", _LAYER_PROBE], capture_output=True, text=True,
                         env=environ, timeout=240, cwd=Path(__file__).parent)
    assert out.returncode == 0, out.stderr[-2000:]
    library, layer = out.stdout.split()
    return library, layer


def _pip_tbb() -> bool:
    from importlib import metadata

    try:
        metadata.distribution("tbb")
    except metadata.PackageNotFoundError:
        return False
    return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the tbb wheel's loader is Linux's")
def test_a_pip_installed_tbb_becomes_numbas_layer_when_asked_for():
    """pip puts libtbb.so.12 in the environment's lib/, off the loader's path: with
    NUMBA_THREADING_LAYER=tbb tfenv loads it so that Numba's TBB layer can be used."""
    if not _pip_tbb():
        pytest.skip("the tbb package is not installed (the tbb extra, Linux x86-64)")
    library, layer = _probe_layer(NUMBA_THREADING_LAYER="tbb")
    assert library.endswith("libtbb.so.12")
    assert layer == "tbb"


def test_tbb_is_opt_in_and_a_layer_the_user_names_is_left_alone():
    """Without NUMBA_THREADING_LAYER the kernels run on workqueue even with TBB installed (its
    spinning workers slow two processes that both launch parallel kernels)."""
    import os

    environ = {key: value for key, value in os.environ.items() if key != "NUMBA_THREADING_LAYER"}
    library, layer = _probe_layer(**{"NUMBA_THREADING_LAYER": "workqueue"})
    assert (library, layer) == ("None", "workqueue")
    out = subprocess.run([sys.executable, "-c", _LAYER_PROBE], capture_output=True, text=True,
                         env={**environ, "NUMBA_NUM_THREADS": "2"}, timeout=240,
                         cwd=Path(__file__).parent)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["None", "workqueue"]


def test_the_batched_env_threads_by_default_only_on_tbb():
    code = ("import tfenv, gymnasium as gym; from tfenv._jit import tbb_threads; "
            "env = gym.make_vec('TerrainFollow-v0', num_envs=256, "
            "vectorization_mode='vector_entry_point'); print(env.unwrapped.parallel, tbb_threads())")
    import os

    for layer in ("workqueue", "tbb"):
        environ = {**os.environ, "NUMBA_NUM_THREADS": "2", "NUMBA_THREADING_LAYER": layer}
        environ.pop("NUMBA_DISABLE_JIT", None)
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=environ, timeout=240, cwd=Path(__file__).parent)
        assert out.returncode == 0, out.stderr[-2000:]
        parallel, tbb = out.stdout.split()
        assert parallel == tbb
        if layer == "workqueue":
            assert parallel == "False"
        elif _pip_tbb() and sys.platform.startswith("linux"):
            assert parallel == "True"
