"""Benchmark: the clearance certificate on generated families (issue 30).

For each drawn problem: the task fit without the certificate, then the certificate of its model
(:func:`tdmp.task.certificate.certify_clearance`): whether it certifies, its bound against the
smallest clearance the grid check saw (the sampled minimum, an upper bound on the true one),
the certificate's time and boxes, and the time of one grid check (the verification grid's
rollouts and distances) for comparison; then the default fit (``certify=True``, which keeps a
margin for the certificate where the plain fit's runs out of budget): whether it certifies.

Usage::

    python scripts/bench_certificate.py [--count 10] [--boxes 10000] [--out results/cert.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import tdmp
from tdmp.problem.families import random_problem
from tdmp.problem.point_families import random_point_problem
from tdmp.task.certificate import certify_clearance


def moving_circle_problem(seed: int, n_demos: int = 24) -> tdmp.Problem:
    """A freshly drawn problem with a 3-D query: the goal's x and y and the x of a circle in
    the way (an AffineObstacle), the goals right of it; demonstrations planned around it
    on the right (Latin hypercube queries)."""
    from scipy.stats import qmc

    rng = np.random.default_rng(seed)
    radius = rng.uniform(0.6, 1.2)
    circle_x = rng.uniform(-0.8, 0.0)
    circle_width = rng.uniform(0.3, 0.8)
    goal_x = circle_x + circle_width + rng.uniform(-0.5, 0.5)
    bounds = [(goal_x, goal_x + rng.uniform(1.5, 3.0)), (8.0, 8.0 + rng.uniform(1.0, 3.0)),
              (circle_x, circle_x + circle_width)]
    circle = tdmp.AffineObstacle(tdmp.Circle(center=(0.0, 5.0), radius=radius),
                                 center=tdmp.AffineMap([[0, 0, 1], [0, 0, 0]], [0.0, 5.0]))
    task = tdmp.Task(start=np.zeros(2), goal=tdmp.AffineMap([[1, 0, 0], [0, 1, 0]], [0, 0]),
                     obstacles=[circle], query_bounds=bounds,
                     clearance=float(rng.uniform(0.05, 0.2)))
    low, high = np.array(bounds).T
    queries = qmc.scale(qmc.LatinHypercube(d=3, seed=seed).random(n_demos), low, high)
    times = np.linspace(0.0, 1.0, 120)
    demos = tdmp.plan_demonstrations(
        task, queries, times, margin=0.05,
        waypoints=lambda q: [(float(q[2]) + radius + task.clearance + 0.3, 5.0)])
    return tdmp.Problem(tdmp.DMP(n_basis=20), task, demos)


def one(problem, boxes):
    """The plain fit's certificate with a budget of ``boxes``, then what the default fit
    (certify=True: its margin when the plain fit's certificate runs out) returns."""
    started = time.perf_counter()
    model = tdmp.TaskOrientedRegression(certify=False).fit(problem)
    fit = time.perf_counter() - started
    grid = model.verification_grid_
    started = time.perf_counter()
    profile = problem.task.constraint_profile(grid, model.generate(grid).trajectories)
    grid_seconds = time.perf_counter() - started
    found = certify_clearance(model, max_boxes=boxes, seconds=None)
    started = time.perf_counter()
    default = tdmp.TaskOrientedRegression(certify_boxes=boxes).fit(problem)
    default_seconds = time.perf_counter() - started
    kept = default.certificate_
    return {"fit_seconds": fit, "grid_queries": len(grid), "grid_seconds": grid_seconds,
            "grid_min": float(profile.min()), "required": problem.task.clearance,
            "certified": found.certified, "bound": found.bound, "boxes": found.boxes,
            "certificate_seconds": found.seconds, "reason": found.reason,
            "default_fit_seconds": default_seconds, "default_certified": kept.certified,
            "default_bound": kept.bound, "default_margin": default.grid_margin_,
            "default_grid_min": default.verified_min_clearance_,
            "default_reason": kept.reason}


def med(values) -> float:
    return float(np.median(values)) if values else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--boxes", type=int, default=10_000,
                        help="the certificate's budget (the fit's default)")
    parser.add_argument("--out", default="results/certificate.json")
    args = parser.parse_args()
    families = {
        "planar, 1-D query": lambda s: random_problem(700 + s, query_dim=1).problem,
        "planar, 2-D query": lambda s: random_problem(700 + s, query_dim=2).problem,
        "3-D point, 2-D query": lambda s: random_point_problem(700 + s, query_dim=2).problem,
        "planar, 3-D query (moving circle)": lambda s: moving_circle_problem(700 + s)}
    results = {}
    for name, draw in families.items():
        rows = []
        for seed in range(args.count):
            try:
                rows.append(one(draw(seed), args.boxes))
            except tdmp.TdmpError as exc:
                rows.append({"error": str(exc)})
            print(name, seed, rows[-1], flush=True)
        results[name] = rows
    print("\nThe plain fit's certificate:\n")
    print("| family | problems | certified | bound - clearance (median) | sampled min - bound "
          "(median) | certificate s (median) | boxes (median) | one grid check s (median) | "
          "fit s (median) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, rows in results.items():
        ok = [r for r in rows if "error" not in r]
        cert = [r for r in ok if r["certified"]]
        print(f"| {name} | {len(ok)} | {len(cert)} | "
              f"{med([r['bound'] - r['required'] for r in cert]):.2g} | "
              f"{med([r['grid_min'] - r['bound'] for r in cert]):.2g} | "
              f"{med([r['certificate_seconds'] for r in ok]):.2f} | "
              f"{med([r['boxes'] for r in ok]):.0f} | "
              f"{med([r['grid_seconds'] for r in ok]):.2f} | "
              f"{med([r['fit_seconds'] for r in ok]):.2f} |")
    print("\nThe default fit (room for the certificate where it needs it):\n")
    print("| family | certified | with a margin | of those certified | grid min - clearance, "
          "plain / default (median) | fit s with the certificate (median) |")
    print("|---|---|---|---|---|---|")
    for name, rows in results.items():
        ok = [r for r in rows if "error" not in r]
        margin = [r for r in ok if r["default_margin"] > 0]
        print(f"| {name} | {sum(r['default_certified'] for r in ok)} of {len(ok)} | "
              f"{len(margin)} | {sum(r['default_certified'] for r in margin)} | "
              f"{med([r['grid_min'] - r['required'] for r in ok]):.3g} / "
              f"{med([r['default_grid_min'] - r['required'] for r in ok]):.3g} | "
              f"{med([r['default_fit_seconds'] for r in ok]):.2f} |")
    from pathlib import Path

    from tdmp.util.io import atomic_write, ensure_directory
    ensure_directory(Path(args.out).parent)
    text = json.dumps(results, indent=1, default=float)
    atomic_write(args.out, lambda f: f.write(text.encode()))


if __name__ == "__main__":
    main()
