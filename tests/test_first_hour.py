"""What a new user meets in the first hour (issue 45): scenario names in Python, predict's
weights are generate's movement, no RuntimeWarning from tdmp's own arithmetic, and the local
models' settings of model switching as an estimator (issue 42)."""

import warnings

import numpy as np
import pytest

import tdmp
from tdmp.problem.families import random_problem

TDMP_WARNINGS = (tdmp.ExtrapolationWarning, tdmp.ClearanceWarning, tdmp.DemonstrationWarning)


def test_load_problem_takes_a_shipped_scenarios_name():
    problem = tdmp.load_problem("irregular")
    assert isinstance(problem, tdmp.Problem)
    assert problem.demos.n_demos == tdmp.scenarios.load_scenario("irregular")[
        "problem"].demos.n_demos
    with pytest.raises(tdmp.TdmpError, match=r"^irreguler: no such problem file, nor a "
                                              r"shipped scenario \(known: singular_obstacle"):
        tdmp.load_problem("irreguler")


@pytest.fixture(scope="module")
def held_out():
    """A generated problem with a 2-D query (goal x and the obstacle's size), not a shipped
    scenario."""
    return random_problem(31, query_dim=2, n_demos=9, n_times=80, n_basis=10).problem


@pytest.mark.parametrize("method", ["kr", "lwr", "task", "switching"])
def test_rolling_out_predicts_weights_is_generates_movement(held_out, method):
    problem = held_out
    model = tdmp.make_estimator(method).fit(problem)
    queries = tdmp.util.grid.query_grid(problem.task.query_bounds, 4)
    weights, goals = model.predict(queries)
    goals = problem.goals(queries) if goals is None else goals
    rolled = problem.dmp.rollout(weights, problem.starts(queries), goals, problem.times)
    generated = model.generate(queries)
    np.testing.assert_allclose(rolled, generated.trajectories, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(weights, generated.weights)
    # the regression's own weights miss the goal or still move: what arrive corrects
    raw = model.regression_weights(queries).weights
    assert not np.allclose(raw, weights, rtol=0, atol=1e-12)


def test_a_huge_query_and_zero_length_demonstrations_raise_only_tdmps_own():
    problem = tdmp.load_problem("irregular")
    model = tdmp.KernelRegression().fit(problem)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for category in TDMP_WARNINGS:
            warnings.simplefilter("ignore", category)
        with pytest.raises(tdmp.TdmpError, match=r"^queries: values up to 1e\+200 are too "
                                                  r"large"):
            model.generate([[1e200]])
        with pytest.raises(tdmp.TdmpError, match="too large"):
            model.predict([[-1e200]])


def test_switching_takes_its_local_models_as_an_estimator():
    problem = tdmp.load_problem("singular_obstacle")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = tdmp.ModelSwitching(task_model=tdmp.TaskOrientedRegression(beta=0.2))
        model.fit(problem)
    assert model.models_ and all(local.beta == 0.2 for local in model.models_)
    assert model.beta == 0.1                      # the E-step's own
    with pytest.warns(FutureWarning, match="task_options is the older spelling"):
        older = tdmp.ModelSwitching(task_options={"max_rounds": 2})
    assert older._local == {"beta": 0.1, "max_rounds": 2}
    with pytest.raises(tdmp.TdmpError, match="task_model .* or task_options, not both"):
        tdmp.ModelSwitching(task_model=tdmp.TaskOrientedRegression(),
                            task_options={"max_rounds": 2})
    with pytest.raises(tdmp.TdmpError, match="task_model: expected a "
                                              "tdmp.TaskOrientedRegression, got RBFRegression"):
        tdmp.ModelSwitching(task_model=tdmp.RBFRegression())


def test_a_switching_model_file_keeps_its_local_estimators_settings(tmp_path):
    problem = tdmp.load_problem("singular_obstacle")
    model = tdmp.ModelSwitching(task_model=tdmp.TaskOrientedRegression(beta=0.2,
                                                                       max_rounds=3))
    model.fit(problem)
    loaded = tdmp.load_model(model.save(tmp_path / "switching.npz"))
    assert loaded.task_model.beta == 0.2 and loaded.task_model.max_rounds == 3
    np.testing.assert_array_equal(loaded.generate([[0.4]], problem).trajectories,
                                  model.generate([[0.4]]).trajectories)
