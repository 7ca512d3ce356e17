"""The task-oriented fit and model switching on freshly drawn problem families
(:func:`tdmp.problem.families.problem_family`: planar problems with circles, ellipses or rectangles,
planned demonstrations, some grazing or bent through the obstacle; query dimensions
alternating 1-D and 2-D).

Each row is one problem, fitted once; the figures check the model independently of its own
verification: the smallest clearance along the whole movement (between samples too) of its
movements over a grid of queries (201 for a 1-D query, 15 x 15 for 2-D), against the task's.
The task fit takes one-sided problems (one model exists), model switching two-sided ones (a
singular query mid-domain).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from conftest import describe, once

import tdmp
from tdmp.problem.families import problem_family
from tdmp.util.grid import query_grid

PROBLEMS = 6


@functools.cache
def family(sides: str) -> list:
    return problem_family(PROBLEMS, random_state=0, sides=sides)


def grid_clearance(problem, model) -> float:
    """Smallest clearance along the movements over the check grid (query box)."""
    per_axis = 201 if problem.task.query_dim == 1 else 15
    grid = query_grid(problem.task.query_bounds, per_axis)
    return float(np.min(model.generate(grid).min_clearance))


def _fit_and_describe(benchmark, item, method: str) -> None:
    problem = item.problem
    try:
        model = once(benchmark, lambda: tdmp.make_estimator(method).fit(problem))
    except tdmp.TdmpError as exc:
        describe(benchmark, item.name, **{"query dim": problem.task.query_dim,
                                         "M": problem.demos.n_demos,
                                         "fitted": f"no: {str(exc)[:80]}"})
        return
    clearance = grid_clearance(problem, model)
    models = {"local models": len(model.models_)} if hasattr(model, "models_") else {}
    describe(benchmark, item.name, **{
        "query dim": problem.task.query_dim, "M": problem.demos.n_demos,
        "fitted": "yes", **models, "verified": model.verified_,
        "grid min clearance": round(clearance, 4), "required": problem.task.clearance,
        "collision-free": clearance >= problem.task.clearance - 1e-9})


@pytest.mark.parametrize("index", range(PROBLEMS))
def test_task_fit(benchmark, index):
    _fit_and_describe(benchmark, family("one")[index], "task")


@pytest.mark.parametrize("index", range(3))
def test_switching(benchmark, index):
    _fit_and_describe(benchmark, family("two")[index], "switching")
