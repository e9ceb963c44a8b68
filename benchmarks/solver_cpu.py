"""CPU seconds of one optimum: the single ``auto`` start (BLAS threads as OpenBLAS sets them,
and one BLAS thread) against the multi-start of ``optimal.optima.solve_optimum``.

    NUMBA_NUM_THREADS=1 python benchmarks/solver_cpu.py --terrains 10 11 12 13 14

CPU time (``time.process_time``: every thread of the process) is measured next to the wall time
because the development machine is shared: wall time there measures the other jobs' load, CPU
time what the solve costs (spin-waiting BLAS threads included). One untimed warm-up solve first
(Numba's cache).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from optimal import optima
from optimal.solver import _solve, solve


def _auto_threaded(sc):
    """optimal.solve's body without the single-BLAS-thread guard (the behaviour before it)."""
    return _solve(sc, "tf", 0.5, 30.0, "auto", 2, 20, 16, None, 200.0, 25.0, 200, 1e-10, True,
                  None, "env", None, 1.0, None, None)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--terrains", type=int, nargs="+", default=[10, 11, 12, 13, 14])
    args = ap.parse_args()
    solve(optima.scenario_for("test-0000"), "tf")  # warm-up
    rows = {"auto, OpenBLAS threads": [], "auto, 1 BLAS thread": [], "multi-start": []}
    for i in args.terrains:
        sc = optima.scenario_for(f"test-{i:04d}")
        for name, fn in (("auto, OpenBLAS threads", _auto_threaded),
                         ("auto, 1 BLAS thread", lambda s: solve(s, "tf")),
                         ("multi-start", optima.solve_optimum)):
            c, w = time.process_time(), time.perf_counter()
            r = fn(sc)
            c, w = time.process_time() - c, time.perf_counter() - w
            rows[name].append((c, w, optima.priced_cost(r)))
            print(f"test-{i:04d} {name:24s} cpu {c:6.2f} s  wall {w:6.2f} s  J* {optima.priced_cost(r):.6f}"
                  f"  success {r.success}", flush=True)
    print(f"load average {os.getloadavg()[0]:.1f}")
    for name, v in rows.items():
        v = np.array(v)
        print(f"{name:24s} CPU median {np.median(v[:, 0]):.2f} s, sum {v[:, 0].sum():.1f} s; wall "
              f"median {np.median(v[:, 1]):.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
