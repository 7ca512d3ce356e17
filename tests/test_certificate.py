"""The clearance certificate (tdmp.task.certificate): its enclosure against brute force, its
bound against dense random queries integrated independently in continuous time, and a model
whose grid check passes but that collides between grid points."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import continuous_clearance as _continuous_clearance
from helpers import dense_clearance

import tdmp
from tdmp.problem.cost import mean_path_length
from tdmp.problem.families import random_problem
from tdmp.problem.tracing import declared_task
from tdmp.task import enclosures
from tdmp.task.certificate import certify_clearance


def test_the_weighted_average_range_is_exact_against_every_vertex():
    rng = np.random.default_rng(0)

    class Linear:   # the shape average_ranges reads
        pass

    for _ in range(20):
        n = int(rng.integers(1, 7))
        values = rng.normal(size=(3, n))
        linear = Linear()
        linear.order = np.argsort(-values, axis=1, kind="stable")
        linear.sorted = np.take_along_axis(values, linear.order, axis=1)
        lo = rng.uniform(0.0, 1.0, size=(2, n))
        hi = lo + rng.uniform(0.0, 1.0, size=(2, n))
        low, high = enclosures.average_ranges(linear, lo, hi)
        for b in range(2):
            vertices = np.array(list(itertools.product(*zip(lo[b], hi[b]))))   # (2^n, n)
            averages = vertices @ values.T / vertices.sum(axis=1, keepdims=True)
            assert np.allclose(low[b], averages.min(axis=0), atol=1e-12)
            assert np.allclose(high[b], averages.max(axis=0), atol=1e-12)
            inside = rng.uniform(lo[b], hi[b], size=(200, n))
            sampled = inside @ values.T / inside.sum(axis=1, keepdims=True)
            assert np.all(sampled >= low[b] - 1e-12) and np.all(sampled <= high[b] + 1e-12)


@pytest.mark.parametrize("seed, query_dim, n_times", [(0, 1, 60), (3, 1, 60), (1, 2, 200)])
def test_the_bound_holds_for_random_queries_in_continuous_time(seed, query_dim, n_times):
    problem = random_problem(seed, query_dim=query_dim, n_times=n_times).problem
    model = tdmp.TaskOrientedRegression().fit(problem)
    found = certify_clearance(model, seconds=60)
    assert found.certified, found.reason
    assert found.bound >= problem.task.clearance
    bounds = problem.task.query_bounds
    rng = np.random.default_rng(seed)
    queries = rng.uniform(bounds[:, 0], bounds[:, 1], size=(6, query_dim))
    assert _continuous_clearance(model, problem, queries) >= found.bound
    assert found.sampled_min >= found.bound


def test_a_collision_between_time_samples_is_kept_out_by_the_grid_check():
    """Found by the certificate: on a generated 2-D problem with 60 sample times, every
    sample of the grid kept the clearance, but between samples the movement cut nearer.
    The grid check now measures the segments between samples: the fit keeps the clearance
    there (the segments sampled densely agree), and the DMP's own path, integrated between
    samples, stays within the linear interpolation's error dt^2 / 8 max|y''| of them."""
    problem = random_problem(1, query_dim=2, n_times=60).problem
    model = tdmp.TaskOrientedRegression().fit(problem)
    assert model.verified_
    grid = model.verification_grid_
    generated = model.generate(grid)
    dense = dense_clearance(problem.task, grid, generated.trajectories, per_segment=200)
    assert model.verified_min_clearance_ <= dense.min() + 1e-9
    assert dense.min() >= problem.task.clearance - 1e-9
    worst = grid[[int(np.argmin(dense))]]
    times = problem.times
    _, _, accelerations = problem.dmp.rollout(generated.weights, generated.starts,
                                              generated.goals, times, derivatives=True)
    bound = np.diff(times).max() ** 2 / 8 * 2.0 * np.abs(accelerations).max()
    assert (_continuous_clearance(model, problem, worst, per_interval=50)
            >= problem.task.clearance - bound)


