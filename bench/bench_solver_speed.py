"""Solver speed: 25 frames x 54 corners, full solve and a 100-resample bootstrap on 2 workers.

Run: ``python bench/bench_solver_speed.py [--repeats 10]``. Prints the median wall time (and the
process CPU time of the solve) with the machine's load average, since other processes on a
2-core machine inflate wall times. Targets: solve < 0.2 s, bootstrap < 3 s.
"""

from __future__ import annotations

import argparse
import os
import resource
import time

import numpy as np

from armcal.solver.problem import SolveOptions
from armcal.solver.refine import solve
from armcal.solver.synthetic import SceneConfig, make_scene
from armcal.solver.uncertainty import bootstrap


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args()
    problem, _ = make_scene(2024, SceneConfig(n_poses=25, nominal_factor=1.025))
    assert sum(o.corner_ids.size for o in problem.observations) == 25 * 54
    solve(problem)                                          # warm-up (imports, caches)
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores)")
    for label, opt in (("robust (default)", SolveOptions()),
                       ("plain LSQ", SolveOptions(cost="plain")),
                       ("trimmed", SolveOptions(cost="trimmed"))):
        wall, cpu = [], []
        for _ in range(args.repeats):
            t, c = time.perf_counter(), time.process_time()
            res = solve(problem, opt)
            wall.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        print(f"solve {label:<17} median {np.median(wall) * 1e3:6.1f} ms wall "
              f"(min {np.min(wall) * 1e3:6.1f}), {np.median(cpu) * 1e3:6.1f} ms CPU, "
              f"{res.convergence.iterations} iterations")
    res = solve(problem)
    times, cpus = [], []
    for rep in range(3):
        t = time.perf_counter()
        c0 = time.process_time()
        ch0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        bootstrap(problem, res, n_resamples=100, seed=rep, workers=2, n_monte_carlo=4000)
        ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        times.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c0 + (ch1.ru_utime + ch1.ru_stime)
                    - (ch0.ru_utime + ch0.ru_stime))
    print(f"bootstrap 100 resamples, 2 workers: median {np.median(times):.2f} s wall "
          f"(min {np.min(times):.2f} s); CPU of parent + workers {np.median(cpus):.2f} s "
          f"(on 2 otherwise idle cores: ~{np.median(cpus) / 2:.2f} s + pool start)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
