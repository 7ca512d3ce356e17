"""Benchmark: the clearance certificate on generated families (issue 30).

For each drawn one-sided problem: the task fit, then the certificate of its model
(:func:`tdmp.task.certificate.certify_clearance`): whether it certifies, its bound against the
smallest clearance the grid check saw (the sampled minimum, an upper bound on the true one),
the certificate's time and boxes, and the time of one grid check (the verification grid's
rollouts and distances) for comparison.

Usage::

    python scripts/bench_certificate.py [--count 10] [--seconds 60] [--out results/certificate.json]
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


def one(problem, seconds):
    started = time.perf_counter()
    model = tdmp.TaskOrientedRegression(certify=False).fit(problem)
    fit = time.perf_counter() - started
    grid = model.verification_grid_
    started = time.perf_counter()
    profile = problem.task.constraint_profile(grid, model.generate(grid).trajectories)
    grid_seconds = time.perf_counter() - started
    found = certify_clearance(model, seconds=seconds)
    return {"fit_seconds": fit, "grid_queries": len(grid), "grid_seconds": grid_seconds,
            "grid_min": float(profile.min()), "required": problem.task.clearance,
            "certified": found.certified, "bound": found.bound, "boxes": found.boxes,
            "certificate_seconds": found.seconds, "reason": found.reason}


def med(values) -> float:
    return float(np.median(values)) if values else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--out", default="results/certificate.json")
    args = parser.parse_args()
    families = {
        "planar, 1-D query": lambda s: random_problem(700 + s, query_dim=1).problem,
        "planar, 2-D query": lambda s: random_problem(700 + s, query_dim=2).problem,
        "3-D point, 2-D query": lambda s: random_point_problem(700 + s, query_dim=2).problem}
    results = {}
    for name, draw in families.items():
        rows = []
        for seed in range(args.count):
            try:
                rows.append(one(draw(seed), args.seconds))
            except tdmp.TdmpError as exc:
                rows.append({"error": str(exc)})
            print(name, seed, rows[-1], flush=True)
        results[name] = rows
    print("\n| family | problems | certified | bound - clearance (median) | sampled min - bound "
          "(median) | certificate s (median) | one grid check s (median) |")
    print("|---|---|---|---|---|---|---|")
    for name, rows in results.items():
        ok = [r for r in rows if "error" not in r]
        cert = [r for r in ok if r["certified"]]
        print(f"| {name} | {len(ok)} | {len(cert)} | "
              f"{med([r['bound'] - r['required'] for r in cert]):.2g} | "
              f"{med([r['grid_min'] - r['bound'] for r in cert]):.2g} | "
              f"{med([r['certificate_seconds'] for r in ok]):.2f} | "
              f"{med([r['grid_seconds'] for r in ok]):.2f} |")
    from pathlib import Path

    from tdmp.util.io import atomic_write, ensure_directory
    ensure_directory(Path(args.out).parent)
    text = json.dumps(results, indent=1, default=float)
    atomic_write(args.out, lambda f: f.write(text.encode()))


if __name__ == "__main__":
    main()