def test_a_spike_between_grid_queries_is_refused():
    """A narrow kernel between two verification queries that drives the movement into the
    obstacle: the grid check passes, the certificate finds the collision."""
    problem = random_problem(0, query_dim=1, n_times=60).problem
    model = tdmp.TaskOrientedRegression().fit(problem)
    grid = model.verification_grid_[:, 0]
    spike = 0.5 * (grid[100] + grid[101])
    spacing = grid[101] - grid[100]
    # the spike's targets: at its center the model's weights become those of a movement
    # through the obstacle's center (the normalised features mix the spike with the rest)
    from tdmp.problem.planner import min_jerk_profile
    from tdmp.regression.rbf import rbf_features

    query = np.array([spike])
    obstacle = problem.task.obstacles_for(query)[0]
    start, goal = problem.task.start_for(query), problem.task.goal_for(query)
    s = min_jerk_profile(problem.times)[:, None]
    through = np.where(s < 0.5, start + 2 * s * (np.asarray(obstacle.center) - start),
                       np.asarray(obstacle.center) + (2 * s - 1) * (goal - obstacle.center))
    wanted = problem.dmp.imitate(problem.times, through).ravel()
    others = model.predict_targets(query[None])[0]
    model.centers_ = np.vstack([model.centers_, [[spike]]])
    model.precisions_ = np.vstack([model.precisions_, [[(0.02 * spacing) ** -2]]])
    share = rbf_features(query[None], model.centers_, model.precisions_)[0, -1]
    model.output_weights_ = np.vstack([model.output_weights_,
                                       (wanted - (1 - share) * others)[None] / share])
    on_grid = model.generate(model.verification_grid_).min_clearance
    assert on_grid.min() >= problem.task.clearance - 1e-9       # the grid sees nothing
    assert model.generate([[spike]]).min_clearance[0] < 0        # it collides
    found = certify_clearance(model, seconds=60)
    assert not found.certified
    assert found.counterexample is not None
    assert abs(found.counterexample[0] - spike) < spacing


def test_a_plain_goal_is_certified_as_its_declaration_and_one_that_branches_says_why():
    import dataclasses

    problem = random_problem(0, query_dim=1, n_times=60).problem
    task = problem.task
    model = tdmp.TaskOrientedRegression(certify=False).fit(problem)
    declared = certify_clearance(model, problem)
    matrix, offset = task.goal.matrix, task.goal.offset
    plain = dataclasses.replace(task, goal=lambda q: matrix @ q + offset)
    traced = certify_clearance(model, tdmp.Problem(problem.dmp, plain, problem.demos))
    assert declared.certified and traced.certified
    assert traced.bound == declared.bound and traced.boxes == declared.boxes
    assert traced.traced == ("goal: affine",) and declared.traced == ()
    assert "traced from the task's functions: goal: affine" in traced.describe()
    branching = dataclasses.replace(
        task, goal=lambda q: np.array([q[0] if q[0] > 0 else 0.0, offset[1]]))
    found = certify_clearance(model, tdmp.Problem(problem.dmp, branching, problem.demos))
    assert not found.certified
    assert "the task's goal branches on the query's value" in found.reason
    assert "no clearance certificate" in found.describe()
    arm = tdmp.scenarios.load_scenario("arm_approach")["problem"]
    found = certify_clearance(tdmp.RBFRegression().fit(arm))
    assert not found.certified and "arm" in found.reason


def test_too_few_sample_times_are_refused_at_once_with_what_to_do():
    problem = random_problem(0, query_dim=1, n_times=15).problem
    model = tdmp.RBFRegression().fit(problem)
    found = certify_clearance(model, seconds=60)
    assert not found.certified and found.boxes == 0
    assert "sample the movement more densely" in found.reason


def _network_outputs(model, evaluator, queries):
    """Every output row's network part at ``queries``, straight from the features."""
    features = enclosures.normalised_features(model, queries)
    return features @ evaluator.linear.kernels.T


@pytest.mark.parametrize("seed, query_dim, method", [(2, 1, "lwr"), (1, 2, "lwr"),
                                                    (5, 2, "task"), (3, 4, "synthetic")])
