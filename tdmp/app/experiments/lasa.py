"""Real recordings: the LASA handwriting demonstrations, every method, leave-one-out.

The LASA Handwriting Dataset (S. M. Khansari-Zadeh and A. Billard, "Learning Stable
Non-Linear Dynamical Systems with Gaussian Mixture Models", IEEE Transactions on Robotics
27(5), 2011): for each shape a person drew 7 demonstrations on a tablet, from different
starts to the same end (the origin), each with its own duration and speed. Six shapes ship
with tdmp (``problems/lasa_handwriting.npz``: positions in mm and each recording's own sample
times, as recorded).

Per shape: the recordings become demonstrations as they come
(:meth:`tdmp.Demonstrations.from_recordings`); the query is the start point, the goal the
origin, ``DMP(n_basis=30)``, every method at its defaults, and beside the default the
paper's forms of eq. 18: its R as written (``TaskOrientedRegression(effort="absolute")``)
and eq. 18 as written, over the kernels with eta from the data (``parameters="kernels"``
too). Measured, as a fraction of the demonstration's path length:

* **LOO**: each demonstration left out in turn, generated at its start; the mean distance to it
  (averaged over the 7).
* **train**: fitted on all 7, the largest over them of the mean distance of the movement
  generated at each training start to its demonstration.
* **obstacle**: a circle where a shortcut would hit it (the middle of the straight line from
  the mean start to the goal), as large as leaves every demonstration twice the clearance
  (a tenth of its radius); every method fitted on all 7, and the movements of a 9 x 9 grid
  of starts over the query box (the starts' bounding box) counted where they come within
  the clearance (between samples too).

Usage::

    tdmp experiment lasa [--out DIR] [--docs docs]
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import tdmp
from tdmp.app.plotting import draw_obstacles, draw_paths, save_figure
from tdmp.app.reporting import report_scenarios
from tdmp.problem.scenarios import scenario_path
from tdmp.regression.base import extrapolation_expected
from tdmp.util.grid import query_grid

SHAPES = ("Angle", "CShape", "GShape", "Leaf_2", "Sine", "Worm")
METHODS = {"kr": "KR", "lwr": "LWR", "task": "task-oriented",
           "task-absolute": "task-oriented, eq. 18's R as written",
           "task-kernels": "task-oriented, eq. 18 as written (over the kernels)"}
COLUMNS = [("loo_error", "LOO err. (% path)", "{:.2f}"),
           ("train_error", "train err. (% path, worst)", "{:.2f}"),
           ("obstacle_below", "obstacle: within clearance (of 81)", "{:d}"),
           ("obstacle_min_clearance", "obstacle: min clearance (mm)", "{:.2f}"),
           ("fit_seconds", "fit s", "{:.2f}")]
N_BASIS = 30
GRID = 9


def load_recordings(shape: str) -> tuple[list, list]:
    """The shipped recordings of ``shape``: (positions, times), one (1000, 2) and (1000,)
    array per demonstration, as recorded (mm, seconds)."""
    path = scenario_path("singular_obstacle").with_name("lasa_handwriting.npz")
    with np.load(path) as data:
        positions = data[f"{shape}/positions"].astype(float)
        times = data[f"{shape}/times"].astype(float)
    return list(positions), list(times)


def estimator(method: str):
    if method == "task-absolute":
        return tdmp.TaskOrientedRegression(effort="absolute")
    if method == "task-kernels":
        return tdmp.TaskOrientedRegression(parameters="kernels", effort="absolute")
    return tdmp.make_estimator(method)


def shape_problem(demos: tdmp.Demonstrations, keep=None, obstacles=(), clearance=0.0):
    """The shape's problem on demonstrations ``keep`` (default all): start = the query, goal
    the origin, the query box the starts' bounding box."""
    keep = np.arange(demos.n_demos) if keep is None else np.asarray(keep)
    starts = demos.queries
    low, high = starts.min(axis=0), starts.max(axis=0)
    task = tdmp.Task(start=tdmp.AffineMap(np.eye(2), np.zeros(2)), goal=np.zeros(2),
                     obstacles=list(obstacles), query_bounds=list(zip(low, high)),
                     clearance=clearance)
    sub = tdmp.Demonstrations(starts[keep], demos.trajectories[keep], demos.times,
                              source=demos.source)
    return tdmp.Problem(tdmp.DMP(n_basis=N_BASIS), task, sub)


