"""KR vs RBF-LWR on the paper's Fig. 2 (boundary) and Fig. 3 (irregular queries) scenarios.

For each scenario and method: leave-one-out error in weight space (eq. 16) and trajectory
space (eq. 17: max deviation and DTW), and the error at the scenario's held-out test queries
against demonstrations planned at those queries. Writes ``metrics.json``, ``table.md`` and one
paper-style figure per scenario into the output directory.

Usage::

    tdmp experiment regression [--out results/regression] [--docs docs]
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import tdmp
from tdmp.app.plotting import draw_obstacles, draw_paths, save_figure
from tdmp.app.reporting import report_scenarios
from tdmp.regression.base import extrapolation_expected
from tdmp.regression.evaluation import leave_one_out_rollouts, regression_metrics

SCENARIOS = {"boundary": "Fig. 2", "irregular": "Fig. 3"}
METHODS = {"kr": ("KR", "tab:blue"), "lwr": ("LWR", "tab:green"),
           "lwr-average": ("LWR, eq. 10 (averaged eta)", "tab:olive")}
#: Each method's estimator: eq. 10 as the paper writes it beside tdmp's least-squares LWR.
ESTIMATORS = {"kr": tdmp.KernelRegression, "lwr": tdmp.RBFRegression,
              "lwr-average": lambda: tdmp.RBFRegression(output_weights="average")}
COLUMNS = [("loo_weight_error", "LOO weight err. (rel.)", "{:.3g}"),
           ("loo_max_deviation", "LOO max dev.", "{:.3f}"),
           ("loo_dtw", "LOO DTW", "{:.3f}"),
           ("test_max_deviation", "test max dev. (mean)", "{:.3f}"),
           ("test_worst_deviation", "test max dev. (worst)", "{:.3f}"),
           ("test_dtw", "test DTW", "{:.3f}"),
           ("test_collisions", "test collisions", "{:d}")]


def run_scenario(name: str):
    module = tdmp.scenarios.load_scenario(name)
    problem = module["problem"]
    test_queries = module["TEST_QUERIES"]
    truth = module["make_demonstrations"](test_queries)
    results, models = {}, {}
    for method in METHODS:
        model = ESTIMATORS[method]().fit(problem)
        results[method] = regression_metrics(model, problem, test_queries, truth.trajectories)
        results[method]["model"] = model.summary()
        models[method] = model
    return problem, test_queries, truth, results, models


def figure(name, problem, test_queries, truth, models, out: Path) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(10, 5), sharey=True)
    obstacles = problem.task.obstacles_for(problem.demos.queries[0])
    for ax in axes:
        draw_obstacles(ax, obstacles)
        ax.set_aspect("equal")
    axes[0].set_title(f"{SCENARIOS[name]}: leave-one-out")
    axes[1].set_title(f"{SCENARIOS[name]}: test queries {np.round(test_queries[:, 0], 2)}")
    draw_paths(axes[0], problem.demos.trajectories, color="tab:red", label="demonstrations",
               linewidth=2.0)
    draw_paths(axes[1], truth.trajectories, color="tab:red", label="planned ground truth",
               linewidth=2.0)
    for method, (label, color) in METHODS.items():
        model = models[method]
        draw_paths(axes[0], leave_one_out_rollouts(model, problem), color=color, label=label,
                   linestyle=":", linewidth=1.8, endpoints=False)
        with extrapolation_expected():     # Fig. 2's tests lie near and beyond the bounds
            tested = model.generate(test_queries).task_trajectories
        draw_paths(axes[1], tested, color=color, label=label, linestyle=":", linewidth=1.8,
                   endpoints=False)
    for ax in axes:
        ax.legend(loc="lower right", fontsize=8)
    return save_figure(fig, out / f"regression_{name}.png")


def run(out, scenarios=None) -> dict:
    """Evaluate ``scenarios`` (default both), write figures, metrics.json and table.md."""
    def evaluate(name, out):
        problem, test_queries, truth, results, models = run_scenario(name)
        return results, figure(name, problem, test_queries, truth, models, out)

    return report_scenarios(out, scenarios or SCENARIOS, evaluate, COLUMNS,
                            lambda n: f"{n} ({SCENARIOS[n]})", lambda m: METHODS[m][0])
