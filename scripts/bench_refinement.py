"""Benchmark: QP refinement per demonstration (200 steps, 2-D, 20 basis) against sampling.

Problems: ``crossing_demos`` (straight demonstrations, seven through the circle) and
``singular_obstacle`` (planned demonstrations, all clear). Each round refines every
demonstration once with PI2, PI^BB and PI^BB-CMA (100 updates x 10 rollouts, their defaults)
and three times with a fresh :class:`tdmp.QPRefinement` (so the first demonstration pays for
building the residual Jacobian), interleaved so that all see the same machine load. Reported:
the QP's per-demonstration times (median, max, first), its QPs solved, the totals, and each
sampling method's total over the QP's, medians over the rounds.

Usage::

    python scripts/bench_refinement.py [--rounds 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import tdmp


def bench(name: str, rounds: int) -> dict:
    problem = tdmp.load_problem(tdmp.scenarios.scenario_path(name))
    tdmp.refine_demonstrations(problem, tdmp.QPRefinement())  # imitation and caches warm
    qp_totals, per_demo, first = [], [], []
    sampling = {variant: [] for variant in ("pi2", "pibb", "pibb-cma")}
    for round_ in range(rounds):
        for variant, totals in sampling.items():
            started = time.perf_counter()
            tdmp.refine_demonstrations(problem, tdmp.PI2(variant=variant, random_state=round_))
            totals.append(time.perf_counter() - started)
        for _ in range(3):
            refiner = tdmp.QPRefinement()
            started = time.perf_counter()
            refined = tdmp.refine_demonstrations(problem, refiner)
            qp_totals.append(time.perf_counter() - started)
            per_demo.extend(refined.seconds[1:])
            first.append(refined.seconds[0])
            if not refined.feasible.all():
                raise SystemExit(f"{name}: QP left a demonstration infeasible")
    qp_total = float(np.median(qp_totals))
    print(f"{name}: M = {problem.demos.n_demos}, {problem.times.size} steps, "
          f"{problem.demos.dim}-D, {problem.dmp.n_basis} basis")
    print(f"  QP per demonstration: median {1000 * np.median(per_demo):.1f} ms, max "
          f"{1000 * np.max(per_demo):.1f} ms, first (with the build) "
          f"{1000 * np.median(first):.1f} ms; "
          f"{sum(r.iterations for r in refined.results)} QP iterations, "
          f"{int(refined.rollouts.sum())} rollouts")
    print(f"  QP total {1000 * qp_total:.1f} ms (median of {rounds} rounds); "
          + ", ".join(f"{variant} {np.median(totals):.2f} s = {np.median(totals) / qp_total:.1f}x"
                      for variant, totals in sampling.items()))
    return {"qp": qp_total} | {variant: float(np.median(totals))
                               for variant, totals in sampling.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    for name in ("crossing_demos", "singular_obstacle"):
        bench(name, args.rounds)


if __name__ == "__main__":
    main()
