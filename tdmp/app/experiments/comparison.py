"""KR vs LWR vs task-oriented vs model switching on the paper's Figs. 1/6, 4/5, 7/8, 9/10, 11.

For each scenario and method: collisions, queries below the clearance and the minimum
clearance over a dense grid of queries across ``query_bounds`` (for the singular scenario with
41 extra queries within 0.02 of the singular point), models found and outliers flagged
(switching), the error at the scenario's test queries against movements planned there, the
task-space goal error, and for the arm scenarios the straightness of the approach lines
(largest distance from the straight segment) or the circle-radius error; and the fit time.
Writes ``metrics.json``, ``table.md`` and one paper-style figure per scenario.

Usage::

    tdmp experiment comparison [--out DIR] [--docs docs]   # every scenario: docs/switching.md
    tdmp experiment singular [--out DIR]                   # one scenario
"""

from __future__ import annotations

import textwrap
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import tdmp
from tdmp.app.plotting import (
    LEGEND_FONTSIZE,
    TITLE_FONTSIZE,
    draw_obstacles,
    draw_obstacles_3d,
    draw_paths,
    equal_aspect,
    save_figure,
)
from tdmp.app.reporting import report_scenarios
from tdmp.regression.base import extrapolation_expected
from tdmp.regression.evaluation import max_deviation
from tdmp.util.grid import query_grid

SCENARIOS = {"singular_obstacle": ("Figs. 1, 6", 201), "ellipse_outlier": ("Figs. 4, 5", 41),
             "arm_approach": ("Figs. 7, 8", 201), "arm_circles": ("Figs. 9, 10", 201),
             "several_obstacles": ("Fig. 11", 401), "rectangle_wall": ("rectangle", 401),
             "point_post": ("3-D point", 41), "pillar_3d": ("3-D singular", 401)}
METHODS = {"kr": ("KR", "tab:blue"), "lwr": ("LWR", "tab:orange"),
           "task": ("task-oriented", "tab:green"), "switching": ("switching", "tab:red"),
           "task-absolute": ("task-oriented, eq. 18's R as written", "tab:purple"),
           "lwr-average": ("LWR, eq. 10's averaged eta", "tab:brown"),
           "task-kernels": ("task-oriented, eq. 18 as written (over the kernels)", "tab:pink")}
#: The estimators that are not a method's defaults (:func:`tdmp.make_estimator`): the
#: paper's forms beside tdmp's (docs/equations.md).
ESTIMATORS = {"task-absolute": lambda: tdmp.TaskOrientedRegression(effort="absolute"),
              "lwr-average": lambda: tdmp.RBFRegression(output_weights="average"),
              # the paper has no certificate: its form is checked on the grid, as it
              # writes it (three N, each certified, took most of the ellipse's fit); nor
              # does it move an arm's regressed end configuration onto the task goal
              "task-kernels": lambda: tdmp.TaskOrientedRegression(
                  parameters="kernels", effort="absolute", certify=False,
                  end_configuration="regressed")}
COLUMNS = [("grid_queries", "grid queries", "{:d}"), ("grid_collisions", "collisions", "{:d}"),
           ("grid_below_clearance", "below clearance", "{:d}"),
           ("grid_min_clearance", "min clearance", "{:.3f}"), ("models", "models", "{}"),
           ("outliers", "outliers", "{}"), ("test_deviation", "test max dev. (mean)", "{:.3f}"),
           ("goal_error", "task goal error (max)", "{:.4f}"),
           ("shape_error", "straightness / radius error (max)", "{}"),
           ("fit_seconds", "fit s", "{:.2f}")]


def scenario_grid(name, problem):
    grid = query_grid(problem.task.query_bounds, SCENARIOS[name][1])
    if name == "singular_obstacle":
        grid = np.vstack([grid, np.linspace(-0.02, 0.02, 41)[:, None]])
    return grid


def shape_error(name, module, queries, paths):
    """Straightness (arm approach) or radius error (arm circles); None elsewhere."""
    if name == "arm_approach":
        errors = []
        for q, path in zip(queries, paths):
            a, b = module["START_POINT"], module["task_goal"](q)
            direction = (b - a) / np.linalg.norm(b - a)
            offsets = path - a
            errors.append(np.max(np.abs(offsets[:, 0] * direction[1]
                                        - offsets[:, 1] * direction[0])))
        return float(np.max(errors))
    if name == "arm_circles":
        radii = np.linalg.norm(paths - module["CENTER"], axis=2)
        return float(np.max(np.abs(radii - queries[:, :1])))
    return None


