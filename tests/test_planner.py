import numpy as np
import pytest

import tdmp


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
