"""Numerical edge cases and fuzzed loaders: a correct result or a clear TdmpError."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import tdmp
from tdmp.models import load_model
from tdmp.regression.rbf import rbf_features
from tdmp.util.io import read_npz, read_queries

TIMES = np.linspace(0.0, 1.0, 50)
S = TIMES**3 * (10 - 15 * TIMES + 6 * TIMES**2)
BUMP = np.sin(np.pi * S) ** 2


def line_problem(queries, scale=1.0, bend=None):
    """Goals (q / scale, 8) reached with a bump; the query is scaled by ``scale``."""
    queries = np.asarray(queries, dtype=float).reshape(-1, 1)
    bend = np.ones(len(queries)) if bend is None else np.asarray(bend)
    paths = np.stack([np.stack([q[0] / scale * S + b * BUMP, 8.0 * S], axis=1)
                      for q, b in zip(queries, bend)])
    low, high = float(queries.min()), float(queries.max())
    if high <= low:                                   # one query: a domain around it
        low, high = low - 1.0, high + 1.0
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0] / scale, 8.0]),
                     query_bounds=[(low, high)])
    return tdmp.Problem(tdmp.DMP(n_basis=8), task, tdmp.Demonstrations(queries, paths, TIMES))


def test_far_queries_do_not_overflow_the_rbf_softmax():
    centers = np.array([[0.0], [1.0]])
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        features = rbf_features(np.array([[1e6], [-1e300], [0.5]]), centers,
                                np.array([[1e4], [1e4]]))
    np.testing.assert_allclose(features.sum(axis=1), 1.0)
    assert features[0, 1] == 1.0 and features[1, 0] == 1.0          # the nearest kernel


@pytest.mark.parametrize("method", ["kr", "lwr"])
def test_predictions_far_outside_the_domain_are_finite(method):
    model = tdmp.make_estimator(method).fit(line_problem(np.linspace(0, 3, 6)))
    with pytest.warns(tdmp.ExtrapolationWarning, match="2 of 2 queries lie outside"):
        generated = model.generate([[1e8], [-1e8]])
    assert np.all(np.isfinite(generated.weights))


@pytest.mark.parametrize("scale", [1e-6, 1e6])
def test_lwr_is_invariant_to_the_query_scale(scale):
    """Queries in micro- or mega-units: the same movements as in units (up to the optimiser's
    stopping point, 1e-4 of the path length)."""
    base = np.linspace(0, 3, 7)
    reference = tdmp.RBFRegression(n_kernels=3).fit(line_problem(base))
    scaled = tdmp.RBFRegression(n_kernels=3).fit(line_problem(base * scale, scale=scale))
    tests = np.array([0.3, 1.7, 2.9])
    np.testing.assert_allclose(scaled.generate(tests[:, None] * scale).trajectories,
                               reference.generate(tests[:, None]).trajectories, atol=1e-3)


def test_duplicate_queries_are_averaged():
    """Two demonstrations for one query: the regressions answer with their mean there."""
    queries = [0.0, 1.0, 1.0, 2.0, 3.0]
    bend = [1.0, 0.5, 1.5, 1.0, 1.0]
    problem = line_problem(queries, bend=bend)
    for model in (tdmp.KernelRegression(), tdmp.RBFRegression(n_kernels=3)):
        model.fit(problem)
        at_duplicate = model.generate([[1.0]]).trajectories[0]
        assert np.all(np.isfinite(at_duplicate))
    kr = tdmp.KernelRegression().fit(problem)
    mean = problem.demo_weights()[1:3].mean(axis=0)
    np.testing.assert_allclose(kr.regression_weights([[1.0]]).weights[0], mean,
                               atol=1e-9 * np.abs(
        mean).max() + 1e-9)


def test_a_single_demonstration():
    problem = line_problem([1.0])
    kr = tdmp.KernelRegression().fit(problem)                     # reproduces it everywhere
    np.testing.assert_allclose(kr.regression_weights([[1.0]]).weights[0],
                               problem.demo_weights()[0])
    with pytest.raises(tdmp.TdmpError, match="at least 2 demonstrations"):
        tdmp.RBFRegression().fit(problem)


def test_n_kernels_not_below_the_demonstrations_is_refused():
    problem = line_problem(np.linspace(0, 3, 4))
    with pytest.raises(tdmp.TdmpError, match="must be < the number of demonstrations"):
        tdmp.RBFRegression(n_kernels=4).fit(problem)


# ---------------------------------------------------------------------------- fuzzed loaders
FUZZ = settings(max_examples=50, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


@FUZZ
@given(st.binary(max_size=400))
def test_random_bytes_to_every_loader(tmp_path, data):
    path = tmp_path / "fuzz"
    path.write_bytes(data)
    loaders = [lambda: tdmp.Demonstrations.load(path), lambda: load_model(path),
               lambda: read_queries(path, query_dim=1),
               lambda: read_npz(path, {"queries": 2})]
    for load in loaders:
        try:
            load()
        except tdmp.TdmpError as exc:
            assert "\n" not in str(exc)
    script = tmp_path / "fuzz.py"
    script.write_bytes(data)
    with pytest.raises(tdmp.TdmpError):
        tdmp.load_problem(script)             # random bytes never define a problem


@FUZZ
@given(queries=hnp.arrays(np.float64, st.tuples(st.integers(0, 4), st.integers(0, 3)),
                          elements=st.floats(allow_nan=True, allow_infinity=True, width=64)),
       trajectories=hnp.arrays(np.float64, st.tuples(st.integers(0, 4), st.integers(0, 6),
                                                     st.integers(0, 3)),
                               elements=st.floats(-1e3, 1e3)),
       times=hnp.arrays(np.float64, st.integers(0, 6),
                        elements=st.floats(allow_nan=True, allow_infinity=True, width=64)))
def test_random_arrays_in_a_demonstrations_file(tmp_path, queries, trajectories, times):
    path = tmp_path / "demos.npz"
    np.savez(path, queries=queries, trajectories=trajectories, times=times)
    try:
        demos = tdmp.Demonstrations.load(path)
    except tdmp.TdmpError as exc:
        assert "\n" not in str(exc)
        return
    assert np.all(np.isfinite(demos.queries)) and np.all(np.diff(demos.times) > 0)
    assert demos.trajectories.shape[:2] == (len(demos.queries), len(demos.times))
