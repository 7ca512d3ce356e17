"""Benchmark: fit times and the clearance between samples, shipped scenarios and a family.

Fits the task-oriented regression and model switching on the shipped planar and 3-D point
scenarios and the task-oriented regression on a generated family, and checks every model on
a dense grid of queries, independently of tdmp's own clearance code: each movement's
straight segments between samples sampled ``--per-segment`` times and measured at those
points only. Uses only the public API that every tdmp since issue 30 has, so the same
script measures an older checkout (``PYTHONPATH=OLD python scripts/bench_fit_times.py``).

Usage::

    python scripts/bench_fit_times.py [--family 8] [--per-segment 20] [--out fits.jsonl]
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

import tdmp
from tdmp.problem.families import problem_family
from tdmp.problem.scenarios import scenario_path
from tdmp.util.grid import query_grid

SCENARIOS = ("singular_obstacle", "ellipse_outlier", "several_obstacles", "crossing_demos",
             "rectangle_wall", "point_post", "pillar_3d")


def dense_clearance(problem, model, per_segment: int) -> float:
    """The smallest distance of the movements of a query grid, their segments sampled."""
    k = problem.task.query_dim
    grid = query_grid(problem.task.query_bounds, 41 if k == 1 else 9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paths = model.generate(grid, problem).trajectories
    s = np.linspace(0.0, 1.0, per_segment + 1)[None, None, :, None]
    dense = (paths[:, :-1, None] + s * (paths[:, 1:, None] - paths[:, :-1, None])).reshape(
        len(paths), -1, paths.shape[-1])
    # a sample-based profile of the dense points (every tdmp has it)
    profile = problem.task.clearance_profile(grid, dense)
    return float(profile.min())


def run(name, problem, method, per_segment) -> dict:
    started = time.perf_counter()
    record = {"problem": name, "method": method}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = tdmp.make_estimator(method).fit(problem)
    except tdmp.TdmpError as exc:
        return record | {"seconds": time.perf_counter() - started, "error": str(exc)[:200]}
    seconds = time.perf_counter() - started
    clearance = dense_clearance(problem, model, per_segment)
    return record | {"seconds": seconds, "verified": bool(getattr(model, "verified_", True)),
                     "claimed": float(getattr(model, "verified_min_clearance_", np.nan)),
                     "dense_margin": clearance - problem.task.clearance}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", type=int, default=8)
    parser.add_argument("--per-segment", type=int, default=20)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    jobs = [(name, tdmp.load_problem(scenario_path(name)), method)
            for name in SCENARIOS for method in ("task", "switching")]
    jobs += [(item.name, item.problem, "task")
             for item in problem_family(args.family, random_state=20, n_times=100,
                                        n_basis=12, n_demos=10)]
    records = []
    print("| problem | method | fit s | verified | claimed clearance | dense margin |")
    print("|---|---|---|---|---|---|")
    for name, problem, method in jobs:
        record = run(name, problem, method, args.per_segment)
        records.append(record)
        if "error" in record:
            print(f"| {name} | {method} | {record['seconds']:.2f} | failed | - | - |",
                  flush=True)
            continue
        print(f"| {name} | {method} | {record['seconds']:.2f} | {record['verified']} | "
              f"{record['claimed']:.4f} | {record['dense_margin']:.4f} |", flush=True)
    if args.out:
        args.out.write_text("".join(json.dumps(r) + "\n" for r in records))


if __name__ == "__main__":
    main()
