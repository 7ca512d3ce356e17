"""Benchmark: a task-space target on the Panda, ``goal=None`` with ``TaskCost(task_goal=...)``
as users write it: the regressed end configuration moved onto the target (the task fit's
default, ``end_configuration="reach"``), as the paper's cost term alone
(``end_configuration="regressed"``), as a constraint (``task_goal_tolerance``), and as a goal
that is met exactly (``tdmp.InverseKinematicsGoal``): fit time, how far the hand ends from
the target on a 6 x 7 grid of targets inside the training range, the smallest clearance there
(the sphere model, between samples too) and the exact mesh clearance at the samples
(Pinocchio and coal; needs ``tdmp[robots]``).

The problem is :func:`tdmp.problem.arm_families.random_panda_problem` (``--seed``, a 7 x 2
grid of training targets, 40 samples), its demonstrations planned once and kept in ``--out``.

Usage::

    python scripts/bench_panda_goal.py [--seed 3] [--weight 10] [--two-forms]
        [--out results/panda-goal]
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
from tdmp.robots.mesh_check import MeshClearance
from tdmp.util.io import ensure_directory


def measure(method: str, problem: tdmp.Problem, grid: np.ndarray, checker, **params) -> dict:
    started = time.perf_counter()
    model = tdmp.make_estimator(method, **params).fit(problem)
    seconds = time.perf_counter() - started
    generated = model.generate(grid)
    error = generated.task_goal_error
    return {"method": method, "fit_seconds": seconds, "error_median": float(np.median(error)),
            "error_max": float(error.max()),
            "min_clearance": float(generated.min_clearance.min()),
            "mesh_min_clearance": float(checker.distances(generated.trajectories).min())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--weight", type=float, default=10.0,
                        help="task_goal_weight of the cost-term form")
    parser.add_argument("--tolerance", type=float, default=0.01,
                        help="task_goal_tolerance of the constrained form (m)")
    parser.add_argument("--two-forms", action="store_true",
                        help="only the task fit as it comes and with "
                             "end_configuration='regressed' (docs/benchmarks.md's seeds)")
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
    arm = task.task_space
    checker = MeshClearance(arm.urdf, arm.package_dirs, arm.joint_names, task.obstacles,
                            frozen=arm.frozen)
    regressed = {"end_configuration": "regressed"}
    runs = [("goal=None (reached, the default)", task, "task", {}),
            ("goal=None", task, "lwr", {}),
            (f"goal=None, end_configuration='regressed', weight {args.weight:g}", task,
             "task", regressed),
            (f"goal=None, end_configuration='regressed', task_goal_tolerance="
             f"{args.tolerance:g}", constrained, "task", regressed),
            ("InverseKinematicsGoal", reached, "task", {}),
            ("InverseKinematicsGoal", reached, "lwr", {})]
    if args.two_forms:
        runs = [runs[0], runs[2]]
    rows = []
    for label, this, method, params in runs:
        with warnings.catch_warnings():
            # the planned ends are the planner's configurations, not the IK goal's
            warnings.simplefilter("ignore", tdmp.DemonstrationWarning)
            problem = tdmp.Problem(tdmp.DMP(n_basis=10), this, demos)
        rows.append({"goal": label} | measure(method, problem, grid, checker, **params))
        print(json.dumps(rows[-1]), flush=True)
    print("| goal | method | fit s | hand from the target, median / max | smallest "
          "clearance (spheres) | mesh clearance |\n|---|---|---|---|---|---|")
    for row in rows:
        print(f"| {row['goal']} | {row['method']} | {row['fit_seconds']:.1f} | "
              f"{row['error_median']:.2g} m / {row['error_max']:.2g} m | "
              f"{100 * row['min_clearance']:.2f} cm | {100 * row['mesh_min_clearance']:.2f} cm |")


if __name__ == "__main__":
    main()
