"""Single-query latency of ``predict`` and ``generate``, as a controller calls them.

Every method is fitted on one generated one-sided planar problem (2-D query, 200 samples,
:func:`tdmp.problem.families.problem_family`, seed 3), model switching also on its two-sided
counterpart (a singular query mid-domain: several local models). Each call answers the next
of 50 held-out queries inside the query box. The baseline is one bare
:meth:`tdmp.DMP.rollout` of the same size (one movement, the problem's sample times, its map
cached).
"""

from __future__ import annotations

import functools
import itertools

import pytest
from conftest import describe, held_out_queries

import tdmp
from tdmp.problem.families import problem_family

CALLS = 300
BARE = "one bare DMP.rollout of that size"
CASES = [("kr", "one"), ("lwr", "one"), ("task", "one"), ("switching", "one"),
         ("switching", "two")]


@functools.cache
def family_problem(sides: str):
    return problem_family(1, random_state=3, sides=sides, query_dims=(2,))[0]


@functools.cache
def fitted(method: str, sides: str):
    return tdmp.make_estimator(method).fit(family_problem(sides).problem)


def _cycling(problem):
    """pedantic's setup: each round's arguments, the next held-out query."""
    queries = itertools.cycle(held_out_queries(problem, 50))
    return lambda: ((next(queries)[None],), {})


def test_bare_rollout(benchmark):
    problem = family_problem("one").problem
    query = held_out_queries(problem, 1)
    start, goal = problem.starts(query)[0], problem.goals(query)[0]
    weights = problem.demo_weights()[0]
    describe(benchmark, BARE, problem=family_problem("one").name,
             samples=problem.times.size)
    benchmark.pedantic(problem.dmp.rollout, (weights, start, goal, problem.times),
                       rounds=CALLS, warmup_rounds=1)


@pytest.mark.parametrize("call", ["generate", "predict"])
@pytest.mark.parametrize(("method", "sides"), CASES)
def test_single_query(benchmark, method, sides, call):
    family = family_problem(sides)
    model = fitted(method, sides)
    models = len(model.models_) if hasattr(model, "models_") else None
    describe(benchmark, f"{method} `{call}`", baseline=BARE,
             problem=family.name, samples=family.problem.times.size, **{"local models": models})
    benchmark.pedantic(getattr(model, call), setup=_cycling(family.problem), rounds=CALLS,
                       warmup_rounds=1)


def test_executor_step(benchmark):
    """One step of the online executor of a KR model: a controller's tick."""
    family = family_problem("one")
    model = fitted("kr", "one")
    run = model.executor(held_out_queries(family.problem, 1)[0])
    describe(benchmark, "one `kr` executor step (`model.executor(q).step()`)", baseline=BARE,
             problem=family.name, samples=family.problem.times.size)
    benchmark.pedantic(run.step, rounds=CALLS, warmup_rounds=1)
