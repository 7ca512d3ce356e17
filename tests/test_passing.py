"""Which movements pass the obstacles the same way (tdmp.problem.passing), in any dimension."""

import numpy as np
import pytest

import tdmp
from tdmp.problem.families import problem_family
from tdmp.problem.passing import blend_crossings, neighbour_links, passing_graph

TIMES = np.linspace(0.0, 1.0, 80)
S = TIMES**3 * (10 - 15 * TIMES + 6 * TIMES**2)
BUMP = np.sin(np.pi * S) ** 2


@pytest.mark.parametrize("shape, depth", [
    (tdmp.Circle(center=(0.3, -0.2), radius=0.7), 0.7),
    (tdmp.Ellipse(center=(0.0, 0.0), radii=(1.2, 0.4), angle=0.3), 0.4),
    (tdmp.Box(center=(0.0, 0.0), half_extents=(0.5, 0.2), angle=0.4), 0.2),
    (tdmp.Box(center=(0.0, 0.0, 0.0), half_extents=(0.5, 0.3, 0.4),
              rotation=(0.9, 0.1, 0.3, 0.3)), 0.3),
    (tdmp.Sphere(center=(0.0, 0.0, 0.0), radius=0.6), 0.6),
    (tdmp.Capsule(start=(0.0, 0.0, -1.0), end=(0.2, 0.0, 1.0), radius=0.25), 0.25),
])
def test_depth_is_the_deepest_signed_distance_by_brute_force(shape, depth):
    assert shape.depth == pytest.approx(depth)
    rng = np.random.default_rng(0)
    points = rng.uniform(-1.5, 1.5, size=(200_000, shape.dim))
    deepest = -float(shape.signed_distance(points).min())
    assert deepest <= depth + 1e-9
    assert deepest >= depth - 0.05


def _cross_product_side(path, center):
    """+1 if the center is on the left of the direction of travel at the closest approach."""
    t = int(np.argmin(np.linalg.norm(path - center, axis=1)))
    t = min(max(t, 1), len(path) - 2)
    d, c = path[t + 1] - path[t - 1], center - path[t]
    return 1 if d[0] * c[1] - d[1] * c[0] > 0 else -1


def test_planar_links_agree_with_the_cross_product_side():
    """On generated planar problems (one- and two-sided), a link is kept exactly when both
    movements pass the main obstacle on the same side by the cross product at the closest
    approach (written here, not the package's)."""
    checked = 0
    for sides in ("one", "two"):
        for item in problem_family(4, random_state=300, sides=sides, n_times=80,
                                   n_basis=10, outlier=False, grazing=0):
            problem = item.problem
            queries, paths = problem.demos.queries, problem.demos.trajectories
            graph = passing_graph(problem.task, queries, paths)
            main = problem.task.obstacles_for(queries[0])[0]
            side = [_cross_product_side(p, np.array(main.center)) for p in paths]
            for (i, j), crossed in zip(graph.links, graph.crossed):
                assert (crossed < 0) == (side[i] == side[j]), (item.name, i, j)
                checked += 1
            # each component one side (a side's queries can form two clusters whose tree
            # edge runs to the other side: two components of one side)
            for c in range(graph.n_components):
                assert len({side[i] for i in np.flatnonzero(graph.labels == c)}) == 1
            assert graph.n_components >= (1 if sides == "one" else 2), item.name
            if sides == "one":
                assert graph.n_components == 1, item.name
    assert checked > 50


def _pillar_task(callable_obstacles=False):
    pillar = tdmp.Capsule(start=(0.0, 2.0, -5.0), end=(0.0, 2.0, 5.0), radius=0.5)
    obstacles = (lambda q: [pillar]) if callable_obstacles else [pillar]
    return tdmp.Task(start=np.zeros(3), goal=lambda q: np.array([q[0], 4.0, 0.3]),
                     obstacles=obstacles, query_bounds=[(-2.0, 2.0)], clearance=0.05)


def _pillar_path(q, side, amplitude=1.2, lift=0.0):
    return np.stack([q * S + side * amplitude * BUMP, 4.0 * S, 0.3 * S + lift * BUMP], axis=1)