def _error(path, target) -> float:
    """Mean distance between two movements on the same times, in % of the target's length."""
    length = float(np.linalg.norm(np.diff(target, axis=0), axis=1).sum())
    return 100.0 * float(np.linalg.norm(path - target, axis=1).mean()) / length


def shortcut_obstacle(demos: tdmp.Demonstrations):
    """The circle where a shortcut would hit it, and the clearance (module docstring)."""
    center = 0.5 * demos.queries.mean(axis=0)    # halfway from the mean start to the origin
    circle = tdmp.Circle(tuple(center), 1.0)
    nearest = float(np.min(circle.signed_distance(demos.trajectories))) + 1.0
    radius = nearest / 1.2          # the demonstrations then keep twice the clearance
    return tdmp.Circle(tuple(center), radius), 0.1 * radius


def evaluate(shape: str, out: Path | None, methods=tuple(METHODS)):
    """Every method of ``methods`` on ``shape``: (metrics per method, the figure's path, or
    None without ``out``)."""
    positions, times = load_recordings(shape)
    demos = tdmp.Demonstrations.from_recordings([p[0] for p in positions], positions, times,
                                                source=f"LASA {shape}")
    m = demos.n_demos
    circle, clearance = shortcut_obstacle(demos)
    obstacle_problem = shape_problem(demos, obstacles=[circle], clearance=clearance)
    grid = query_grid(obstacle_problem.task.query_bounds, GRID)
    results, drawn = {}, {}
    for method in methods:
        loo, left_out = [], []
        for i in range(m):
            model = estimator(method).fit(shape_problem(demos, [j for j in range(m) if j != i]))
            with extrapolation_expected():      # a left-out start may lie outside the box
                path = model.generate(demos.queries[[i]]).trajectories[0]
            loo.append(_error(path, demos.trajectories[i]))
            left_out.append(path)
        model = estimator(method).fit(shape_problem(demos))
        train = model.generate(demos.queries).trajectories
        started = time.perf_counter()
        try:
            fitted = estimator(method).fit(obstacle_problem)
            seconds = time.perf_counter() - started
            clear = fitted.generate(grid).min_clearance
            below, smallest = int(np.sum(clear < clearance)), float(clear.min())
            drawn[method] = fitted.generate(grid).trajectories
        except tdmp.TdmpError as exc:
            seconds, below, smallest = time.perf_counter() - started, "failed", "-"
            warnings.warn(f"LASA {shape}, {method} with the obstacle: {exc}", stacklevel=1)
        results[method] = {
            "loo_error": float(np.mean(loo)), "loo_errors": loo,
            "train_error": max(_error(p, d) for p, d in zip(train, demos.trajectories)),
            "obstacle_below": below, "obstacle_min_clearance": smallest,
            "obstacle_clearance": clearance, "fit_seconds": seconds,
            "durations": demos.durations.tolist()}
        results[method]["left_out"] = np.asarray(left_out)
    figure_path = None if out is None else figure(shape, demos, results, circle, drawn, out)
    for metrics in results.values():
        metrics.pop("left_out")
    return results, figure_path


def figure(shape, demos, results, circle, drawn, out: Path) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    colors = {"kr": "tab:blue", "lwr": "tab:green", "task": "tab:orange",
              "task-absolute": "tab:purple", "task-kernels": "tab:pink"}
    axes[0].set_title(f"LASA {shape}: each demonstration left out")
    draw_paths(axes[0], demos.trajectories, color="0.2", label="demonstrations",
               linewidth=2.0)
    for method, label in METHODS.items():
        draw_paths(axes[0], results[method]["left_out"], color=colors[method], label=label,
                   linestyle=":", linewidth=1.5, endpoints=False)
    axes[1].set_title(f"with an obstacle: {GRID} x {GRID} starts (task-oriented)")
    draw_obstacles(axes[1], [circle])
    if "task" in drawn:
        draw_paths(axes[1], drawn["task"], color=colors["task"], linewidth=0.8,
                   endpoints=False)
    draw_paths(axes[1], demos.trajectories, color="0.2", linewidth=2.0)
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
    axes[0].set_ylabel("y (mm)")
    axes[0].legend(loc="best", fontsize=7)
    return save_figure(fig, out / f"lasa_{shape}.png")


def run(out, scenarios=None) -> dict:
    """Evaluate ``scenarios`` (LASA shape names; default all six), write figures,
    metrics.json and table.md."""
    return report_scenarios(out, scenarios or SHAPES, evaluate, COLUMNS,
                            lambda name: f"LASA {name}", lambda method: METHODS[method])
