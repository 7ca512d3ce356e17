import numpy as np
import pytest
from helpers import needs_robots

import tdmp
from tdmp.problem.planner import PLAN_MARGIN


def test_planner_keeps_clearance_and_chosen_side():
    circle = tdmp.Circle(center=(0.0, 5.0), radius=1.5)
    times = np.linspace(0, 1, 120)
    for side in (-1.0, 1.0):
        path = tdmp.plan_path((0.0, 0.0), (0.0, 10.0), times, [circle], clearance=0.2,
                              waypoints=[(side * 3.0, 5.0)])
        assert np.min(circle.signed_distance(path)) >= 0.2 - 1e-6
        assert np.sign(path[60, 0]) == side
        np.testing.assert_allclose(path[[0, -1]], [[0, 0], [0, 10]])
        # starts and ends at rest: the first and last steps are tiny
        steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
        assert steps[0] < 0.02 * steps.max() and steps[-1] < 0.02 * steps.max()


def test_planner_without_obstacles_is_nearly_a_straight_line():
    times = np.linspace(0, 1, 100)
    path = tdmp.plan_path((0.0, 0.0), (3.0, 4.0), times)
    direction = np.array([3.0, 4.0]) / 5.0
    off_line = path - np.outer(path @ direction, direction)
    assert np.abs(off_line).max() < 1e-6


def test_planner_reports_infeasible_problems():
    times = np.linspace(0, 1, 50)
    with pytest.raises(tdmp.TdmpError, match="planner"):
        # the goal lies inside the obstacle
        tdmp.plan_path((0.0, 0.0), (0.0, 5.0), times, [tdmp.Circle((0.0, 5.0), 1.0)])


def test_arm_paths_are_lines_and_circles():
    times = np.linspace(0, 2, 101)
    line = tdmp.line_path([0.0, 1.0], [2.0, 3.0], times)
    np.testing.assert_allclose(line[:, 1] - line[:, 0], 1.0)
    circle = tdmp.circle_path((1.0, 0.0), 0.5, times)
    np.testing.assert_allclose(np.linalg.norm(circle - (1.0, 0.0), axis=1), 0.5)
    np.testing.assert_allclose(circle[0], circle[-1], atol=1e-12)
    s = tdmp.min_jerk_profile(times)
    assert s[0] == 0 and s[-1] == pytest.approx(1.0) and np.all(np.diff(s) > 0)


# ---------------------------------------------------------------- 3-D points


def _box_distance_brute_force(box, points, n=41):
    """Distance of each point to the box's surface sampled on an n x n grid per face,
    positive outside: independent of tdmp's signed distance."""
    center, half = np.array(box.center), np.array(box.half_extents)
    u = np.linspace(-1.0, 1.0, n)
    faces = []
    for axis in range(3):
        a, b = [k for k in range(3) if k != axis]
        grid = np.zeros((n * n, 3))
        grid[:, a] = np.repeat(u, n) * half[a]
        grid[:, b] = np.tile(u, n) * half[b]
        for side in (-1.0, 1.0):
            face = grid.copy()
            face[:, axis] = side * half[axis]
            faces.append(face)
    surface = center + np.concatenate(faces)
    distance = np.linalg.norm(points[:, None] - surface[None], axis=2).min(axis=1)
    inside = np.all(np.abs(points - center) <= half, axis=1)
    return np.where(inside, -distance, distance)


