"""Ablation: what each optional step of the task-oriented fit and of model switching buys.

Draws ``--n`` problems per family with :func:`tdmp.families.random_problem` from seeds
``--seed``, ``--seed + 1``, ... (fresh ones: not the seeds the code's comments or other
benchmarks name), and fits each with every step on ("all") and with one step left out at a
time (``TaskOrientedRegression(steps=...)``, ``ModelSwitching(steps=...)``). A fit succeeds
when it returns a model that its own domain-wide check verified; on two-sided families the
task fit's correct answer is a refusal (no single smooth model exists), so there a refusal
counts as its success. Every model is also checked on ``--dense`` random queries (every
sample of every movement against the clearance): ``dense_ok`` says whether it held.

One JSON line per (problem, method, variant) goes to ``OUT/results.jsonl``; a rerun skips what
is there (Ctrl-C keeps the finished lines). ``OUT/table.md`` gets the table: per family and
variant, successes, median and total fit time.

Usage::

    python scripts/ablation.py [--n 6] [--seed 9200] [--out results/ablation] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

#: Family name -> (method, random_problem settings).
FAMILIES = {
    "task one-1d": ("task", {"sides": "one", "query_dim": 1}),
    "task one-2d": ("task", {"sides": "one", "query_dim": 2}),
    "task two-1d": ("task", {"sides": "two", "query_dim": 1}),
    "task one-2d outlier+grazing": ("task", {"sides": "one", "query_dim": 2, "outlier": True,
                                             "grazing": 2}),
    "switching two-1d": ("switching", {"sides": "two", "query_dim": 1}),
    "switching two-2d": ("switching", {"sides": "two", "query_dim": 2}),
}


def variants(method: str) -> dict[str, tuple]:
    """Variant name -> the steps it runs: all, then each step left out."""
    from tdmp.switching.model_switching import SWITCHING_STEPS
    from tdmp.task.strategy import TASK_FIT_STEPS

    steps = TASK_FIT_STEPS if method == "task" else SWITCHING_STEPS
    return {"all": steps} | {f"no {step}": tuple(s for s in steps if s != step)
                             for step in steps}


def dense_check(problem, model, n: int, seed: int) -> float:
    """Smallest clearance minus the task's over ``n`` random queries of the domain."""
    bounds = problem.task.query_bounds
    rng = np.random.default_rng(seed)
    queries = bounds[:, 0] + rng.random((n, len(bounds))) * (bounds[:, 1] - bounds[:, 0])
    movements = model.generate(queries, problem).trajectories
    return float(problem.task.min_clearance(queries, movements).min() - problem.task.clearance)


def run_problem(family: str, seed: int, todo: list[str], dense: int) -> list[dict]:
    """Plan one problem, then fit every variant of ``todo`` on it."""
    from threadpoolctl import threadpool_limits

    import tdmp

    # One BLAS thread per worker (the fits limit themselves; planning does not): two workers
    # on two cores must not oversubscribe them.
    threadpool_limits(limits=1)
    method, settings = FAMILIES[family]
    drawn = tdmp.families.random_problem(seed, **settings)
    problem = drawn.problem
    records = []
    for variant in todo:
        steps = variants(method)[variant]
        estimator = (tdmp.TaskOrientedRegression(steps=steps) if method == "task" else
                     tdmp.ModelSwitching(steps=steps))
        started = time.perf_counter()
        record = {"family": family, "problem": drawn.name, "seed": seed, "variant": variant,
                  "method": method, "n_demos": problem.demos.n_demos}
        try:
            estimator.fit(problem)
        except tdmp.TdmpError as exc:
            refused = "different sides" in str(exc)
            record |= {"outcome": "refused" if refused else "failed",
                       "error": str(exc)[:300]}
        else:
            record |= {"outcome": "verified", "dense_margin": dense_check(
                problem, estimator, dense, seed)}
            record["dense_ok"] = record["dense_margin"] >= -1e-9
            if method == "task":
                record["phases"] = [p["name"] for p in estimator.phases_]
            else:
                record["models"] = len(estimator.models_)
                record["escalated"] = list(estimator.escalated_)
        record["seconds"] = time.perf_counter() - started
        record["success"] = (record["outcome"] == "refused" if settings["sides"] == "two"
                             and method == "task" else record["outcome"] == "verified")
        records.append(record)
    return records


