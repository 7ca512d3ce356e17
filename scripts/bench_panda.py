"""Benchmark: the Franka Panda (needs ``pip install "tdmp[robots]"``).

* the task-oriented fit on ``panda_table`` (9 planned demonstrations, 7 joints, whole-arm
  clearance of a table and a sphere; target: under 30 s);
* whole-arm clearance (:meth:`tdmp.SerialArm.clearance`, the sphere model) of 10,000
  generated movements of 200 samples each (target: under 2 s), and the exact mesh distance
  (Pinocchio + coal, :class:`tdmp.robots.mesh_check.MeshClearance`) per configuration on a subset,
  as a ratio measured in the same run.

Usage::

    python scripts/bench_panda.py [--repeats 3] [--movements 10000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import tdmp
from tdmp.robots.mesh_check import MeshClearance
from tdmp.robots.panda import panda_urdf, robot_data_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--movements", type=int, default=10_000)
    args = parser.parse_args()
    problem = tdmp.load_problem(tdmp.scenarios.scenario_path("panda_table"))
    task = problem.task

    fits = []
    for _ in range(args.repeats):
        started = time.perf_counter()
        model = tdmp.TaskOrientedRegression().fit(problem)
        fits.append(time.perf_counter() - started)
    print(f"task fit on panda_table: median {np.median(fits):.1f} s of {args.repeats} "
          f"({', '.join(f'{s:.1f}' for s in fits)}); verified {model.verified_}, minimum "
          f"clearance {model.verified_min_clearance_:.4f} over "
          f"{len(model.verification_grid_)} grid queries")

    rng = np.random.default_rng(0)
    bounds = task.query_bounds
    queries = rng.uniform(bounds[:, 0], bounds[:, 1], size=(args.movements, task.query_dim))
    weights, starts, goals = model.movement_parameters(problem, queries,
                                                       model.predict_targets(queries))
    times = np.linspace(problem.times[0], problem.times[-1], 200)
    movements = problem.dmp.rollout(weights, starts, goals, times)
    arm = task.task_space
    runs = []
    for _ in range(args.repeats):
        started = time.perf_counter()
        clearance = arm.clearance(movements, task.obstacles)
        runs.append(time.perf_counter() - started)
    sphere_seconds = float(np.median(runs))
    configurations = movements.shape[0] * movements.shape[1]
    print(f"whole-arm clearance of {args.movements} movements x 200 samples "
          f"({configurations} configurations, {arm.n_spheres} spheres, "
          f"{len(task.obstacles)} obstacles): median {sphere_seconds:.2f} s of "
          f"{args.repeats} ({', '.join(f'{s:.2f}' for s in runs)}); smallest "
          f"{clearance.min():.4f} m")

    checker = MeshClearance(panda_urdf(), [robot_data_dir()], arm.joint_names,
                            task.obstacles)
    subset = movements[:10]
    started = time.perf_counter()
    mesh = checker.distances(subset)
    mesh_seconds = (time.perf_counter() - started) / subset[..., 0].size
    per_sphere = sphere_seconds / configurations
    gap = mesh - clearance[:10]
    print(f"exact mesh distance (Pinocchio + coal, {checker.robot_geometries} geometries): "
          f"{mesh_seconds * 1e3:.3f} ms per configuration, {mesh_seconds / per_sphere:.0f}x "
          f"the sphere model's {per_sphere * 1e6:.2f} us; the sphere model is below the mesh "
          f"distance by {np.median(gap):.4f} m (median), {gap.min():.4f} to {gap.max():.4f} m")


if __name__ == "__main__":
    main()
