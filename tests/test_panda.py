"""The Panda end to end, as a user builds it: a problem of our own (not a shipped scenario),
demonstrations planned by tdmp, the task-oriented fit, generation on a grid of targets, and
the check by Pinocchio and coal from the generated joint trajectories alone."""

import numpy as np
import pytest
from helpers import needs_robots

import tdmp

pytestmark = needs_robots


def own_panda_problem():
    """Targets above a low box, the arm starting turned to the right, a sphere where the
    straight joint-space movements would sweep the arm through it (not panda_table's
    numbers: another box, sphere, target height, grid and sampling)."""
    from tdmp.robots.panda import panda

    arm = panda()
    block = tdmp.Box(center=(0.6, 0.0, 0.075), half_extents=(0.2, 0.35, 0.075))
    ball = tdmp.Sphere(center=(0.32, -0.38, 0.58), radius=0.07)
    start = arm.home + np.array([-np.pi / 2, 0, 0, 0, 0, 0, 0])

    def target(q):
        return np.array([q[0], q[1], 0.3])

    task = tdmp.Task(start=start, goal=tdmp.InverseKinematicsGoal(arm, target),
                     obstacles=[block, ball], query_bounds=[(0.5, 0.65), (-0.15, 0.15)],
                     clearance=0.03, task_space=arm)
    queries = np.array([[x, y] for x in (0.5, 0.65) for y in (-0.15, 0.15)])
    times = np.linspace(0.0, 2.0, 40)
    demos = tdmp.plan_demonstrations(task, queries, times, margin=0.01)
    return tdmp.Problem(tdmp.DMP(n_basis=10), task, demos)


@pytest.fixture(scope="module")
def problem():
    return own_panda_problem()


def mesh_clearance(task, trajectories):
    """Independent of tdmp's kinematics and sphere model: Pinocchio reads the URDF, coal the
    meshes; obstacles added as coal shapes."""
    import coal
    import pinocchio as pin

    from tdmp.robots.panda import panda_urdf, robot_data_dir

    model, collision, _ = pin.buildModelsFromUrdf(str(panda_urdf()), str(robot_data_dir()))
    robot = len(collision.geometryObjects)
    for i, obstacle in enumerate(task.obstacles):
        shape = (coal.Sphere(obstacle.radius) if isinstance(obstacle, tdmp.Sphere)
                 else coal.Box(*(2 * np.array(obstacle.half_extents))))
        index = collision.addGeometryObject(pin.GeometryObject(
            f"o{i}", 0, 0, pin.SE3(np.eye(3), np.array(obstacle.center)), shape))
        for r in range(robot):
            collision.addCollisionPair(pin.CollisionPair(r, index))
    data, cdata = model.createData(), collision.createData()
    q = pin.neutral(model)
    worst = np.inf
    for configuration in trajectories.reshape(-1, 7):
        q[:7] = configuration      # panda_joint1..7 come first in Pinocchio's q
        pin.computeDistances(model, data, collision, cdata, q)
        worst = min(worst, min(r.min_distance for r in cdata.distanceResults))
    within = bool(np.all(trajectories >= model.lowerPositionLimit[:7])
                  and np.all(trajectories <= model.upperPositionLimit[:7]))
    return worst, within


def test_demonstrations_are_clear_by_the_meshes(problem):
    worst, within = mesh_clearance(problem.task, problem.demos.trajectories)
    assert worst >= problem.task.clearance and within


def test_task_fit_and_generate_keep_clear_by_exact_mesh_distance(problem, tmp_path):
    lwr = tdmp.RBFRegression().fit(problem)
    grid = np.array([[x, y] for x in np.linspace(0.5, 0.65, 6)
                     for y in np.linspace(-0.15, 0.15, 6)])
    # LWR alone sweeps the arm through an obstacle or the clearance somewhere on the grid:
    # the test is not about a problem that needs no task-oriented fit.
    assert lwr.generate(grid).min_clearance.min() < problem.task.clearance

    model = tdmp.TaskOrientedRegression(verify_resolution=9).fit(problem)
    assert model.verified_
    generated = model.generate(grid)
    assert generated.trajectories.shape == (36, 40, 7)
    assert generated.task_trajectories.shape == (36, 40, 3)
    # the DMP ends at the inverse kinematics of each target (to a few millimetres at T)
    np.testing.assert_allclose(generated.task_trajectories[:, -1],
                               np.c_[grid, np.full(36, 0.3)], atol=5e-3)
    worst, within = mesh_clearance(problem.task, generated.trajectories)
    assert within and worst >= problem.task.clearance
    # the sphere model is conservative: its clearance is below the meshes'
    assert generated.min_clearance.min() <= worst
    path = generated.save(tmp_path / "generated.npz")
    saved = np.load(path)
    assert np.all(saved["limit_margin"] >= 0)


