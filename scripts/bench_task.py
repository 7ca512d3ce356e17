"""Benchmark: task-oriented regression (eq. 18 as a CasADi/IPOPT NLP).

Two problems:

* one-sided obstacle: the singular scenario's task restricted to goals right of the obstacle
  (q in [0.5, 5]), 12 planned demonstrations, 200 steps, N = 3 kernels;
* the 2-D query scenario with the ellipse whose half-width is part of the query and one
  outlier demonstration (25 demonstrations), N = 10 kernels and N chosen by leave-one-out.

Each is fitted ``--repeats`` times; reported are the median wall time of the whole fit
(LWR start, NLP build, IPOPT, verification rounds), IPOPT iterations and the verified minimum
clearance over the dense grid.

``--ellipse-graph`` instead compares the two ways of putting the ellipse distance into CasADi,
in one run: its Newton steps written out in every MX graph (``Obstacle.signed_distance_casadi``),
and the shared SX function mapped over the points that ``Ellipse`` uses: NLP build, IPOPT and
whole-fit times of a generated 2-D problem fitted with the kernels free, and the planning time
of one demonstration around an ellipse.

Usage::

    python scripts/bench_task.py [--repeats 3] [--all]
    python scripts/bench_task.py --ellipse-graph [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import tdmp


def one_sided_problem() -> tdmp.Problem:
    times = np.linspace(0.0, 1.0, 200)
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 10.0]),
                     obstacles=[tdmp.Circle(center=(0.0, 5.0), radius=1.5)],
                     query_bounds=[(0.5, 5.0)], clearance=0.1)
    queries = np.linspace(0.5, 5.0, 12)[:, None]
    demos = tdmp.plan_demonstrations(task, queries, times, waypoints=lambda q: [(2.5, 5.0)],
                                     margin=0.3)
    return tdmp.Problem(tdmp.DMP(n_basis=20), task, demos)


def bench(name, problem, n_kernels, repeats, **settings):
    runs = []
    for _ in range(repeats):
        started = time.perf_counter()
        try:
            model = tdmp.TaskOrientedRegression(n_kernels=n_kernels, **settings).fit(problem)
        except tdmp.TdmpError as exc:
            print(f"{name}: FAILED after {time.perf_counter() - started:.1f} s: {exc}")
            return
        runs.append((time.perf_counter() - started, model))
    seconds = float(np.median([s for s, _ in runs]))
    model = runs[-1][1]
    iterations = [f"{r['iterations']} ({r['kernels']}, {r.get('solver', 'ipopt')})"
                  for r in model.rounds_]
    ipopt = sum(r["seconds"] for r in model.rounds_)
    build = sum(r["build_seconds"] for r in model.rounds_)
    print(f"{name}: M = {problem.demos.n_demos}, N = {model.n_kernels_}, "
          f"{problem.times.size} steps, basis rank {model.weight_basis_rank_}")
    print(f"  fit {seconds:.2f} s (median of {repeats}); last fit: {len(model.rounds_)} solve(s), "
          f"iterations (QPs or IPOPT) {iterations}, solvers {ipopt:.2f} s, "
          f"NLP build {build:.2f} s, "
          f"constraints {[r['inequalities'] for r in model.rounds_]}")
    print(f"  verified minimum clearance {model.verified_min_clearance_:.4f} "
          f"(required {problem.task.clearance}) over {len(model.verification_grid_)} queries")


def bench_ellipse_graph(repeats: int) -> None:
    """Inline MX Newton steps vs the mapped SX function, measured side by side."""
    from tdmp.geometry.ellipse import Ellipse
    from tdmp.geometry.shapes import Obstacle
    from tdmp.problem.families import random_problem
    from tdmp.problem.planner import plan_path

    problem = random_problem(2, query_dim=2, n_demos=12, n_times=100, n_basis=12).problem
    times = np.linspace(0.0, 1.0, 80)
    ellipse = [tdmp.Ellipse((0.0, 4.0), (1.5, 0.7), 0.3)]
    mapped = Ellipse.signed_distance_casadi
    rows = {}
    for label, method in (("inline MX", Obstacle.signed_distance_casadi), ("mapped SX", mapped)):
        Ellipse.signed_distance_casadi = method
        try:
            fits, plans = [], []
            for _ in range(repeats):
                started = time.perf_counter()
                model = tdmp.TaskOrientedRegression(n_kernels=6, optimize_kernels=True,
                                                    fixed_rounds=1).fit(problem)
                fits.append((time.perf_counter() - started, model))
                started = time.perf_counter()
                plan_path([0.0, 0.0], [1.0, 8.0], times, ellipse, clearance=0.05,
                          waypoints=[(1.5, 4.0)])
                plans.append(time.perf_counter() - started)
        finally:
            Ellipse.signed_distance_casadi = mapped
        seconds, model = sorted(fits, key=lambda f: f[0])[len(fits) // 2]
        ipopt = [r for r in model.rounds_ if r.get("solver", "ipopt") == "ipopt"]
        rows[label] = (seconds, sum(r["build_seconds"] for r in ipopt),
                       sum(r["seconds"] for r in ipopt), model.solve_counts()["ipopt_iterations"],
                       float(np.median(plans)), model.verified_)
        print(f"{label}: fit {seconds:.2f} s (median of {repeats}), {len(ipopt)} IPOPT solve(s), "
              f"build {rows[label][1]:.2f} s, IPOPT {rows[label][2]:.2f} s "
              f"({rows[label][3]} iterations), verified {model.verified_}; planning one "
              f"demonstration {rows[label][4] * 1e3:.0f} ms")
    inline, ours = rows["inline MX"], rows["mapped SX"]
    print(f"ratios inline / mapped: fit {inline[0] / ours[0]:.1f}x, build "
          f"{inline[1] / max(ours[1], 1e-9):.1f}x, planning {inline[4] / ours[4]:.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--all", action="store_true",
                        help="also time optimize_kernels=True (slow: minutes)")
    parser.add_argument("--ellipse-graph", action="store_true",
                        help="compare inline and mapped ellipse distances in CasADi instead")
    args = parser.parse_args()
    if args.ellipse_graph:
        bench_ellipse_graph(args.repeats)
        return
    bench("one-sided obstacle", one_sided_problem(), 3, args.repeats)
    ellipse = tdmp.load_problem(tdmp.scenarios.scenario_path("ellipse_outlier"))
    bench("ellipse outlier (2-D query), N = 10", ellipse, 10, args.repeats)
    bench("ellipse outlier (2-D query), N by leave-one-out", ellipse, None, args.repeats)
    if args.all:
        for n in (10, None):
            bench(f"ellipse outlier, N = {n or 'LOO'}, kernels always free", ellipse, n,
                  args.repeats, optimize_kernels=True)


if __name__ == "__main__":
    main()
