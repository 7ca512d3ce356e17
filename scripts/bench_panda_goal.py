"""Benchmark: a task-space target on the Panda, as the paper's cost term (``goal=None`` with
``TaskCost(task_goal=...)``), as a constraint (``task_goal_tolerance``) and as a goal that is
met exactly (``tdmp.InverseKinematicsGoal``): fit
time, how far the hand ends from the target on a 6 x 7 grid of targets inside the training
range, and the smallest clearance there (needs ``tdmp[robots]``).

The problem is :func:`tdmp.problem.arm_families.random_panda_problem` (``--seed``, a 7 x 2
grid of training targets, 40 samples), its demonstrations planned once and kept in ``--out``.

Usage::

    python scripts/bench_panda_goal.py [--seed 3] [--weight 10] [--out results/panda-goal]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
import warnings
from pathlib import Path

import numpy as np

import tdmp
from tdmp.problem.arm_families import random_panda_problem
from tdmp.util.io import ensure_directory


def measure(method: str, problem: tdmp.Problem, grid: np.ndarray) -> dict:
    started = time.perf_counter()
    model = tdmp.make_estimator(method).fit(problem)
    seconds = time.perf_counter() - started
    generated = model.generate(grid)
    error = generated.task_goal_error
    return {"method": method, "fit_seconds": seconds, "error_median": float(np.median(error)),
            "error_max": float(error.max()),
            "min_clearance": float(generated.min_clearance.min())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--weight", type=float, default=10.0,
                        help="task_goal_weight of the cost-term form")
    parser.add_argument("--tolerance", type=float, default=0.01,
                        help="task_goal_tolerance of the constrained form (m)")
    parser.add_argument("--out", default="results/panda-goal")
    args = parser.parse_args()
    out = ensure_directory(Path(args.out))
    item = random_panda_problem(args.seed, grid=(7, 2))
    task = dataclasses.replace(item.task, cost=dataclasses.replace(
        item.task.cost, task_goal_weight=args.weight))
    cache = out / f"demos_{args.seed}.npz"
    if cache.exists():
        demos = tdmp.Demonstrations.load(cache)
    else:
        demos = tdmp.plan_demonstrations(task, item.queries, item.times)
        demos.save(cache)
    bounds = task.query_bounds
    grid = np.array([[x, y] for x in np.linspace(*bounds[0], 6)
                     for y in np.linspace(*bounds[1], 7)])
    reached = dataclasses.replace(
        task, goal=tdmp.InverseKinematicsGoal(task.task_space, task.cost.task_goal))
    constrained = dataclasses.replace(task, cost=dataclasses.replace(
        task.cost, task_goal_tolerance=args.tolerance))
    rows = []
    for label, this in (("goal=None (cost term)", task),
                        (f"goal=None, task_goal_tolerance={args.tolerance:g}", constrained),
                        ("InverseKinematicsGoal", reached)):
        with warnings.catch_warnings():
            # the planned ends are the planner's configurations, not the IK goal's
            warnings.simplefilter("ignore", tdmp.DemonstrationWarning)
            problem = tdmp.Problem(tdmp.DMP(n_basis=10), this, demos)
        for method in ("task",) if "tolerance" in label else ("task", "lwr"):
            rows.append({"goal": label} | measure(method, problem, grid))
            print(json.dumps(rows[-1]), flush=True)
    print("| goal | method | fit s | hand from the target, median / max (cm) | smallest "
          "clearance (cm) |\n|---|---|---|---|---|")
    for row in rows:
        print(f"| {row['goal']} | {row['method']} | {row['fit_seconds']:.1f} | "
              f"{100 * row['error_median']:.2f} / {100 * row['error_max']:.2f} | "
              f"{100 * row['min_clearance']:.2f} |")


if __name__ == "__main__":
    main()
