import casadi as ca
import numpy as np
import pytest
from helpers import TASK_TIMES as TIMES
from helpers import planar_problem

import tdmp
from tdmp.models import load_model
from tdmp.problem.cost import task_cost_values
from tdmp.regression.rbf import rbf_features
from tdmp.task.nlp import ConstrainedQuery, TaskNLP
from tdmp.task.nlp_settings import NLPSettings
from tdmp.task.regression import closest_approaches
from tdmp.util.grid import query_grid


def brute_clearance(paths, circle):
    return np.min(np.linalg.norm(paths - np.array(circle.center), axis=2), axis=1) - circle.radius


def test_closest_approaches_and_grid():
    profile = np.array([5.0, 3.0, 1.0, 2.0, 4.0, 0.5, 0.7, 9.0])
    np.testing.assert_array_equal(closest_approaches(profile, 1.5, width=1), [1, 2, 3, 4, 5, 6])
    assert closest_approaches(profile, 0.1).size == 0
    grid = query_grid(np.array([[0.0, 1.0], [10.0, 20.0]]), 3)
    assert grid.shape == (9, 2) and grid.min(axis=0).tolist() == [0.0, 10.0]


def test_task_cost_numpy_equals_casadi(rng):
    circle = tdmp.Circle(center=(1.0, 4.0), radius=0.7)
    cost = tdmp.TaskCost(acceleration=1.0, proximity=2.0, proximity_margin=1.5,
                         via_points=[(0.5, (0.5, 4.0))], via_weight=3.0,
                         task_goal=lambda q: np.array([q[0] + 0.1, 8.0]), task_goal_weight=0.5)
    problem = planar_problem([0.0, 1.0, 2.0], circle, cost=cost)
    dmp, times = problem.dmp, problem.times
    w = rng.normal(size=(2, 10)) * 30
    y0, g, q = np.zeros(2), np.array([1.5, 8.0]), np.array([1.5])
    scales = {"acceleration": 7.0, "proximity": 2.0, "via": 3.0, "task_goal": 5.0}
    numpy_value = task_cost_values(problem, scales, q[None], w[None], y0[None], g[None])[0]
    w_sym = ca.SX.sym("w", 2, 10)
    positions = dmp.rollout_casadi(w_sym, y0, g, times)
    accelerations = dmp.rollout_casadi(w_sym, y0, g, times, order=2)
    distances = [circle.signed_distance_casadi(positions[:, 0], positions[:, 1])]
    terms = cost.raw_terms(q, times, accelerations, lambda idx: positions[idx, :], distances)
    value = ca.Function("R", [w_sym], [cost.combine(terms, scales)])(w)
    assert float(value) == pytest.approx(numpy_value, rel=1e-10)
    assert set(terms) == {"acceleration", "proximity", "via", "task_goal"}


def test_nlp_gradient_matches_finite_differences(rng):
    circle = tdmp.Circle(center=(-0.6, 4.0), radius=0.4)
    problem = planar_problem([0.0, 1.0, 2.0, 3.0], circle)
    p = 2 * 10
    targets = problem.demo_weights().reshape(4, -1)
    mean, basis = targets.mean(axis=0), np.diag(targets.std(axis=0) + 1.0)
    items = [ConstrainedQuery(query=np.array([q]), z=np.array([q / 3.0]),
                              indices=np.array([30, 50, 70]), start=np.zeros(2),
                              goal=np.array([q, 8.0]), target=rng.normal(size=p))
             for q in (0.0, 1.5, 3.0)]
    nlp = TaskNLP(problem, items, 2, mean, basis,
                  NLPSettings(beta=0.3, cost_scales={"acceleration": 100.0}, clearance=0.05))
    f = ca.Function("f", [nlp.nlp["x"]], [nlp.nlp["f"], ca.gradient(nlp.nlp["f"], nlp.nlp["x"]),
                                          nlp.nlp["g"], ca.jacobian(nlp.nlp["g"],
                                                                    nlp.nlp["x"])])
    x = rng.normal(size=nlp.nlp["x"].shape[0]) * 0.3
    value, gradient, g, jac = (np.asarray(v) for v in f(x))
    h = 1e-6
    for i in rng.choice(x.size, 25, replace=False):
        step = np.zeros_like(x)
        step[i] = h
        up, down = f(x + step), f(x - step)
        assert float(gradient[i, 0]) == pytest.approx(
            float(up[0] - down[0]) / (2 * h), rel=1e-5, abs=1e-7)
        np.testing.assert_allclose(jac[:, i], np.asarray(up[2] - down[2]).ravel() / (2 * h),
                                   rtol=1e-5, atol=1e-6)


