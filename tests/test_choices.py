import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import tdmp
from tdmp.regression.rbf import RBFRegression
from tdmp.util.choices import first_within, nearest, spans


def test_first_within_breaks_ties_by_position():
    assert first_within([2.0, 1.0 + 1e-12, 1.0, 0.9]) == 3
    assert first_within([1.0 + 1e-12, 1.0, 2.0]) == 0
    assert first_within([3.0, 1.0, 1.0 + 1e-13, 0.5 + 1e-3]) == 3
    assert first_within([1.0, 1.0 - 1e-6]) == 1          # not a tie
    # distances whose smallest is zero: the tolerance is the space's size
    assert first_within([1e-12, 0.0, 0.5], scale=1.0) == 0
    assert first_within([1e-12, 0.0, 0.5]) == 1


@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=20), st.integers(0, 2**32 - 1))
def test_first_within_is_argmin_up_to_rounding(values, seed):
    """The chosen value is within the tolerance of the minimum, no earlier value is, and a
    rounding-level change of every value (well below the tolerance) keeps the choice unless
    the chosen value sat at the tolerance's edge."""
    values = np.array(values)
    i = first_within(values)
    lowest = values.min()
    edge = 1e-9 * max(abs(lowest), 1e-300)
    assert values[i] <= lowest + edge
    assert np.all(values[:i] > lowest + edge)
    noisy = values * (1 + 1e-15 * np.random.default_rng(seed).standard_normal(values.shape))
    near_edge = np.abs(values - (lowest + edge)) < 1e-12 * max(abs(lowest), 1.0)
    if not near_edge.any():
        assert first_within(noisy) == i


def test_nearest_sends_a_midway_point_to_the_first_sample():
    samples = np.array([[-1.0], [1.0]])
    points = np.array([[0.0], [0.3], [-0.2], [1e-13]])
    distances = np.abs(points - samples.T)
    np.testing.assert_array_equal(nearest(distances, scale=2.0), [0, 1, 0, 0])


def test_spans_treat_rounding_of_a_constant_as_no_extent():
    points = np.array([[3.0, 1.0], [3.0 * (1 + 1e-13), 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(spans(points), [0.0, 3.0])


def test_lwr_does_not_stretch_an_axis_that_varies_only_by_rounding():
    """Demonstrations on one column of a 2-D query grid: the first query value is the same
    for all, up to 1e-13. LWR must treat that axis as constant (precisions finite and the
    same model as with the exactly constant axis), not stretch the rounding over [0, 1]."""
    times = np.linspace(0.0, 1.0, 50)
    second = np.array([1.0, 1.2, 1.4, 1.6, 1.8])
    queries = np.stack([np.full(5, -3.36), second], axis=1)
    u = times**3 * (10 - 15 * times + 6 * times**2)
    paths = np.stack([np.stack([u * 2.0, u * s * 3.0 + 0.5 * np.sin(np.pi * u) * s], axis=1)
                      for s in second])
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([2.0, 3.0 * q[1]]),
                     query_bounds=[(-4.0, -3.0), (1.0, 2.0)])
    dmp = tdmp.DMP(n_basis=8)
    exact = RBFRegression().fit(tdmp.Problem(dmp=dmp, task=task, demos=tdmp.Demonstrations(
        queries, paths, times)))
    nudged = queries.copy()
    nudged[1:, 0] *= 1 + 1e-13 * np.arange(1, 5)
    model = RBFRegression().fit(tdmp.Problem(dmp=dmp, task=task, demos=tdmp.Demonstrations(
        nudged, paths, times)))
    assert model.n_kernels_ == exact.n_kernels_
    np.testing.assert_allclose(model.precisions_, exact.precisions_, rtol=1e-9)
    np.testing.assert_allclose(model.output_weights_, exact.output_weights_, rtol=1e-7,
                               atol=1e-7 * np.abs(exact.output_weights_).max())
