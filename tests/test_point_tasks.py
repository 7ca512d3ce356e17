"""Tasks without an arm in 3-D (a point moving past spheres, boxes and capsules) and planar
rectangles: every method runs on them, and the task-oriented fit keeps the clearance by a
distance computed here, independently of tdmp's geometry."""

import numpy as np
import pytest
from helpers import needs_robots, segment_circle_clearance

import tdmp
from tdmp.models import make_estimator
from tdmp.problem.families import random_problem
from tdmp.problem.point_families import point_family, random_point_problem
from tdmp.refine.demonstrations import make_refiner, refine_demonstrations
from tdmp.util.grid import query_grid


def sphere_clearance(paths, center, radius):
    """Closed form: the distance of every segment between samples to the ball, the smallest
    per path."""
    return segment_circle_clearance(paths, center, radius)


def rectangle_clearance(paths, box):
    """The distance to a turned rectangle by its four edges, each sampled every 1e-4 of its
    length; inside counts as negative (never the case for a clear path)."""
    half = np.asarray(box.half_extents)
    c, s = np.cos(box.angle), np.sin(box.angle)
    rotation = np.array([[c, -s], [s, c]])
    t = np.linspace(-1, 1, 20_001)
    edges = np.concatenate([np.stack([np.full_like(t, side), t], 1) if axis == 0 else
                            np.stack([t, np.full_like(t, side)], 1)
                            for axis in (0, 1) for side in (-1, 1)])
    boundary = edges * half @ rotation.T + box.center
    points = paths.reshape(-1, 2)
    local = (points - box.center) @ rotation
    inside = np.all(np.abs(local) < half, axis=1)
    # Only samples near the box need the boundary; the rest are far by the box's corners.
    nearest = np.full(len(points), np.inf)
    near = np.linalg.norm(points - box.center, axis=1) < np.linalg.norm(half) + 0.5
    for i in np.flatnonzero(near):
        nearest[i] = np.min(np.linalg.norm(boundary - points[i], axis=1))
    signed = np.where(inside, -nearest, nearest)
    return signed.reshape(paths.shape[:-1]).min(axis=-1)


@pytest.fixture(scope="module")
def sphere_problem():
    return random_point_problem(3, obstacle="sphere", query_dim=2, n_demos=12, n_times=80,
                                n_basis=12, grazing=1).problem


def test_point_problems_validate_their_dimensions():
    times = np.linspace(0, 1, 10)
    demos2 = tdmp.Demonstrations([[0.0], [1.0]], np.zeros((2, 10, 2)) + [5.0, 5.0], times)
    task3 = tdmp.Task(start=lambda q: np.full(2, 5.0), query_bounds=[(0, 1)],
                      obstacles=[tdmp.Sphere((0, 0, 0), 1)])
    with pytest.raises(tdmp.TdmpError, match="obstacles are 3-D but the demonstrations are 2-D"):
        tdmp.Problem(tdmp.DMP(n_basis=5), task3, demos2)
    with pytest.raises(tdmp.TdmpError, match=r"obstacles\[0\]: expected a 3-D .* got Circle "
                                             r"\(the start is 3-D"):
        tdmp.Task(start=np.zeros(3), query_bounds=[(0, 1)], obstacles=[tdmp.Circle((0, 0), 1)])
    demos4 = tdmp.Demonstrations([[0.0], [1.0]], np.ones((2, 10, 4)) * 5, times)
    task4 = tdmp.Task(start=lambda q: np.full(4, 5.0), query_bounds=[(0, 1)],
                      obstacles=lambda q: [tdmp.Sphere((0, 0, 0), 1)])
    with pytest.raises(tdmp.TdmpError, match="demonstrations are 4-D .* plane or in 3-D"):
        tdmp.Problem(tdmp.DMP(n_basis=5), task4, demos4)
    # A function of the query giving obstacles of the wrong dimension is refused at a query.
    task = tdmp.Task(start=lambda q: np.full(3, 5.0), query_bounds=[(0, 1)],
                     obstacles=lambda q: [tdmp.Circle((0, 0), 1)])
    demos3 = tdmp.Demonstrations([[0.0], [1.0]], np.ones((2, 10, 3)) * 5, times)
    with pytest.raises(tdmp.TdmpError, match=r"at query \(0\).*expected a 3-D"):
        tdmp.Problem(tdmp.DMP(n_basis=5), task, demos3)


def test_point_family_is_reproducible_and_covers_every_kind():
    family = point_family(6, random_state=11, n_demos=6, n_times=40)
    kinds = [(fp.description["obstacle"], fp.problem.task.query_dim) for fp in family]
    assert sorted(kinds) == sorted((k, d) for k in ("sphere", "box", "capsule") for d in (1, 2))
    again = random_point_problem(13, obstacle=family[2].description["obstacle"],
                                 query_dim=1, n_demos=6, n_times=40)
    np.testing.assert_array_equal(again.problem.demos.trajectories,
                                  family[2].problem.demos.trajectories)
    for fp in family:
        task, demos = fp.problem.task, fp.problem.demos
        assert demos.dim == 3 and task.workspace_dim == 3
        # planned clear (no graze asked for here beyond the drawn ones)
        grazed = {int(i) for i in fp.description["grazing"]}
        clear = task.min_clearance(demos.queries, demos.trajectories)
        assert all(clear[i] >= task.clearance - 1e-6 for i in range(len(clear))
                   if i not in grazed)
    with pytest.raises(tdmp.TdmpError, match="obstacle: expected one of 'sphere'"):
        random_point_problem(0, obstacle="cone")
    with pytest.raises(tdmp.TdmpError, match="unknown setting"):
        point_family(2, obstacle="sphere")


