"""Pose tasks: a 3-D position and an orientation per sample, every method, files, refinement,
planning, and an arm's pose goal through inverse kinematics."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import needs_robots
from scipy.spatial.transform import Rotation, Slerp

import tdmp
from tdmp.pose import (
    from_rotation_vector,
    orientation_angle,
    quaternion_product,
    rotation_vector,
)
from tdmp.problem.planner import min_jerk_profile, slerp_path

TIMES = np.linspace(0.0, 1.0, 60)
QUERIES = np.linspace(-0.5, 0.5, 7)[:, None]
SPHERE = tdmp.Sphere(center=(0.5, 0.0, 0.0), radius=0.12)


def _goal(q):
    return np.array([1.0, 0.4 * q[0], 0.1])


def _goal_orientation(q):
    return from_rotation_vector(np.array([0.5, 0.0, 0.9 * q[0]]))


def _recorded(q, times=TIMES):
    """A demonstrator's orientation: a lagging turn to the goal with a sway on the way."""
    u = (times - times[0]) / (times[-1] - times[0])
    s = min_jerk_profile(u ** 1.5)
    sway = 0.2 * np.sin(np.pi * u) ** 2
    turn = from_rotation_vector(np.outer(s, rotation_vector(_goal_orientation(q))))
    return quaternion_product(from_rotation_vector(np.outer(sway, [0.0, 1.0, 0.0])), turn)


def _task(**changes):
    settings = dict(start=np.zeros(3), goal=_goal, start_orientation=[1.0, 0.0, 0.0, 0.0],
                    goal_orientation=_goal_orientation, obstacles=[SPHERE],
                    query_bounds=[(-0.5, 0.5)], clearance=0.02)
    return tdmp.Task(**(settings | changes))


def _demos():
    """Positions over the sphere (a lifted minimum-jerk line), orientations recorded."""
    s = min_jerk_profile(TIMES)[:, None]
    lift = np.sin(np.pi * s) * np.array([0.0, 0.0, 0.25])
    poses = [np.hstack([s * _goal(q) + lift, _recorded(q)]) for q in QUERIES]
    return tdmp.Demonstrations(QUERIES, np.stack(poses), TIMES)


@pytest.fixture(scope="module")
def problem():
    return tdmp.Problem(tdmp.DMP(n_basis=10), _task(), _demos())


# ---------------------------------------------------------------- the task and the problem
def test_a_pose_task_needs_both_orientations_and_no_arm(problem):
    with pytest.raises(tdmp.TdmpError, match="needs both start_orientation and goal"):
        _task(goal_orientation=None)
    with pytest.raises(tdmp.TdmpError, match="start_orientation: a pose task needs both"):
        _task(start_orientation=None)
    arm = tdmp.PlanarArm(link_lengths=(1.0, 1.0))
    with pytest.raises(tdmp.TdmpError, match="InverseKinematicsGoal"):
        tdmp.Task(start=[0.1, 0.2], goal=[0.3, 0.4], query_bounds=[(0, 1)], task_space=arm,
                  start_orientation=[1, 0, 0, 0], goal_orientation=[1, 0, 0, 0])
    with pytest.raises(tdmp.TdmpError, match="norm"):
        _task(start_orientation=[0.0, 0.0, 0.0, 0.0])
    with pytest.raises(tdmp.TdmpError, match="3-D position"):
        _task(start=np.zeros(2), obstacles=[])


def test_a_pose_problem_checks_its_demonstrations():
    demos = _demos()
    with pytest.raises(tdmp.TdmpError, match=r"poses \(M, T, 7\).*3 values per sample"):
        tdmp.Problem(tdmp.DMP(n_basis=10), _task(),
                     tdmp.Demonstrations(QUERIES, demos.trajectories[..., :3], TIMES))
    broken = demos.trajectories.copy()
    broken[2, 5, 3:] = 0.0
    with pytest.raises(tdmp.TdmpError, match=r"quaternion part.*index \(2, 5\)"):
        tdmp.Problem(tdmp.DMP(n_basis=10), _task(), tdmp.Demonstrations(QUERIES, broken, TIMES))
    bad = _task(goal_orientation=lambda q: [0.0, 0.0, 0.0, 0.0])
    with pytest.raises(tdmp.TdmpError, match="goal_orientation at query"):
        tdmp.Problem(tdmp.DMP(n_basis=10), bad, demos)


def test_the_position_problem_is_the_point_task(problem):
    positions = problem.position_problem
    assert not positions.is_pose and positions.demos.dim == 3
    assert np.array_equal(positions.demos.trajectories, problem.demos.trajectories[..., :3])
    weights = problem.demo_weights()
    assert weights.shape == (7, 6, 10)
    assert np.array_equal(weights[:, :3], positions.demo_weights())
    assert np.array_equal(weights[:, 3:], tdmp.QuaternionDMP(n_basis=10).imitate(
        TIMES, problem.demos.trajectories[..., 3:]))