@pytest.mark.parametrize("callable_obstacles", [False, True])
def test_pillar_in_space_left_and_right_are_told_apart(callable_obstacles):
    task = _pillar_task(callable_obstacles)
    queries = np.array([[-1.5], [-1.0], [-0.5], [0.5], [1.0], [1.5]])
    paths = np.stack([_pillar_path(q[0], np.sign(q[0])) for q in queries])
    assert task.min_clearance(queries, paths).min() > 0.05
    graph = passing_graph(task, queries, paths)
    np.testing.assert_array_equal(graph.labels, [0, 0, 0, 1, 1, 1])
    crossing = [(int(i), int(j)) for (i, j), c in zip(graph.links, graph.crossed) if c >= 0]
    assert crossing == [(2, 3)]


def test_same_side_movements_hugging_a_convex_obstacle_stay_linked():
    """Two movements at the clearance on the same side of a post, their closest points a
    quarter turn apart: the blend cuts the post's edge (a chord of the arc) but not its
    core. Going over a low sphere and round it on one side stays one way too."""
    post = tdmp.Capsule(start=(0.0, 0.0, -3.0), end=(0.0, 0.0, 3.0), radius=1.0)
    task = tdmp.Task(start=np.zeros(3), goal=lambda q: np.array([0.0, 0.0, 0.0]),
                     obstacles=[post], query_bounds=[(0.0, 1.0)], clearance=0.05)
    angles = np.linspace(0, 2 * np.pi, 80)
    r = 1.05

    def arc(phase):
        return np.stack([r * np.cos(angles * 0.25 + phase), r * np.sin(angles * 0.25 + phase),
                         np.zeros_like(angles)], axis=1)

    a, b = arc(0.0), arc(np.pi / 2)
    assert post.signed_distance(0.5 * (a + b)).min() < 0        # the chord does cut the edge
    crossed = blend_crossings(task, [[0.0]], [[1.0]], a[None], b[None])
    assert crossed.tolist() == [-1]
    # Opposite sides of the same post: through its core.
    crossed = blend_crossings(task, [[0.0]], [[1.0]], a[None], -a[None])
    assert crossed.tolist() == [0]


def test_an_arm_is_tested_in_joint_space_with_its_whole_body():
    """A two-link arm whose first joint sweeps past a disc at its full reach, the elbow
    folded up or down to keep the hand inside it. In task space both hands pass on the
    disc's inner side, but a model blending the two joint-space movements straightens the
    elbow and runs the hand through the disc: different ways. A movement and a copy shifted
    by 0.01 rad stay linked."""
    arm = tdmp.PlanarArm(link_lengths=(1.0, 1.0))
    disc = tdmp.Circle(center=(2.0, 0.0), radius=0.15)
    task = tdmp.Task(start=np.array([-0.6, 0.0]), goal=lambda q: np.array([0.6, 0.0]),
                     task_space=arm, obstacles=[disc], query_bounds=[(0.0, 1.0)],
                     clearance=0.01)
    shoulder = -0.6 + 1.2 * S
    up = np.stack([shoulder, np.full_like(S, 1.2)], axis=1)       # the hand at radius 1.65
    down = np.stack([shoulder, np.full_like(S, -1.2)], axis=1)
    queries = np.array([[0.0], [1.0]])
    trajectories = np.stack([up, down])
    assert task.min_clearance(queries, trajectories).min() > 0.1
    middle = 0.5 * (up + down)                   # the arm straight: the hand at its reach
    assert task.min_clearance(queries[:1], middle[None]).min() < -0.1
    crossed = blend_crossings(task, queries[:1], queries[1:], trajectories[:1],
                              trajectories[1:])
    assert crossed.tolist() == [0]
    same = blend_crossings(task, queries[:1], queries[1:], up[None], up[None] + 0.01)
    assert same.tolist() == [-1]


def test_neighbour_links_are_the_nearest_and_the_spanning_tree():
    z = np.array([[0.0], [0.1], [0.2], [0.9], [1.0]])
    links = neighbour_links(z, 1)
    # nearest neighbours (0-1, 1-0/2, 2-1, 3-4) and the tree's bridge over the gap (2-3)
    assert {tuple(p) for p in links} == {(0, 1), (1, 2), (2, 3), (3, 4)}
    assert neighbour_links(z[:1], 2).shape == (0, 2)
