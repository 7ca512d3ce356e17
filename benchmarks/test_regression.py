"""Fitting and predicting with kernel regression (tricube) and RBF-based LWR.

The ellipse-outlier scenario: 25 demonstrations, 2-D queries, a 2-D DMP with 20 basis
functions (40 regression outputs). LWR's fit includes its whole leave-one-out search (every
number of kernels from 1 to 24, each with a lattice of 25 shared precisions, in closed form).
Prediction: weights for 10,000 random queries in the query box.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import describe, scenario

import tdmp

QUERIES = 10_000


@pytest.fixture(scope="module")
def problem():
    return scenario("ellipse_outlier")


@pytest.fixture(scope="module")
def queries(problem):
    bounds = problem.task.query_bounds
    return np.random.default_rng(0).uniform(bounds[:, 0], bounds[:, 1],
                                            size=(QUERIES, bounds.shape[0]))


def _sizes(problem) -> dict:
    return {"M": problem.demos.n_demos, "query dim": problem.demos.query_dim,
            "outputs": problem.demos.dim * problem.dmp.n_basis}


@pytest.mark.parametrize("method", ["kr", "lwr"])
def test_fit(benchmark, problem, method):
    model = tdmp.make_estimator(method).fit(problem)
    kernels = getattr(model, "n_kernels_", None)
    describe(benchmark, f"{method.upper()} fit", **_sizes(problem), kernels=kernels)
    benchmark.pedantic(lambda: tdmp.make_estimator(method).fit(problem), rounds=5,
                       warmup_rounds=1)


@pytest.mark.parametrize("method", ["kr", "lwr"])
def test_predict(benchmark, problem, queries, method):
    model = tdmp.make_estimator(method).fit(problem)
    describe(benchmark, f"{method.upper()} predict, {QUERIES:,} queries", **_sizes(problem),
             kernels=getattr(model, "n_kernels_", None))
    weights = benchmark.pedantic(model.predict_weights, (queries,), rounds=11, warmup_rounds=1)
    assert np.all(np.isfinite(weights))
