import numpy as np
import pytest
from helpers import needs_robots
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import tdmp
from tdmp.geometry.quaternion import orientation_angle
from tdmp.problem.scenarios import SCENARIOS, scenario_path


def make_demos(m=3, t=20, d=2, k=1):
    times = np.linspace(0, 1, t)
    return tdmp.Demonstrations(np.arange(m * k, dtype=float).reshape(m, k),
                               np.zeros((m, t, d)) + np.linspace(0, 1, t)[:, None], times)


def test_demonstrations_round_trip(tmp_path):
    demos = make_demos()
    path = demos.save(tmp_path / "demos.npz", weights=np.ones(3))
    loaded = tdmp.Demonstrations.load(path)
    for key in ("queries", "trajectories", "times"):
        np.testing.assert_array_equal(getattr(loaded, key), getattr(demos, key))
    assert sorted(np.load(path).files) == ["queries", "times", "trajectories", "weights"]
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


@pytest.mark.parametrize("arrays, match", [
    ({"queries": np.zeros((2, 1)), "trajectories": np.zeros((2, 5, 2))}, "missing key.*'times'"),
    ({"queries": np.zeros((2, 1)), "trajectories": np.zeros((2, 5)), "times": np.arange(5.0)},
     "key 'trajectories': expected 3 dimension"),
    ({"queries": np.zeros((2, 1)), "trajectories": np.full((2, 5, 2), np.nan),
      "times": np.arange(5.0)}, "key 'trajectories': contains NaN"),
    ({"queries": np.zeros((3, 1)), "trajectories": np.zeros((2, 5, 2)), "times": np.arange(5.0)},
     "3 queries but 2 trajectories"),
    ({"queries": np.zeros((2, 1)), "trajectories": np.zeros((2, 5, 2)), "times": np.zeros(5)},
     "times: must be strictly increasing"),
    ({"queries": np.zeros((2, 1)), "trajectories": np.zeros((2, 5, 2)), "times": np.arange(4.0)},
     "4"),
])
def test_broken_demos_files_name_file_and_key(tmp_path, arrays, match):
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(tdmp.TdmpError, match=match) as info:
        tdmp.Demonstrations.load(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_not_an_npz(tmp_path):
    path = tmp_path / "demos.npz"
    path.write_text("hello")
    with pytest.raises(tdmp.TdmpError, match="not an .npz archive"):
        tdmp.Demonstrations.load(path)
    with pytest.raises(tdmp.TdmpError, match="no such file"):
        tdmp.Demonstrations.load(tmp_path / "missing.npz")


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=600))
def test_random_bytes_never_escape_as_other_errors(tmp_path, data):
    path = tmp_path / "fuzz.npz"
    path.write_bytes(data)
    with pytest.raises(tdmp.TdmpError):
        tdmp.Demonstrations.load(path)


def _float_arrays(max_dims):
    return hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=max_dims, max_side=5),
                      elements=st.floats(allow_nan=True, allow_infinity=True, width=32))


@settings(max_examples=100, deadline=None)
@given(_float_arrays(3), _float_arrays(4), _float_arrays(2))
def test_random_arrays_are_accepted_or_rejected_cleanly(queries, trajectories, times):
    try:
        demos = tdmp.Demonstrations(queries, trajectories, times)
    except tdmp.TdmpError as exc:
        assert "\n" not in str(exc)
    else:
        assert demos.trajectories.shape[0] == demos.queries.shape[0] >= 1
        assert np.all(np.isfinite(demos.trajectories)) and np.all(np.diff(demos.times) > 0)


