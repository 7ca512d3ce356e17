"""Benchmark: model switching started as Algorithm 1 starts (one model) against the passing
graph's components, on generated one-sided and two-sided families.

For each drawn problem, ``tdmp.ModelSwitching(init=...)`` is fitted with both
initialisations (every other setting default) and checked independently of the fit:

* **models**: how many, and whether each holds the demonstrations of one side only. The
  side of a planar demonstration is computed here from its own path (the sign of the cross
  product of its direction and the vector to the main obstacle's center at the closest
  approach), not by the package's passing graph;
* **clearance**: every sample of every movement generated on a dense query grid (``--grid``
  queries along a 1-D query, its square root per axis in 2-D), signed distance against the
  task's clearance;
* **same**: whether both initialisations ended with the same partition of the samples.

One JSON line per (problem, init) goes to ``--out``; a rerun skips what is there. Then a
table per family and init: problems, one model per side (two-sided) or one model (one-sided),
colliding problems, EM rounds and fit time (median, max).

Usage::

    python scripts/bench_switching_init.py [--n 20] [--seed 5000] [--grid 401]
        [--out bench-switching-init.jsonl] [--param NAME=JSON ...]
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

INITS = ("single", "sides")


def planar_side(path: np.ndarray, center) -> int:
    """+1 if the obstacle's center is on the left of the direction of travel at the closest
    approach (the path passes on its right), else -1."""
    center = np.asarray(center, dtype=float)
    t = int(np.argmin(np.linalg.norm(path - center, axis=1)))
    t = min(max(t, 1), len(path) - 2)
    direction = path[t + 1] - path[t - 1]
    to_center = center - path[t]
    return 1 if direction[0] * to_center[1] - direction[1] * to_center[0] > 0 else -1


def run_one(item, init: str, grid_size: int, params: dict) -> dict:
    problem = item.problem
    record = {"name": item.name, "sides": item.sides, "init": init,
              "query_dim": problem.task.query_dim, "n_demos": problem.demos.n_demos,
              "outlier": item.description["outlier"], "params": params}
    started = time.perf_counter()
    try:
        model = tdmp.ModelSwitching(init=init, **params).fit(problem)
    except tdmp.TdmpError as exc:
        return record | {"ok": False, "error": str(exc),
                         "seconds": time.perf_counter() - started}
    seconds = time.perf_counter() - started
    labels = model.labels_
    center = problem.task.obstacles_for(problem.demos.queries[0])[0].center
    sides = np.array([planar_side(path, center) for path in problem.demos.trajectories])
    pure = all(len(set(sides[labels == g].tolist())) == 1 for g in range(len(model.models_)))
    k = problem.task.query_dim
    grid = query_grid(problem.task.query_bounds, grid_size if k == 1 else
                      int(round(grid_size ** 0.5)))
    generated = model.generate(grid, problem)
    worst = float(problem.task.min_clearance(grid, generated.trajectories).min())
    return record | {"ok": True, "seconds": seconds, "n_models": len(model.models_),
                     "sizes": [int(np.sum(labels == g)) for g in range(len(model.models_))],
                     "outliers": model.outliers_.tolist(), "labels": labels.tolist(),
                     "one_side_each": bool(pure), "rounds": len(model.em_history_),
                     "merges": sum(1 for r in model.em_history_ if "merged" in r),
                     "min_clearance": worst, "clearance": problem.task.clearance,
                     "collides": bool(worst < problem.task.clearance)}


def table(records: list[dict]) -> str:
    lines = ["| family | init | problems | fitted | expected models | colliding | "
             "EM rounds (median / max) | fit s (median / max) | same as other init |",
             "|---|---|---|---|---|---|---|---|---|"]
    by_name = {(r["name"], r["init"]): r for r in records}
    for family in ("two", "one"):
        for init in INITS:
            rows = [r for r in records if r["sides"] == family and r["init"] == init]
            if not rows:
                continue
            ok = [r for r in rows if r["ok"]]
            expected = sum(1 for r in ok if (r["n_models"] == 2 and r["one_side_each"])
                           or (family == "one" and r["n_models"] == 1))
            other = "sides" if init == "single" else "single"
            same = sum(1 for r in ok if by_name.get((r["name"], other), {}).get("labels")
                       == r["labels"])
            rounds = [r["rounds"] for r in ok] or [0]
            secs = [r["seconds"] for r in rows]
            lines.append(
                f"| {family}-sided | {init} | {len(rows)} | {len(ok)} | {expected} | "
                f"{sum(r['collides'] for r in ok)} | {np.median(rounds):.0f} / "
                f"{max(rounds)} | {np.median(secs):.1f} / {max(secs):.1f} | {same} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20, help="problems per family and sides")
    parser.add_argument("--seed", type=int, default=5000)
    parser.add_argument("--grid", type=int, default=401)
    parser.add_argument("--families", default="two,one")
    parser.add_argument("--inits", default=",".join(INITS),
                        help="the initialisations to run (default both)")
    parser.add_argument("--out", type=Path, default=Path("bench-switching-init.jsonl"))
    parser.add_argument("--param", action="append", default=[], metavar="NAME=JSON",
                        help="another ModelSwitching setting, e.g. likelihood='\"squared\"'")
    args = parser.parse_args()
    params = {}
    for item in args.param:
        name, _, value = item.partition("=")
        params[name] = json.loads(value)
    done = set()
    if args.out.exists():
        done = {(r["name"], r["init"]) for r in map(json.loads, args.out.read_text().splitlines())}
    for family in args.families.split(","):
        for i, item in enumerate(problem_family(2 * args.n, random_state=args.seed,
                                                sides=family)):
            for init in args.inits.split(","):
                if (item.name, init) in done:
                    continue
                record = run_one(item, init, args.grid, params)
                with args.out.open("a") as handle:
                    handle.write(json.dumps(record) + "\n")
                status = (f"{record['n_models']} model(s) {record['sizes']}, clearance "
                          f"{record['min_clearance']:.3f}" if record["ok"]
                          else f"failed: {record['error'][:120]}")
                print(f"[{i + 1}/{2 * args.n}] {item.name} {init}: {status} "
                      f"({record['seconds']:.1f} s)", flush=True)
    records = [json.loads(line) for line in args.out.read_text().splitlines()]
    print(table(records))


if __name__ == "__main__":
    main()