def test_the_taylor_form_has_the_true_derivatives_and_its_remainder_holds(seed, query_dim,
                                                                          method):
    """The Taylor form's gradient and Hessian against central differences of the network's
    own values, and its third-order remainder bound against those values at random queries
    of random boxes (every output row)."""
    rng = np.random.default_rng(seed)
    if method == "synthetic":
        # a 4-D query and an ill-conditioned network: wide kernels of one precision whose
        # values of +-1e4 nearly cancel, and narrow ones of their own precisions
        bounds = np.array([[0.0, 2.0], [-1.0, 1.0], [0.5, 1.5], [3.0, 4.0]])
        wide = rng.uniform(bounds[:, 0], bounds[:, 1], size=(6, 4))
        narrow = rng.uniform(bounds[:, 0], bounds[:, 1], size=(4, 4))
        model = SimpleNamespace(centers_=np.vstack([wide, narrow]), precisions_=np.vstack(
            [np.full((6, 4), 0.2), rng.uniform(5.0, 40.0, size=(4, 4))]))
        kernels = rng.normal(size=(30, 10))
        kernels[:, :6] = 1e4 * (kernels[:, :6] - kernels[:, :6].mean(axis=1, keepdims=True))
        evaluator = SimpleNamespace(linear=SimpleNamespace(kernels=kernels))
    else:
        problem = random_problem(seed, query_dim=query_dim, n_times=40).problem
        model = (tdmp.RBFRegression() if method == "lwr"
                 else tdmp.TaskOrientedRegression(certify=False)).fit(problem)
        evaluator = enclosures.BoxEvaluator(model, problem, declared_task(problem.task))
        bounds = problem.task.query_bounds
    span = bounds[:, 1] - bounds[:, 0]

    def outputs(q):
        return _network_outputs(model, evaluator, q)

    for width in (0.3, 0.05, 0.005):
        middle = rng.uniform(bounds[:, 0], bounds[:, 1], size=(5, query_dim))
        half = 0.5 * width * span * np.ones((5, query_dim))
        low, high = middle - half, middle + half
        act_lo, act_hi = enclosures.activation_ranges(model.centers_, model.precisions_,
                                                        low, high)
        values, gradient, hessian, third = enclosures.taylor_network(
            model, evaluator.linear, middle, half, low, high, act_lo, act_hi)
        assert np.allclose(values, outputs(middle), rtol=0, atol=1e-9 * np.abs(values).max())
        step = 1e-4 * span
        scale = np.abs(values).max() + 1.0
        for k in range(query_dim):
            e_k = np.zeros(query_dim)
            e_k[k] = step[k]
            central = (outputs(middle + e_k) - outputs(middle - e_k)) / (2 * step[k])
            assert np.abs(gradient[:, k] - central).max() < 1e-5 * scale
            for m in range(query_dim):
                e_m = np.zeros(query_dim)
                e_m[m] = step[m]
                mixed = (outputs(middle + e_k + e_m) - outputs(middle + e_k - e_m)
                         - outputs(middle - e_k + e_m) + outputs(middle - e_k - e_m)) / (
                    4 * step[k] * step[m])
                assert np.abs(hessian[:, k, m] - mixed).max() < 1e-4 * scale
        for b in range(5):
            inside = rng.uniform(low[b], high[b], size=(50, query_dim))
            delta = inside - middle[b]
            taylor = (values[b] + delta @ gradient[b]
                      + 0.5 * np.einsum("nk,klo,nl->no", delta, hessian[b], delta))
            error = np.abs(outputs(inside) - taylor)
            assert np.all(error <= third[b] * (1 + 1e-9) + 1e-9 * scale)


