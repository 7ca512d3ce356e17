"""Reading a task's plain functions of the query (tdmp.problem.tracing) and the interval
arithmetic behind their Lipschitz bounds (tdmp.util.intervals): against the declarations they
replace, brute-force sampling and closed forms."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tdmp
from tdmp.problem.query_maps import AffineObstacleList
from tdmp.problem.tracing import declared_task, traced_map, traced_obstacles
from tdmp.util.intervals import UnsupportedOperation, interval_bounds, split_box

BOUNDS = np.array([(0.5, 3.0), (8.0, 10.0), (-0.6, 0.2), (0.8, 1.2)])


def _task(goal, obstacles):
    return tdmp.Task(start=np.zeros(2), goal=goal, obstacles=obstacles, query_bounds=BOUNDS,
                     clearance=0.1)


def test_the_4d_problem_written_plainly_traces_to_its_declaration():
    """docs/certificate.md's 4-D problem: declared, and as a user writes it."""
    circle = tdmp.AffineObstacle(tdmp.Circle(center=(0.0, 5.0), radius=1.0),
                                 center=tdmp.AffineMap([[0, 0, 1, 0], [0, 0, 0, 0]], [0, 5]),
                                 radius=tdmp.AffineMap([[0, 0, 0, 1]], [0]))
    declared = _task(tdmp.AffineMap([[1, 0, 0, 0], [0, 1, 0, 0]], [0, 0]), [circle])
    plain = _task(lambda q: np.array([q[0], q[1]]),
                  lambda q: [tdmp.Circle(center=(q[2], 5.0), radius=q[3])])
    found = declared_task(plain, 2)
    assert found.reason == "" and found.traced == ("goal: affine", "obstacles: affine")
    assert np.array_equal(found.goal.matrix, declared.goal.matrix)
    assert np.array_equal(found.goal.offset, declared.goal.offset)
    (item,) = found.obstacles.items
    for name in ("center", "radius"):
        assert np.array_equal(getattr(item, name).matrix, getattr(circle, name).matrix)
        assert np.array_equal(getattr(item, name).offset, getattr(circle, name).offset)
    normals = np.random.default_rng(0).normal(size=(5, 2))
    assert np.array_equal(found.obstacles.query_gradient(0, normals),
                          declared.obstacles.query_gradient(0, normals))
    # declared forms pass through untouched, with nothing traced
    again = declared_task(declared, 2)
    assert again.traced == () and again.goal is declared.goal
    assert again.obstacles is declared.obstacles


@pytest.mark.parametrize("goal, matrix, offset", [
    (lambda q: (2 * q[0] + 1, 10.0), [[2, 0, 0, 0], [0, 0, 0, 0]], [1, 10]),
    (lambda q: np.array([[1, 0, 0, 0], [0, 1, 0, 0.5]]) @ q - 1,
     [[1, 0, 0, 0], [0, 1, 0, 0.5]], [-1, -1]),
    (lambda q: np.concatenate([q[1:2] * 3, [q[0] - q[2]]]), [[0, 3, 0, 0], [1, 0, -1, 0]],
     [0, 0]),
    (lambda q: np.asarray(q)[[3, 0]] / 4, [[0, 0, 0, 0.25], [0.25, 0, 0, 0]], [0, 0]),
])
def test_affine_goals_are_read_exactly(goal, matrix, offset):
    found = traced_map(goal, BOUNDS, 2, "goal")
    assert isinstance(found, tdmp.AffineMap)
    assert np.allclose(found.matrix, matrix, atol=1e-15)
    assert np.allclose(found.offset, offset, atol=1e-15)


def _sampled_largest_norm(function, bounds, count=4000, step=1e-6):
    """The largest spectral norm of a function's Jacobian at random queries (central
    differences): a lower bound on the true supremum."""
    rng = np.random.default_rng(1)
    queries = rng.uniform(bounds[:, 0], bounds[:, 1], size=(count, len(bounds)))
    largest = 0.0
    for q in queries:
        columns = []
        for k in range(len(q)):
            dq = np.zeros(len(q))
            dq[k] = step
            columns.append((np.asarray(function(q + dq), float)
                            - np.asarray(function(q - dq), float)) / (2 * step))
        largest = max(largest, np.linalg.norm(np.array(columns).T, 2))
    return largest