@settings(max_examples=50, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(hnp.arrays(np.float64, st.tuples(st.integers(1, 8), st.integers(1, 4)),
                  elements=st.floats(-1e6, 1e6, allow_nan=False)))
def test_queries_csv_round_trip(tmp_path, queries):
    path = tmp_path / "q.csv"
    lines = ["# header comment", ""] + [",".join(repr(float(v)) for v in row) for row in queries]
    path.write_text("\n".join(lines) + "\n")
    np.testing.assert_array_equal(tdmp.read_queries(path), queries)


@settings(max_examples=80, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(max_size=200))
def test_queries_csv_random_text(tmp_path, text):
    path = tmp_path / "q.csv"
    path.write_text(text, encoding="utf-8")
    try:
        result = tdmp.read_queries(path)
    except tdmp.TdmpError as exc:
        assert "\n" not in str(exc) and str(path) in str(exc)
    else:
        assert result.ndim == 2 and np.all(np.isfinite(result))


@pytest.mark.parametrize("text, match", [
    ("1.0,2.0\n3.0\n", r"q.csv:2: expected 2 value"),
    ("1.0\nabc\n", r"q.csv:2: expected comma-separated numbers"),
    ("nan\n", r"q.csv:1: NaN"),
    ("# only a comment\n", "contains no queries"),
])
def test_queries_csv_errors(tmp_path, text, match):
    path = tmp_path / "q.csv"
    path.write_text(text)
    with pytest.raises(tdmp.TdmpError, match=match):
        tdmp.read_queries(path)
    with pytest.raises(tdmp.TdmpError, match="expected 3 value"):
        path.write_text("1,2\n")
        tdmp.read_queries(path, query_dim=3)


def test_task_validation():
    with pytest.raises(tdmp.TdmpError, match="query_bounds: dimension 0 has low"):
        tdmp.Task(start=np.zeros(2), query_bounds=[(1.0, 0.0)])
    with pytest.raises(tdmp.TdmpError, match="query_bounds"):
        tdmp.Task(start=np.zeros(2), query_bounds=[])
    with pytest.raises(tdmp.TdmpError, match=r"obstacles\[1\]"):
        tdmp.Task(start=np.zeros(2), query_bounds=[(0, 1)],
                  obstacles=[tdmp.Circle((0, 0), 1), "rock"])
    with pytest.raises(tdmp.TdmpError, match="clearance"):
        tdmp.Task(start=np.zeros(2), query_bounds=[(0, 1)], clearance=-1)
    with pytest.raises(tdmp.TdmpError, match="task_space"):
        tdmp.Task(start=np.zeros(2), query_bounds=[(0, 1)], task_space=(1.0, 1.0))
    task = tdmp.Task(start=np.zeros(2), query_bounds=[(0, 1)],
                     obstacles=lambda q: [tdmp.Circle((0, 0), q[0] + 1)])
    assert task.obstacles_for([0.5])[0].radius == 1.5
    with pytest.raises(tdmp.TdmpError, match="query: expected shape"):
        task.obstacles_for([0.5, 1.0])


def test_problem_consistency_checks():
    task = tdmp.Task(start=np.zeros(3), goal=lambda q: np.ones(2), query_bounds=[(0, 1)])
    with pytest.raises(tdmp.TdmpError, match="task start at demonstration 0"):
        tdmp.Problem(tdmp.DMP(n_basis=5), task, make_demos())
    task2 = tdmp.Task(start=np.zeros(2), query_bounds=[(0, 1), (0, 1)])
    with pytest.raises(tdmp.TdmpError, match="1-D queries but task query_bounds has 2"):
        tdmp.Problem(tdmp.DMP(n_basis=5), task2, make_demos())
    arm = tdmp.Task(start=np.zeros(3), query_bounds=[(0, 1)],
                    task_space=tdmp.PlanarArm((1.0, 1.0)))
    with pytest.raises(tdmp.TdmpError, match="arm has 2 joints"):
        tdmp.Problem(tdmp.DMP(n_basis=5), arm, make_demos(d=3))


def test_load_problem_errors(tmp_path):
    with pytest.raises(tdmp.TdmpError, match="no such problem file"):
        tdmp.load_problem(tmp_path / "nope.py")
    raising = tmp_path / "raising.py"
    raising.write_text("raise RuntimeError('broken\\nsecond line')\n")
    with pytest.raises(tdmp.TdmpError, match="raised RuntimeError: broken$"):
        tdmp.load_problem(raising)
    empty = tmp_path / "empty.py"
    empty.write_text("x = 1\n")
    with pytest.raises(tdmp.TdmpError, match="defines no module-level `problem`"):
        tdmp.load_problem(empty)
    wrong = tmp_path / "wrong.py"
    wrong.write_text("problem = 3\n")
    with pytest.raises(tdmp.TdmpError, match="is a int"):
        tdmp.load_problem(wrong)
    syntax = tmp_path / "syntax.py"
    syntax.write_text("problem = (\n")
    with pytest.raises(tdmp.TdmpError, match="SyntaxError"):
        tdmp.load_problem(syntax)


def test_unknown_scenario():
    with pytest.raises(tdmp.TdmpError, match="unknown scenario 'nope'; known: singular"):
        scenario_path("nope")


def test_user_problem_file_with_relative_data(tmp_path):
    make_demos().save(tmp_path / "demos.npz")
    (tmp_path / "mine.py").write_text(
        "from pathlib import Path\nimport numpy as np\nimport tdmp\n"
        "demos = tdmp.Demonstrations.load(Path(__file__).with_name('demos.npz'))\n"
        "problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=5), task=tdmp.Task(start=lambda q: "
        "np.zeros(2), goal=lambda q: np.ones(2), query_bounds=[(0.0, 9.0)]), demos=demos)\n")
    problem = tdmp.load_problem(tmp_path / "mine.py")
    assert problem.demos.n_demos == 3 and problem.goals(problem.demos.queries).shape == (3, 2)


@pytest.mark.parametrize("name", [pytest.param(name, marks=needs_robots)
                                  if "tdmp[robots]" in SCENARIOS[name] else name
                                  for name in SCENARIOS])
def test_shipped_scenarios_load_imitate_and_are_clear(name):
    problem = tdmp.load_problem(scenario_path(name))
    if problem.is_pose:   # the orientations imitated to 0.05 degrees; the positions below
        dmp, quaternions = problem.orientation_dmp, problem.demos.trajectories[..., 3:]
        rolled = dmp.rollout(problem.orientation_weights(), quaternions[:, 0],
                             quaternions[:, -1], problem.times)
        assert orientation_angle(rolled, quaternions, degrees=True).max() < 0.05
        positions = problem.demos.trajectories[..., :3]
        assert np.array_equal(problem.task.min_clearance(problem.demos.queries,
                                                         problem.demos.trajectories),
                              problem.task.min_clearance(problem.demos.queries, positions))
        problem = problem.position_problem
    demos, task = problem.demos, problem.task
    weights = problem.demo_weights()
    reproduced = problem.dmp.rollout(weights, demos.trajectories[:, 0],
                                     demos.trajectories[:, -1], demos.times)
    paths = task.to_task_space(demos.trajectories)
    length = np.linalg.norm(np.diff(paths, axis=1), axis=2).sum(axis=1)
    error = np.abs(task.to_task_space(reproduced) - paths).max(axis=(1, 2))
    assert np.all(error < 0.01 * length)
    clearance = task.min_clearance(demos.queries, demos.trajectories)
    if name == "ellipse_outlier":
        assert np.sum(clearance < 0) == 1  # exactly the planted outlier collides
    elif name == "crossing_demos":
        assert np.sum(clearance < 0) == 7  # straight lines through the circle, by design
    else:
        assert np.all(clearance >= task.clearance)


def test_missing_demonstrations_say_how_to_make_them(tmp_path):
    """Issue 31: a problem file whose npz is missing says to run the file where it writes
    its demonstrations when run as a script (the shipped convention), and what to do
    otherwise."""
    copy = tmp_path / "my_pillar.py"
    copy.write_text(scenario_path("pillar_3d").read_text())
    with pytest.raises(tdmp.TdmpError) as caught:
        tdmp.load_problem(copy)
    message = str(caught.value)
    assert message.endswith(f"my_pillar.npz: no such file; run `python {copy}` first, which "
                            f"writes its demonstrations")
    plain = tmp_path / "plain.py"
    plain.write_text(f"import numpy as np\ndata = np.load({str(tmp_path / 'none.npz')!r})\n")
    with pytest.raises(tdmp.TdmpError, match=r"FileNotFoundError.*none\.npz.*; record or plan "
                                             r"the demonstrations first"):
        tdmp.load_problem(plain)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.integers(0, 2**31 - 1),
       st.sampled_from(["circle", "sphere", "box", "ellipse"]), st.booleans())
