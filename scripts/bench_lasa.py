"""Benchmark: every method on the LASA handwriting shapes, leave-one-out (issue 41).

For each ``.mat`` file of a folder of the LASA Handwriting Dataset (Khansari-Zadeh and
Billard 2011; the full set of 30 is distributed with public repositories, for example
nbfigueroa/ds-opt, ``datasets/lasaDataset_seds/Dataset``; the ``Multi_Models`` files are
skipped, leaving the 26 single-pattern shapes): the query is the start point, the goal the
origin, ``DMP(n_basis=30)``, every method at its defaults; each demonstration is left out in
turn and generated at its start, and its error is the mean distance to it over its path
length. Printed: each shape's mean error per method, then per method the median (over shapes)
and the largest of its ratio to LWR's, and on how many shapes it is worse than LWR.

The recordings go in with ``tdmp.Demonstrations.from_recordings`` where it exists; an older
tdmp (``PYTHONPATH=OLD``) gets them as the issue measured them, put on one normalised time
grid of 200 samples by hand (linear interpolation, nothing trimmed or smoothed).

Usage::

    python scripts/bench_lasa.py DIR [--methods kr,lwr,task,task-absolute] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np
import scipy.io

import tdmp


def load(path: Path):
    demos = scipy.io.loadmat(path)["demos"][0]
    return ([np.asarray(d["pos"][0, 0], dtype=float).T for d in demos],
            [np.asarray(d["t"][0, 0], dtype=float).ravel() for d in demos])


def demonstrations(positions, times) -> tdmp.Demonstrations:
    starts = np.array([p[0] for p in positions])
    if hasattr(tdmp.Demonstrations, "from_recordings"):
        return tdmp.Demonstrations.from_recordings(starts, positions, times)
    grid = np.linspace(0.0, 1.0, 200)
    paths = [np.stack([np.interp(grid, (t - t[0]) / (t[-1] - t[0]), p[:, j])
                       for j in range(p.shape[1])], axis=1) for p, t in zip(positions, times)]
    duration = float(np.median([t[-1] - t[0] for t in times]))
    return tdmp.Demonstrations(starts, np.stack(paths), duration * grid)


def estimator(method: str):
    if method == "task-absolute":
        return tdmp.TaskOrientedRegression(effort="absolute")
    return tdmp.make_estimator(method)


def shape_errors(path: Path, methods) -> dict:
    positions, times = load(path)
    demos = demonstrations(positions, times)
    low, high = demos.queries.min(axis=0), demos.queries.max(axis=0)
    task = tdmp.Task(start=lambda q: np.asarray(q, dtype=float), goal=np.zeros(2),
                     query_bounds=list(zip(low, high)))
    errors = {method: [] for method in methods}
    m = demos.n_demos
    for i in range(m):
        keep = [j for j in range(m) if j != i]
        sub = tdmp.Demonstrations(demos.queries[keep], demos.trajectories[keep], demos.times)
        problem = tdmp.Problem(tdmp.DMP(n_basis=30), task, sub)
        target = demos.trajectories[i]
        length = float(np.linalg.norm(np.diff(target, axis=0), axis=1).sum())
        for method in methods:
            model = estimator(method).fit(problem)
            path = model.generate(demos.queries[[i]]).trajectories[0]
            errors[method].append(float(np.linalg.norm(path - target, axis=1).mean()) / length)
    return {method: float(np.mean(values)) for method, values in errors.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--methods", default="kr,lwr,task,task-absolute")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    methods = args.methods.split(",")
    if not hasattr(tdmp.TaskOrientedRegression(), "effort"):
        methods = [m for m in methods if m != "task-absolute"]   # before: "task" is eq. 18
    files = sorted(p for p in args.folder.glob("*.mat") if "Multi" not in p.name)
    results = {}
    warnings.simplefilter("ignore")
    for path in files:
        results[path.stem] = shape_errors(path, methods)
        print(path.stem, " ".join(f"{m} {100 * v:.2f}%" for m, v in results[path.stem].items()),
              flush=True)
    print(f"\n{len(results)} shapes; error relative to LWR's (median over shapes, largest, "
          f"shapes where worse than LWR):")
    for method in methods:
        ratios = np.array([results[s][method] / results[s]["lwr"] for s in results])
        print(f"  {method}: median {np.median(ratios):.3f}, largest {ratios.max():.3f}, worse "
              f"on {int(np.sum(ratios > 1.0 + 1e-9))} of {len(ratios)}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
