"""Bad inputs through the Python API: a one-line tdmp.TdmpError, never a numpy or pathlib
error from deep inside (each line is one kind)."""

import functools
import io

import numpy as np
import pytest
from helpers import straight_problem

import tdmp
from tdmp.geometry.distances import min_signed_distance
from tdmp.refine.demonstrations import refine_demonstrations

PROBLEM = straight_problem()


@functools.cache
def kr():
    """A fitted KernelRegression, fitted on first use (not when the tests are collected)."""
    return tdmp.KernelRegression().fit(PROBLEM)

ONE_DEMO = tdmp.Problem(tdmp.DMP(n_basis=6), PROBLEM.task, tdmp.Demonstrations(
    PROBLEM.demos.queries[:1], PROBLEM.demos.trajectories[:1], PROBLEM.demos.times))

CASES = {
    "load_model(None)": lambda: tdmp.load_model(None),
    "load_problem(123)": lambda: tdmp.load_problem(123),
    "read_queries(bytes)": lambda: tdmp.read_queries(b"queries.csv"),
    "Demonstrations.load(open file)": lambda: tdmp.Demonstrations.load(io.BytesIO(b"x")),
    "generate(problem='x')": lambda: kr().generate([[1.0]], problem="x"),
    "check_compatible(42)": lambda: kr().check_compatible(42),
    "refine_demonstrations(refiner='qp')": lambda: refine_demonstrations(PROBLEM, "qp"),
    "refine_demonstrations(problem='P')": lambda: refine_demonstrations(
        "P", tdmp.QPRefinement()),
    "refine_demonstrations(pull_targets wrong shape)": lambda: refine_demonstrations(
        PROBLEM, tdmp.QPRefinement(), pull_targets=np.zeros((2, 2, 12))),
    "refine_demonstrations(progress=5)": lambda: refine_demonstrations(
        PROBLEM, tdmp.QPRefinement(), progress=5),
    "ModelSwitching on one demonstration": lambda: tdmp.ModelSwitching().fit(ONE_DEMO),
    "KernelRegression two bandwidths, 1-D queries": lambda: tdmp.KernelRegression(
        bandwidth=[1.0, 2.0]).fit(PROBLEM),
    "TaskCost(via_points=5)": lambda: tdmp.TaskCost(via_points=5),
    "TaskCost via point in 4-D": lambda: tdmp.TaskCost(via_points=[(0.5, (1.0, 1.0, 1.0, 1.0))]),
    "TaskCost via point at time NaN": lambda: tdmp.TaskCost(via_points=[(np.nan, (1.0, 1.0))]),
    "QPRefinement(osqp=5)": lambda: tdmp.QPRefinement(osqp=5),
    "DMP(stiffness=1e300)": lambda: tdmp.DMP(stiffness=1e300),
    "DMP.forcing_basis('x')": lambda: tdmp.DMP().forcing_basis("x"),
    "Demonstrations ragged": lambda: tdmp.Demonstrations(
        [[0.0], [1.0]], [np.zeros((5, 2)), np.zeros((6, 2))], np.linspace(0, 1, 5)),
    "Demonstrations in 1-D with planar obstacles": lambda: tdmp.Problem(
        tdmp.DMP(n_basis=5), tdmp.Task(start=np.zeros(1), goal=np.ones(1),
                                        query_bounds=[(0, 1)],
                                        obstacles=[tdmp.Circle((0.0, 0.0), 1.0)]),
        tdmp.Demonstrations([[0.0], [1.0]], np.zeros((2, 5, 1)), np.linspace(0, 1, 5))),
    "Demonstrations times as timedelta64": lambda: tdmp.Demonstrations(
        [[0.0]], np.zeros((1, 3, 2)), np.array([0, 1, 2], dtype="timedelta64[ms]")),
    "Demonstrations too large to square": lambda: tdmp.Demonstrations(
        [[0.0]], np.full((1, 3, 2), 1e300), np.linspace(0, 1, 3)),
    "Task.min_clearance of one path without a batch axis": lambda: PROBLEM.task.min_clearance(
        [[1.0]], np.zeros((60, 2))),
    "Task.min_clearance 2 queries, 3 paths": lambda: PROBLEM.task.min_clearance(
        [[1.0], [2.0]], np.zeros((3, 60, 2))),
    "min_signed_distance('ab', points)": lambda: min_signed_distance("ab", np.zeros((3, 2))),
    "Task with an Obstacle base instance": lambda: tdmp.Task(
        start=np.zeros(2), query_bounds=[(0, 1)], obstacles=[tdmp.Obstacle()]),
    "Circle radius 1e300": lambda: tdmp.Circle((0.0, 0.0), 1e300),
    "Task clearance 1e300": lambda: tdmp.Task(start=np.zeros(2), query_bounds=[(0, 1)],
                                               clearance=1e300),
    "query_bounds (-1e308, 1e308)": lambda: tdmp.Task(start=np.zeros(2),
                                                      query_bounds=[(-1e308, 1e308)]),
    "times lasting 1e-300 s": lambda: tdmp.Demonstrations(
        [[0.0]], np.zeros((1, 3, 2)), np.array([0.0, 1e-300, 2e-300])),
    "ModelSwitching(random_state='abc')": lambda: tdmp.ModelSwitching(random_state="abc"),
    "ModelSwitching(random_state=-1)": lambda: tdmp.ModelSwitching(random_state=-1),
    "ModelSwitching(require_verified='no')": lambda: tdmp.ModelSwitching(require_verified="no"),
    "TaskOrientedRegression(optimise_kernels=array)": lambda: tdmp.TaskOrientedRegression(
        optimise_kernels=np.array([1, 2])),
    "summary() before fit": lambda: tdmp.RBFRegression().summary(),
    "generate with no queries": lambda: kr().generate(np.zeros((0, 1))),
    "problem_family(query_dims=())": lambda: tdmp.families.problem_family(2, query_dims=()),
    "problem_family(bogus=1)": lambda: tdmp.families.problem_family(2, bogus=1),
    "random_problem(n_obstacles='2')": lambda: tdmp.families.random_problem(0,
                                                                          n_obstacles="2"),
    "random_problem(outlier='no')": lambda: tdmp.families.random_problem(0, outlier="no"),
    "random_problem(n_demos=10**6)": lambda: tdmp.families.random_problem(0, n_demos=10**6),
    "plan_demonstrations with no queries": lambda: tdmp.plan_demonstrations(
        PROBLEM.task, np.zeros((0, 1)), np.linspace(0, 1, 20)),
    "plan_demonstrations on two sample times": lambda: tdmp.plan_demonstrations(
        PROBLEM.task, [[1.0]], [0.0, 1.0]),
    "plan_demonstrations waypoints not callable": lambda: tdmp.plan_demonstrations(
        PROBLEM.task, [[1.0]], np.linspace(0, 1, 20), waypoints=[(1.0, 1.0)]),
    "plan_demonstrations waypoints raising": lambda: tdmp.plan_demonstrations(
        PROBLEM.task, [[1.0]], np.linspace(0, 1, 20), waypoints=lambda q: 1 / 0),
    "plan_demonstrations(None)": lambda: tdmp.plan_demonstrations(None, [[1.0]],
                                                                   np.linspace(0, 1, 20)),
    "QPRefinement osqp eps_abs NaN": lambda: tdmp.QPRefinement(osqp={"eps_abs": np.nan}),
    "QPRefinement osqp max_iter 'x'": lambda: tdmp.QPRefinement(osqp={"max_iter": "x"}),
    "QPRefinement osqp max_iter -5": lambda: tdmp.QPRefinement(osqp={"max_iter": -5}),
    "QPRefinement osqp solver_type bogus": lambda: tdmp.QPRefinement(
        osqp={"solver_type": "bogus"}),
    "PI2 with 10**8 rollouts per update": lambda: tdmp.PI2(n_rollouts=10**8, n_updates=1,
                                                           random_state=0).refine(PROBLEM, 0),
    "Circle radius 1e40 (beyond OSQP's infinity)": lambda: tdmp.Circle((0.0, 4.0), 1e40),
    "check_positive(True)": lambda: tdmp.KernelRegression(bandwidth_factor=True),
    "check_positive('2')": lambda: tdmp.KernelRegression(bandwidth_factor="2"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_api_bad_input_is_one_line_tdmp_error(name):
    with pytest.raises(tdmp.TdmpError) as info:
        CASES[name]()
    assert "\n" not in str(info.value) and str(info.value)


def test_numpy_error_state_set_by_a_problem_file_does_not_leak(tmp_path):
    from bad_inputs import _custom

    _custom(tmp_path, before="np.seterr(all='raise')")
    before = np.geterr()
    problem = tdmp.load_problem(tmp_path / "problem.py")
    assert np.geterr() == before
    tdmp.KernelRegression().fit(problem).generate([[1.25]])


def test_queries_csv_with_a_byte_order_mark(tmp_path):
    path = tmp_path / "q.csv"
    path.write_bytes("\ufeff1.0\n1.5\n".encode())
    np.testing.assert_array_equal(tdmp.read_queries(path), [[1.0], [1.5]])


def test_tasks_and_fitted_models_pickle():
    import pickle

    task = tdmp.Task(start=np.zeros(2), goal=np.ones(2), query_bounds=[(0, 1)])
    assert np.array_equal(pickle.loads(pickle.dumps(task)).goal_for([0.5]), np.ones(2))
    model = tdmp.RBFRegression().fit(tdmp.Problem(
        tdmp.DMP(n_basis=6), task, tdmp.Demonstrations(
            [[0.0], [0.5], [1.0]], np.stack([np.linspace([0, 0], [1, 1], 20)] * 3),
            np.linspace(0, 1, 20))))
    again = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(again.predict([[0.3]])[0], model.predict([[0.3]])[0])


def test_task_options_are_stored_as_validated_plain_values(tmp_path):
    """numpy scalars in ModelSwitching's task_options are stored as TaskOrientedRegression
    validated them: np.True_ counts as True, and the model file (JSON) takes them."""
    from fractions import Fraction

    model = tdmp.ModelSwitching(task_options={"end_weight": np.int64(5),
                                              "end_velocity_weight": Fraction(1, 2),
                                              "optimise_kernels": np.True_})
    assert model.task_options == {"end_weight": 5.0, "end_velocity_weight": 0.5,
                                  "optimise_kernels": True}
    assert type(model.task_options["end_weight"]) is float
    assert model.task_options["optimise_kernels"] is True


def test_arrival_scales_and_scenario_names_are_checked():
    from tdmp.problem.cost import Arrival

    for settings, match in (({"length": float("nan")}, "Arrival length"),
                            ({"duration": -1.0}, "Arrival duration"),
                            ({"duration": None}, "Arrival duration"),
                            ({"end_weight": -1.0}, "Arrival end_weight")):
        with pytest.raises(tdmp.TdmpError, match=match):
            Arrival(**settings)
    assert Arrival(length=0.0).length == 1e-12   # movements that stand still
    with pytest.raises(tdmp.TdmpError, match="unknown scenario"):
        tdmp.scenarios.load_scenario(["singular_obstacle"])
    with pytest.raises(tdmp.TdmpError, match="cannot be read"):
        tdmp.load_problem_file("a" * 300)


def test_a_problem_files_warning_filters_do_not_leak(tmp_path):
    import warnings

    path = tmp_path / "problem.py"
    path.write_text("import warnings\nwarnings.simplefilter('error')\nproblem = None\n")
    before = list(warnings.filters)
    with pytest.raises(tdmp.TdmpError, match="expected tdmp.Problem"):
        tdmp.load_problem_file(path)
    assert list(warnings.filters) == before


def test_generate_warns_outside_query_bounds_and_strict_refuses():
    """Issue 31: Python's generate says what the command line says about extrapolation."""
    import warnings

    from tdmp.scenarios import load_scenario

    problem = load_scenario("pillar_3d")["problem"]
    model = tdmp.RBFRegression().fit(problem)
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # inside the bounds: no warning at all
        model.generate([[0.5], [-2.5], [2.5]])
    with pytest.warns(tdmp.ExtrapolationWarning,
                      match=r"1 of 2 queries lie outside query_bounds \(first: query 2, "
                            r"\(5\.0\)\); generating them anyway"):
        generated = model.generate([[0.5], [5.0]])
    assert generated.trajectories.shape[0] == 2
    assert issubclass(tdmp.ExtrapolationWarning, UserWarning)
    with pytest.raises(tdmp.TdmpError, match=r"generate: 1 of 2 queries .*refused with "
                                             r"strict=True"):
        model.generate([[0.5], [5.0]], strict=True)
    model.generate([[0.5]], strict=True)
    with pytest.raises(tdmp.TdmpError, match="generate strict"):
        model.generate([[0.5]], strict="yes")