def test_an_affine_obstacle_is_the_shape_at_its_maps_values_or_a_one_line_error(
        k, seed, kind, with_radius):
    """Any affine center (and radius) map of any query size: at a query the obstacle is the
    shape moved there; a radius for a shape that has none, a map of the wrong size or a
    Task whose query does not match are refused with one line naming the field."""
    rng = np.random.default_rng(seed)
    shape = {"circle": tdmp.Circle(center=(0.0, 1.0), radius=1.0),
             "sphere": tdmp.Sphere(center=(0.0, 1.0, 2.0), radius=1.0),
             "box": tdmp.Box(center=(0.0, 1.0), half_extents=(1.0, 0.5), angle=0.3),
             "ellipse": tdmp.Ellipse(center=(0.0, 1.0), radii=(1.0, 0.5))}[kind]
    center = tdmp.AffineMap(rng.normal(size=(shape.dim, k)), rng.normal(size=shape.dim))
    radius = tdmp.AffineMap(0.1 * rng.normal(size=(1, k)), [5.0]) if with_radius else None
    if with_radius and kind in ("box", "ellipse"):
        with pytest.raises(tdmp.TdmpError, match="AffineObstacle radius") as info:
            tdmp.AffineObstacle(shape, center=center, radius=radius)
        assert "\n" not in str(info.value)
        return
    moving = tdmp.AffineObstacle(shape, center=center, radius=radius)
    q = rng.uniform(-1, 1, size=k)
    moved = moving(q)
    assert type(moved) is type(shape)
    assert np.allclose(moved.center, center.matrix @ q + center.offset)
    if with_radius:
        assert np.isclose(moved.radius, radius.matrix[0] @ q + 5.0)
    wrong = tdmp.AffineMap(np.ones((shape.dim + 1, k)), np.zeros(shape.dim + 1))
    with pytest.raises(tdmp.TdmpError, match="AffineObstacle center: the map gives"):
        tdmp.AffineObstacle(shape, center=wrong)
    start = np.zeros(shape.dim)
    with pytest.raises(tdmp.TdmpError, match=r"Task obstacles\[0\]"):
        tdmp.Task(start=start, goal=start + 1, obstacles=[moving],
                  query_bounds=[(0.0, 1.0)] * (k + 1))
    task = tdmp.Task(start=start, goal=start + 1, obstacles=[moving, shape],
                     query_bounds=[(-1.0, 1.0)] * k)
    found = task.obstacles_for(q)
    assert found[1] == shape and np.allclose(found[0].center, moved.center)


