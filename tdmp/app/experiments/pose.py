"""Pose tasks: KR, LWR, task-oriented and switching on a Cartesian pose scenario.

For each method, on a dense grid of queries: collisions and the minimum clearance of the
positions; the largest angle between a generated movement's final orientation and the task's
goal orientation; how far the generated quaternions are from unit length; the orientation
error against the demonstrations at their own queries and against the demonstrator's
orientations at the scenario's test queries (the largest angle along each path, mean over
paths); the fit and generate times. Writes ``metrics.json``, ``table.md`` and a 3-D figure
(the obstacles; generated paths at the test queries with the cup's up axis drawn along them).

Usage::

    tdmp experiment pose [--out DIR] [--docs docs]
"""

from __future__ import annotations

import time

import matplotlib.pyplot as plt
import numpy as np

import tdmp
from tdmp.app.plotting import draw_obstacles_3d, draw_orientations, draw_paths, save_figure
from tdmp.app.reporting import report_scenarios
from tdmp.geometry.quaternion import orientation_angle
from tdmp.util.grid import query_grid

SCENARIOS = {"pose_pour": ("cup, tipped to pour", 21)}
METHODS = {"kr": ("KR", "tab:blue"), "lwr": ("LWR", "tab:orange"),
           "task": ("task-oriented", "tab:green"), "switching": ("switching", "tab:red")}
COLUMNS = [("grid_queries", "grid queries", "{:d}"), ("grid_collisions", "collisions", "{:d}"),
           ("grid_min_clearance", "min clearance", "{:.3f}"),
           ("goal_orientation_error", "goal orientation error (max, deg)", "{:.1e}"),
           ("unit_error", "max abs(norm - 1)", "{:.1e}"),
           ("demo_orientation_error", "at the demos: orientation error (max, deg)", "{:.3f}"),
           ("test_orientation_error", "at the tests: orientation error (mean of max, deg)",
            "{:.3f}"),
           ("fit_seconds", "fit s", "{:.2f}"), ("generate_seconds", "generate s", "{:.2f}")]


def evaluate(name: str, methods=tuple(METHODS)):
    module = tdmp.scenarios.load_scenario(name)
    problem = module["problem"]
    tests = module["TEST_QUERIES"]
    truth = np.stack([module["recorded_orientations"](q, problem.times) for q in tests])
    grid = query_grid(problem.task.query_bounds, SCENARIOS[name][1])
    goals = problem.goal_orientations(grid)
    results, models = {}, {}
    for method in methods:
        started = time.perf_counter()
        try:
            model = tdmp.make_estimator(method).fit(problem)
        except tdmp.TdmpError as exc:
            results[method] = {key: "-" for key, _, _ in COLUMNS} | {
                "grid_queries": len(grid), "grid_collisions": "fit failed", "error": str(exc)}
            print(f"{name}: {method} failed: {exc}", flush=True)
            continue
        fitted = time.perf_counter()
        on_grid = model.generate(grid)
        generated = time.perf_counter()
        quaternions = on_grid.trajectories[..., 3:]
        at_demos = model.generate(problem.demos.queries).trajectories[..., 3:]
        at_tests = model.generate(tests).trajectories[..., 3:]
        results[method] = {
            "grid_queries": len(grid),
            "grid_collisions": int(np.sum(on_grid.min_clearance < 0)),
            "grid_min_clearance": float(on_grid.min_clearance.min()),
            "goal_orientation_error": float(orientation_angle(quaternions[:, -1], goals,
                                                              degrees=True).max()),
            "unit_error": float(np.abs(np.linalg.norm(quaternions, axis=-1) - 1.0).max()),
            "demo_orientation_error": float(orientation_angle(
                at_demos, problem.demos.trajectories[..., 3:], degrees=True).max()),
            "test_orientation_error": float(np.mean(orientation_angle(
                at_tests, truth, degrees=True).max(axis=1))),
            "fit_seconds": fitted - started, "generate_seconds": generated - fitted,
            "model": model.summary()}
        models[method] = model
    return problem, tests, results, models


def figure(name, problem, tests, models, out, filename):
    shown = [m for m in ("lwr", "task") if m in models] or list(models)
    fig = plt.figure(figsize=(6.0 * len(shown), 5.0))
    for i, method in enumerate(shown):
        ax = fig.add_subplot(1, len(shown), i + 1, projection="3d")
        draw_obstacles_3d(ax, problem.task.obstacles)
        generated = models[method].generate(tests)
        draw_paths(ax, generated.task_trajectories, color=METHODS[method][1],
                   label=METHODS[method][0])
        draw_orientations(ax, generated.trajectories, label="cup's up axis")
        # the paths' surroundings, to scale: the table would dwarf them
        low = generated.task_trajectories.min(axis=(0, 1)) - 0.12
        high = generated.task_trajectories.max(axis=(0, 1)) + 0.12
        for axis, lo, hi in zip("xyz", low, high):
            getattr(ax, f"set_{axis}lim")(lo, hi)
        ax.set_box_aspect(high - low)
        ax.set_title(f"{name}: {METHODS[method][0]} at the test queries")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        ax.legend(loc="upper left", fontsize=9)
    return save_figure(fig, out / filename)


def run(out, scenarios=None, methods=tuple(METHODS)) -> dict:
    """Evaluate ``scenarios`` (default all pose scenarios); one figure per scenario
    (``pose_SCENARIO.png``), metrics.json and table.md."""
    def evaluate_and_draw(name, out):
        problem, tests, results, models = evaluate(name, methods)
        return results, figure(name, problem, tests, models, out, f"pose_{name}.png")

    return report_scenarios(out, scenarios or SCENARIOS, evaluate_and_draw, COLUMNS,
                            lambda n: f"{n} ({SCENARIOS[n][0]})", lambda m: METHODS[m][0])