def test_an_affine_obstacle_moves_as_declared_and_its_distance_gradient_is_exact():
    moving = tdmp.AffineObstacle(tdmp.Circle(center=(0.0, 5.0), radius=1.0),
                                 center=tdmp.AffineMap([[1.0, 0.5], [0.0, -1.0]], [0.0, 5.0]),
                                 radius=tdmp.AffineMap([[0.0, 0.2]], [1.0]))
    q = np.array([0.3, 0.7])
    circle = moving(q)
    assert np.allclose(circle.center, [0.65, 4.3]) and np.isclose(circle.radius, 1.14)
    points = np.array([[2.0, 1.0], [-1.0, 6.0]])
    _, normals = circle.distance_and_gradient(points)
    analytic = moving.query_gradient(normals)
    for k in range(2):
        dq = np.zeros(2)
        dq[k] = 1e-6
        central = (moving(q + dq).signed_distance(points)
                   - moving(q - dq).signed_distance(points)) / 2e-6
        assert np.allclose(analytic[:, k], central, atol=1e-7)
    with pytest.raises(tdmp.TdmpError, match="only a circle's or a sphere's radius"):
        tdmp.AffineObstacle(tdmp.Box(center=(0, 0), half_extents=(1, 1)),
                            radius=tdmp.AffineMap([[1.0]], [1.0]))
    with pytest.raises(tdmp.TdmpError, match="expected a tdmp.AffineMap"):
        tdmp.AffineObstacle(tdmp.Circle(center=(0, 0), radius=1.0), center=lambda q: q)
    # a radius that would pass zero somewhere in the query box: refused by the Task, where
    # the box is known (the smallest value of an affine map is at a corner)
    shrinking = tdmp.AffineObstacle(tdmp.Circle(center=(0, 5), radius=1.0),
                                    radius=tdmp.AffineMap([[-1.0, 0.5]], [1.5]))
    assert np.isclose(shrinking.smallest_radius([(0, 2), (0, 1)]), -0.5)
    with pytest.raises(tdmp.TdmpError, match=r"obstacles\[0\].*radius comes down to -0.5"):
        tdmp.Task(start=np.zeros(2), goal=np.ones(2), query_bounds=[(0, 2), (0, 1)],
                  obstacles=[shrinking])
    with pytest.raises(tdmp.TdmpError, match=r"obstacles\[0\].*1 query value"):
        tdmp.Task(start=np.zeros(2), goal=np.ones(2), query_bounds=[(0, 1), (0, 1)],
                  obstacles=[tdmp.AffineObstacle(tdmp.Circle(center=(0, 0), radius=1.0),
                                                 center=tdmp.AffineMap([[1.0], [0.0]],
                                                                       [0.0, 0.0]))])


def test_a_moving_circle_declared_affine_certifies_and_the_bound_holds():
    """A 2-D query: the goal's x and the circle's radius. Declared affine the certificate
    holds, and random queries integrated between samples keep the certified bound."""
    circle = tdmp.AffineObstacle(tdmp.Circle(center=(0.0, 5.0), radius=1.0),
                                 radius=tdmp.AffineMap([[0.0, 1.0]], [0.0]))
    task = tdmp.Task(start=np.zeros(2), goal=tdmp.AffineMap([[1.0, 0.0], [0.0, 0.0]],
                                                            [0.0, 10.0]),
                     obstacles=[circle], query_bounds=[(1.5, 3.0), (0.8, 1.1)],
                     clearance=0.1)
    times = np.linspace(0.0, 1.0, 80)
    queries = np.array([[a, r] for a in (1.5, 2.25, 3.0) for r in (0.8, 0.95, 1.1)])
    demos = tdmp.plan_demonstrations(task, queries, times, margin=0.15,
                                     waypoints=lambda q: [(float(q[1]) + 0.6, 5.0)])
    problem = tdmp.Problem(tdmp.DMP(n_basis=15), task, demos)
    model = tdmp.TaskOrientedRegression().fit(problem)
    found = model.certificate_
    assert found.certified, found.reason
    rng = np.random.default_rng(0)
    probe = rng.uniform(*task.query_bounds.T, size=(5, 2))
    assert _continuous_clearance(model, problem, probe) >= found.bound
    # the same task written with plain functions: traced, the same certificate
    plain = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 10.0]),
                      obstacles=lambda q: [tdmp.Circle(center=(0.0, 5.0), radius=q[1])],
                      query_bounds=task.query_bounds, clearance=task.clearance)
    traced = certify_clearance(model, tdmp.Problem(problem.dmp, plain, demos))
    again = certify_clearance(model, problem)
    assert traced.certified and traced.traced == ("goal: affine", "obstacles: affine")
    assert (traced.bound, traced.boxes) == (again.bound, again.boxes)


