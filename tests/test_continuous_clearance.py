"""Clearance along the whole movement, between samples too (issue 40).

Every reported clearance is checked against independent computations: the straight segments
between samples sampled densely (helpers.dense_clearance: distances at points only), and the
DMP's own continuous path by scipy's ODE solver (helpers.continuous_clearance).
"""

import time
import warnings

import numpy as np
import pytest
from helpers import continuous_clearance, dense_clearance, needs_robots

import tdmp

ROTATION = np.array([0.9, 0.1, 0.3, 0.2]) / np.linalg.norm([0.9, 0.1, 0.3, 0.2])
SHAPES = {
    "circle": tdmp.Circle((0.0, 0.0), 1.0),
    "ellipse": tdmp.Ellipse((0.3, -0.2), (2.0, 0.3), angle=0.7),
    "rectangle": tdmp.Box((0.0, 0.0), (0.05, 3.0), angle=0.3),
    "capsule-2d": tdmp.Capsule((-1.0, 0.0), (1.0, 0.5), 0.2),
    "sphere": tdmp.Sphere((0.0, 0.0, 0.0), 0.5),
    "box-3d": tdmp.Box((0.0, 0.0, 0.0), (0.02, 1.0, 1.0), rotation=ROTATION),
    "capsule-3d": tdmp.Capsule((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.1),
}


def _point_task(obstacle, clearance=0.0):
    dim = obstacle.dim
    return tdmp.Task(start=np.zeros(dim), goal=np.ones(dim), obstacles=[obstacle],
                     query_bounds=[(0.0, 1.0)], clearance=clearance)


@pytest.mark.parametrize("kind", sorted(SHAPES))
def test_reported_clearance_is_the_segments_not_the_samples(kind):
    """Random coarse polylines: Task.min_clearance is at most the densely sampled segments'
    clearance (never more: nothing between samples is missed) and within the sampling's
    error of it, and below the samples' own where a segment dips."""
    obstacle = SHAPES[kind]
    task = _point_task(obstacle)
    paths = np.random.default_rng(0).normal(size=(40, 9, obstacle.dim)) * 1.5
    queries = np.zeros((40, 1))
    reported = task.min_clearance(queries, paths)
    dense = dense_clearance(task, queries, paths, per_segment=4000)
    assert np.all(reported <= dense + 1e-12)
    np.testing.assert_allclose(reported, dense, atol=2e-3)
    at_samples = task.clearance_profile(queries, paths, between_samples=False).min(axis=1)
    assert np.all(reported <= at_samples + 1e-12)
    assert np.any(reported < at_samples - 0.05)    # coarse paths dip between their samples



@pytest.mark.parametrize("kind", sorted(SHAPES))
def test_a_floor_keeps_every_value_below_it_exact_and_none_above_the_segments(kind):
    """polyline_profile(floor=...): below the floor the values are the exact ones; at or
    above it they may be lower bounds, never above the segment's minimum (the densely
    sampled segment)."""
    from tdmp.geometry.polyline import polyline_profile

    obstacle = SHAPES[kind]
    paths = np.random.default_rng(1).normal(size=(60, 12, obstacle.dim)) * 1.5
    exact = polyline_profile(obstacle, paths).values
    floor = float(np.quantile(exact, 0.3))
    floored = polyline_profile(obstacle, paths, floor=floor).values
    below = exact < floor
    assert below.any() and (~below).any()
    np.testing.assert_array_equal(floored[below], exact[below])
    assert np.all(floored[~below] >= floor) and np.all(floored <= exact)
    # the exact values themselves: the segments sampled densely, never above them and below
    # them by at most half a sampling step (a signed distance is 1-Lipschitz)
    s = np.linspace(0.0, 1.0, 2001)[:, None]
    segment = paths[:, :-1, None] + s * (paths[:, 1:, None] - paths[:, :-1, None])
    dense = obstacle.signed_distance(segment.reshape(-1, obstacle.dim)).reshape(
        segment.shape[:-1]).min(axis=-1)
    step = np.linalg.norm(np.diff(paths, axis=1), axis=2) / 2000
    assert np.all(exact[:, :-1] <= dense + 1e-12)
    assert np.all(exact[:, :-1] >= dense - 0.5 * step - 1e-12)

@pytest.mark.parametrize("kind", ["circle", "rectangle", "sphere", "capsule-3d"])
def test_generated_clearance_against_the_dmp_integrated_between_samples(kind):
    """A KR model's movements sampled 15 times: generate's clearance is the segments'; the
    DMP's own path between samples (scipy's ODE solver) is within dt^2 / 8 max|y''| of
    those segments, the linear interpolation's error the docs state."""
    obstacle = SHAPES[kind]
    dim = obstacle.dim
    times = np.linspace(0.0, 1.0, 15)
    ends = np.array([[2.5, -2.0, 2.0], [2.0, -2.5, 1.5]])[:, :dim]
    queries = np.array([[0.0], [1.0]])
    demos = np.stack([tdmp.line_path(-end, end, times) for end in ends])
    task = tdmp.Task(start=lambda q: -ends[int(round(q[0]))], goal=lambda q: ends[int(round(q[0]))],
                     obstacles=[obstacle], query_bounds=[(0.0, 1.0)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tdmp.DemonstrationWarning)   # they cross it
        problem = tdmp.Problem(tdmp.DMP(n_basis=8), task, tdmp.Demonstrations(queries, demos,
                                                                             times))
    model = tdmp.KernelRegression().fit(problem)
    generated = model.generate(queries)
    dense = dense_clearance(task, queries, generated.trajectories, per_segment=4000)
    assert np.all(generated.min_clearance <= dense + 1e-12)
    np.testing.assert_allclose(generated.min_clearance, dense, atol=2e-3)
    _, _, accelerations = problem.dmp.rollout(generated.weights, generated.starts,
                                              generated.goals, times, derivatives=True)
    bound = np.diff(times).max() ** 2 / 8 * 2.0 * np.abs(accelerations).max()
    integrated = continuous_clearance(model, problem, queries, per_interval=64)
    assert abs(integrated - generated.min_clearance.min()) <= bound


def random_planar_arm_movements():
    """A two-link arm past a circle and a thin box, and 30 random joint-space walks of 20
    samples: (task, queries, joints)."""
    arm = tdmp.PlanarArm((1.0, 1.0))
    obstacles = [tdmp.Circle((1.2, 0.5), 0.2), tdmp.Box((0.3, 1.4), (0.02, 0.3))]
    task = tdmp.Task(start=np.zeros(2), goal=np.ones(2), obstacles=obstacles,
                     query_bounds=[(0.0, 1.0)], task_space=arm)
    joints = np.cumsum(np.random.default_rng(1).normal(size=(30, 20, 2)) * 0.15, axis=1)
    return task, np.zeros((30, 1)), joints


def test_the_planar_arms_swept_tip_is_bounded_from_below():
    task, queries, joints = random_planar_arm_movements()
    reported = task.min_clearance(queries, joints)
    dense = dense_clearance(task, queries, joints, per_segment=2000)
    assert np.all(reported <= dense + 1e-12)
    np.testing.assert_allclose(reported, dense, atol=1e-4)


def test_an_arms_dip_between_samples_is_located_on_its_joint_space_segment():
    """Where the swept bound says an arm comes nearest, the configuration on the joint-space
    chord there has (within the bound's tolerance) that distance, measured by the sampled
    distance alone; where no segment dips, the position is the sample's own."""
    task, queries, joints = random_planar_arm_movements()
    profile, where = task.clearance_points(queries, joints)
    np.testing.assert_array_equal(profile, task.clearance_profile(queries, joints))
    samples = np.arange(joints.shape[1])
    assert np.all((where >= samples) & (where <= np.minimum(samples + 1, samples[-1])))
    at_samples = task.clearance_profile(queries, joints, between_samples=False)
    worst = profile.argmin(axis=1)
    rows = np.arange(len(joints))
    dipped = profile[rows, worst] < at_samples[rows, worst] - 1e-6
    assert dipped.sum() >= 5                 # the check below is about dips between samples
    position = where[rows, worst]
    low = np.floor(position).astype(int)
    fraction = (position - low)[:, None]
    located = (1 - fraction) * joints[rows, low] + fraction * joints[rows,
                                                                   np.minimum(low + 1, 19)]
    there = task.clearance_profile(queries, located[:, None], between_samples=False)[:, 0]
    assert np.all(there >= profile[rows, worst] - 1e-12)
    np.testing.assert_allclose(there[dipped], profile[rows, worst][dipped], atol=1e-4)
    plain = profile >= at_samples - 1e-15
    np.testing.assert_array_equal(where[plain], np.broadcast_to(samples, where.shape)[plain])


@needs_robots
@pytest.mark.robots
def test_the_pandas_swept_spheres_are_bounded_from_below():
    from tdmp.robots.panda import panda

    arm = panda()
    obstacles = [tdmp.Sphere((0.5, 0.0, 0.4), 0.1), tdmp.Box((0.4, 0.3, 0.2), (0.1, 0.01, 0.3))]
    task = tdmp.Task(start=arm.home, goal=arm.home, obstacles=obstacles,
                     query_bounds=[(0.0, 1.0)], task_space=arm)
    joints = arm.home + np.cumsum(np.random.default_rng(0).normal(size=(6, 25, 7)) * 0.04,
                                  axis=1)
    queries = np.zeros((6, 1))
    reported = task.min_clearance(queries, joints)
    dense = dense_clearance(task, queries, joints, per_segment=200)
    assert np.all(reported <= dense + 1e-12)
    np.testing.assert_allclose(reported, dense, atol=1e-4)


def test_planner_refuses_a_wall_with_no_way_round_at_once():
    wall = tdmp.Box((0.0, 3.0), (1e3, 0.3))
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 6.0]), obstacles=[wall],
                     query_bounds=[(-1.0, 1.0)], clearance=0.1)
    started = time.perf_counter()
    with pytest.raises(tdmp.TdmpError, match=r"^planner: no path from \(0, 0\) to \(-1, 6\) "
                                             r"keeps the clearance 0\.1: obstacle 0 encloses"):
        tdmp.plan_demonstrations(task, [[-1.0], [1.0]], np.linspace(0.0, 1.0, 200))
    assert time.perf_counter() - started < 30   # a grid of the free space, not a solve


