"""The paper's two-link arm experiments (Figs. 7-10) and the task-path term they need.

Every movement is measured here by forward kinematics written out in this file (not
tdmp's), against the circle or goal each query asks for.
"""

import casadi as ca
import numpy as np
import pytest

import tdmp
from tdmp.problem.cost import task_cost_values

#: The arm of both problem files: two links of length 1 (reach 2).
LINKS = (1.0, 1.0)
REACH = sum(LINKS)


def hand(joints):
    """Tip of the planar two-link arm at joint angles (..., 2)."""
    a, b = joints[..., 0], joints[..., 1]
    return np.stack([LINKS[0] * np.cos(a) + LINKS[1] * np.cos(a + b),
                     LINKS[0] * np.sin(a) + LINKS[1] * np.sin(a + b)], axis=-1)


@pytest.fixture(scope="module")
def circles():
    return tdmp.scenarios.load_scenario("arm_circles")


@pytest.fixture(scope="module")
def approach():
    return tdmp.scenarios.load_scenario("arm_approach")


def worst_radius_errors(module, method, radii):
    """Largest |distance from the center - radius| along each generated circle."""
    model = tdmp.make_estimator(method).fit(module["problem"])
    tips = hand(model.generate(radii[:, None]).trajectories)
    return np.max(np.abs(np.linalg.norm(tips - module["CENTER"], axis=2) - radii[:, None]),
                  axis=1)


def test_task_fit_draws_interpolated_circles_at_least_as_well_as_lwr(circles):
    """Figs. 9, 10: between the training radii 0.3 and 0.7 (the paper's test radius 0.6 and
    a dense grid) the task-oriented circles are no worse than LWR's. Before the task path
    was part of the cost the task fit drew every circle too small: 0.195 off at 0.6."""
    inside = np.linspace(0.3, 0.7, 41)[1:-1]
    lwr = worst_radius_errors(circles, "lwr", inside)
    task = worst_radius_errors(circles, "task", inside)
    assert task.max() <= lwr.max()
    at_test = worst_radius_errors(circles, "task", np.array([0.6]))[0]
    assert at_test <= worst_radius_errors(circles, "lwr", np.array([0.6]))[0]
    assert at_test < 0.02


def test_task_fit_reaches_the_papers_test_goals(approach):
    """Figs. 7, 8: the goals (q, 0.4) at the paper's test queries 0.4, 0.9, 1.4 (two of
    them outside the training range) are reached within 1 % of the arm's reach. Before, the
    task fit missed the goal at 0.4 by 0.040 (2 % of the reach)."""
    queries = approach["TEST_QUERIES"]
    model = tdmp.make_estimator("task").fit(approach["problem"])
    generated = model.generate(queries)
    ends = hand(generated.trajectories[:, -1])
    goals = np.stack([(q[0], 0.4) for q in queries])
    errors = np.linalg.norm(ends - goals, axis=1)
    assert np.all(errors < 0.01 * REACH)
    # what generate and the fit's summary report of the task-space goal: the same distances
    assert np.allclose(generated.task_goal_error, errors, atol=1e-12)
    grid = model.verification_grid_
    on_grid = np.linalg.norm(hand(model.generate(grid).trajectories[:, -1])
                             - np.stack([(q[0], 0.4) for q in grid]), axis=1)
    assert np.allclose(model.task_goal_error_, on_grid, atol=1e-12)
    assert (f"end {np.median(on_grid):.3g} from the task_goal at the median, "
            f"{on_grid.max():.3g} at most") in model.summary()
    assert tdmp.RBFRegression().fit(tdmp.scenarios.load_scenario("singular_obstacle")[
        "problem"]).generate([[0.0]]).task_goal_error is None


