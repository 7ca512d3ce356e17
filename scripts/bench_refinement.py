"""Benchmark: QP refinement per demonstration (200 steps, 2-D, 20 basis) against PI2.

Problems: ``crossing_demos`` (straight demonstrations, seven through the circle) and
``singular_obstacle`` (planned demonstrations, all clear). Each round refines every
demonstration once with PI2 (100 updates x 10 rollouts) and three times with a fresh
:class:`tdmp.QPRefinement` (so the first demonstration pays for building the residual Jacobian
and the OSQP setup), interleaved so that both see the same machine load. Reported: the QP's
per-demonstration times (median, max, first), its QPs solved (and how many needed the
trust-region box), the totals, and PI2's total over the QP's, both medians over the rounds.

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
    qp_totals, pi2_totals, per_demo, first = [], [], [], []
    for round_ in range(rounds):
        started = time.perf_counter()
        pi2 = tdmp.refine_demonstrations(problem, tdmp.PI2(seed=round_))
        pi2_totals.append(time.perf_counter() - started)
        for _ in range(3):
            refiner = tdmp.QPRefinement()
            started = time.perf_counter()
            refined = tdmp.refine_demonstrations(problem, refiner)
            qp_totals.append(time.perf_counter() - started)
            per_demo.extend(refined.seconds[1:])
            first.append(refined.seconds[0])
            if not refined.feasible.all():
                raise SystemExit(f"{name}: QP left a demonstration infeasible")
    solves = {"relaxed": 0, "boxed": 0}
    for qp in refiner._qps.values():
        for kind in solves:
            solves[kind] += qp.solves[kind]
    qp_total, pi2_total = float(np.median(qp_totals)), float(np.median(pi2_totals))
    print(f"{name}: M = {problem.demos.n_demos}, {problem.times.size} steps, "
          f"{problem.demos.dim}-D, {problem.dmp.n_basis} basis")
    print(f"  QP per demonstration: median {1000 * np.median(per_demo):.1f} ms, max "
          f"{1000 * np.max(per_demo):.1f} ms, first (with the build) "
          f"{1000 * np.median(first):.1f} ms; {solves['relaxed']} QPs "
          f"({solves['boxed']} needed the box), {int(refined.rollouts.sum())} rollouts")
    print(f"  QP total {1000 * qp_total:.1f} ms, PI2 total {pi2_total:.2f} s "
          f"(medians of {rounds} rounds); PI2 / QP = {pi2_total / qp_total:.1f}")
    print(f"  mean cost QP {refined.cost.mean():.4f}, PI2 {pi2.cost.mean():.4f}; "
          f"PI2 below clearance: {int(np.sum(~pi2.feasible))}")
    return {"qp": qp_total, "pi2": pi2_total}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    for name in ("crossing_demos", "singular_obstacle"):
        bench(name, args.rounds)


if __name__ == "__main__":
    main()