def test_planner_keeps_a_thin_wall_clear_between_its_samples():
    """30 samples past a wall of half-thickness 0.01: the planned path goes round it, and
    no segment between two samples comes nearer than the clearance."""
    wall = tdmp.Box((0.0, 5.0), (1.5, 0.01))
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 10.0]),
                     obstacles=[wall], query_bounds=[(-1.0, 1.0)], clearance=0.05)
    demos = tdmp.plan_demonstrations(task, [[-1.0], [1.0]], np.linspace(0.0, 1.0, 30),
                                     waypoints=lambda q: [(2.2, 5.0)])
    dense = dense_clearance(task, demos.queries, demos.trajectories, per_segment=2000)
    assert np.all(dense >= 0.05 - 1e-6)


def _coarse_problem():
    """Demonstrations sampled 30 times past a circle that two of them cut through (between
    their samples deeper than at them)."""
    times = np.linspace(0.0, 1.0, 30)
    queries = np.linspace(-2.0, 2.0, 5)[:, None]
    paths = np.stack([tdmp.line_path(np.zeros(2), np.array([q[0], 10.0]), times)
                      for q in queries])
    paths[:, :, 0] -= 0.8 * np.sin(np.pi * tdmp.min_jerk_profile(times))[None] ** 2
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 10.0]),
                     obstacles=[tdmp.Circle((-0.2, 5.0), 0.5)], query_bounds=[(-2.0, 2.0)],
                     clearance=0.05)
    with pytest.warns(tdmp.DemonstrationWarning, match=r"demonstration 3 \(query \(1\)\) comes "
                                                        r"within -0\.409 of an obstacle or a "
                                                        r"joint limit between samples 14 and "
                                                        r"15, inside the clearance 0\.05 \(and "
                                                        r"1 more\)"):
        problem = tdmp.Problem(tdmp.DMP(n_basis=10), task,
                               tdmp.Demonstrations(queries, paths, times))
    return problem


