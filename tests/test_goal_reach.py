"""An arm's regressed end configuration moved onto its task-space target
(:mod:`tdmp.problem.goal_reach`), and the task fit that rolls it out (``end_configuration``).
Checked against closed forms (the two-link arm's inverse kinematics), finite differences
and a brute-force nearest point."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

import tdmp
from tdmp.problem.goal_reach import reach_linearisation, reached_goals

TWO_LINKS = tdmp.PlanarArm(link_lengths=(1.0, 1.0))
THREE_LINKS = tdmp.PlanarArm(link_lengths=(0.8, 0.7, 0.5))


@pytest.fixture(scope="module")
def approach():
    return tdmp.scenarios.load_scenario("arm_approach")


@pytest.mark.parametrize("elbow", ["up", "down"])
def test_two_links_reach_the_closed_form_solution_on_the_regressed_side(rng, elbow):
    targets = np.column_stack([rng.uniform(0.4, 1.4, 20), rng.uniform(0.2, 0.9, 20)])
    exact = TWO_LINKS.inverse(targets, elbow=elbow)
    regressed = exact + rng.normal(0.0, 0.05, exact.shape)
    reached = reached_goals(TWO_LINKS, regressed, targets)
    np.testing.assert_allclose(reached, exact, atol=1e-10)


def test_a_redundant_arm_reaches_the_target_near_the_nearest_configuration(rng):
    """Iterated least-change steps: the tip on the target (forward kinematics), and the
    configuration about as near the regressed one as the nearest that reaches it (a
    constrained least-squares solve by SLSQP)."""
    # bent elbows: away from the stretched (singular) configurations, where the damping
    # slows the steps down
    regressed = np.column_stack([rng.uniform(-1.0, 1.0, 8), rng.uniform(0.4, 1.4, (8, 2))])
    targets = THREE_LINKS.forward(regressed) + rng.normal(0.0, 0.04, (8, 2))
    reached = reached_goals(THREE_LINKS, regressed, targets)
    np.testing.assert_allclose(THREE_LINKS.forward(reached), targets, atol=1e-10)
    for g, x, r in zip(regressed, targets, reached):
        nearest = minimize(lambda v, g=g: np.sum((v - g) ** 2), g, method="SLSQP",
                           constraints={"type": "eq",
                                        "fun": lambda v, x=x: THREE_LINKS.forward(v) - x},
                           options={"ftol": 1e-14, "maxiter": 200}).x
        assert np.linalg.norm(r - g) <= 1.02 * np.linalg.norm(nearest - g) + 1e-9


def test_the_linearisation_is_the_reach_and_its_finite_difference_jacobian(rng):
    goal = np.array([0.3, -0.4, 0.9])
    target = THREE_LINKS.forward(goal) + np.array([0.03, -0.02])
    reached, jacobian = reach_linearisation(THREE_LINKS, goal, target)
    np.testing.assert_allclose(reached, reached_goals(THREE_LINKS, goal[None],
                                                      target[None])[0], atol=1e-14)
    h = 1e-6
    columns = [(reached_goals(THREE_LINKS, (goal + h * e)[None], target[None])[0]
                - reached_goals(THREE_LINKS, (goal - h * e)[None], target[None])[0]) / (2 * h)
               for e in np.eye(3)]
    np.testing.assert_allclose(jacobian, np.column_stack(columns), atol=1e-7)


def test_the_task_fit_ends_at_the_task_goal_and_lwr_where_it_regresses(approach):
    """arm_approach (goal=None, a task_goal): the task fit's movements end on the target at
    the paper's test queries and on its grid, by forward kinematics here; LWR's (which
    regresses the end configuration only) and the paper's form's end near it."""
    problem, queries = approach["problem"], approach["TEST_QUERIES"]
    goals = np.column_stack([queries[:, 0], np.full(len(queries), approach["GOAL_Y"])])

    def ends(model, at):
        return TWO_LINKS.forward(model.generate(at).trajectories[:, -1])

    model = tdmp.TaskOrientedRegression().fit(problem)
    np.testing.assert_allclose(ends(model, queries), goals, atol=1e-9)
    grid = model.verification_grid_
    on_grid = np.column_stack([grid[:, 0], np.full(len(grid), approach["GOAL_Y"])])
    np.testing.assert_allclose(ends(model, grid), on_grid, atol=1e-9)
    assert model.task_goal_error_.max() < 1e-9
    # predict gives the goals generate rolls out to
    prediction = model.predict(queries)
    np.testing.assert_allclose(problem.dmp.rollout(prediction.weights, problem.starts(queries),
                                                   prediction.goals, problem.times),
                               model.generate(queries).trajectories, atol=1e-12)
    assert "(the regressed end configuration moved onto it)" in model.summary()
    lwr = tdmp.RBFRegression().fit(problem)
    assert np.linalg.norm(ends(lwr, queries) - goals, axis=1).max() > 1e-3
    paper = tdmp.TaskOrientedRegression(end_configuration="regressed").fit(problem)
    assert np.linalg.norm(ends(paper, queries) - goals, axis=1).max() > 1e-4
    assert not lwr.reaches_task_goal(problem) and not paper.reaches_task_goal(problem)


def test_the_nlp_moves_the_regressed_goal_by_the_reach_linearised_at_its_point(approach):
    """One source of truth: the NLP's goal of a constrained query is the numpy reach at the
    linearisation point, and its first-order model beside it (the difference second order
    in the offset)."""
    import casadi as ca

    from tdmp.task.nlp import ConstrainedQuery, TaskNLP
    from tdmp.task.nlp_settings import NLPSettings

    problem = approach["problem"]
    lwr = tdmp.RBFRegression().fit(problem)
    query = np.array([0.5])
    targets = lwr.predict_targets(query[None])[0]
    goal = targets[-2:]
    target = approach["task_goal"](query)
    item = ConstrainedQuery(query=query, z=query, start=problem.starts(query[None])[0],
                            goal=None, target=None, indices=np.zeros(0, dtype=int),
                            reach=(goal,) + reach_linearisation(TWO_LINKS, goal, target))
    p = targets.size
    nlp = TaskNLP(problem, [item], 1, np.zeros(p), np.eye(p),
                  NLPSettings(cost_scales={}, clearance=0.0, beta=0.0, reach_task_goal=True))
    for offset in (0.0, 1e-3, 1e-2):
        moved = targets.copy()
        moved[-2:] += offset
        block = np.array(nlp.movement(nlp.prediction(ca.DM(moved)), item))
        exact = reached_goals(TWO_LINKS, moved[None, -2:], target[None])[0]
        assert np.abs(block[:, -1] - exact).max() <= 10.0 * offset**2 + 1e-14
        # the task cost's task-goal term, at the regressed configuration (before the reach)
        term = float(nlp._regressed_goal_term(nlp.prediction(ca.DM(moved)), item))
        assert term == pytest.approx(np.sum((TWO_LINKS.forward(moved[-2:]) - target) ** 2),
                                     rel=1e-12, abs=1e-15)


def test_model_switching_ends_as_its_local_models_do(approach):
    problem = approach["problem"]
    assert tdmp.ModelSwitching().reaches_task_goal(problem)
    assert not tdmp.ModelSwitching(
        task_model={"end_configuration": "regressed"}).reaches_task_goal(problem)
    with pytest.raises(tdmp.TdmpError, match="end_configuration"):
        tdmp.TaskOrientedRegression(end_configuration="exact")