def table(records: list[dict], methods=("task", "switching")) -> str:
    """Per family (of ``methods``) and variant: successes, what the fits ended in, the dense
    check, the number of models (switching) and the fit time."""
    from collections import Counter

    rows = ["| family | variant | success | outcomes | dense check held | models | phases run "
            "| median s | total s |", "|---|---|---|---|---|---|---|---|---|"]
    for family, (method, _) in FAMILIES.items():
        if method not in methods:
            continue
        for variant in variants(method):
            done = [r for r in records if r["family"] == family and r["variant"] == variant]
            if not done:
                continue
            seconds = np.array([r["seconds"] for r in done])
            ok = sum(r["success"] for r in done)
            outcomes = Counter(r["outcome"] for r in done)
            checked = [r for r in done if "dense_ok" in r]
            held = (f"{sum(r['dense_ok'] for r in checked)}/{len(checked)}" if checked
                    else "-")
            models = Counter(r["models"] for r in done if "models" in r)
            escalated = sum(bool(r.get("escalated")) for r in done)
            phases = Counter(p.replace("feasibility, weak arrival", "weak-arrival")
                             for r in done for p in r.get("phases", []) if p != "sides")
            ran = (", ".join(f"{name} {n}" for name, n in phases.items()) if phases else
                   f"escalated in {escalated}" if method == "switching" else "-")
            rows.append(f"| {family} | {variant} | {ok}/{len(done)} | "
                        + ", ".join(f"{n} {name}" for name, n in sorted(outcomes.items()))
                        + f" | {held} | "
                        + (", ".join(f"{k}: {n}" for k, n in sorted(models.items())) or "-")
                        + f" | {ran} | {np.median(seconds):.1f} | {seconds.sum():.0f} |")
    return "\n".join(rows) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=6, help="problems per family")
    parser.add_argument("--seed", type=int, default=9200, help="first seed")
    parser.add_argument("--out", default="results/ablation")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--dense", type=int, default=2000, help="random queries per check")
    parser.add_argument("--families", nargs="*", default=list(FAMILIES), choices=FAMILIES)
    parser.add_argument("--variants", nargs="*", help="only these variants (default: all)")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.jsonl"
    records = ([json.loads(line) for line in results.read_text().splitlines() if line.strip()]
               if results.exists() else [])
    done = {(r["family"], r["seed"], r["variant"]) for r in records}
    jobs = []
    for family in args.families:
        method = FAMILIES[family][0]
        for seed in range(args.seed, args.seed + args.n):
            todo = [v for v in variants(method) if (family, seed, v) not in done
                    and (not args.variants or v in args.variants)]
            if todo:
                jobs.append((family, seed, todo))
    print(f"{len(jobs)} problem(s) to run ({len(done)} result(s) kept)", flush=True)
    try:
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            futures = [pool.submit(run_problem, *job, args.dense) for job in jobs]
            for count, future in enumerate(as_completed(futures), 1):
                new = future.result()
                with results.open("a") as handle:
                    for record in new:
                        handle.write(json.dumps(record) + "\n")
                records += new
                print(f"[{count}/{len(jobs)}] {new[0]['problem']}: "
                      + ", ".join(f"{r['variant']} {r['outcome']} {r['seconds']:.1f}s"
                                  for r in new), flush=True)
    except KeyboardInterrupt:
        print("interrupted: the finished problems are kept; rerun to resume")
    for name, methods in (("table.md", ("task", "switching")), ("table_task.md", ("task",)),
                          ("table_switching.md", ("switching",))):
        (out / name).write_text(table(records, methods))
    print(table(records))


if __name__ == "__main__":
    main()