@pytest.mark.parametrize("method", ["task", "switching"])
def test_fits_claim_only_the_clearance_their_movements_have_between_samples(method):
    problem = _coarse_problem()
    model = tdmp.make_estimator(method).fit(problem)
    grid = model.verification_grid_
    generated = model.generate(grid)
    dense = dense_clearance(problem.task, grid, generated.trajectories, per_segment=1000)
    assert model.verified_ and model.verified_min_clearance_ >= problem.task.clearance
    assert model.verified_min_clearance_ <= dense.min() + 1e-9
    assert np.all(generated.min_clearance <= dense + 1e-12)
    certified = getattr(model, "certified_clearance_", None)
    assert certified is None or certified <= dense.min()


def test_generated_movements_through_a_thin_wall_are_reported_colliding():
    times = np.linspace(0.0, 1.0, 12)
    queries = np.array([[-1.0], [1.0]])
    paths = np.stack([tdmp.line_path(np.zeros(2), np.array([q[0], 10.0]), times)
                      for q in queries])
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 10.0]),
                     obstacles=[tdmp.Box((0.0, 5.3), (3.0, 0.02))], query_bounds=[(-1.0, 1.0)],
                     clearance=0.2)
    at_samples = task.clearance_profile(queries, paths, between_samples=False).min(axis=1)
    assert np.all(at_samples > 0.1)                  # the wall falls between two samples
    with pytest.warns(tdmp.DemonstrationWarning, match="between samples"):
        problem = tdmp.Problem(tdmp.DMP(n_basis=8), task,
                               tdmp.Demonstrations(queries, paths, times))
    for method in ("kr", "lwr"):
        generated = tdmp.make_estimator(method).fit(problem).generate(queries)
        dense = dense_clearance(task, queries, generated.trajectories)
        assert np.all(generated.min_clearance <= dense + 1e-12)
        assert np.all(generated.min_clearance < 0)