def test_beta_zero_with_fixed_kernels_is_lwr_least_squares():
    """No task cost, no obstacle: the NLP is the least squares of the RBF network's output
    weights with LWR's kernels, here solved independently with numpy."""
    problem = planar_problem(np.linspace(0, 3, 7), None)
    lwr = tdmp.RBFRegression().fit(problem)
    task = tdmp.TaskOrientedRegression(beta=0.0, optimise_kernels=False,
                                       weight_basis="full").fit(problem)
    np.testing.assert_allclose(task.centers_, lwr.centers_, atol=1e-9)
    features = rbf_features(problem.demos.queries, lwr.centers_, lwr.precisions_)
    targets = problem.demo_weights().reshape(7, -1)
    eta = np.linalg.lstsq(features, targets, rcond=None)[0]
    queries = np.linspace(0.0, 3.0, 15)[:, None]
    expected = (rbf_features(queries, lwr.centers_, lwr.precisions_) @ eta).reshape(-1, 2, 10)
    goals = np.stack([queries[:, 0], np.full(15, 8.0)], axis=1)
    paths = problem.dmp.rollout(expected, np.zeros(2), goals, problem.times)
    # the regression's own weights (generate adds the arrival correction, tested in test_dmp)
    np.testing.assert_allclose(problem.dmp.rollout(task.regression_weights(queries)[0],
                                                   np.zeros(2), goals,
                                                   problem.times), paths, atol=1e-4)


def test_obstacle_on_a_demo_makes_constraints_active_and_met():
    queries = np.linspace(0, 3, 7)
    circle = tdmp.Circle(center=(0.4, 4.0), radius=0.5)   # sits on the q = 2 and 2.5 demos
    problem = planar_problem(queries, circle, clearance=0.05)
    lwr = tdmp.RBFRegression().fit(problem)
    assert np.min(lwr.generate(queries[:, None]).min_clearance) < 0
    model = tdmp.TaskOrientedRegression(beta=0.1).fit(problem)
    assert model.verified_ and model.verified_min_clearance_ >= 0.05
    dense = np.linspace(0, 3, 301)[:, None]
    generated = model.generate(dense)
    clearance = brute_clearance(generated.trajectories, circle)
    assert clearance.min() >= 0.05
    assert clearance.min() < 0.05 + 0.05   # the constraint is active, not slack
    rounds = model.rounds_
    assert all(r["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level", "SCP converged")
               for r in rounds)
    assert rounds[-1]["iterations"] > 0 and rounds[-1]["inequalities"] > 0


def test_two_dimensional_query_with_size_in_query_and_outlier():
    """Goal x and obstacle radius as the query; one demonstration cuts through the obstacle."""
    s = TIMES**3 * (10 - 15 * TIMES + 6 * TIMES**2)
    bump = np.sin(np.pi * s) ** 2
    grid = [(x, r) for x in (2.0, 3.0, 4.0) for r in (0.5, 0.8, 1.1)]

    def path(q, outlier=False):
        side = 0.0 if outlier else q[1] + 0.6
        return np.stack([q[0] * s + side * bump, 8.0 * s], axis=1)

    trajectories = np.stack([path(q, outlier=(q == (3.0, 0.8))) for q in grid])
    demos = tdmp.Demonstrations(np.array(grid), trajectories, TIMES)
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 8.0]),
                     obstacles=lambda q: [tdmp.Circle(center=(1.5, 4.0), radius=q[1])],
                     query_bounds=[(2.0, 4.0), (0.5, 1.1)], clearance=0.05)
    problem = tdmp.Problem(tdmp.DMP(n_basis=10), task, demos)
    assert np.sum(task.min_clearance(demos.queries, demos.trajectories) < 0) == 1
    model = tdmp.TaskOrientedRegression(beta=0.1, verify_resolution=15).fit(problem)
    assert model.verified_
    rng = np.random.default_rng(3)
    queries = rng.uniform([2.0, 0.5], [4.0, 1.1], size=(200, 2))
    generated = model.generate(queries)
    clearance = np.array([np.min(np.linalg.norm(p - (1.5, 4.0), axis=1)) - q[1]
                          for p, q in zip(generated.trajectories, queries)])
    assert clearance.min() >= 0.05 - 1e-3


