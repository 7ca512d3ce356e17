"""Benchmark: the task-oriented fit (or another method) over a generated problem family.

Draws ``--n`` problems with :func:`tdmp.families.problem_family` (query dimensions
alternating 1-D and 2-D), fits each with ``--method`` and checks the model on a dense grid
of queries, independently of the fit's own verification: every sample of every movement,
signed distance against the task's clearance. One JSON line per problem goes to ``--out``
(a rerun skips the problems already there), and a table per query dimension is printed:
success rate, solves, IPOPT iterations, fit time (median, p90, max), verified clearance.

Usage::

    python scripts/bench_task_family.py [--n 40] [--sides one] [--method task]
        [--seed 0] [--out bench-family.jsonl] [--grid 301] [--param NAME=JSON ...]

    # model switching with either M-step, on one-sided and two-sided families
    python scripts/bench_task_family.py --method switching --n 12 --out sw.jsonl
    python scripts/bench_task_family.py --method switching --param m_step=lwr --n 12 \
        --out sw.jsonl
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import tdmp
from tdmp.problem.families import problem_family
from tdmp.util.grid import query_grid


def dense_check(problem, model, per_axis: int) -> tuple[float, float]:
    """(min clearance - task clearance, min clearance, largest end error) over a dense grid:
    the clearance at every sample; the end error as the distance of the last sample from
    the goal in DMP space, in % of the demonstrations' mean path length there."""
    k = problem.task.query_dim
    grid = query_grid(problem.task.query_bounds, per_axis if k == 1 else int(per_axis ** 0.5))
    generated = model.generate(grid, problem)
    worst = float(problem.task.min_clearance(grid, generated.trajectories).min())
    length = np.mean(np.linalg.norm(np.diff(problem.demos.trajectories, axis=1),
                                    axis=2).sum(axis=1))
    end = np.linalg.norm(generated.trajectories[:, -1] - generated.goals, axis=1)
    return worst - problem.task.clearance, worst, float(100 * end.max() / length)


def imitation_error(problem, model) -> float:
    """The largest task-space distance between the model's movement at a training query and
    its demonstration (sample by sample), in % of the demonstrations' mean path length."""
    task = problem.task
    demos = task.to_task_space(problem.demos.trajectories)
    generated = task.to_task_space(model.generate(problem.demos.queries,
                                                  problem).trajectories)
    length = np.mean(np.linalg.norm(np.diff(demos, axis=1), axis=2).sum(axis=1))
    return float(100 * np.linalg.norm(generated - demos, axis=2).max() / length)


def run_one(item, method: str, grid: int, seed: int, params: dict) -> dict:
    problem = item.problem
    started = time.perf_counter()
    record = {"name": item.name, "sides": item.sides, "query_dim": problem.task.query_dim,
              "n_demos": problem.demos.n_demos, "method": method, "params": params,
              "outlier": item.description["outlier"],
              "grazing": len(item.description["grazing"])}
    try:
        model = tdmp.make_estimator(method, random_state=seed, **params).fit(problem)
    except tdmp.TdmpError as exc:
        record |= {"ok": False, "seconds": time.perf_counter() - started, "error": str(exc)}
        return record
    seconds = time.perf_counter() - started
    margin, worst, end_error = dense_check(problem, model, grid)
    rounds = getattr(model, "rounds_", [])
    record |= {"ok": True, "seconds": seconds, "dense_margin": margin, "dense_min": worst,
               "end_error_percent": end_error,
               "imitation_percent": imitation_error(problem, model),
               "collision_free": margin >= -1e-9,
               "solves": len(rounds),
               "ipopt_iterations": (model.solve_counts()["ipopt_iterations"]
                                    if hasattr(model, "solve_counts") else 0),
               "qp_solves": (model.solve_counts()["qp_solves"]
                             if hasattr(model, "solve_counts") else 0),
               "phases": getattr(model, "phases_", None),
               "models": len(model.models_) if hasattr(model, "models_") else None,
               "flagged_outliers": ([int(i) for i in model.outliers_]
                                    if hasattr(model, "outliers_") else None),
               "em_history": getattr(model, "em_history_", None)}
    if record["em_history"] is not None:
        # Switching: solves and iterations inside EM and the final models together.
        history = record["em_history"] + [model.task_model_fits_]
        record["solves"] = int(sum(r.get("nlp_solves", 0) for r in history))
        record["ipopt_iterations"] = int(sum(r.get("ipopt_iterations", 0) for r in history))
        record["qp_solves"] = int(sum(r.get("qp_solves", 0) for r in history))
    return record