def test_task_path_term_is_the_time_mean_of_the_squared_deviation(rng):
    """Closed form: a path offset by a constant vector c from the reference costs |c|^2,
    in numpy and in CasADi alike."""
    times = np.linspace(0.0, 1.0, 50)
    reference = np.stack([np.cos(times), np.sin(3 * times)], axis=1)
    offset = np.array([0.3, -0.4])
    cost = tdmp.TaskCost(acceleration=0.0, task_path=lambda q: reference)
    terms = cost.raw_terms(np.array([0.0]), times, np.zeros((50, 2)),
                           lambda idx: (reference + offset)[idx], [])
    assert terms == {"task_path": pytest.approx(0.25)}
    noise = rng.normal(size=(50, 2))
    path = ca.DM(reference + noise)
    symbolic = cost.raw_terms(np.array([0.0]), times, ca.DM.zeros(50, 2),
                              lambda idx: path[idx, :], [])
    assert float(symbolic["task_path"]) == pytest.approx(np.mean(np.sum(noise**2, axis=1)))


def test_task_path_through_the_arm_in_the_fits_cost(circles):
    """R of a demonstration: its acceleration term plus the task-path term, whose value is
    the mean squared distance of the hand (forward kinematics here) from the circle."""
    problem = circles["problem"]
    weights = problem.demo_weights()
    demos = problem.demos.trajectories
    q = problem.demos.queries[:1]
    scales = {"acceleration": 1e30, "task_path": 1.0}
    value = task_cost_values(problem, scales, q, weights[:1], demos[:1, 0], demos[:1, -1])[0]
    rollout = problem.dmp.rollout(weights[:1], demos[:1, 0], demos[:1, -1], problem.times)
    deviation = hand(rollout[0]) - tdmp.circle_path(circles["CENTER"], q[0, 0], problem.times)
    expected = 1e4 * np.mean(np.sum(deviation**2, axis=1))
    assert value == pytest.approx(expected, rel=1e-6)


def test_bad_task_paths_fail_in_one_line():
    with pytest.raises(tdmp.TdmpError, match="task_path: expected a function of the query"):
        tdmp.TaskCost(task_path=np.zeros((5, 2)))
    cost = tdmp.TaskCost(task_path=lambda q: np.zeros((4, 2)))
    with pytest.raises(tdmp.TdmpError, match=r"expected 5 samples .* got shape \(4, 2\)"):
        cost.task_path_for(np.array([0.0]), 5)
    with pytest.raises(tdmp.TdmpError, match="task_path"):
        tdmp.TaskCost(task_path_weight=-1.0)


def test_on_the_papers_terms_refinement_shrinks_the_circles(circles):
    """docs/experiments.md: with the acceleration cost alone (``tdmp experiment
    paper-terms``), Algorithm 1's refinement draws every demonstrated circle smaller, mean
    radii 0.230, 0.391 and 0.566 for 0.3, 0.5 and 0.7 (measured by this file's kinematics)."""
    from tdmp.app.experiments.paper_terms import paper_problem

    problem = paper_problem(circles)
    assert problem.task.query_bounds.tolist() == [[0.3, 0.7]]
    refined = tdmp.refine_demonstrations(problem, tdmp.QPRefinement())
    radii = np.linalg.norm(hand(refined.demos.trajectories) - circles["CENTER"], axis=2)
    np.testing.assert_allclose(radii.mean(axis=1), [0.2304, 0.3908, 0.5655], atol=1e-3)


