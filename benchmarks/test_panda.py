"""The Franka Panda (the robots extra: ``pip install "tdmp[robots]"``).

The task fit on the shipped ``panda_table`` problem (joint-space DMP, collision spheres
against the table's obstacles); the whole-arm sphere clearance of 10,000 of the model's
movements of 200 samples; and the exact mesh distance of Pinocchio and coal for the same
configurations, per configuration, with how far below it the sphere model stays.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from conftest import describe, once, scenario

import tdmp

pytest.importorskip("pinocchio", reason="the robots extra (pip install \"tdmp[robots]\")")

MOVEMENTS = 10_000


@functools.cache
def fitted():
    problem = scenario("panda_table")
    return problem, tdmp.TaskOrientedRegression().fit(problem)


@functools.cache
def movements() -> np.ndarray:
    problem, model = fitted()
    bounds = problem.task.query_bounds
    queries = np.random.default_rng(0).uniform(bounds[:, 0], bounds[:, 1],
                                               size=(MOVEMENTS, problem.task.query_dim))
    weights, starts, goals = model.movement_parameters(problem, queries,
                                                       model.predict_targets(queries))
    times = np.linspace(problem.times[0], problem.times[-1], 200)
    return problem.dmp.rollout(weights, starts, goals, times)


def test_task_fit(benchmark):
    problem = scenario("panda_table")
    model = once(benchmark, lambda: tdmp.TaskOrientedRegression().fit(problem))
    describe(benchmark, "task fit, panda_table", M=problem.demos.n_demos,
             verified=model.verified_,
             **{"verified min clearance": round(float(model.verified_min_clearance_), 4),
                "required": problem.task.clearance,
                "grid queries": len(model.verification_grid_)})


def test_sphere_clearance(benchmark):
    problem, _ = fitted()
    arm, obstacles = problem.task.task_space, problem.task.obstacles
    paths = movements()
    clearance = benchmark.pedantic(arm.clearance, (paths, obstacles), rounds=3,
                                   warmup_rounds=0)
    describe(benchmark, f"sphere-model clearance, {MOVEMENTS:,} movements x 200 samples",
             configurations=paths.shape[0] * paths.shape[1], spheres=arm.n_spheres,
             obstacles=len(obstacles), **{"smallest clearance": round(float(clearance.min()),
                                                                       4)})


def test_mesh_distance(benchmark):
    from tdmp.robots.mesh_check import MeshClearance
    from tdmp.robots.panda import panda_urdf, robot_data_dir

    problem, _ = fitted()
    arm, obstacles = problem.task.task_space, problem.task.obstacles
    subset = movements()[:10]
    checker = MeshClearance(panda_urdf(), [robot_data_dir()], arm.joint_names, obstacles)
    mesh = once(benchmark, lambda: checker.distances(subset))
    gap = mesh - arm.clearance(subset, obstacles)
    describe(benchmark, "exact mesh distance (Pinocchio + coal), 10 movements x 200 samples",
             configurations=subset.shape[0] * subset.shape[1],
             **{"geometries": checker.robot_geometries,
                "sphere model below the mesh by (median)": round(float(np.median(gap)), 4),
                "at least": round(float(gap.min()), 4)})
    assert gap.min() >= -1e-9
