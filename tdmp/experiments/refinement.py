"""QP refinement (OSQP) vs PI2 and PI^BB on the paper's problems and on crossing demos.

For every scenario and refinement method, every demonstration is refined with the same cost
(``beta = 0.5``; constraints hard for the QP, a penalty for PI2) and the script reports the mean
final cost, the demonstrations still closer than the clearance and the worst violation, the
rollouts evaluated, and the wall time (all measured in the same run; the ratio is PI2's time
over the QP's). PI2 and PI^BB run 100 updates of 10 rollouts with a fixed seed. Writes
``metrics.json``, ``table.md``, ``refinement_curves.png`` (cost against rollouts: PI2's
learning curves against the QP's iterations) and ``refinement_crossing.png`` (the crossing
demonstrations before and after) into the output directory.

Usage::

    python scripts/compare_refinement.py [--out results/refinement]
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

import tdmp
from tdmp.io import ensure_directory
from tdmp.plotting import draw_obstacles, draw_paths, save_figure
from tdmp.reporting import markdown_table, write_results

SCENARIOS = ["crossing_demos", "singular_obstacle", "several_obstacles", "ellipse_outlier",
             "arm_approach", "arm_circles"]
METHODS = {"qp": ("QP (OSQP)", "tab:green"), "pi2": ("PI2", "tab:purple"),
           "pibb": ("PI^BB", "tab:orange")}
COLUMNS = [("demos", "demos", "{:d}"), ("initial_cost", "initial cost", "{:.4f}"),
           ("mean_cost", "final cost (mean)", "{:.4f}"),
           ("infeasible", "below clearance", "{:d}"),
           ("max_violation", "worst violation", "{:.4f}"),
           ("rollouts", "rollouts (total)", "{:d}"), ("seconds", "wall s", "{:.3f}"),
           ("ms_per_demo", "ms per demo", "{:.1f}"), ("time_ratio", "time / QP's", "{:.1f}")]


def refine_all(problem, method: str, updates: int):
    settings = {} if method == "qp" else {"n_updates": updates, "n_rollouts": 10}
    refiner = tdmp.make_refiner(method, seed=0, **settings)
    return tdmp.refine_demonstrations(problem, refiner)


def evaluate(name: str, updates: int):
    problem = tdmp.load_problem(tdmp.scenarios.scenario_path(name))
    clearance = problem.task.clearance
    results, refined = {}, {}
    for method in METHODS:
        outcome = refine_all(problem, method, updates)
        refined[method] = outcome
        initial = np.mean([r.history[0][1] for r in outcome.results])
        violation = np.maximum(clearance - outcome.min_clearance, 0.0)
        results[method] = {
            "demos": len(outcome.cost), "initial_cost": float(initial),
            "mean_cost": float(outcome.cost.mean()),
            "infeasible": int(np.sum(~outcome.feasible)),
            "max_violation": float(violation.max()) if np.isfinite(violation).all() else 0.0,
            "rollouts": int(outcome.rollouts.sum()), "seconds": float(outcome.seconds.sum()),
            "ms_per_demo": float(1000 * outcome.seconds.mean()),
            "ms_per_demo_max": float(1000 * outcome.seconds.max())}
    qp_seconds = results["qp"]["seconds"]
    for method in METHODS:
        results[method]["time_ratio"] = results[method]["seconds"] / qp_seconds
    return problem, results, refined


def curves_figure(all_refined, out):
    names = list(all_refined)
    fig, axes = plt.subplots(2, (len(names) + 1) // 2, figsize=(15, 8))
    for ax, name in zip(axes.ravel(), names):
        refined = all_refined[name]
        # The demonstration whose start was worst (the most to repair).
        start_clearance = np.array([r.history[0][2] for r in refined["qp"].results])
        i = int(np.argmin(start_clearance))
        for method, (label, color) in METHODS.items():
            history = np.array(refined[method].results[i].history)
            style = "o-" if method == "qp" else "-"
            ax.plot(history[:, 0], history[:, 1], style, color=color, label=label,
                    markersize=4, linewidth=1.3)
        ax.set_xscale("log")
        ax.set_xlabel("rollouts")
        ax.set_ylabel("cost r")
        ax.set_title(f"{name}, demonstration {i}", fontsize=9)
        ax.legend(fontsize=7)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    target = out / "refinement_curves.png"
    save_figure(fig, target)
    return target


def crossing_figure(problem, refined, out):
    fig, axes = plt.subplots(1, len(METHODS), figsize=(5 * len(METHODS), 5), sharey=True)
    for ax, (method, (label, color)) in zip(axes, METHODS.items()):
        draw_obstacles(ax, problem.task.obstacles_for(problem.demos.queries[0]))
        draw_paths(ax, problem.demos.trajectories, color="0.6", linewidth=0.8,
                   label="demonstrations", endpoints=False)
        draw_paths(ax, refined[method].demos.trajectories, color=color, linewidth=1.5,
                   label=f"refined ({label})")
        ax.set_aspect("equal")
        ax.set_title(f"crossing demos: {label}")
        ax.legend(loc="lower right", fontsize=7)
    target = out / "refinement_crossing.png"
    save_figure(fig, target)
    return target


def run(out, scenarios=None, updates: int = 100) -> dict:
    """Compare the refiners on ``scenarios`` (default all); write figures and tables."""
    out = ensure_directory(out)
    all_results, all_refined = {}, {}
    for name in scenarios or SCENARIOS:
        problem, results, refined = evaluate(name, updates)
        all_results[name], all_refined[name] = results, refined
        print(f"{name}: " + ", ".join(f"{m} cost {r['mean_cost']:.4f} in {r['seconds']:.2f} s"
                                      for m, r in results.items()), flush=True)
        if name == "crossing_demos":
            print(f"wrote {crossing_figure(problem, refined, out)}")
    print(f"wrote {curves_figure(all_refined, out)}")
    table = markdown_table(all_results, COLUMNS, lambda n: n, lambda m: METHODS[m][0])
    write_results(out, all_results, table)
    print(table)
    return all_results