def test_demonstrations_that_contradict_their_task_are_named():
    times = np.linspace(0.0, 1.0, 50)
    queries = np.array([[0.0], [1.0]])
    paths = np.stack([tdmp.line_path(np.zeros(2), np.array([q[0], 5.0]), times)
                      for q in queries])
    demos = tdmp.Demonstrations(queries, paths, times)
    shifted = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0] + 3.0, 5.0]),
                        query_bounds=[(0.0, 1.0)])
    with pytest.warns(tdmp.DemonstrationWarning,
                      match=r"demonstration 0 \(query \(0\)\) ends at \(0, 5\), 3 from the "
                            r"task's goal \(3, 5\) there \(and 1 more\)"):
        tdmp.Problem(tdmp.DMP(n_basis=8), shifted, demos)
    moved = tdmp.Task(start=(4.0, -3.0), goal=lambda q: np.array([q[0], 5.0]),
                      query_bounds=[(0.0, 1.0)])
    with pytest.warns(tdmp.DemonstrationWarning, match=r"starts at \(0, 0\), 5 from the task's "
                                                        r"start \(4, -3\)"):
        tdmp.Problem(tdmp.DMP(n_basis=8), moved, demos)
    near = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 5.0]),
                     obstacles=[tdmp.Circle((-0.8, 2.5), 0.661)], query_bounds=[(0.0, 1.0)],
                     clearance=0.2)
    with pytest.warns(tdmp.DemonstrationWarning, match=r"demonstration 0 \(query \(0\)\) comes "
                                                        r"within 0\.139 of an obstacle"):
        tdmp.Problem(tdmp.DMP(n_basis=8), near, demos)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                # a clean problem: nothing
        tdmp.Problem(tdmp.DMP(n_basis=8), near, demos, warn=False)


def _ring_problem():
    ring = [tdmp.Circle((2.0 * np.cos(a), 2.0 * np.sin(a)), 0.6)
            for a in np.linspace(0.0, 2.0 * np.pi, 13)[:-1]]
    times = np.linspace(0.0, 1.0, 40)
    queries = np.array([[4.0], [6.0]])
    paths = np.stack([tdmp.line_path(np.zeros(2), np.array([q[0], 5.0]), times)
                      for q in queries])
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 5.0]), obstacles=ring,
                     query_bounds=[(4.0, 6.0)], clearance=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tdmp.DemonstrationWarning)   # they cross the ring
        return tdmp.Problem(tdmp.DMP(n_basis=8), task, tdmp.Demonstrations(queries, paths,
                                                                           times))