def goal_error(name, module, problem, queries, paths):
    if name == "arm_approach":
        goals = np.stack([module["task_goal"](q) for q in queries])
    elif problem.task.goal is not None:
        goals = problem.task.to_task_space(problem.goals(queries)[:, None, :])[:, 0]
    else:
        return float("nan")
    return float(np.max(np.linalg.norm(paths[:, -1] - goals, axis=1)))


def outlier_mask(module, problem) -> np.ndarray:
    """True for the demonstrations a scenario plants as outliers (``OUTLIER_QUERY``)."""
    if "OUTLIER_QUERY" not in module:
        return np.zeros(problem.demos.n_demos, dtype=bool)
    return np.all(np.isclose(problem.demos.queries, module["OUTLIER_QUERY"]), axis=1)


def evaluate(name: str, methods=("kr", "lwr", "task", "switching"), change_problem=None):
    """Fit ``methods`` on scenario ``name`` (its problem, or ``change_problem(module)``'s:
    the same demonstrations under other terms) and measure them; see the module."""
    module = tdmp.scenarios.load_scenario(name)
    problem = module["problem"] if change_problem is None else change_problem(module)
    tests = module["TEST_QUERIES"]
    planner_kwargs = {"outlier": False} if "OUTLIER_QUERY" in module else {}
    truth = problem.task.to_task_space(
        module["make_demonstrations"](tests, **planner_kwargs).trajectories)
    clean = ~outlier_mask(module, problem)
    demos = problem.task.to_task_space(problem.demos.trajectories)
    grid = scenario_grid(name, problem)
    results, models = {}, {}
    for method in methods:
        started = time.perf_counter()
        try:
            model = ESTIMATORS.get(method, lambda m=method: tdmp.make_estimator(m))().fit(
                problem)
        except tdmp.TdmpError as exc:  # one smooth model cannot serve a singular task
            seconds = time.perf_counter() - started
            results[method] = {key: "-" for key, _, _ in COLUMNS} | {
                "grid_queries": len(grid), "grid_collisions": "fit failed",
                "fit_seconds": seconds, "error": str(exc)}
            print(f"{name}: {method} failed after {seconds:.1f} s: {exc}", flush=True)
            continue
        seconds = time.perf_counter() - started
        on_grid = model.generate(grid)
        with extrapolation_expected():     # the paper's tests extrapolate on purpose
            at_tests = model.generate(tests)
        at_demos = model.generate(problem.demos.queries)
        finite = np.isfinite(on_grid.min_clearance)
        shape = shape_error(name, module, tests, at_tests.task_trajectories)
        results[method] = {
            "grid_queries": len(grid),
            "grid_collisions": int(np.sum(on_grid.min_clearance < 0)),
            "grid_below_clearance": int(np.sum(on_grid.min_clearance
                                               < problem.task.clearance)),
            "grid_min_clearance": (float(on_grid.min_clearance.min()) if finite.any()
                                   else float("inf")),
            "models": len(model.models_) if method == "switching" else 1,
            "outliers": (model.outliers_.tolist() if method == "switching" else "-"),
            "imitation_deviation": float(np.mean(max_deviation(
                at_demos.task_trajectories[clean], demos[clean]))),
            "test_deviation": float(np.mean(max_deviation(at_tests.task_trajectories,
                                                          truth))),
            "goal_error": goal_error(name, module, problem, tests,
                                     at_tests.task_trajectories),
            "shape_error": "-" if shape is None else f"{shape:.4f}",
            "fit_seconds": seconds, "model": model.summary()}
        models[method] = model
    return problem, module, tests, truth, results, models, grid, clean


#: Colours of model switching's local models in the figures.
MODEL_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:olive")
#: Colliding grid movements drawn per panel (the table counts all of them).
MAX_COLLIDING_SHOWN = 25