def imitation(records, statistic) -> float:
    values = [r["imitation_percent"] for r in records if "imitation_percent" in r]
    return float(statistic(values)) if values else float("nan")


def table(records) -> str:
    switching = any(r.get("models") is not None for r in records)
    lines = ["| query dim | problems | verified fits | collision-free | solves (median / max) "
             "| IPOPT iterations (median / max) | fit s (median / p90 / max) "
             "| end error % (max) | imitation error % (median / max) |"
             + (" models: 1 / 2 / more |" if switching else ""),
             "|---|---|---|---|---|---|---|---|---|" + ("---|" if switching else "")]
    for k in sorted({r["query_dim"] for r in records}) + ["all"]:
        rows = [r for r in records if k == "all" or r["query_dim"] == k]
        ok = [r for r in rows if r["ok"]]
        seconds = np.array([r["seconds"] for r in rows])
        solves = [r["solves"] for r in ok] or [0]
        iterations = [r["ipopt_iterations"] for r in ok] or [0]
        lines.append(
            f"| {k} | {len(rows)} | {len(ok)} | {sum(r['collision_free'] for r in ok)} | "
            f"{np.median(solves):.0f} / {max(solves)} | {np.median(iterations):.0f} / "
            f"{max(iterations)} | {np.median(seconds):.2f} / {np.percentile(seconds, 90):.2f}"
            f" / {seconds.max():.2f} | "
            f"{max((r.get('end_error_percent', np.nan) for r in ok), default=np.nan):.3f} | "
            f"{imitation(ok, np.median):.2f} / {imitation(ok, np.max):.2f} |"
            + (" {} / {} / {} |".format(
                sum(r["models"] == 1 for r in ok), sum(r["models"] == 2 for r in ok),
                sum(r["models"] > 2 for r in ok)) if switching else ""))
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=40)
    parser.add_argument("--sides", choices=("one", "two"), default="one")
    parser.add_argument("--method", default="task")
    parser.add_argument("--seed", type=int, default=0, help="first family seed")
    parser.add_argument("--grid", type=int, default=301,
                        help="dense check: queries for 1-D problems (its square root per "
                        "axis for 2-D)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=JSON",
                        help="a setting of the method, e.g. m_step='\"lwr\"' (repeatable)")
    parser.add_argument("--out", type=Path, default=Path("bench-family.jsonl"))
    args = parser.parse_args(argv)
    params = {}
    for entry in args.param:
        name, sep, value = entry.partition("=")
        if not sep:
            parser.error(f"--param {entry!r}: expected NAME=JSON")
        try:
            params[name] = json.loads(value)
        except json.JSONDecodeError:
            params[name] = value        # a bare string
    label = json.dumps(params, sort_keys=True)
    done = {}
    if args.out.exists():
        for line in args.out.read_text().splitlines():
            if line.strip():
                record = json.loads(line)
                done[(record["name"], record["method"],
                      json.dumps(record.get("params", {}), sort_keys=True))] = record
    records = []
    for item in problem_family(args.n, random_state=args.seed, sides=args.sides):
        key = (item.name, args.method, label)
        if key in done:
            records.append(done[key])
            continue
        record = run_one(item, args.method, args.grid, 0, params)
        records.append(record)
        with args.out.open("a") as handle:
            handle.write(json.dumps(record) + "\n")
        models = f", {record['models']} model(s)" if record.get("models") else ""
        status = (f"ok, {record['solves']} solves{models}, dense margin "
                  f"{record['dense_margin']:.3g}"
                  if record["ok"] else f"FAILED: {record['error'][:160]}")
        print(f"{item.name} (M = {record['n_demos']}): {record['seconds']:.1f} s, {status}",
              flush=True)
    print(table(records))


if __name__ == "__main__":
    main()
