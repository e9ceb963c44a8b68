"""The self-invalidating Numba cache of tfenv._jit."""

import subprocess
import sys
from pathlib import Path

import pytest

import tfenv._jit as jit


def test_cached_kernels_are_dropped_when_a_kernel_source_changes(tmp_path, monkeypatch):
    root = tmp_path
    for pkg in ("tfenv", "optimal"):
        (root / pkg / "__pycache__").mkdir(parents=True)
        (root / pkg / "kernels.py").write_text("x = 1\n")
        (root / pkg / "__pycache__" / "kernels.f-1.py311.nbi").write_text("index")
        (root / pkg / "__pycache__" / "kernels.f-1.py311.1.nbc").write_text("code")
    monkeypatch.setattr(jit, "_ROOT", root)
    jit._drop_stale_cache()  # no stamp yet: everything cached is dropped, the stamp written
    assert not list(root.glob("*/__pycache__/*.nb[ic]"))
    stamp = root / "tfenv" / "__pycache__" / jit._STAMP
    assert stamp.exists()
    (root / "optimal" / "__pycache__" / "kernels.f-1.py311.nbi").write_text("index")
    jit._drop_stale_cache()  # unchanged sources: the cache stays
    assert (root / "optimal" / "__pycache__" / "kernels.f-1.py311.nbi").exists()
    (root / "tfenv" / "kernels.py").write_text("x = 2\n")
    jit._drop_stale_cache()  # a changed callee in another package: dropped
    assert not (root / "optimal" / "__pycache__" / "kernels.f-1.py311.nbi").exists()


def test_kernels_run_as_plain_python_with_the_jit_disabled():
    code = ("import numpy as np, gymnasium as gym, tfenv; env = gym.make('TerrainFollow-v0'); "
            "env.reset(seed=0); print(env.step(np.array([0.0, 1.0], np.float32))[1])")
    env = {"NUMBA_DISABLE_JIT": "1", "PATH": "/usr/bin:/bin"}
    plain = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env=env, check=True, cwd=Path(__file__).parent)
    compiled = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              check=True, cwd=Path(__file__).parent)
    assert float(plain.stdout) == pytest.approx(float(compiled.stdout), rel=1e-12)