def test_every_generaliser_on_a_3d_point_task(sphere_problem):
    """KR and LWR run (and cut into the sphere somewhere); the task-oriented fit and model
    switching keep the clearance over a dense grid by the ball's closed-form distance."""
    problem = sphere_problem
    sphere = problem.task.obstacles[0]
    queries = query_grid(problem.task.query_bounds, 25)
    clearances = {}
    for method in ("kr", "lwr", "task", "switching"):
        generated = make_estimator(method).fit(problem).generate(queries)
        assert generated.trajectories.shape == (len(queries), 80, 3)
        clearances[method] = sphere_clearance(generated.trajectories, sphere.center,
                                              sphere.radius)
        np.testing.assert_allclose(generated.min_clearance, clearances[method], atol=1e-6)
    clearance = problem.task.clearance
    assert clearances["task"].min() >= clearance - 1e-6
    assert clearances["switching"].min() >= clearance - 1e-6
    assert min(clearances["kr"].min(), clearances["lwr"].min()) < clearance


@pytest.mark.parametrize("method", ["qp", "pi2", "pibb", "pibb-cma"])
def test_refinement_pushes_a_3d_demonstration_out_of_the_sphere(sphere_problem, method):
    problem = sphere_problem
    task, demos = problem.task, problem.demos
    trajectories = demos.trajectories.copy()
    cutting = int(np.argmin(task.min_clearance(demos.queries, trajectories)))
    line = tdmp.line_path(trajectories[cutting, 0], trajectories[cutting, -1],
                          demos.times)
    sphere = task.obstacles[0]
    assert sphere_clearance(line[None], sphere.center, sphere.radius)[0] < 0
    trajectories[cutting] = line
    problem = tdmp.Problem(problem.dmp, task,
                           tdmp.Demonstrations(demos.queries, trajectories, demos.times))
    refiner = make_refiner(method) if method == "qp" else make_refiner(method, n_updates=60)
    refined = refine_demonstrations(problem, refiner)
    movements = refined.demos.trajectories
    independent = sphere_clearance(movements, sphere.center, sphere.radius)
    np.testing.assert_allclose(refined.min_clearance, independent, atol=1e-6)
    assert refined.feasible[cutting]
    assert independent[cutting] >= task.clearance - 1e-6


def test_task_fit_keeps_clear_of_a_turned_rectangle():
    """A freshly drawn planar rectangle problem: the task fit over a dense grid, by the
    rectangle's edges sampled here."""
    problem = random_problem(901, obstacle="rectangle", query_dim=1, n_obstacles=1,
                             n_demos=12, n_times=80, n_basis=12, outlier=False).problem
    box = problem.task.obstacles_for([0.0])[0]
    assert isinstance(box, tdmp.Box) and box.dim == 2 and box.angle != 0
    queries = query_grid(problem.task.query_bounds, 201)
    generated = make_estimator("task").fit(problem).generate(queries)
    independent = rectangle_clearance(generated.trajectories, box)
    assert independent.min() >= problem.task.clearance - 1e-4


@needs_robots
def test_task_fit_clear_of_boxes_and_capsules_by_coal():
    """The task fit on a rotated-box and a capsule problem, every sample of a dense grid
    checked by coal (GJK on its own shapes, placed from the obstacles' parameters)."""
    import coal
    from scipy.spatial.transform import Rotation

    for seed, kind in ((21, "box"), (22, "capsule")):
        problem = random_point_problem(seed, obstacle=kind, query_dim=1, n_demos=10,
                                       n_times=60, n_basis=12).problem
        obstacle = problem.task.obstacles[0]
        if kind == "box":
            shape = coal.Box(*(2 * np.asarray(obstacle.half_extents)))
            rotation, translation = np.array(obstacle.rotation), np.asarray(obstacle.center)
        else:
            a, b = np.asarray(obstacle.start), np.asarray(obstacle.end)
            shape = coal.Capsule(obstacle.radius, float(np.linalg.norm(b - a)))
            rotation = Rotation.align_vectors([(b - a) / np.linalg.norm(b - a)],
                                              [[0.0, 0.0, 1.0]])[0].as_matrix()
            translation = (a + b) / 2
        queries = query_grid(problem.task.query_bounds, 101)
        paths = make_estimator("task").fit(problem).generate(queries).trajectories
        placement = coal.Transform3s(rotation, translation)
        probe = coal.Sphere(1e-3)
        worst = min(1e-3 + coal.distance(shape, placement, probe,
                                         coal.Transform3s(np.eye(3), p),
                                         coal.DistanceRequest(), coal.DistanceResult())
                    for p in paths.reshape(-1, 3))
        assert worst >= problem.task.clearance - 1e-5, (kind, worst)