def test_a_fit_too_tight_to_certify_is_fitted_again_with_room_and_then_certifies(tmp_path):
    """A generated 2-D problem whose plain fit keeps the clearance by too little for the
    certificate's budget: the default fit makes room (``certify_margin`` of the mean path
    length on its grid) and certifies; the bound holds between samples at random queries;
    without the margin there is no certificate, and the reason says the budget ran out.
    Decided by a count of boxes (a budget of 1,000 here), so the same on every machine."""
    problem = random_problem(22, query_dim=2, n_times=100, n_basis=12, n_demos=10).problem
    plain = tdmp.TaskOrientedRegression(certify_margin=0.0, certify_boxes=1000).fit(problem)
    assert not plain.certificate_.certified and "box budget" in plain.certificate_.reason
    assert plain.grid_margin_ == 0.0
    model = tdmp.TaskOrientedRegression(certify_boxes=1000).fit(problem)
    found = model.certificate_
    assert found.certified and model.certified_clearance_ >= problem.task.clearance
    length = mean_path_length(problem.demos.trajectories)
    assert np.isclose(model.grid_margin_, 1e-3 * length)
    assert model.verified_min_clearance_ >= problem.task.clearance + model.grid_margin_
    rng = np.random.default_rng(4)
    queries = rng.uniform(*problem.task.query_bounds.T, size=(4, 2))
    assert _continuous_clearance(model, problem, queries) >= found.bound
    model.save(tmp_path / "model.json")
    loaded = tdmp.load_model(tmp_path / "model.json")
    assert loaded.grid_margin_ == model.grid_margin_
    assert loaded.certified_clearance_ == model.certified_clearance_


def test_a_3d_query_written_with_plain_functions_is_fitted_on_its_coarse_grid_and_certified(
        monkeypatch):
    """The goal's x, a circle's x and its radius, as lambdas. Traced, the certificate applies,
    so the fit checks its 9 x 9 x 9 grid (with room for the certificate) and certifies; the
    dense grid a fit without the certificate needs is refused by the memory budget in one
    line, and only that fit is (the budget is checked for the grid a fit uses)."""
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 10.0]),
                     obstacles=lambda q: [tdmp.Circle(center=(q[1], 5.0), radius=q[2])],
                     query_bounds=[(1.5, 3.0), (-0.4, 0.2), (0.8, 1.1)], clearance=0.1)
    corners = [[a, c, r] for a in (1.5, 3.0) for c in (-0.4, 0.2) for r in (0.8, 1.1)]
    demos = tdmp.plan_demonstrations(task, np.array(corners + [[2.25, -0.1, 0.95]]),
                                     np.linspace(0.0, 1.0, 80), margin=0.15,
                                     waypoints=lambda q: [(float(q[1] + q[2]) + 0.6, 5.0)])
    problem = tdmp.Problem(tdmp.DMP(n_basis=15), task, demos)
    monkeypatch.setenv("TDMP_MAX_MEMORY_GB", "0.05")
    model = tdmp.TaskOrientedRegression().fit(problem)
    assert model.certificate_.certified, model.certificate_.reason
    assert model.certificate_.traced == ("goal: affine", "obstacles: affine")
    assert len(model.verification_grid_) == 9**3
    rng = np.random.default_rng(0)
    probe = rng.uniform(*task.query_bounds.T, size=(4, 3))
    assert _continuous_clearance(model, problem, probe) >= model.certificate_.bound
    with pytest.raises(tdmp.TdmpError, match="verification grid of .* queries per dimension "
                                             ".* more than the 0.05 GiB budget"):
        tdmp.TaskOrientedRegression(certify=False).fit(problem)