def test_a_task_goal_tolerance_is_a_constraint_the_fit_meets_on_its_grid(approach):
    """The approach with TaskCost(task_goal_tolerance=0.01) and the end configuration as
    regressed (the paper's form): every grid query's movement ends within 1 cm of its goal
    (forward kinematics here), where the cost term alone leaves up to about 1.9 cm; the
    summary says which form it is, and the verified clearance is the obstacles' (none here:
    inf), not the task-goal rows'."""
    import dataclasses

    problem = approach["problem"]
    soft = tdmp.TaskOrientedRegression(end_configuration="regressed").fit(problem)
    task = dataclasses.replace(problem.task, cost=dataclasses.replace(
        problem.task.cost, task_goal_tolerance=0.01))
    reaching = tdmp.Problem(problem.dmp, task, problem.demos)
    model = tdmp.TaskOrientedRegression(end_configuration="regressed").fit(reaching)
    grid = model.verification_grid_

    def errors(fitted):
        ends = hand(fitted.generate(grid).trajectories[:, -1])
        return np.linalg.norm(ends - np.stack([(q[0], 0.4) for q in grid]), axis=1)

    assert errors(soft).max() > 0.015
    assert model.verified_ and errors(model).max() <= 0.01
    assert np.allclose(model.task_goal_error_, errors(model), atol=1e-12)
    assert "within task_goal_tolerance 0.01, a constraint of the fit" in model.summary()
    assert "a term of the cost, not a constraint" in soft.summary()
    assert model.verified_min_clearance_ == np.inf


def test_the_nlp_task_goal_row_is_the_verified_value_with_its_band(approach):
    """One source of truth: the NLP's task-goal row at a network is clearance +
    (b^2 - e^2) / (2 b), b = TASK_GOAL_BAND tol, e the tip's distance from the target by
    forward kinematics here; the grid check's value is the same form with b = tol."""
    import dataclasses

    import casadi as ca

    from tdmp.task.nlp import TASK_GOAL_BAND, TASK_GOAL_ROW, ConstrainedQuery, TaskNLP
    from tdmp.task.nlp_settings import NLPSettings
    from tdmp.task.regression import verification_profile

    problem = approach["problem"]
    task = dataclasses.replace(problem.task, cost=dataclasses.replace(
        problem.task.cost, task_goal_tolerance=0.01))
    reaching = tdmp.Problem(problem.dmp, task, problem.demos)
    model = tdmp.RBFRegression().fit(reaching)
    queries = np.array([[0.5], [1.3]])
    targets = model.predict_targets(queries)
    mean, basis = np.zeros(targets.shape[1]), np.eye(targets.shape[1])
    items = [ConstrainedQuery(query=q, z=q, start=reaching.starts(q[None])[0], goal=None,
                              target=None, indices=np.zeros(0, dtype=int))
             for q in queries]
    nlp = TaskNLP(reaching, items, 1, mean, basis, NLPSettings(cost_scales={}, clearance=0.05,
                                                     lift="weights", beta=0.0))
    g = ca.Function("g", [nlp.nlp["x"]], [nlp.nlp["g"]])
    x = np.concatenate([np.zeros(2), np.zeros(targets.shape[1]), targets.ravel(order="F")])
    rows = np.array(g(x)).ravel()[nlp.n_equalities:]
    goal_rows = [r for r, owner in zip(rows, nlp.inequality_owner) if owner[1] == TASK_GOAL_ROW]
    ends = hand(targets[:, -2:])
    e = np.linalg.norm(ends - np.stack([(q[0], 0.4) for q in queries]), axis=1)
    band = TASK_GOAL_BAND * 0.01
    assert len(goal_rows) == 2
    assert np.allclose(goal_rows, nlp.settings.clearance + (band**2 - e**2) / (2 * band),
                       atol=1e-12)
    rollouts = reaching.dmp.rollout(*model.movement_parameters(reaching, queries, targets),
                                    reaching.times)
    profile = verification_profile(task, queries, rollouts)[0]
    assert np.allclose(profile[:, -1], np.minimum(
        task.clearance + (0.01**2 - e**2) / 0.02, profile[:, -1]), atol=1e-12)


def test_a_task_goal_tolerance_needs_a_task_goal_and_a_positive_value():
    with pytest.raises(tdmp.TdmpError, match="task_goal_tolerance: there is no task_goal"):
        tdmp.TaskCost(task_goal_tolerance=0.01)
    with pytest.raises(tdmp.TdmpError, match="TaskCost task_goal_tolerance: must be > 0"):
        tdmp.TaskCost(task_goal=lambda q: q, task_goal_tolerance=0.0)