@pytest.mark.parametrize("goal", [
    lambda q: np.array([np.sin(3 * q[0]), q[1] ** 2 / 10]),
    lambda q: np.array([np.sqrt(q[0] + q[3]), np.exp(q[2]) * q[1]]),
    lambda q: np.array([q[0] * q[2], np.cos(q[2] + q[3]) - np.tanh(q[0])]),
])
def test_a_goal_that_is_not_affine_gets_a_lipschitz_constant_that_holds(goal):
    found = traced_map(goal, BOUNDS, 2, "goal")
    assert isinstance(found, tdmp.Lipschitz)
    sampled = _sampled_largest_norm(goal, BOUNDS)
    # it holds (above every sampled norm) and is not far above (the split box is tight)
    assert sampled <= found.constant * (1 + 1e-7) and found.constant <= 1.6 * sampled


def test_obstacles_not_affine_get_the_constant_of_their_fastest_point():
    """A circle whose center swings with cos(q2) and whose radius is q3: its distance to a
    fixed point moves by at most |sin q2| + 1 per unit, sin(0.6) + 1 over the box."""
    found = traced_obstacles(lambda q: [tdmp.Circle(center=(np.cos(q[2]), 5.0), radius=q[3]),
                                        tdmp.Box(center=(2.0, 2.0), half_extents=(1, 1))],
                             BOUNDS)
    assert isinstance(found, tdmp.Lipschitz)
    assert math.sin(0.6) + 1 <= found.constant <= 1.05 * (math.sin(0.6) + 1)
    capsule = traced_obstacles(
        lambda q: [tdmp.Capsule(start=(q[2], 4.0), end=(2 * q[2], 6.0), radius=q[3] / 2)],
        BOUNDS)
    assert isinstance(capsule, tdmp.Lipschitz) and np.isclose(capsule.constant, 2.5)


def test_moving_boxes_and_ellipses_trace_to_affine_obstacles_beside_static_ones():
    found = traced_obstacles(
        lambda q: [tdmp.Box(center=(q[2], 5.0), half_extents=(1.0, 0.5), angle=0.3),
                   tdmp.Circle(center=(0.0, -5.0), radius=1.0),
                   tdmp.Ellipse(center=np.array([1.0, 2.0]) * q[0], radii=(1.0, 0.5))],
        BOUNDS)
    assert isinstance(found, AffineObstacleList)
    box, circle, ellipse = found.items
    assert isinstance(box, tdmp.AffineObstacle) and isinstance(circle, tdmp.Circle)
    assert np.array_equal(box.center.matrix, [[0, 0, 1, 0], [0, 0, 0, 0]])
    assert np.array_equal(ellipse.center.matrix, [[1, 0, 0, 0], [2, 0, 0, 0]])
    q = np.array([1.0, 9.0, 0.1, 1.0])
    assert found(q)[0] == tdmp.Box(center=(0.1, 5.0), half_extents=(1.0, 0.5), angle=0.3)


@pytest.mark.parametrize("goal", [
    lambda q: np.array([np.minimum(q[0], 2.0), q[1]]),
    lambda q: np.array([np.clip(q[0], 1.0, 2.0), np.maximum(q[1], 9.0) - q[2]]),
    lambda q: np.array([abs(q[0] - 2.0) + abs(q[3] - 1.0), q[1]]),
])
def test_a_goal_with_kinks_gets_a_lipschitz_constant_that_holds(goal):
    """min, max, np.clip of one value and abs are continuous: bounded through
    (a + b -+ |a - b|) / 2 and sign in [-1, 1], not refused."""
    found = traced_map(goal, BOUNDS, 2, "goal")
    assert isinstance(found, tdmp.Lipschitz)
    # (central differences carry rounding of about 1e-10)
    assert _sampled_largest_norm(goal, BOUNDS) <= found.constant * (1 + 1e-7)
    assert found.constant <= 1.6 * math.sqrt(2)


def test_a_step_in_a_moving_obstacle_gets_no_certificate():
    """A circle whose radius jumps by 0.3 at q1 = 1.099: CasADi's derivative of the step is
    0, so read as affine the certificate would claim a clearance the movement at (2.5, 1.1)
    does not have; it refuses instead, and says why."""
    bounds = [(1.5, 3.0), (0.8, 1.1)]
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 10.0]),
                     obstacles=lambda q: [tdmp.Circle(center=(0.0, 5.0),
                                                      radius=q[1] + 0.3 * (q[1] > 1.099))],
                     query_bounds=bounds, clearance=0.1)
    found = declared_task(task, 2)
    assert found.reason.startswith("the task's obstacles[0] radius is not continuous")