# ---------------------------------------------------------------- every method
@pytest.mark.parametrize("method", ["kr", "lwr", "task", "switching"])
def test_every_method_generates_poses_that_arrive(problem, method):
    model = tdmp.make_estimator(method).fit(problem)
    queries = np.linspace(-0.5, 0.5, 11)[:, None]
    generated = model.generate(queries)
    assert generated.trajectories.shape == (11, TIMES.size, 7)
    assert generated.weights.shape == (11, 6, 10)
    assert generated.task_trajectories.shape == (11, TIMES.size, 3)
    quaternions = generated.trajectories[..., 3:]
    assert np.abs(np.linalg.norm(quaternions, axis=-1) - 1.0).max() < 1e-12
    goals = np.stack([_goal_orientation(q) for q in queries])
    assert orientation_angle(quaternions[:, -1], goals, degrees=True).max() < 0.5
    assert orientation_angle(quaternions[:, 0], [1.0, 0.0, 0.0, 0.0]).max() < 1e-12
    # the positions are the method's on the point task: the orientation leaves them alone
    alone = tdmp.make_estimator(method).fit(problem.position_problem).generate(queries)
    assert np.array_equal(generated.trajectories[..., :3], alone.trajectories)
    assert np.array_equal(generated.min_clearance, alone.min_clearance)
    if method in ("task", "switching"):
        assert generated.min_clearance.min() >= problem.task.clearance - 1e-6
    # predict: position rows, then orientation rows
    prediction = model.predict(queries)
    assert prediction.weights.shape == (11, 6, 10)


def test_kernel_regression_of_the_orientation_weights_is_the_tricube_mean(problem):
    model = tdmp.KernelRegression().fit(problem)
    queries = np.array([[-0.37], [0.08], [0.41]])
    bandwidth = model.bandwidth_
    distance = np.abs(queries - QUERIES.T) / bandwidth
    kernel = np.where(distance < 1.0, (1.0 - distance**3) ** 3, 0.0)
    kernel /= kernel.sum(axis=1, keepdims=True)
    expected = np.einsum("nm,mdk->ndk", kernel, problem.orientation_weights())
    assert np.allclose(model.regression_weights(queries).weights[:, 3:], expected, atol=1e-12)


def test_a_pose_model_file_round_trips(problem, tmp_path):
    model = tdmp.RBFRegression().fit(problem)
    path = model.save(tmp_path / "pose.npz")
    loaded = tdmp.load_model(path)
    queries = np.array([[-0.2], [0.35]])
    assert np.array_equal(loaded.generate(queries, problem).trajectories,
                          model.generate(queries).trajectories)
    point_problem = problem.position_problem
    with pytest.raises(tdmp.TdmpError, match="fitted on a pose task"):
        loaded.generate(queries, point_problem)
    point_model = tdmp.RBFRegression().fit(point_problem)
    with pytest.raises(tdmp.TdmpError, match="fitted on a task without orientation"):
        point_model.generate(queries, problem)


def test_refinement_of_a_pose_problem_refines_positions_and_keeps_orientations():
    demos = _demos()
    poses = demos.trajectories.copy()
    s = min_jerk_profile(TIMES)[:, None]
    poses[3, :, :3] = s * _goal(QUERIES[3])            # straight through the sphere
    problem = tdmp.Problem(tdmp.DMP(n_basis=10), _task(),
                           tdmp.Demonstrations(QUERIES, poses, TIMES))
    assert problem.task.min_clearance(QUERIES[3:4], poses[3:4, :, :3])[0] < 0
    refined = tdmp.refine_demonstrations(problem, tdmp.QPRefinement())
    assert refined.feasible.all()
    assert refined.weights.shape == (7, 6, 10)
    assert refined.demos.trajectories.shape == poses.shape
    # every refined position keeps the clearance, by the sphere's own distance
    distance = np.linalg.norm(refined.demos.trajectories[..., :3] - SPHERE.center, axis=-1)
    assert (distance - SPHERE.radius).min() >= 0.02 - 1e-6
    # the orientations are the demonstrations' (to the imitation's error)
    angle = orientation_angle(refined.demos.trajectories[..., 3:], poses[..., 3:],
                              degrees=True)
    assert angle.max() < 0.05
    # and the refined file is a pose problem's demonstrations again
    tdmp.Problem(tdmp.DMP(n_basis=10), _task(), refined.demos)


# ---------------------------------------------------------------- planning
def test_slerp_path_is_scipy_slerp_at_minimum_jerk_times():
    start = from_rotation_vector([0.3, -0.2, 0.1])
    goal = from_rotation_vector([-0.4, 1.1, 0.5])
    path = slerp_path(start, goal, TIMES)
    xyzw = np.roll(np.stack([start, goal]), -1, axis=1)
    slerp = Slerp([0.0, 1.0], Rotation.from_quat(xyzw))
    expected = np.roll(slerp(min_jerk_profile(TIMES)).as_quat(), 1, axis=1)
    assert orientation_angle(path, expected).max() < 1e-12
    assert np.abs(np.linalg.norm(path, axis=1) - 1.0).max() < 1e-15


