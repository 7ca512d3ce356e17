"""Benchmark: model switching's time against the task fit's, problem by problem, on a
generated family where one model suffices (``sides="one"``, 1-D and 2-D queries alternating).

Both fits run in the same process on the same problem, one after the other, so their ratio
is what the machine's noise cancels in. One JSON line per problem goes to ``--out`` (a rerun
skips the problems already there), then a table: the task fit's and switching's times
(median, max), the ratio (median, max), the model counts, and where switching's time went
(refinement, EM, final task models, its own split ``fit_seconds_``), with the time per EM
round.

Usage::

    python scripts/bench_switching_ratio.py [--n 16] [--seed 9500] [--out sw-ratio.jsonl]
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

import tdmp
from tdmp.problem.families import problem_family
from tdmp.util.io import ensure_directory


def run_one(item) -> dict:
    record = {"name": item.name, "query_dim": item.problem.task.query_dim}
    for method in ("task", "switching"):
        started = time.perf_counter()
        try:
            model = tdmp.make_estimator(method, random_state=0).fit(item.problem)
        except tdmp.TdmpError as exc:
            record |= {method: None, f"{method}_error": str(exc)}
            continue
        record[method] = time.perf_counter() - started
        if method == "switching":
            record["models"] = len(model.models_)
            record["split"] = dict(model.fit_seconds_)
            record["em_rounds"] = [entry.get("seconds") for entry in model.em_history_]
    return record


def table(records: list[dict]) -> str:
    done = [r for r in records if r.get("task") and r.get("switching")]
    if not done:
        return "no problem fitted by both"
    task = np.array([r["task"] for r in done])
    switching = np.array([r["switching"] for r in done])
    ratio = switching / task
    rounds = [s for r in done for s in r.get("em_rounds", []) if s is not None]
    split = {key: np.median([r["split"].get(key, 0.0) for r in done])
             for key in ("refinement", "em", "task_models")}
    lines = ["| problems | task s, median / max | switching s, median / max | ratio, median / "
             "max | one model | switching: refinement / EM / final models s (median) | "
             "EM round s, median |", "|---|---|---|---|---|---|---|",
             f"| {len(done)} of {len(records)} | {np.median(task):.2f} / {task.max():.2f} | "
             f"{np.median(switching):.2f} / {switching.max():.2f} | {np.median(ratio):.2f} / "
             f"{ratio.max():.2f} | {sum(r['models'] == 1 for r in done)} | "
             f"{split['refinement']:.2f} / {split['em']:.2f} / {split['task_models']:.2f} | "
             f"{np.median(rounds) if rounds else float('nan'):.2f} |"]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=16)
    parser.add_argument("--seed", type=int, default=9500)
    parser.add_argument("--out", default="results/sw-ratio.jsonl")
    args = parser.parse_args()
    out = Path(args.out)
    ensure_directory(out.parent)
    records = [json.loads(line) for line in out.read_text().splitlines()] \
        if out.exists() else []
    done = {r["name"] for r in records}
    warnings.simplefilter("ignore")   # the family's demonstrations warn by design
    for item in problem_family(args.n, random_state=args.seed, sides="one"):
        if item.name in done:
            continue
        record = run_one(item)
        print(json.dumps(record), flush=True)
        with out.open("a") as handle:   # one finished line per problem: a rerun resumes
            handle.write(json.dumps(record) + "\n")
        records.append(record)
    print(table(records))


if __name__ == "__main__":
    main()