def test_no_obstacles_certify_whatever_the_goal():
    from tdmp.task.certificate import certify_clearance

    problem = tdmp.scenarios.load_scenario("singular_obstacle")["problem"]
    # a goal that branches (cannot be traced) does not matter without obstacles
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0] if q[0] > 0 else 0.0,
                                                                 10.0]),
                     query_bounds=problem.task.query_bounds, clearance=0.1)
    bare = tdmp.Problem(problem.dmp, task, problem.demos, warn=False)
    found = certify_clearance(tdmp.RBFRegression().fit(bare), bare)
    assert found.certified and found.bound == np.inf


def _circle(q):
    return [tdmp.Circle(center=(q[2], 5.0), radius=q[3])]


def _flip(q):
    return [tdmp.Circle(center=(q[2], 5.0), radius=1.0)] * (2 if isinstance(q[0], float) else 1)


@pytest.mark.parametrize("goal, obstacles, reason", [
    (lambda q: np.array([q[0] if q[0] > 1 else 1.0, q[1]]), _circle,
     "the task's goal branches on the query's value"),
    (lambda q: np.clip(q[:2], 0, 5), _circle, "the task's goal branches on the query's value"),
    (lambda q: np.array([float(q[0]), q[1]]), _circle,
     "the task's goal at query (1.75, 9, -0.2, 1): it turns the query into numbers"),
    (lambda q: np.array([math.sin(q[0]), q[1]]), _circle, "it turns the query into numbers"),
    (lambda q: np.asarray(q, dtype=float)[:2], _circle, "it turns the query into numbers"),
    (lambda q: q[:3], _circle, "the task's goal gives 3 values on a symbolic query, the "
                               "movement is 2-D"),
    (lambda q: q[:2] if isinstance(q[0], float) else q[:2] * 2, _circle,
     "computes something else than on numbers"),
    (lambda q: np.array([q[0] ** q[1], 0.0]), _circle,
     "not affine in the query and uses the operation pow"),
    (lambda q: ca.MX(1.0), _circle, "MX expression"),
    (lambda q: q[:2], lambda q: [tdmp.Box(center=(q[2], 5.0), half_extents=(1, 1),
                                          angle=q[3])],
     r"the task's obstacles[0] (Box): its angle depends on the query"),
    (lambda q: q[:2], lambda q: [tdmp.Circle(center=(float(q[2]), 5.0), radius=1.0)],
     "the task's obstacles turn the query into numbers"),
    (lambda q: q[:2], _flip, "another list of obstacles than on a symbolic query"),
    (lambda q: q[:2], lambda q: tdmp.Circle(center=(q[2], 5.0), radius=1.0),
     "the task's obstacles on a symbolic query are Circle, not a list of obstacles"),
    # steps: CasADi's derivative of floor, %, a comparison or np.where is 0 (or 1), which
    # would read them as affine
    (lambda q: np.array([np.floor(q[0]), q[1]]), _circle,
     "the task's goal is not continuous in the query (it uses the operation floor"),
    (lambda q: np.array([q[0] % 1.0, q[1]]), _circle, "not continuous in the query"),
    (lambda q: np.array([q[0] // 0.5, q[1]]), _circle, "not continuous in the query"),
    (lambda q: np.array([np.where(q[0] > 1.7, 2.0, 1.0), q[1]]), _circle,
     "not continuous in the query (it uses the operation lt"),
    (lambda q: np.array([(q[0] > 1.7) * 3.0, q[1]]), _circle, "not continuous in the query"),
    (lambda q: np.array([np.sign(q[0] - 1.0), q[1]]), _circle, "not continuous"),
    (lambda q: np.array([np.round(q[0]), q[1]]), _circle, "not continuous"),
    (lambda q: q[:2], lambda q: [tdmp.Circle(center=(0.0, 5.0),
                                             radius=np.where(q[3] > 1.0, 1.0, 0.5))],
     "the task's obstacles[0] radius is not continuous in the query"),
    (lambda q: q[:2], lambda q: [tdmp.Circle(center=(np.floor(4 * q[2]), 5.0), radius=1.0)],
     "the task's obstacles[0] center is not continuous in the query"),
    # the function's own nan or infinity is said as such
    (lambda q: np.array([np.sqrt(q[0] - 1.0), q[1]]), _circle,
     "the task's goal at query (0.5, 8, -0.6, 0.8): it gives nan or infinity there"),
    (lambda q: np.array([1.0 / (q[0] - 1.0), q[1]]), _circle,
     "its derivative has no finite bound over the query box"),
    (lambda q: None, _circle, "the task's goal is a NoneType on a symbolic query"),
])
def test_a_function_that_cannot_be_traced_gets_its_reason(goal, obstacles, reason):
    found = declared_task(_task(goal, obstacles), 2)
    assert reason in found.reason
    assert found.reason.endswith("(declare it: tdmp.AffineMap, tdmp.Lipschitz or "
                                 "tdmp.AffineObstacle)")
    assert "\n" not in found.reason


def test_recording_leaves_shapes_checked_outside_the_tracer():
    with pytest.raises(tdmp.TdmpError, match="Circle radius"):
        tdmp.Circle(center=(0.0, 0.0), radius=-1.0)
    declared_task(_task(lambda q: q[:2], _circle), 2)
    with pytest.raises(tdmp.TdmpError, match="Circle radius"):
        tdmp.Circle(center=(0.0, 0.0), radius=-1.0)


# the expressions of the interval test: each with a numpy twin
EXPRESSIONS = [
    (lambda x: x[0] * x[1] - x[0] ** 2, lambda x: x[0] * x[1] - x[0] ** 2),
    (lambda x: ca.sin(x[0]) * ca.cos(3 * x[1]), lambda x: np.sin(x[0]) * np.cos(3 * x[1])),
    (lambda x: ca.exp(-x[0] ** 2) / (2 + x[1] ** 2), lambda x: np.exp(-x[0] ** 2)
     / (2 + x[1] ** 2)),
    (lambda x: ca.sqrt(x[0] ** 2 + x[1] ** 2 + 1) + ca.fabs(x[0] - x[1]),
     lambda x: np.sqrt(x[0] ** 2 + x[1] ** 2 + 1) + np.abs(x[0] - x[1])),
    (lambda x: ca.fmax(x[0], x[1]) - ca.fmin(x[0], 2 * x[1]) + ca.tanh(x[0]) * x[1] ** 3,
     lambda x: np.maximum(x[0], x[1]) - np.minimum(x[0], 2 * x[1])
     + np.tanh(x[0]) * x[1] ** 3),
    (lambda x: ca.atan(x[0]) + ca.log(1 + x[1] ** 2) + 1 / (3 + x[0]),
     lambda x: np.arctan(x[0]) + np.log(1 + x[1] ** 2) + 1 / (3 + x[0])),
]


@settings(max_examples=60, deadline=None)
@given(index=st.integers(0, len(EXPRESSIONS) - 1),
       center=st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
       width=st.tuples(st.floats(0, 3), st.floats(0, 3)))
def test_interval_bounds_enclose_the_function_on_its_box(index, center, width):
    symbolic, numeric = EXPRESSIONS[index]
    x = ca.SX.sym("x", 2)
    function = ca.Function("f", [x], [symbolic(x)])
    low = np.array(center) - np.array(width) / 2
    high = np.array(center) + np.array(width) / 2
    lower, upper = interval_bounds(function, low, high)
    grid = np.array(np.meshgrid(np.linspace(low[0], high[0], 25),
                                np.linspace(low[1], high[1], 25))).reshape(2, -1)
    values = numeric(grid)
    assert np.all(values >= lower[0]) and np.all(values <= upper[0])


def test_interval_bounds_of_sine_are_exact_at_its_peaks_and_a_split_box_covers_it():
    x = ca.SX.sym("x", 1)
    function = ca.Function("f", [x], [ca.sin(x)])
    lower, upper = interval_bounds(function, [[0.0], [1.0], [2.0], [2.0]],
                                   [[np.pi], [1.2], [7.0], [8.0]])
    assert np.allclose(lower[:, 0], [0.0, np.sin(1.0), -1.0, -1.0], atol=1e-12)
    assert np.allclose(upper[:, 0], [1.0, np.sin(1.2), np.sin(2.0), 1.0], atol=1e-12)
    low, high = split_box([(0.0, 1.0), (-1.0, 1.0)], 3)
    assert low.shape == (9, 2) and np.isclose(np.prod(high - low, axis=1).sum(), 2.0)
    with pytest.raises(UnsupportedOperation, match="atan2"):
        interval_bounds(ca.Function("g", [x], [ca.atan2(x, 1)]), [0.0], [1.0])