def test_plan_demonstrations_of_a_pose_task_gives_poses_its_problem_accepts():
    task = _task()
    queries = QUERIES[::3]
    planned = tdmp.plan_demonstrations(task, queries, TIMES, margin=0.01,
                                       waypoints=lambda q: [(0.5, 0.0, 0.25)])
    assert planned.trajectories.shape == (3, TIMES.size, 7)
    problem = tdmp.Problem(tdmp.DMP(n_basis=10), task, planned)
    ends = planned.trajectories[:, -1, 3:]
    goals = problem.goal_orientations(queries)
    assert orientation_angle(ends, goals).max() < 1e-12


# ---------------------------------------------------------------- an arm's pose goal
@needs_robots
def test_inverse_kinematics_reaches_poses_and_its_jacobian_is_the_derivative():
    arm = tdmp.robots.panda()
    rng = np.random.default_rng(3)
    middle = 0.5 * (arm.lower + arm.upper)
    configurations = middle + rng.uniform(-0.3, 0.3, size=(6, arm.n_joints))
    points, orientations = arm.forward(configurations), arm.tip_orientation(configurations)
    # the angular Jacobian against central differences of the tip's orientation
    q, step = configurations[0], 1e-6
    columns = []
    for j in range(arm.n_joints):
        e = np.eye(arm.n_joints)[j] * step
        turn = quaternion_product(arm.tip_orientation(q + e),
                                  arm.tip_orientation(q - e) * [1.0, -1.0, -1.0, -1.0])
        columns.append(rotation_vector(turn) / (2 * step))
    assert np.abs(np.stack(columns, axis=1) - arm.angular_jacobian(q)).max() < 1e-8
    # the tip's orientation against the rotation of the last frame, by scipy
    rotations, _ = arm.frames(configurations)
    expected = np.roll(Rotation.from_matrix(rotations[:, -1]).as_quat(), 1, axis=1)
    assert orientation_angle(orientations, expected).max() < 1e-12
    solved = arm.inverse(points, orientations=orientations)
    assert np.abs(arm.forward(solved) - points).max() < 1e-8
    assert orientation_angle(arm.tip_orientation(solved), orientations).max() < 1e-8
    goal = tdmp.InverseKinematicsGoal(arm, lambda q: points[0],
                                      orientation=lambda q: orientations[0])
    reached = goal(np.array([0.0]))
    assert orientation_angle(arm.tip_orientation(reached), orientations[0]) < 1e-8
    constant = tdmp.InverseKinematicsGoal(arm, points[0], orientation=orientations[0])
    assert np.allclose(constant(np.array([0.3])), reached, atol=1e-9)
    with pytest.raises(tdmp.TdmpError, match="one quaternion per point"):
        arm.inverse(points, orientations=orientations[:2])


@needs_robots
def test_the_panda_grasp_scenario_ends_every_movement_at_its_queried_pose():
    """An arm's pose target (problems/panda_grasp.py): the hand turned by the query about
    the vertical. The demonstrations and every generated movement end with the hand at the
    queried position and orientation, by the arm's own forward kinematics."""
    module = tdmp.scenarios.load_scenario("panda_grasp")
    problem, arm = module["problem"], module["ARM"]

    def pose_errors(queries, configurations):
        targets = np.stack([module["task_goal"](q) for q in queries])
        wanted = np.stack([module["hand_orientation"](q) for q in queries])
        # the wanted orientation turns the home one about the vertical by q1 (scipy)
        turned = Rotation.from_rotvec(np.outer(queries[:, 1], [0.0, 0.0, 1.0])) * \
            Rotation.from_quat(np.roll(arm.tip_orientation(arm.home), -1))
        assert orientation_angle(wanted, np.roll(turned.as_quat(), 1, axis=1)).max() < 1e-12
        return (np.abs(arm.forward(configurations) - targets).max(),
                orientation_angle(arm.tip_orientation(configurations), wanted).max())

    position, angle = pose_errors(problem.demos.queries, problem.demos.trajectories[:, -1])
    assert position < 1e-6 and angle < 1e-6
    queries = np.array([[0.47, -0.7], [0.58, 0.25], [0.69, 0.75]])
    for method in ("lwr", "switching"):
        model = tdmp.make_estimator(method).fit(problem)
        generated = model.generate(queries)
        position, angle = pose_errors(queries, generated.trajectories[:, -1])
        assert position < 1e-6 and angle < 1e-6, (method, position, angle)
    assert generated.min_clearance.min() >= problem.task.clearance - 1e-6


def test_tdmp_pose_is_there_after_import_tdmp_alone():
    import subprocess
    import sys

    code = "import tdmp; print(tdmp.pose.from_rotation_vector([0.0, 0.0, 0.0]))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "1." in result.stdout
