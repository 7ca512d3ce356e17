"""Every method on the LASA handwriting shapes (Khansari-Zadeh and Billard 2011), recordings
as they come, leave-one-out.

Each ``.mat`` file of the folder in ``TDMP_LASA`` (default: ``../shared/data/lasa`` beside
the checkout; the full set of 30 is distributed with public repositories, for example
nbfigueroa/ds-opt, ``datasets/lasaDataset_seds/Dataset``; ``Multi_Models`` files are
skipped) is one row: the query is the start point, the goal the origin, ``DMP(n_basis=30)``,
the recordings loaded with :meth:`tdmp.Demonstrations.from_recordings`; each demonstration is
left out in turn and generated at its start by every method at its defaults, its error the
mean distance to it over its path length (in % of that length). The time is the whole
leave-one-out of every method on the shape.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from conftest import describe, once

import tdmp

FOLDER = Path(os.environ.get("TDMP_LASA",
                             Path(__file__).resolve().parents[2] / "shared" / "data" / "lasa"))
SHAPES = sorted(p for p in FOLDER.glob("*.mat") if "Multi" not in p.name)
METHODS = {"KR": lambda: tdmp.make_estimator("kr"), "LWR": lambda: tdmp.make_estimator("lwr"),
           "task": lambda: tdmp.TaskOrientedRegression(),
           "task, eq. 18 as written": lambda: tdmp.TaskOrientedRegression(effort="absolute")}


def recordings(path: Path):
    scipy_io = pytest.importorskip("scipy.io")
    demos = scipy_io.loadmat(path)["demos"][0]
    positions = [np.asarray(d["pos"][0, 0], dtype=float).T for d in demos]
    times = [np.asarray(d["t"][0, 0], dtype=float).ravel() for d in demos]
    starts = np.array([p[0] for p in positions])
    return tdmp.Demonstrations.from_recordings(starts, positions, times)


def leave_one_out_errors(demos) -> dict:
    """Mean over the left-out demonstrations of each method's error, % of the path length."""
    low, high = demos.queries.min(axis=0), demos.queries.max(axis=0)
    task = tdmp.Task(start=lambda q: np.asarray(q, dtype=float), goal=np.zeros(2),
                     query_bounds=list(zip(low, high)))
    errors = {method: [] for method in METHODS}
    for i in range(demos.n_demos):
        keep = [j for j in range(demos.n_demos) if j != i]
        problem = tdmp.Problem(tdmp.DMP(n_basis=30), task, tdmp.Demonstrations(
            demos.queries[keep], demos.trajectories[keep], demos.times))
        target = demos.trajectories[i]
        length = float(np.linalg.norm(np.diff(target, axis=0), axis=1).sum())
        for method, make in METHODS.items():
            path = make().fit(problem).generate(demos.queries[[i]]).trajectories[0]
            errors[method].append(float(np.linalg.norm(path - target, axis=1).mean()) / length)
    return {method: 100 * float(np.mean(values)) for method, values in errors.items()}


@pytest.mark.skipif(not SHAPES, reason=f"no LASA .mat files in {FOLDER} (set TDMP_LASA)")
@pytest.mark.parametrize("path", SHAPES, ids=[p.stem for p in SHAPES])
def test_shape(benchmark, path):
    demos = recordings(path)
    errors = once(benchmark, lambda: leave_one_out_errors(demos))
    describe(benchmark, path.stem, demonstrations=demos.n_demos, **{
        f"{method} error %": round(value, 3) for method, value in errors.items()},
        **{f"{method} / LWR": round(errors[method] / errors["LWR"], 4)
           for method in METHODS if method != "LWR"})