def test_plan_path_in_3d_keeps_clear_of_a_sphere_and_a_box():
    sphere = tdmp.Sphere(center=(0.0, 0.0, 0.5), radius=0.2)
    box = tdmp.Box(center=(-0.3, 0.0, 0.8), half_extents=(0.1, 0.3, 0.05))
    times = np.linspace(0.0, 1.0, 60)
    path = tdmp.plan_path((0.0, 0.0, 0.0), (0.0, 0.1, 1.0), times, [sphere, box],
                          clearance=0.05, waypoints=[(0.4, 0.0, 0.5)])
    assert path.shape == (60, 3)
    np.testing.assert_allclose(path[[0, -1]], [[0, 0, 0], [0, 0.1, 1.0]])
    # independent distances: the plain norm, and the box's sampled surface (to a grid step)
    to_sphere = np.linalg.norm(path - np.array(sphere.center), axis=1) - sphere.radius
    assert to_sphere.min() >= 0.05 - 1e-6
    assert _box_distance_brute_force(box, path).min() >= 0.05 - 1e-6
    # round the sphere (in 3-D every side is one homotopy class: IPOPT may turn the side)
    assert np.hypot(path[30, 0], path[30, 1]) > sphere.radius
    # the straight line would go through the sphere
    assert np.min(np.linalg.norm(tdmp.line_path((0, 0, 0), (0, 0.1, 1.0), times)
                                 - np.array(sphere.center), axis=1)) < sphere.radius


def test_plan_path_refuses_mixed_dimensions():
    times = np.linspace(0.0, 1.0, 20)
    with pytest.raises(tdmp.TdmpError, match=r"plan_path obstacles\[0\]: expected a 3-D"):
        tdmp.plan_path((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), times, [tdmp.Circle((0, 0), 1.0)])
    with pytest.raises(tdmp.TdmpError, match="2-D or 3-D point"):
        tdmp.plan_path((0.0,) * 4, (1.0,) * 4, times)
    with pytest.raises(tdmp.TdmpError, match="goal"):
        tdmp.plan_path((0.0, 0.0, 0.0), (1.0, 1.0), times)


def test_plan_demonstrations_of_3d_points():
    """A task without an arm whose movement is a 3-D position: planned by plan_path."""
    task = tdmp.Task(start=np.zeros(3), goal=lambda q: np.array([q[0], 1.0, 0.5]),
                     query_bounds=[(0.0, 1.0)])
    demos = tdmp.plan_demonstrations(task, [[0.0], [1.0]], np.linspace(0.0, 1.0, 30))
    assert demos.trajectories.shape == (2, 30, 3)
    np.testing.assert_allclose(demos.trajectories[1, -1], [1.0, 1.0, 0.5])
    tdmp.Problem(tdmp.DMP(n_basis=5), task, demos)


def test_plan_demonstrations_of_3d_points_around_a_sphere():
    sphere = tdmp.Sphere(center=(0.5, 0.0, 0.5), radius=0.2)
    try:
        task = tdmp.Task(start=np.zeros(3), goal=lambda q: np.array([1.0, q[0], 1.0]),
                         obstacles=[sphere], query_bounds=[(-0.1, 0.1)], clearance=0.05)
    except tdmp.TdmpError:
        pytest.skip("tasks of 3-D points with obstacles are not in this version yet")
    demos = tdmp.plan_demonstrations(task, [[-0.1], [0.1]], np.linspace(0.0, 1.0, 40),
                                     waypoints=lambda q: [(0.5, 0.4, 0.5)])
    distance = np.linalg.norm(demos.trajectories - np.array(sphere.center), axis=2)
    assert distance.min() - sphere.radius >= 0.05 - 1e-6


# ---------------------------------------------------------------- refusals


def test_a_start_within_the_clearance_is_refused_before_planning():
    circle = tdmp.Circle(center=(0.0, 1.0), radius=0.95)
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 3.0]),
                     obstacles=[circle], query_bounds=[(0.0, 1.0)], clearance=0.1)
    with pytest.raises(tdmp.TdmpError, match=r"^plan_demonstrations: the task's start at "
                       r"query \(0\.5\) is 0\.05 from an obstacle, inside the clearance 0\.1: "
                       r"no movement can begin there \(nothing was planned"):
        tdmp.plan_demonstrations(task, [[0.5]], np.linspace(0.0, 1.0, 20))


# ---------------------------------------------------------------- the Panda