@pytest.mark.parametrize("method", ["task", "switching", "refine"])
def test_an_enclosed_start_is_refused_before_anything_is_solved(method):
    problem = _ring_problem()
    started = time.perf_counter()
    with pytest.raises(tdmp.TdmpError, match=r"no movement at query \(4\) can keep the "
                                              r"clearance 0\.05 from its start \(0, 0\) to its "
                                              r"goal \(4, 5\): obstacles 0, 1, .*, 11 enclose "
                                              r"the start"):
        if method == "refine":
            tdmp.refine_demonstrations(problem, tdmp.QPRefinement())
        else:
            tdmp.make_estimator(method).fit(problem)
    assert time.perf_counter() - started < 30


def test_a_goal_inside_an_obstacle_for_part_of_the_query_domain_is_refused_at_once():
    times = np.linspace(0.0, 1.0, 40)
    queries = np.array([[0.0], [1.0]])
    paths = np.stack([tdmp.line_path(np.zeros(2), np.array([q[0], 5.0]), times)
                      for q in queries])
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0] * 4.0, 5.0]),
                     obstacles=[tdmp.Circle((2.0, 5.0), 0.5)], query_bounds=[(0.0, 1.0)],
                     clearance=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tdmp.DemonstrationWarning)
        problem = tdmp.Problem(tdmp.DMP(n_basis=8), task, tdmp.Demonstrations(queries, paths,
                                                                              times))
    with pytest.raises(tdmp.TdmpError, match=r"^task-oriented regression: the task's goal at "
                                              r"query \(0\.5\) is -0\.5 from an obstacle"):
        tdmp.TaskOrientedRegression().fit(problem)


def test_a_verification_grid_too_large_for_memory_is_refused_in_one_line():
    problem = _coarse_problem()
    with pytest.raises(tdmp.TdmpError, match=r"verification grid of 100000000 queries per "
                                              r"dimension \(verify_resolution\) would need "
                                              r"about .* GiB"):
        tdmp.TaskOrientedRegression(verify_resolution=100_000_000).fit(problem)
    with pytest.raises(tdmp.TdmpError, match=r"^model switching: the verification grid"):
        tdmp.ModelSwitching(verify_resolution=100_000_000).fit(problem)


@pytest.mark.parametrize("method", ["kr", "lwr", "task", "switching", "qp", "pi2"])
def test_demonstrations_of_zero_length_get_one_line_in_every_method(method):
    times = np.linspace(0.0, 1.0, 20)
    queries = np.array([[0.0], [1.0]])
    still = np.zeros((2, 20, 2))
    task = tdmp.Task(start=np.zeros(2), goal=np.zeros(2), query_bounds=[(0.0, 1.0)])
    problem = tdmp.Problem(tdmp.DMP(n_basis=5), task, tdmp.Demonstrations(queries, still, times))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(tdmp.TdmpError, match="every demonstration of demonstrations has "
                                                 "zero length"):
            if method in ("qp", "pi2"):
                tdmp.refine_demonstrations(problem, tdmp.make_refiner(method))
            else:
                tdmp.make_estimator(method).fit(problem)


def test_a_model_file_given_as_the_problem_file_gets_a_plain_message(tmp_path):
    problem = tdmp.load_problem("irregular")
    path = tdmp.RBFRegression().fit(problem).save(tmp_path / "model.npz")
    with pytest.raises(tdmp.TdmpError, match=r"model\.npz: not a problem file: a problem is a "
                                              r"Python file \(\.py\).*give the problem first"):
        tdmp.load_problem(path)
    renamed = tmp_path / "model.data"
    renamed.write_bytes(path.read_bytes())
    with pytest.raises(tdmp.TdmpError, match=r"not a problem file but a zip archive"):
        tdmp.load_problem(renamed)
