"""Check: the Panda behind a post (``problems/panda_post.py``, issue 28 Must show 3).

Fits model switching (:class:`tdmp.ModelSwitching`) and, for comparison, RBF-LWR and one
task-oriented model on the scenario, generates a movement for every target of a dense grid
along the query (``--grid``, default 41), and measures on each:

* the exact clearance of the Panda's collision meshes from the post, by Pinocchio and coal
  (:class:`tdmp.robots.mesh_check.MeshClearance`, from the joint trajectories alone), and
  the sphere model's;
* the joint-limit margin and the tip's distance from its target at the end;
* the side on which the movement passes the post: the sign of the tip's y where its x first
  reaches the post's axis (tdmp's forward kinematics); for switching also which model
  served each target, and the side of every model's training demonstrations.

A method that cannot be fitted (one task-oriented model cannot serve both sides) is
recorded with its error. Writes ``metrics.json`` (everything, with switching's
``summary()``, ``initial_labels_``, ``labels_`` and ``em_history_``) and ``table.csv`` into
``--out`` and prints the table.

Usage::

    python scripts/check_panda_post.py --out results/panda_post [--grid 41]
        [--methods switching,lwr,task] [--switching-options '{"m_step": "task"}']
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

import tdmp
from tdmp.robots.mesh_check import MeshClearance

METHODS = {"switching": "switching", "lwr": "LWR", "task": "task-oriented"}
COLUMNS = ["method", "fit_s", "models", "movements", "fit_error", "mesh_min_clearance",
           "mesh_within_clearance", "sphere_min_clearance", "sphere_within_clearance",
           "limit_violations", "max_end_error_mm", "wrong_side"]


def passing_side(arm, trajectories, post_x: float) -> np.ndarray:
    """+1 (left, y > 0) or -1 per movement: the sign of the tip's y at the first sample
    where its x reaches ``post_x``; 0 where it never does."""
    tips = arm.forward(trajectories)                                # (n, T, 3)
    beyond = tips[..., 0] >= post_x
    first = np.argmax(beyond, axis=1)
    ys = tips[np.arange(len(tips)), first, 1]
    return np.where(beyond.any(axis=1), np.sign(ys), 0.0)


def evaluate(module, model, grid, checker) -> dict:
    """Generate on ``grid`` and measure every movement."""
    task = module["problem"].task
    arm = task.task_space
    generated = model.generate(grid)
    mesh = checker.distances(generated.trajectories).min(axis=1)
    targets = np.stack([module["task_goal"](q) for q in grid])
    end_error = np.linalg.norm(generated.task_trajectories[:, -1] - targets, axis=1)
    sides = passing_side(arm, generated.trajectories, module["POST_X"])
    expected = np.array([module["side"](q) for q in grid])
    # The singular query itself may be served from either side.
    off_middle = np.abs(grid[:, 0]) > 1e-12
    result = {
        "movements": len(grid),
        "mesh_min_clearance": float(mesh.min()),
        "mesh_within_clearance": int(np.sum(mesh < task.clearance)),
        "sphere_min_clearance": float(generated.min_clearance.min()),
        "sphere_within_clearance": int(np.sum(generated.min_clearance < task.clearance)),
        "limit_violations": int(np.sum(generated.limit_margin < 0)),
        "max_end_error_mm": float(end_error.max() * 1e3),
        "wrong_side": int(np.sum((sides != expected) & off_middle)),
        "per_target": {"query": grid[:, 0].tolist(), "mesh": mesh.tolist(),
                       "spheres": generated.min_clearance.tolist(), "side": sides.tolist(),
                       "end_error_mm": (end_error * 1e3).tolist()},
    }
    if generated.model_index is not None:
        result["per_target"]["model_index"] = np.asarray(generated.model_index).tolist()
    return result


def switching_details(module, model) -> dict:
    """What EM did and whether it ended with one model per side."""
    problem = module["problem"]
    demo_sides = passing_side(problem.task.task_space, problem.demos.trajectories,
                              module["POST_X"])
    model_sides = [sorted({int(s) for s in demo_sides[model.labels_ == g]})
                   for g in range(len(model.models_))]
    one_per_side = (len(model.models_) == 2
                    and sorted(tuple(s) for s in model_sides) == [(-1,), (1,)])
    return {"summary": model.summary(), "initial_labels": model.initial_labels_.tolist(),
            "labels": model.labels_.tolist(), "demo_sides": demo_sides.tolist(),
            "model_sides": model_sides, "one_model_per_side": bool(one_per_side),
            "em_history": model.em_history_, "fit_seconds": model.fit_seconds_}


def make_method(name: str, switching_options: dict):
    if name == "switching":
        return tdmp.ModelSwitching(**switching_options)
    return tdmp.make_estimator(name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="results folder")
    parser.add_argument("--grid", type=int, default=41, help="targets along the query")
    parser.add_argument("--methods", default="switching,lwr,task",
                        help=f"comma-separated, of {', '.join(METHODS)}")
    parser.add_argument("--switching-options", default="{}",
                        help="JSON object of tdmp.ModelSwitching keyword arguments")
    args = parser.parse_args(argv)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        parser.error(f"--methods: unknown {unknown}; choose from {', '.join(METHODS)}")
    if args.grid < 2:
        parser.error("--grid: at least 2 targets")
    try:
        switching_options = json.loads(args.switching_options)
    except json.JSONDecodeError as exc:
        parser.error(f"--switching-options: not JSON ({exc})")
    if not isinstance(switching_options, dict):
        parser.error("--switching-options: expected a JSON object")

    module = tdmp.scenarios.load_scenario("panda_post")
    problem = module["problem"]
    task, arm = problem.task, problem.task.task_space
    checker = MeshClearance(arm.urdf, arm.package_dirs, arm.joint_names, task.obstacles,
                            frozen=arm.frozen)
    grid = np.linspace(*task.query_bounds[0], args.grid)[:, None]
    demo_mesh = checker.distances(problem.demos.trajectories).min(axis=1)
    results = {"scenario": "panda_post", "grid": args.grid, "clearance": task.clearance,
               "demonstrations": problem.demos.n_demos,
               "demo_mesh_min_clearance": float(demo_mesh.min()),
               "switching_options": switching_options, "methods": {}}
    for name in methods:
        started = time.perf_counter()
        try:
            model = make_method(name, switching_options).fit(problem)
        except tdmp.TdmpError as exc:
            seconds = time.perf_counter() - started
            results["methods"][name] = {"fit_s": seconds, "fit_error": str(exc)}
            print(f"{name}: not fitted in {seconds:.1f} s: {exc}", flush=True)
            continue
        seconds = time.perf_counter() - started
        entry = {"fit_s": seconds, "fit_error": "",
                 "models": len(getattr(model, "models_", [model]))}
        entry.update(evaluate(module, model, grid, checker))
        if name == "switching":
            entry["switching"] = switching_details(module, model)
            print(entry["switching"]["summary"], flush=True)
        results["methods"][name] = entry
        print(f"{name}: fitted in {seconds:.1f} s, min mesh clearance "
              f"{entry['mesh_min_clearance']:.4f} m", flush=True)

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics.json").write_text(json.dumps(results, indent=1, default=float))
    rows = []
    for name, entry in results["methods"].items():
        rows.append({column: entry.get(column, "") for column in COLUMNS} | {
            "method": METHODS[name]})
    with open(args.out / "table.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    print(f"\npanda_post: {args.grid} targets, clearance {task.clearance:g} m, "
          f"{problem.demos.n_demos} demonstrations (min mesh clearance "
          f"{results['demo_mesh_min_clearance']:.4f} m)")
    print("| " + " | ".join(COLUMNS) + " |")
    print("|" + "---|" * len(COLUMNS))
    for row in rows:
        cells = [f"{v:.4f}" if isinstance(v, float) else str(v) for v in row.values()]
        print("| " + " | ".join(cells) + " |")
    if "switching" in results["methods"] and "switching" in results["methods"]["switching"]:
        details = results["methods"]["switching"]["switching"]
        print(f"switching: one model per side: {details['one_model_per_side']} "
              f"(models' demonstration sides {details['model_sides']})")
    print(f"wrote {args.out / 'metrics.json'} and {args.out / 'table.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