def figure(name, problem, tests, models, out: Path, filename: str | None = None,
           grid=None, clean=None, methods=("kr", "lwr", "task", "switching")) -> Path:
    """One panel per method: demonstrations (planted outliers, where ``clean`` is False, in
    red), the movements at sample queries (model switching's coloured by local model), and
    the movements of the dense ``grid`` that collide (the ones the table counts), in black."""
    spatial = problem.task.workspace_dim == 3
    if spatial:   # a point moving in 3-D: one 3-D panel per method
        fig = plt.figure(figsize=(4.5 * len(methods), 4.8))
        axes = [fig.add_subplot(1, len(methods), i + 1, projection="3d")
                for i in range(len(methods))]
    else:
        fig, axes = plt.subplots(1, len(methods), figsize=(4.5 * len(methods), 4.8),
                                 sharey=True)
    shown = tests
    if name == "singular_obstacle":
        shown = np.concatenate([np.linspace(-5, 5, 11), [-0.02, 0.02]])[:, None]
    if problem.task.query_dim == 2:
        width = tests[len(tests) // 2, 1]
        shown = np.stack([np.linspace(*problem.task.query_bounds[0], 9),
                          np.full(9, width)], axis=1)
    demos = problem.task.to_task_space(problem.demos.trajectories)
    if clean is None:
        clean = np.ones(len(demos), dtype=bool)
    for ax, method in zip(axes, methods):
        label, color = METHODS[method]
        (draw_obstacles_3d if spatial else draw_obstacles)(ax,
                                                            problem.task.obstacles_for(shown[0]))
        if method not in models:
            ax.set_title(textwrap.fill(f"{SCENARIOS[name][0]}: {label} (fit failed)", 40),
                         fontsize=TITLE_FONTSIZE)
            draw_paths(ax, demos, color="0.7", linewidth=0.8, endpoints=False)
            equal_aspect(ax, demos if spatial else None)
            continue
        draw_paths(ax, demos[clean], color="0.7", linewidth=0.8, label="demonstrations",
                   endpoints=False)
        if not np.all(clean):
            draw_paths(ax, demos[~clean], color="tab:red", linewidth=1.5,
                       label="outlier demonstration", endpoints=False)
        with extrapolation_expected():
            generated = models[method].generate(shown)
        if method == "switching" and len(models[method].models_) > 1:
            index = generated.model_index
            for m in np.unique(index):
                draw_paths(ax, generated.task_trajectories[index == m],
                           color=MODEL_COLORS[m % len(MODEL_COLORS)], linestyle="--",
                           linewidth=1.6, label=f"{label}, model {m}")
        else:
            draw_paths(ax, generated.task_trajectories, color=color, linestyle="--",
                       linewidth=1.6, label=label)
        if grid is not None:
            dense = models[method].generate(grid)
            colliding = np.flatnonzero(dense.min_clearance < 0)
            colliding_label = f"colliding: {colliding.size} of {len(grid)} grid queries"
            if problem.task.query_dim == 2:
                # Only the grid's row at the drawn obstacle's size: the others collide with
                # obstacles that are not drawn.
                row = np.isclose(grid[:, 1], grid[np.argmin(np.abs(grid[:, 1] - width)), 1])
                colliding_label += (f"; drawn: the {int(np.sum(row[colliding]))} at q1 = "
                                    f"{grid[row][0, 1]:.3g}")
                colliding = colliding[row[colliding]]
            if colliding.size:
                drawn = colliding[np.linspace(0, colliding.size - 1,
                                              min(colliding.size, MAX_COLLIDING_SHOWN)
                                              ).astype(int)]
                if drawn.size < colliding.size:
                    colliding_label += f" ({drawn.size} of them drawn)"
                draw_paths(ax, dense.task_trajectories[drawn], color="k", linewidth=1.0,
                           endpoints=False, label=colliding_label)
        # the paper's forms have long names: wrapped, they stay over their own panel
        ax.set_title(textwrap.fill(f"{SCENARIOS[name][0]}: {label}", 40),
                     fontsize=TITLE_FONTSIZE)
        equal_aspect(ax, demos if spatial else None)
        # Below the panel: inside, it hid the obstacle.
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.06), fontsize=LEGEND_FONTSIZE)
    return save_figure(fig, out / (filename or f"switching_{name}.png"))


def run(out, scenarios=None, methods=("kr", "lwr", "task", "switching"), columns=COLUMNS,
        prefix="switching", change_problem=None) -> dict:
    """Evaluate ``scenarios`` (default all) with ``methods``; write one figure per scenario
    (``PREFIX_SCENARIO.png``), metrics.json and table.md (``columns``). ``change_problem``:
    see :func:`evaluate`."""
    def evaluate_and_draw(name, out):
        problem, module, tests, truth, results, models, grid, clean = evaluate(
            name, methods, change_problem)
        return results, figure(name, problem, tests, models, out, f"{prefix}_{name}.png",
                               grid=grid, clean=clean, methods=methods)

    return report_scenarios(out, scenarios or SCENARIOS, evaluate_and_draw, columns,
                            lambda n: f"{n} ({SCENARIOS[n][0]})", lambda m: METHODS[m][0])