def _table_wall_sphere_task():
    """The report's kind of problem: a table, a wall of height 0.2 m on it to reach over,
    a sphere; targets on the table, the goal regressed (the planner picks the end)."""
    from tdmp.robots.panda import panda

    arm = panda()
    top = 0.15
    table = tdmp.Box(center=(0.6, 0.0, top / 2), half_extents=(0.3, 0.5, top / 2))
    wall = tdmp.Box(center=(0.4, 0.0, top + 0.1), half_extents=(0.02, 0.4, 0.1))
    ball = tdmp.Sphere(center=(0.35, -0.35, 0.55), radius=0.07)
    start = arm.home + np.array([-np.pi / 2, 0, 0, 0, 0, 0, 0])
    return tdmp.Task(start=start, goal=None, obstacles=[table, wall, ball],
                     query_bounds=[(0.5, 0.7), (-0.3, 0.3)], clearance=0.02, task_space=arm,
                     cost=tdmp.TaskCost(task_goal=_TableTarget(top + 0.05)))


class _TableTarget:
    def __init__(self, z):
        self.z = z

    def __call__(self, q):
        return np.array([q[0], q[1], self.z])


@needs_robots
def test_planned_panda_demonstrations_are_accepted_by_their_problem():
    """Regression: these two targets' end configurations came out 1e-8 inside the clearance
    (IPOPT meets an active row only to its tolerance) and the Problem refused them."""
    task = _table_wall_sphere_task()
    queries = np.array([[0.5, -0.2], [0.7, -0.3]])
    demos = tdmp.plan_demonstrations(task, queries, np.linspace(0.0, 2.0, 40))
    tdmp.Problem(tdmp.DMP(n_basis=10), task, demos)       # accepted
    ends = task.clearance_profile(queries, demos.trajectories)[:, -1]
    assert np.all(ends >= task.clearance + 0.9 * PLAN_MARGIN)
    assert np.all(task.constraint_profile(queries, demos.trajectories) >= task.clearance)
    arm = task.task_space
    np.testing.assert_allclose(arm.forward(demos.trajectories[:, -1]),
                               np.c_[queries, np.full(2, 0.2)], atol=1e-6)


@needs_robots
def test_a_panda_start_within_the_clearance_is_refused_before_planning():
    from tdmp.robots.panda import panda

    arm = panda()
    hand = arm.forward(arm.home)
    ball = tdmp.Sphere(center=tuple(hand + np.array([0.0, 0.0, 0.25])), radius=0.05)
    task = tdmp.Task(start=arm.home, goal=None, obstacles=[ball], query_bounds=[(0.4, 0.6)],
                     clearance=0.5, task_space=arm,
                     cost=tdmp.TaskCost(task_goal=lambda q: np.array([q[0], 0.0, 0.3])))
    with pytest.raises(tdmp.TdmpError, match=r"^plan_demonstrations: the task's start at "
                       r"query \(0\.5\) is .* from an obstacle, inside the clearance 0\.5: "
                       r"no movement can begin there \(nothing was planned"):
        tdmp.plan_demonstrations(task, [[0.5]], np.linspace(0.0, 1.0, 20))


@needs_robots
def test_arm_planning_is_deterministic_and_keeps_nothing_between_problems():
    from tdmp.problem.arm_families import panda_family

    def plan(family_problem):
        return tdmp.plan_demonstrations(family_problem.task, family_problem.queries[:2],
                                        family_problem.times).trajectories

    first, second = panda_family(2, random_state=3, grid=(2, 2), n_times=30)
    a = plan(first)
    plan(second)                                # another problem in between
    again = panda_family(1, random_state=3, grid=(2, 2), n_times=30)[0]
    assert np.array_equal(a, plan(again))       # bit for bit
    assert np.array_equal(a, plan(first))


