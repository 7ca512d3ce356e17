"""KR vs LWR vs task-oriented regression on Figs. 4/5 (ellipse + outlier) and Fig. 11.

For each scenario and method: collisions and minimum clearance over a dense grid of queries
across ``query_bounds``, the imitation error at the training queries (largest deviation from
each demonstration, the outlier excluded), the error at the scenario's test queries against
demonstrations planned there, and the fit time. Writes ``metrics.json``, ``table.md`` and one
paper-style figure per scenario into the output directory.

Usage::

    python scripts/experiment_task.py [--out results/task]
"""

from __future__ import annotations

import argparse
import runpy
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import tdmp
from tdmp.evaluation import max_deviation
from tdmp.grid import query_grid
from tdmp.io import ensure_directory
from tdmp.plotting import draw_generated, draw_obstacles, draw_paths, save_figure
from tdmp.reporting import markdown_table, write_results

SCENARIOS = {"ellipse_outlier": ("Figs. 4, 5", 41), "several_obstacles": ("Fig. 11", 401)}
METHODS = {"kr": ("KR", "tab:blue"), "lwr": ("LWR", "tab:orange"),
           "task": ("task-oriented", "tab:green")}
COLUMNS = [("grid_queries", "grid queries", "{:d}"), ("grid_collisions", "collisions", "{:d}"),
           ("grid_below_clearance", "below clearance", "{:d}"),
           ("grid_min_clearance", "min clearance", "{:.3f}"),
           ("imitation_deviation", "imitation max dev. (mean)", "{:.3f}"),
           ("test_deviation", "test max dev. (mean)", "{:.3f}"),
           ("fit_seconds", "fit s", "{:.2f}")]


def evaluate(name: str):
    path = tdmp.scenarios.scenario_path(name)
    problem = tdmp.load_problem(path)
    module = runpy.run_path(str(path), run_name="tdmp_problem")
    test_queries = module["TEST_QUERIES"]
    planner_kwargs = {"outlier": False} if "OUTLIER_QUERY" in module else {}
    truth = module["make_demonstrations"](test_queries, **planner_kwargs)
    demos = problem.demos
    clean = np.ones(demos.n_demos, dtype=bool)
    if "OUTLIER_QUERY" in module:
        clean = ~np.all(np.isclose(demos.queries, module["OUTLIER_QUERY"]), axis=1)
    grid = query_grid(problem.task.query_bounds, SCENARIOS[name][1])
    results, models = {}, {}
    for method in METHODS:
        started = time.perf_counter()
        model = tdmp.make_estimator(method).fit(problem)
        seconds = time.perf_counter() - started
        on_grid = model.generate(grid)
        at_demos = model.generate(demos.queries)
        at_tests = model.generate(test_queries)
        results[method] = {
            "grid_queries": len(grid),
            "grid_collisions": int(np.sum(on_grid.min_clearance < 0)),
            "grid_below_clearance": int(np.sum(on_grid.min_clearance < problem.task.clearance)),
            "grid_min_clearance": float(on_grid.min_clearance.min()),
            "imitation_deviation": float(np.mean(max_deviation(
                at_demos.task_trajectories[clean], demos.trajectories[clean]))),
            "test_deviation": float(np.mean(max_deviation(at_tests.task_trajectories,
                                                          truth.trajectories))),
            "fit_seconds": seconds, "model": model.summary()}
        models[method] = model
    return problem, test_queries, truth, results, models, clean


def figure(name, problem, test_queries, truth, models, clean, out: Path) -> Path:
    fig, axes = plt.subplots(1, len(METHODS), figsize=(5 * len(METHODS), 5), sharey=True)
    shown = test_queries
    if problem.task.query_dim == 2:  # one half-width, so that one ellipse is drawn
        width = test_queries[len(test_queries) // 2, 1]
        shown = np.stack([np.linspace(*problem.task.query_bounds[0], 9),
                          np.full(9, width)], axis=1)
    for ax, (method, (label, color)) in zip(axes, METHODS.items()):
        draw_obstacles(ax, problem.task.obstacles_for(shown[0]))
        draw_paths(ax, problem.demos.trajectories[clean], color="0.7", linewidth=0.8,
                   label="demonstrations", endpoints=False)
        if not np.all(clean):
            draw_paths(ax, problem.demos.trajectories[~clean], color="tab:red",
                       linewidth=1.5, label="outlier demonstration", endpoints=False)
        generated = models[method].generate(shown)
        draw_generated(ax, generated, color=color, label=label)
        ax.set_title(f"{SCENARIOS[name][0]}: {label}")
        ax.set_aspect("equal")
        ax.legend(loc="lower right", fontsize=7)
    target = out / f"{name}.png"
    save_figure(fig, target)
    return target


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/task", help="output directory")
    args = parser.parse_args()
    out = ensure_directory(args.out)
    all_results = {}
    for name in SCENARIOS:
        problem, test_queries, truth, results, models, clean = evaluate(name)
        all_results[name] = results
        print(f"wrote {figure(name, problem, test_queries, truth, models, clean, out)}")
    table = markdown_table(all_results, COLUMNS, lambda n: f"{n} ({SCENARIOS[n][0]})",
                           lambda m: METHODS[m][0])
    write_results(out, all_results, table)
    print(table)


if __name__ == "__main__":
    main()