def test_qp_refinement_keeps_the_arm_clear_and_in_its_limits(problem):
    refined = tdmp.refine_demonstrations(problem, tdmp.QPRefinement())
    worst, within = mesh_clearance(problem.task, refined.demos.trajectories)
    assert within and worst >= problem.task.clearance
    assert np.all(refined.cost <= refined.initial_cost + 1e-9)


def test_planning_to_a_task_goal_when_the_goal_is_regressed():
    """goal=None: the planner ends anywhere the tip is at task_goal(q), clear and within the
    limits (the initial guess comes from inverse kinematics, from home or else the start)."""
    from tdmp.robots.panda import panda

    arm = panda()
    ball = tdmp.Sphere(center=(0.32, 0.22, 0.42), radius=0.07)
    start = arm.home + np.array([np.pi / 2, 0, 0, 0, 0, 0, 0])
    task = tdmp.Task(start=start, goal=None, obstacles=[ball],
                     query_bounds=[(-0.3, -0.05), (0.3, 0.45)], clearance=0.02, task_space=arm,
                     cost=tdmp.TaskCost(task_goal=lambda q: np.array([0.5, q[0], q[1]])))
    queries = np.array([[-0.175, 0.375], [-0.3, 0.45]])
    demos = tdmp.plan_demonstrations(task, queries, np.linspace(0.0, 2.0, 30))
    np.testing.assert_allclose(arm.forward(demos.trajectories[:, -1]),
                               np.c_[np.full(2, 0.5), queries], atol=1e-6)
    worst, within = mesh_clearance(task, demos.trajectories)
    assert within and worst >= task.clearance


def test_the_nlps_lifted_configurations_are_its_rollouts(problem):
    """A serial arm's NLP reads its kinematics from lifted configurations tied to the
    rollout by equalities; at any network (the lifted values set to its rollout) its cost
    and its rows are those of the same NLP written on the rollout directly, samples and
    points between them alike."""
    import casadi as ca

    from tdmp.task.nlp import ConstrainedQuery, TaskNLP
    from tdmp.task.nlp_settings import NLPSettings

    class OnTheRollout(TaskNLP):
        lifts_configurations = False

    task = problem.task
    queries = np.array([[0.55, -0.1], [0.6, 0.12], [0.52, 0.0]])
    items = [ConstrainedQuery(query=q, z=(q - [0.5, -0.15]) / [0.15, 0.3],
                              indices=np.array(indices), start=task.start_for(q),
                              goal=task.goal_for(q), target=None,
                              between=np.array(between, dtype=float))
             for q, indices, between in zip(queries, ([5, 12, 20], [], [0, 30]),
                                            ([7.25, 12.5], [], [30.75]))]
    p = problem.dmp.n_basis * 7
    rng = np.random.default_rng(3)
    mean = rng.normal(size=p) * 0.1
    settings = NLPSettings(cost_scales=task.cost.scales([], 0.5), clearance=0.03, beta=0.5)
    lifted = TaskNLP(problem, items, 2, mean, np.eye(p), settings)
    plain = OnTheRollout(problem, items, 2, mean, np.eye(p), settings)
    assert lifted.configurations_shape() == (7, 2 * problem.times.size)
    assert plain.configurations_shape() == (7, 0)
    for _ in range(2):
        centers, log_precisions = rng.uniform(size=(2, 2)), rng.normal(size=(2, 2))
        eta = rng.normal(size=(2, p)) * 0.05
        values = []
        for nlp in (lifted, plain):
            parts = (centers, log_precisions, eta,
                     nlp.initial_lifted(centers, log_precisions, eta))
            configurations = np.asarray(nlp._rollout_configurations(*parts)).ravel()
            x = np.concatenate([np.ravel(v, order="F") for v in parts] + [configurations])
            f, g = ca.Function("fg", [nlp.nlp["x"]], [nlp.nlp["f"], nlp.nlp["g"]])(x)
            g = np.asarray(g).ravel()
            values.append((float(f), g[nlp.n_equalities:], g[:nlp.n_equalities]))
        (f_lifted, rows_lifted, tied), (f_plain, rows_plain, _) = values
        # two obstacles and the joint limits at 3 + 2 samples and 2 + 1 points between
        assert rows_lifted.size == rows_plain.size == 3 * (3 + 2 + 2 + 1)
        assert f_lifted == pytest.approx(f_plain, rel=1e-12)
        np.testing.assert_allclose(rows_lifted, rows_plain, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tied, 0.0, atol=1e-12)