def test_a_plain_functions_points_are_each_querys_own_and_bad_values_say_where():
    """Task.points_for on a plain function: the rows goal_for gives one query at a time, the
    function called once per query; a value that goal_for refuses (text, a wrong shape, NaN
    at one query) is refused with that query's message."""
    calls = []

    def goal(q):
        calls.append(float(q[0]))
        return np.array([q[0], 2.0 * q[1]])

    task = tdmp.Task(start=np.zeros(2), goal=goal, query_bounds=[(0.0, 1.0), (0.0, 1.0)])
    queries = np.random.default_rng(0).uniform(size=(7, 2))
    points = task.points_for(task.goal, queries, "goal")
    assert len(calls) == 7
    np.testing.assert_array_equal(points, np.stack([task.goal_for(q) for q in queries]))
    for bad, match in ((lambda q: ["1.0", "2.0"], "expected numbers, got text"),
                       (lambda q: np.ones(3) if q[0] > 0.5 else np.ones(2),
                        r"Task goal at query \(0\.7\d*, [\d.]+\): has shape \(3,\)"),
                       (lambda q: np.array([q[0], np.nan]), r"Task goal at query \(0\.1")):
        task = tdmp.Task(start=np.zeros(2), goal=bad, query_bounds=[(0.0, 1.0), (0.0, 1.0)])
        task._dim = 2       # as tdmp.Problem sets it from the demonstrations
        with pytest.raises(tdmp.TdmpError, match=match):
            task.points_for(task.goal, np.array([[0.1, 0.2], [0.7, 0.3]]), "goal")


def test_an_obstacle_function_is_called_once_per_query_and_its_answers_kept_apart():
    """A fit asks for the same queries' obstacles many times: the function runs once per
    query; each caller gets its own list; a function put in its place is asked anew; a
    result it refuses is refused every time."""
    calls = []

    def obstacles(q):
        calls.append(float(q[0]))
        return [tdmp.Circle((q[0], 1.0), 0.2)]

    task = tdmp.Task(start=np.zeros(2), goal=np.ones(2), obstacles=obstacles,
                     query_bounds=[(0.0, 1.0)])
    first = task.obstacles_for([0.25])
    first.append(tdmp.Circle((5.0, 5.0), 1.0))
    assert task.obstacles_for([0.25]) == [tdmp.Circle((0.25, 1.0), 0.2)]
    assert task.obstacles_for(np.array([0.5])) == [tdmp.Circle((0.5, 1.0), 0.2)]
    paths = np.zeros((3, 4, 2))
    task.clearance_profile(np.array([[0.25], [0.5], [0.25]]), paths)
    assert calls == [0.25, 0.5]
    # many queries at once: the same lists, their own, new queries asked once
    grid = np.array([[0.25], [0.75], [0.5], [0.75]])
    each = task.obstacles_for_each(grid)
    assert each == [task.obstacles_for(q) for q in grid] and each[1] is not each[3]
    assert task.obstacles_for_each([[0.75], [1.0]]) == [task.obstacles_for([0.75]),
                                                        task.obstacles_for([1.0])]
    assert calls == [0.25, 0.5, 0.75, 1.0]
    with pytest.raises(tdmp.TdmpError, match="query"):
        task.obstacles_for_each([[np.nan]])
    task.obstacles = lambda q: [tdmp.Circle((q[0], 2.0), 0.1)]
    assert task.obstacles_for([0.25]) == [tdmp.Circle((0.25, 2.0), 0.1)]
    task.obstacles = lambda q: ["not an obstacle"]
    for _ in range(2):
        with pytest.raises(tdmp.TdmpError, match=r"Task obstacles at query \(0.25\)"):
            task.obstacles_for([0.25])
