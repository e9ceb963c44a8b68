"""PyTorch's thread count and step time before and after an optimizer solve (docs/performance.md).

    python benchmarks/torch_threads.py                              # Numba's layer as tfenv sets it
    NUMBA_THREADING_LAYER=omp python benchmarks/torch_threads.py    # the old default, OpenMP

Sets ``torch.set_num_threads(1)``, times 300 Adam steps of a 20-256-256-2 MLP on a batch of 256
(a PPO actor's refit, as in DAgger), solves test-0002's optimum (the multi-start of
``optimal.optima.solve_optimum``; its process CPU time and wall time are printed: the CPU time
counts the threading layer's workers, waiting ones included), then times the steps again
and prints torch's thread count and Numba's threading layer. Not a test.
"""

from __future__ import annotations

import time


def step_ms(torch, steps: int = 300) -> float:
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(20, 256), torch.nn.Tanh(), torch.nn.Linear(256, 256),
                              torch.nn.Tanh(), torch.nn.Linear(256, 2))
    opt = torch.optim.Adam(net.parameters())
    x = torch.randn(256, 20)
    t = time.perf_counter()
    for _ in range(steps):
        loss = net(x).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return (time.perf_counter() - t) / steps * 1e3


def main() -> None:
    import numba
    import torch

    import tfenv  # noqa: F401  (chooses Numba's threading layer)
    from optimal.optima import scenario_for, solve_optimum

    torch.set_num_threads(1)
    before = step_ms(torch)
    cpu, wall = time.process_time(), time.perf_counter()
    result = solve_optimum(scenario_for("test-0002"))
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    after = step_ms(torch)
    print(f"layer {numba.threading_layer()}: torch step {before:.2f} ms before the solve, "
          f"{after:.2f} ms after ({torch.get_num_threads()} torch threads); solve "
          f"{cpu:.2f} CPU-s in {wall:.2f} s, J + P_f {result.priced_cost:.10f}")


if __name__ == "__main__":
    main()
