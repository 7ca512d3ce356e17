"""The Franka Panda (``tdmp[robots]``): KR, LWR, task-oriented and switching, whole arm.

For each scenario and method: the fit time, and on a dense grid of targets (21 x 21) the
movements that collide or come within the clearance by the sphere model, the exact mesh
clearance of every generated movement by Pinocchio and coal (:mod:`tdmp.robots.mesh_check`, on
the joint trajectories alone), the joint-limit margin and the tip's distance from its target
at the end. Writes ``metrics.json``, ``table.md`` and one 3-D figure per scenario (the
obstacles, the hands' paths of LWR and the task-oriented model on a 4 x 4 grid of targets
between the training ones, the arm at the start and at three targets).

Usage::

    tdmp experiment panda [--out results/panda] [--docs docs]
"""

from __future__ import annotations

import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import tdmp
from tdmp.app.plotting import draw_arm, save_figure
from tdmp.app.reporting import report_scenarios
from tdmp.regression.base import extrapolation_expected
from tdmp.robots.mesh_check import MeshClearance
from tdmp.util.grid import query_grid

SCENARIOS = ("panda_table", "panda_shelf")
METHODS = {"kr": ("KR", "tab:blue"), "lwr": ("LWR", "tab:green"),
           "task": ("task-oriented", "tab:red"), "switching": ("switching", "tab:purple")}
GRID = 21
COLUMNS = [("fit_seconds", "fit (s)", "{:.1f}"),
           ("collisions", "collide (spheres)", "{:d}"),
           ("within_clearance", "within clearance (spheres)", "{:d}"),
           ("mesh_within_clearance", "within clearance (meshes)", "{:d}"),
           ("mesh_min_clearance", "min mesh clearance (m)", "{:.4f}"),
           ("sphere_min_clearance", "min sphere clearance (m)", "{:.4f}"),
           ("limit_violations", "cross a joint limit", "{:d}"),
           ("max_end_error_mm", "max end error (mm)", "{:.1f}")]


def evaluate(problem, model, grid, target, checker) -> dict:
    task = problem.task
    generated = model.generate(grid)
    mesh = checker.distances(generated.trajectories).min(axis=1)
    end = generated.task_trajectories[:, -1]
    targets = np.stack([target(q) for q in grid])
    return {"movements": len(grid),
            "collisions": int(np.sum(generated.min_clearance < 0)),
            "within_clearance": int(np.sum(generated.min_clearance < task.clearance)),
            "mesh_within_clearance": int(np.sum(mesh < task.clearance)),
            "mesh_min_clearance": float(mesh.min()),
            "sphere_min_clearance": float(generated.min_clearance.min()),
            "limit_violations": int(np.sum(generated.limit_margin < 0)),
            "max_end_error_mm": float(np.linalg.norm(end - targets, axis=1).max() * 1e3),
            "model": model.summary()}


def _box_edges(box):
    c, h = np.asarray(box.center), np.asarray(box.half_extents)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h + c
    return [(corners[i], corners[j]) for i in range(8) for j in range(i + 1, 8)
            if np.sum(np.abs(corners[i] - corners[j]) > 1e-12) == 1]


def figure(name, problem, models, out: Path) -> Path:
    task, arm = problem.task, problem.task.task_space
    fig = plt.figure(figsize=(12, 5.5))
    # Between the training targets (a 4 x 4 grid against their 3 x 3), where the methods
    # differ; movements that come within the clearance are drawn thick.
    shown = query_grid(task.query_bounds, 4)
    for column, method in enumerate(("lwr", "task")):
        ax = fig.add_subplot(1, 2, column + 1, projection="3d")
        for obstacle in task.obstacles:
            if isinstance(obstacle, tdmp.Box):
                for a, b in _box_edges(obstacle):
                    ax.plot(*np.stack([a, b]).T, color="0.4", linewidth=1.0)
            else:
                u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
                r, c = obstacle.radius, obstacle.center
                ax.plot_surface(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                                c[2] + r * np.cos(v), color="0.6", alpha=0.5, linewidth=0)
        with extrapolation_expected():
            generated = models[method].generate(shown)
        label, color = METHODS[method]
        close = generated.min_clearance < task.clearance
        for k, path in enumerate(generated.task_trajectories):
            ax.plot(*path.T, color="k" if close[k] else color,
                    linewidth=3.0 if close[k] else 1.5,
                    label=f"{label} hand" if k == 0 else None)
        if np.any(close):
            ax.plot([], [], color="k", linewidth=3.0,
                    label=f"{int(close.sum())} within the clearance (whole arm)")
        demo_paths = task.to_task_space(problem.demos.trajectories)
        for k, path in enumerate(demo_paths):
            ax.plot(*path.T, color="k", linewidth=0.8, linestyle=":",
                    label="demonstrations" if k == 0 else None)
        poses = [generated.trajectories[0, 0]] + [generated.trajectories[i, -1]
                                                  for i in (0, 6, 15)]
        for k, pose in enumerate(poses):
            draw_arm(ax, arm, pose, label="arm (start, three targets)" if k == 0 else None)
        clearance = generated.min_clearance.min()
        ax.set_title(f"{name}: {label} (min clearance {clearance:.3f} m)", fontsize=9)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.set_box_aspect((1, 1, 0.8))
        ax.view_init(elev=25, azim=-130)
        ax.legend(loc="upper left", fontsize=7)
    return save_figure(fig, out / f"{name}.png")


def run(out, scenarios=None) -> dict:
    """Evaluate ``scenarios`` (default: both), write the figures, metrics and table."""
    return report_scenarios(out, scenarios or SCENARIOS, evaluate_scenario, COLUMNS,
                            lambda n: f"{n} ({GRID}x{GRID} targets)", lambda m: METHODS[m][0])


def evaluate_scenario(name: str, out: Path) -> tuple[dict, Path]:
    """Fit every method on scenario ``name`` and check it on the grid; draw the figure."""
    module = tdmp.scenarios.load_scenario(name)
    problem, target = module["problem"], module["task_goal"]
    arm = problem.task.task_space
    checker = MeshClearance(arm.urdf, arm.package_dirs, arm.joint_names,
                            problem.task.obstacles, frozen=arm.frozen)
    grid = query_grid(problem.task.query_bounds, GRID)
    results, models = {}, {}
    for method in METHODS:
        started = time.perf_counter()
        model = tdmp.make_estimator(method).fit(problem)
        seconds = time.perf_counter() - started
        results[method] = evaluate(problem, model, grid, target, checker)
        results[method]["fit_seconds"] = seconds
        models[method] = model
        print(f"{name} {method}: fitted in {seconds:.1f} s, min mesh clearance "
              f"{results[method]['mesh_min_clearance']:.4f} m", flush=True)
    return results, figure(name, problem, models, out)