@needs_robots
def test_panda_family_is_seeded_and_its_starts_are_clear():
    from tdmp.problem.arm_families import panda_family

    family = panda_family(3, random_state=7, grid=(4, 3))
    again = panda_family(3, random_state=7, grid=(4, 3))
    for problem, same in zip(family, again):
        assert problem.description == same.description
        assert problem.queries.shape == (12, 2)
        task = problem.task
        start = task.start_for(problem.queries[0])
        assert float(task.task_space.clearance(start, task.obstacles)) >= task.clearance
        assert {"table"} < set(problem.description) and len(task.obstacles) >= 2
    with pytest.raises(tdmp.TdmpError, match="grid"):
        panda_family(1, grid=(1, 5))
    with pytest.raises(tdmp.TdmpError, match="unknown setting"):
        panda_family(1, seed=3)


@needs_robots
def test_arm_planner_falls_back_on_lifted_guesses_and_the_clearance_continuation(
        monkeypatch):
    """Every short solve made to fail, and the first long one: the planner goes on to the
    lifted initial guesses and the continuation (a lowered clearance, then warm-started),
    and what it returns is still accepted."""
    import tdmp.problem.arm_planner as planner

    task = _table_wall_sphere_task()
    q, times = np.array([0.6, 0.1]), np.linspace(0.0, 2.0, 30)
    monkeypatch.setattr(planner, "QUICK_ITERATIONS", 1)
    solves, labels = [], []
    original, guesses = planner._optimise_path, planner._initial_guesses

    def failing_first_long_solve(query, guess, clearance, max_iterations, between=()):
        solves.append(clearance)
        if len(solves) == len(labels) + 1:     # the first solve after the short ones
            raise tdmp.TdmpError("planner: IPOPT failed (made to fail)")
        return original(query, guess, clearance, max_iterations, between)

    def recorded(query, failures):
        for label, guess in guesses(query, failures):
            labels.append(label)
            yield label, guess

    monkeypatch.setattr(planner, "_optimise_path", failing_first_long_solve)
    monkeypatch.setattr(planner, "_initial_guesses", recorded)
    path = planner.plan_arm_path(task, q, times)
    assert any("above the end" in label for label in labels)
    full = task.clearance + PLAN_MARGIN
    assert solves[len(labels) + 1] < full and solves[len(labels) + 2] == full  # continuation
    tdmp.Problem(tdmp.DMP(n_basis=5), task, tdmp.Demonstrations(q[None], path[None], times))


@needs_robots
def test_arm_waypoints_choose_the_side_on_which_the_arm_passes_a_post():
    """The target straight behind panda_post's post, planned through waypoints of the tip
    on the post's left and on its right: the hand passes the post on that side each time,
    and the plan is accepted; waypoints that are not 3-D, or that no clear configuration
    reaches, are refused in one line."""
    scenario = tdmp.scenarios.load_scenario("panda_post")
    task, post_x, arm = scenario["task"], scenario["POST_X"], scenario["ARM"]
    # The scenario's sampling and margin: the clearance holds at the samples, and much
    # coarser samples of a 2 s movement could step past the 12 cm post between two.
    q, times = np.array([0.0]), scenario["TIMES"]
    for side in (-1.0, 1.0):
        demos = tdmp.plan_demonstrations(
            task, [q], times, margin=0.01,
            waypoints=lambda q, s=side: [(x, s * y, z) for x, y, z in scenario["WAYPOINTS"]])
        tips = arm.forward(demos.trajectories[0])
        assert np.sign(tips[np.argmax(tips[:, 0] >= post_x), 1]) == side
        np.testing.assert_allclose(tips[-1], scenario["task_goal"](q), atol=1e-6)
        assert task.min_clearance(demos.queries, demos.trajectories)[0] >= task.clearance
    with pytest.raises(tdmp.TdmpError, match=r"^waypoints\[0\] at query \(0\): expected "
                       r"shape \(3,\)"):
        tdmp.plan_demonstrations(task, [q], times, waypoints=lambda q: [(0.4, 0.2)])
    with pytest.raises(tdmp.TdmpError, match=r"^planner: no configuration with the tip at "
                       r"waypoints\[0\] \(2, 0, 0\.5\) is clear"):
        tdmp.plan_demonstrations(task, [q], times, waypoints=lambda q: [(2.0, 0.0, 0.5)])