def test_singular_problem_fails_honestly():
    """Demos pass a circle on both sides: one smooth model must cross it somewhere."""
    s = TIMES**3 * (10 - 15 * TIMES + 6 * TIMES**2)
    bump = np.sin(np.pi * s) ** 2
    queries = np.array([-2.0, -1.0, -0.5, 0.5, 1.0, 2.0])
    paths = np.stack([np.stack([q * s + np.sign(q) * 1.5 * bump, 8.0 * s], axis=1)
                      for q in queries])
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 8.0]),
                     obstacles=[tdmp.Circle(center=(0.0, 4.0), radius=1.0)],
                     query_bounds=[(-2.0, 2.0)], clearance=0.05)
    problem = tdmp.Problem(tdmp.DMP(n_basis=10),
                           task, tdmp.Demonstrations(queries[:, None], paths, TIMES))
    with pytest.raises(tdmp.TdmpError, match="switching"):
        tdmp.TaskOrientedRegression(max_iterations=60, max_rounds=2).fit(problem)


def test_task_model_file_round_trip(tmp_path):
    circle = tdmp.Circle(center=(0.4, 4.0), radius=0.5)
    problem = planar_problem(np.linspace(0, 3, 6), circle)
    model = tdmp.TaskOrientedRegression().fit(problem)
    loaded = load_model(model.save(tmp_path / "task.npz"))
    queries = np.linspace(0, 3, 11)[:, None]
    np.testing.assert_allclose(loaded.predict_weights(queries, problem),
                               model.predict_weights(queries))
    assert loaded.verified_ == model.verified_
    assert loaded.verified_min_clearance_ == pytest.approx(model.verified_min_clearance_)
    assert loaded.summary() == model.summary()


def test_settings_are_validated():
    with pytest.raises(tdmp.TdmpError, match="beta"):
        tdmp.TaskOrientedRegression(beta=1.0)
    with pytest.raises(tdmp.TdmpError, match="lift"):
        tdmp.TaskOrientedRegression(lift="everything")
    with pytest.raises(tdmp.TdmpError, match="weight_basis"):
        tdmp.TaskOrientedRegression(weight_basis="pca")
    with pytest.raises(tdmp.TdmpError, match="TaskCost proximity_margin"):
        tdmp.TaskCost(proximity_margin=0.0)
    with pytest.raises(tdmp.TdmpError, match="Task cost"):
        tdmp.Task(start=np.zeros(2), query_bounds=[(0, 1)], cost={"acceleration": 1})


def test_iteration_limit_reaches_ipopt_and_kernel_strategy_is_recorded():
    circle = tdmp.Circle(center=(0.4, 4.0), radius=0.5)
    problem = planar_problem(np.linspace(0, 3, 6), circle)
    with pytest.raises(tdmp.TdmpError, match=r"after 2 iterations"):
        tdmp.TaskOrientedRegression(n_kernels=3, optimise_kernels=True,
                                    max_iterations=2).fit(problem)
    model = tdmp.TaskOrientedRegression(n_kernels=3, optimise_kernels=False).fit(problem)
    assert not model.kernels_optimised_
    assert {r["kernels"] for r in model.rounds_} == {"fixed"}
    np.testing.assert_allclose(model.centers_, model.lwr_.centers_)
    with pytest.raises(tdmp.TdmpError, match="optimise_kernels"):
        tdmp.TaskOrientedRegression(optimise_kernels="yes")
