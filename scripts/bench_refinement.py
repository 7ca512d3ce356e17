"""Benchmark: QP refinement per demonstration (200 steps, 2-D, 20 basis) against PI2.

Problems: ``crossing_demos`` (straight demonstrations, seven through the circle) and
``singular_obstacle`` (planned demonstrations, all clear). For each, every demonstration is
refined ``--repeats`` times with a fresh :class:`tdmp.QPRefinement` (so the first
demonstration pays for building the CasADi linearisation and the OSQP setup) and once with
PI2 (100 updates x 10 rollouts); reported are the per-demonstration QP times (median, max,
first), the total, and PI2's total over the QP's, measured in the same run.

Usage::

    python scripts/bench_refinement.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import tdmp


def bench(name: str, repeats: int) -> None:
    problem = tdmp.load_problem(tdmp.scenarios.scenario_path(name))
    totals, per_demo, first = [], [], []
    for _ in range(repeats):
        started = time.perf_counter()
        refined = tdmp.refine_demonstrations(problem, tdmp.QPRefinement())
        totals.append(time.perf_counter() - started)
        per_demo.extend(refined.seconds[1:])
        first.append(refined.seconds[0])
        assert refined.feasible.all(), f"{name}: QP left a demonstration infeasible"
    started = time.perf_counter()
    pi2 = tdmp.refine_demonstrations(problem, tdmp.PI2(seed=0))
    pi2_seconds = time.perf_counter() - started
    qp_total = float(np.median(totals))
    print(f"{name}: M = {problem.demos.n_demos}, {problem.times.size} steps, "
          f"{problem.demos.dim}-D, {problem.dmp.n_basis} basis")
    print(f"  QP per demonstration: median {1000 * np.median(per_demo):.1f} ms, max "
          f"{1000 * np.max(per_demo):.1f} ms, first (with CasADi build) "
          f"{1000 * np.median(first):.1f} ms")
    print(f"  QP total {qp_total:.3f} s (median of {repeats}); PI2 total {pi2_seconds:.2f} s; "
          f"PI2 / QP = {pi2_seconds / qp_total:.1f}")
    print(f"  mean cost QP {refined.cost.mean():.4f}, PI2 {pi2.cost.mean():.4f}; "
          f"PI2 below clearance: {int(np.sum(~pi2.feasible))}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    for name in ("crossing_demos", "singular_obstacle"):
        bench(name, args.repeats)


if __name__ == "__main__":
    main()
