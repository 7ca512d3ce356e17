"""QP refinement (OSQP) against PI2, PI^BB and PI^BB-CMA, on the paper's problems and a family.

Every demonstration of every scenario is refined by every method with the same cost r
(``beta = 0.5``, the arrival term included; constraints hard for the QP, a penalty for the
sampling methods), all in one run. The sampling methods run 100 updates of 10 rollouts
(plus the 5 best of the previous update reused), seeded per demonstration. Besides the paper's
scenarios, a generated family (:func:`tdmp.families.problem_family`: four one-sided and four
two-sided problems, queries of one and two dimensions, outliers and grazing recordings as
drawn) is refined and reported as one row per method.

Reported per scenario and method: the mean cost before and after, on how many of the
demonstrations that start feasible the cost went up, how many refined movements are below the
clearance (and of those, where the QP's is not), the largest distance of a movement's end
from its goal (% of the mean path length), rollouts and wall time, and how long each method
took to come within 1 % of the QP's final cost on each demonstration (feasible, best so far).

Writes ``metrics.json``, ``table.md`` (both tables), ``refinement_curves.png`` (cost against
rollouts and against wall time, every method, the demonstration that started worst in each
scenario) and ``refinement_crossing.png`` (the crossing demonstrations before and after).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from ...problem.families import problem_family
from ...problem.files import load_problem
from ...problem.scenarios import scenario_path
from ...refine.demonstrations import make_refiner, refine_demonstrations
from ...util.io import ensure_directory
from ..plotting import draw_obstacles, draw_paths, save_figure
from ..reporting import markdown_table, write_results

SCENARIOS = ["crossing_demos", "singular_obstacle", "several_obstacles", "ellipse_outlier",
             "arm_approach", "arm_circles"]
#: The generated family's row: name -> (number, seed) per side.
FAMILY = {"one": (4, 700), "two": (4, 800)}
FAMILY_NAME = "family (8 generated)"
METHODS = {"qp": ("QP (OSQP)", "tab:green"), "pi2": ("PI2", "tab:purple"),
           "pibb": ("PI^BB", "tab:orange"), "pibb-cma": ("PI^BB-CMA", "tab:blue")}
SAMPLING_UPDATES = 100
#: "Reached the QP's cost": feasible and within this fraction of the QP's final cost.
REACH_TOLERANCE = 0.01

COLUMNS = [("demos", "demos", "{:d}"), ("initial_cost", "initial cost", "{:.4f}"),
           ("mean_cost", "final cost (mean)", "{:.4f}"),
           ("worse", "worse (of feasible starts)", "{}"),
           ("infeasible", "below clearance", "{:d}"),
           ("infeasible_where_qp_is_not", "of those, QP feasible", "{:d}"),
           ("max_end_error", "end error max (% path)", "{:.2f}"),
           ("rollouts", "rollouts (total)", "{:d}"), ("seconds", "wall s", "{:.3f}"),
           ("time_ratio", "time / QP's", "{:.1f}"), ("rollout_ratio", "rollouts / QP's",
                                                      "{:.0f}")]
REACH_COLUMNS = [("reached", "demos within 1 % of the QP's cost", "{}"),
                 ("reach_seconds", "median s to get there", "{}"),
                 ("reach_rollouts", "median rollouts to get there", "{}"),
                 ("qp_ms", "QP ms per demo", "{:.1f}")]


def _refine(problem, method: str):
    settings = {} if method == "qp" else {"n_updates": SAMPLING_UPDATES}
    return refine_demonstrations(problem, make_refiner(method, random_state=0, **settings))


def _end_errors(problem, refined) -> np.ndarray:
    """Distance of each refined movement's end from its goal in task space, over the mean
    task-space path length of the demonstrations."""
    task, demos = problem.task, problem.demos
    paths = task.to_task_space(demos.trajectories)
    length = np.mean(np.linalg.norm(np.diff(paths, axis=1), axis=2).sum(axis=1))
    ends = task.to_task_space(refined.demos.trajectories[:, -1:])[:, 0]
    return np.linalg.norm(ends - paths[:, -1], axis=1) / length


def _reach(result, target: float, clearance: float):
    """(seconds, rollouts) at which a learning curve first comes within the tolerance of
    ``target`` while feasible, or None."""
    limit = target + REACH_TOLERANCE * abs(target)
    for rollouts, cost, min_clearance, seconds in result.history:
        if cost <= limit and min_clearance >= clearance:
            return seconds, rollouts
    return None


def _per_demo(problems) -> dict:
    """Every method on every problem: per-demonstration records, concatenated."""
    records = {method: [] for method in METHODS}
    refined_by_problem = []
    for problem in problems:
        clearance = problem.task.clearance
        refined = {method: _refine(problem, method) for method in METHODS}
        refined_by_problem.append(refined)
        qp = refined["qp"]
        for method, outcome in refined.items():
            ends = _end_errors(problem, outcome)
            for i, result in enumerate(outcome.results):
                records[method].append({
                    "initial_cost": result.initial_cost, "cost": result.cost,
                    "starts_feasible": result.initial_min_clearance >= clearance,
                    "feasible": bool(outcome.feasible[i]),
                    "qp_feasible": bool(qp.feasible[i]),
                    "violation": max(clearance - result.min_clearance, 0.0),
                    "end_error": float(ends[i]), "rollouts": result.rollouts,
                    "seconds": result.seconds,
                    "reach": (None if method == "qp" or not qp.feasible[i]
                              else _reach(result, qp.cost[i], clearance))})
    return {"records": records, "refined": refined_by_problem}


def _summarise(records: dict) -> dict:
    results = {}
    for method, rows in records.items():
        starts = [r for r in rows if r["starts_feasible"]]
        worse = sum(r["cost"] > r["initial_cost"] for r in starts)
        results[method] = {
            "demos": len(rows),
            "initial_cost": float(np.mean([r["initial_cost"] for r in rows])),
            "mean_cost": float(np.mean([r["cost"] for r in rows])),
            "worse": f"{worse} of {len(starts)}",
            "infeasible": int(sum(not r["feasible"] for r in rows)),
            "infeasible_where_qp_is_not": int(sum(r["qp_feasible"] and not r["feasible"]
                                                  for r in rows)),
            "max_violation": float(max(r["violation"] for r in rows)),
            "max_end_error": 100.0 * float(max(r["end_error"] for r in rows)),
            "rollouts": int(sum(r["rollouts"] for r in rows)),
            "seconds": float(sum(r["seconds"] for r in rows)),
            "ms_per_demo": 1000.0 * float(np.mean([r["seconds"] for r in rows]))}
        if method != "qp":
            eligible = [r for r in rows if r["qp_feasible"]]
            reached = [r["reach"] for r in eligible if r["reach"] is not None]
            budget = max(r["rollouts"] for r in rows)
            results[method] |= {
                "reached": f"{len(reached)} of {len(eligible)}",
                "reach_seconds": (f"{np.median([s for s, _ in reached]):.3f}" if reached
                                  else f"never within {budget} rollouts"),
                "reach_rollouts": (f"{np.median([n for _, n in reached]):.0f}" if reached
                                   else "-")}
    qp = results["qp"]
    for method, metrics in results.items():
        metrics["time_ratio"] = metrics["seconds"] / qp["seconds"]
        metrics["rollout_ratio"] = metrics["rollouts"] / qp["rollouts"]
        if method != "qp":
            metrics["qp_ms"] = qp["ms_per_demo"]
    return results


def curves_figure(curves: dict, out):
    """Per scenario: cost against rollouts (top) and against wall time (bottom); dashed
    where the movement is still below the clearance."""
    names = list(curves)
    fig, axes = plt.subplots(2, len(names), figsize=(3.6 * len(names), 7), squeeze=False)
    for column, name in enumerate(names):
        index, results, clearance = curves[name]
        for row, (x_index, label) in enumerate(((0, "rollouts"), (3, "wall time (s)"))):
            ax = axes[row, column]
            for method, (method_label, color) in METHODS.items():
                history = np.array(results[method].history)
                x = np.maximum(history[:, x_index], 1e-5)
                feasible = history[:, 2] >= clearance
                marker = "o" if method == "qp" else None
                ax.plot(x, history[:, 1], "--", color=color, linewidth=0.8, alpha=0.6)
                ax.plot(x, np.where(feasible, history[:, 1], np.nan), "-", marker=marker,
                        color=color, label=method_label, markersize=4, linewidth=1.4)
            ax.set_xscale("log")
            ax.set_xlabel(label)
            if column == 0:
                ax.set_ylabel("cost r (best so far)")
            if row == 0:
                ax.set_title(f"{name}, demonstration {index}", fontsize=9)
            ax.legend(fontsize=7)
    return save_figure(fig, out / "refinement_curves.png")


def crossing_figure(problem, refined, out):
    fig, axes = plt.subplots(1, len(METHODS), figsize=(4.5 * len(METHODS), 4.5), sharey=True)
    for ax, (method, (label, color)) in zip(axes, METHODS.items()):
        draw_obstacles(ax, problem.task.obstacles_for(problem.demos.queries[0]))
        draw_paths(ax, problem.demos.trajectories, color="0.6", linewidth=0.8,
                   label="demonstrations", endpoints=False)
        draw_paths(ax, refined[method].demos.trajectories, color=color, linewidth=1.5,
                   label=f"refined ({label})")
        ax.set_aspect("equal")
        ax.set_title(f"crossing demos: {label}")
        ax.legend(loc="lower right", fontsize=7)
    return save_figure(fig, out / "refinement_crossing.png")


def _worst_start(refined: dict) -> int:
    """The demonstration whose start was least clear (the most to repair)."""
    return int(np.argmin([r.initial_min_clearance for r in refined["qp"].results]))


def run(out, scenarios=None, family: bool = True) -> dict:
    """Compare the refiners on ``scenarios`` (default all) and the generated family."""
    out = ensure_directory(out)
    groups = {name: [load_problem(scenario_path(name))] for name in scenarios or SCENARIOS}
    if family:
        groups[FAMILY_NAME] = [drawn.problem for side, (n, seed) in FAMILY.items()
                               for drawn in problem_family(n, random_state=seed, sides=side)]
    # One untimed refinement per method first, so that the first scenario's times do not
    # include what a process pays once (first calls into CasADi, OSQP and numpy's kernels).
    warm = next(iter(groups.values()))[0]
    for method in METHODS:
        make_refiner(method, random_state=0, **({} if method == "qp" else {"n_updates": 2})).refine(
            warm, 0)
    all_results, curves = {}, {}
    for name, problems in groups.items():
        evaluated = _per_demo(problems)
        results = all_results[name] = _summarise(evaluated["records"])
        first = evaluated["refined"][0]
        worst = _worst_start(first)
        curves[name] = (worst, {m: r.results[worst] for m, r in first.items()},
                        problems[0].task.clearance)
        print(f"{name}: " + ", ".join(f"{m} cost {r['mean_cost']:.4f} in {r['seconds']:.2f} s"
                                      for m, r in results.items()), flush=True)
        if name == "crossing_demos":
            print(f"wrote {crossing_figure(problems[0], first, out)}")
    print(f"wrote {curves_figure(curves, out)}")
    table = markdown_table(all_results, COLUMNS, lambda n: n, lambda m: METHODS[m][0])
    sampling = {name: {m: r for m, r in by_method.items() if m != "qp"}
                for name, by_method in all_results.items()}
    reach = markdown_table(sampling, REACH_COLUMNS, lambda n: n, lambda m: METHODS[m][0])
    write_results(out, all_results, table + "\n" + reach)
    print(table)
    print(reach)
    return all_results
