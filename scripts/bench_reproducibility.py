"""Benchmark: the same model from the same data on another CPU and after a rounding change.

Draws ``--n`` problems (:func:`tdmp.families.random_problem`, one-sided unless ``--sides
two``, 1-D and 2-D queries alternating; a draw the planner cannot plan is skipped), plans their
demonstrations once and saves them, then fits every method of ``--methods`` on them in one
subprocess per *variant*:

- ``reference``: the demonstrations as planned, the default BLAS kernel;
- ``kernel``: the same demonstrations with ``OPENBLAS_CORETYPE=<--kernel>`` (what another CPU
  selects: other SIMD kernels, other rounding in every matrix product);
- ``perturbed``: the default kernel, every query and trajectory value multiplied by
  ``1 + 1e-12 * N(0, 1)`` (seeded per problem).

Each variant writes its model files and one JSON line per (problem, method) to
``OUT/VARIANT/`` (a rerun skips what is there, so an interrupted run resumes). The comparison
then reports, per method and variant against the reference: problems whose kernel count,
model count or other choices (the task fit's phases, EM's rounds, labels and outliers)
changed, the largest relative difference of the model arrays, problems whose
collision count on the dense grid changed, and every movement's arrival (end error and final
speed, relative to the mean demonstrated path length) against the bounds of docs/contract.md.

Usage::

    python scripts/bench_reproducibility.py [--n 40] [--seed 500] [--methods lwr,task,switching]
        [--sides one] [--kernel SandyBridge] [--grid 201] [--out bench-repro]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

VARIANTS = ("reference", "kernel", "perturbed")
PERTURBATION = 1e-12


def read_records(log: Path) -> list[dict]:
    """The records of a variant's log; a last line cut short by an interruption is dropped
    (that fit runs again)."""
    records = []
    for line in log.read_text().splitlines() if log.exists() else []:
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


def planned_seeds(args) -> list[tuple[int, int]]:
    """(seed, query dimension) of the first ``--n`` problems from ``--seed`` on whose
    demonstrations the planner could make (a draw it cannot plan is skipped, and recorded as
    such so that a rerun skips it too); 1-D and 2-D queries alternate."""
    from tdmp.problem.families import random_problem
    from tdmp.util.validation import TdmpError

    demos_dir = args.out / "demos"
    demos_dir.mkdir(parents=True, exist_ok=True)
    chosen, seed = [], args.seed
    while len(chosen) < args.n:
        query_dim = (1, 2)[len(chosen) % 2]
        path = demos_dir / f"{seed}-{query_dim}d.npz"
        skip = path.with_suffix(".skip")
        if not path.exists() and not skip.exists():
            try:
                item = random_problem(seed, sides=args.sides, query_dim=query_dim)
            except TdmpError as exc:
                skip.write_text(str(exc))
            else:
                item.problem.demos.save(path)
                print(f"planned {item.name}", file=sys.stderr, flush=True)
        if path.exists():
            chosen.append((seed, query_dim))
        seed += 1
    return chosen


def load_item(args, seed: int, query_dim: int, variant: str):
    """The family problem of ``seed`` with the saved demonstrations of ``variant``."""
    import tdmp
    from tdmp.problem.families import random_problem

    item = random_problem(seed, sides=args.sides, query_dim=query_dim)
    with np.load(args.out / "demos" / f"{seed}-{query_dim}d.npz") as data:
        queries, trajectories, times = data["queries"], data["trajectories"], data["times"]
    if variant == "perturbed":
        rng = np.random.default_rng(seed)
        queries = queries * (1 + PERTURBATION * rng.standard_normal(queries.shape))
        trajectories = trajectories * (1 + PERTURBATION
                                       * rng.standard_normal(trajectories.shape))
    demos = tdmp.Demonstrations(queries=queries, trajectories=trajectories, times=times,
                                source=item.name)
    problem = tdmp.Problem(dmp=item.problem.dmp, task=item.problem.task, demos=demos)
    return item.name, problem


def arrival(problem, generated) -> tuple[float, float]:
    """(largest end error, largest final speed * duration), relative to the mean path length
    of the demonstrations in DMP space."""
    length = float(np.mean(np.linalg.norm(np.diff(problem.demos.trajectories, axis=1),
                                          axis=2).sum(axis=1)))
    _, velocities = problem.dmp.rollout(generated.weights, generated.starts, generated.goals,
                                        problem.times, derivatives=True)[:2]
    tau = problem.times[-1] - problem.times[0]
    end = np.linalg.norm(generated.trajectories[:, -1] - generated.goals, axis=1)
    speed = np.linalg.norm(velocities[:, -1], axis=1) * tau
    return float(end.max() / length), float(speed.max() / length)


def worker(args, variant: str) -> None:
    import tdmp
    from tdmp.util.grid import query_grid

    folder = args.out / variant
    folder.mkdir(parents=True, exist_ok=True)
    log = folder / "records.jsonl"
    done = {(r["name"], r["method"]) for r in read_records(log)}
    methods = args.methods.split(",")
    from threadpoolctl import threadpool_info

    kernels = sorted({str(info.get("architecture")) for info in threadpool_info()})
    for seed, query_dim in planned_seeds(args):
        name, problem = load_item(args, seed, query_dim, variant)
        k = problem.task.query_dim
        grid = query_grid(problem.task.query_bounds, args.grid if k == 1
                          else int(round(args.grid ** 0.5)))
        for method in methods:
            if (name, method) in done:
                continue
            started = time.perf_counter()
            record = {"name": name, "method": method, "query_dim": k, "blas": kernels}
            try:
                model = tdmp.make_estimator(method, random_state=0).fit(problem)
            except tdmp.TdmpError as exc:
                record |= {"ok": False, "error": str(exc)}
            else:
                record["seconds"] = time.perf_counter() - started
                model.save(folder / f"{name}-{method}.npz")
                generated = model.generate(grid, problem)
                clearance = generated.min_clearance
                end, speed = arrival(problem, generated)
                record |= {
                    "ok": True, "n_kernels": int(getattr(model, "n_kernels_", 0)),
                    "kernel_counts": ([int(m.n_kernels_) for m in model.models_]
                                      if hasattr(model, "models_") else None),
                    "models": len(model.models_) if hasattr(model, "models_") else 1,
                    "loo_error": (float(model.loo_error_) if hasattr(model, "loo_error_")
                                  else None),
                    "collisions": int(np.sum(clearance < 0.0)),
                    "below_clearance": int(np.sum(clearance
                                                  < problem.task.clearance - 1e-9)),
                    "min_clearance": float(clearance.min()),
                    # every other choice a fit makes: its phases, EM's rounds and outliers
                    "choices": {
                        "phases": [p["name"] for p in getattr(model, "phases_", [])],
                        "em_rounds": len(getattr(model, "em_history_", [])),
                        "outliers": [int(i) for i in getattr(model, "outliers_", [])],
                        "labels": [int(i) for i in getattr(model, "labels_", [])]},
                    "end_error": end, "final_speed": speed}
            cut = log.exists() and log.stat().st_size and not log.read_bytes().endswith(b"\n")
            with open(log, "a") as stream:
                stream.write(("\n" if cut else "") + json.dumps(record) + "\n")
            print(f"{variant} {name} {method}: {'ok' if record['ok'] else record['error']}",
                  file=sys.stderr, flush=True)


def model_difference(a: Path, b: Path) -> float:
    """Largest relative difference between the fitted arrays of two model files (inf when
    their shapes or names differ)."""
    with np.load(a) as first, np.load(b) as second:
        names = sorted(n for n in first.files if n != "meta")
        if names != sorted(n for n in second.files if n != "meta"):
            return np.inf
        worst = 0.0
        for name in names:
            x, y = first[name], second[name]
            if x.shape != y.shape:
                return np.inf
            if x.size == 0 or not np.issubdtype(x.dtype, np.number):
                continue
            scale = max(float(np.max(np.abs(x))), 1e-300)
            worst = max(worst, float(np.max(np.abs(x - y))) / scale)
        return worst


def compare(args) -> str:
    records = {}
    for variant in VARIANTS:
        log = args.out / variant / "records.jsonl"
        for r in read_records(log):
            records[(variant, r["name"], r["method"])] = r
    tolerance = {"lwr": 1e-6, "task": 1e-4, "switching": 1e-4, "kr": 1e-6}
    lines = ["| method | variant | problems | fits ok | kernel count changed | model count "
             "changed | other choices changed | arrays within tolerance (worst rel. diff) | "
             "collision count changed |", "|---|---|---|---|---|---|---|---|---|"]
    summary = {}
    for method in args.methods.split(","):
        names = sorted({n for (v, n, m) in records if m == method and v == "reference"})
        for variant in VARIANTS[1:]:
            pairs = [(records[("reference", n, method)], records.get((variant, n, method)))
                     for n in names]
            pairs = [(a, b) for a, b in pairs if b is not None]
            ok = [(a, b) for a, b in pairs if a["ok"] and b["ok"]]
            kernels = sum((a["n_kernels"], a["kernel_counts"])
                          != (b["n_kernels"], b["kernel_counts"]) for a, b in ok)
            models = sum(a["models"] != b["models"] for a, b in ok)
            choices = sum(a.get("choices") != b.get("choices") for a, b in ok)
            diffs = [model_difference(args.out / "reference" / f"{a['name']}-{method}.npz",
                                      args.out / variant / f"{a['name']}-{method}.npz")
                     for a, b in ok]
            within = sum(d <= tolerance.get(method, 1e-6) for d in diffs)
            collisions = sum(a["collisions"] != b["collisions"] for a, b in ok)
            mismatched_ok = sum(a["ok"] != b["ok"] for a, b in pairs)
            summary[f"{method}/{variant}"] = {
                "problems": len(pairs), "both_ok": len(ok), "ok_changed": mismatched_ok,
                "kernel_count_changed": kernels, "model_count_changed": models,
                "choices_changed": choices,
                "within_tolerance": within, "worst_difference": max(diffs, default=0.0),
                "collision_count_changed": collisions}
            lines.append(f"| {method} | {variant} | {len(pairs)} | {len(ok)}"
                         f"{f' ({mismatched_ok} differ)' if mismatched_ok else ''} | "
                         f"{kernels} | {models} | {choices} | {within} of {len(ok)} "
                         f"({max(diffs, default=0.0):.1e}) | {collisions} |")
    lines += ["", "| method | fits | LOO error (median / worst) | end error / path length "
              "(worst) | final speed x duration / path length (worst) | collisions (total) |",
              "|---|---|---|---|---|---|"]
    for method in args.methods.split(","):
        rows = [r for (v, n, m), r in records.items() if m == method and r["ok"]]
        loo = [r["loo_error"] for r in rows if r.get("loo_error") is not None]
        loo_text = (f"{np.median(loo):.4g} / {max(loo):.4g}" if loo else "-")
        lines.append(f"| {method} | {len(rows)} | {loo_text} | "
                     f"{max((r['end_error'] for r in rows), default=np.nan):.2e} | "
                     f"{max((r['final_speed'] for r in rows), default=np.nan):.2e} | "
                     f"{sum(r['collisions'] for r in rows)} |")
        summary[f"{method}/arrival"] = {
            "end_error": max((r["end_error"] for r in rows), default=None),
            "final_speed": max((r["final_speed"] for r in rows), default=None),
            "loo_median": float(np.median(loo)) if loo else None,
            "loo_worst": max(loo) if loo else None}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=40)
    parser.add_argument("--seed", type=int, default=500, help="first family seed")
    parser.add_argument("--methods", default="lwr,task,switching")
    parser.add_argument("--sides", choices=("one", "two"), default="one",
                        help="one-sided problems (one model exists) or two-sided ones")
    parser.add_argument("--kernel", default="SandyBridge",
                        help="OPENBLAS_CORETYPE of the 'kernel' variant")
    parser.add_argument("--grid", type=int, default=201,
                        help="dense grid: queries for 1-D problems (its square root per axis "
                        "for 2-D)")
    parser.add_argument("--jobs", type=int, default=2, help="variants run at once")
    parser.add_argument("--out", type=Path, default=Path("bench-repro"))
    parser.add_argument("--worker", choices=VARIANTS, help=argparse.SUPPRESS)
    parser.add_argument("--compare-only", action="store_true")
    args = parser.parse_args(argv)
    if args.worker:
        worker(args, args.worker)
        return
    if not args.compare_only:
        planned_seeds(args)
        base = [sys.executable, __file__, "--n", str(args.n), "--seed", str(args.seed),
                "--sides", args.sides,
                "--methods", args.methods, "--grid", str(args.grid), "--out", str(args.out)]
        pending = list(VARIANTS)
        running = []
        while pending or running:
            while pending and len(running) < args.jobs:
                variant = pending.pop(0)
                env = dict(os.environ)
                if variant == "kernel":
                    env["OPENBLAS_CORETYPE"] = args.kernel
                running.append(subprocess.Popen(base + ["--worker", variant], env=env))
            running[0].wait()
            if running[0].returncode != 0:
                raise SystemExit(f"a worker failed with exit code {running[0].returncode}")
            running.pop(0)
    print(compare(args))


if __name__ == "__main__":
    main()
