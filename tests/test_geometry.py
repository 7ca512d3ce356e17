import casadi as ca
import numpy as np
import pytest
from helpers import needs_robots
from hypothesis import given, settings
from hypothesis import strategies as st

import tdmp


def brute_force_distance(boundary, inside, points):
    """Signed distance by dense sampling of the boundary curve."""
    dist = np.min(np.linalg.norm(points[:, None, :] - boundary[None], axis=2), axis=1)
    return np.where(inside(points), -dist, dist)


def ellipse_boundary(e, n=40_000):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    local = np.stack([e.radii[0] * np.cos(t), e.radii[1] * np.sin(t)], axis=1)
    c, s = np.cos(e.angle), np.sin(e.angle)
    return local @ np.array([[c, s], [-s, c]]) + e.center


def test_circle_matches_brute_force(rng):
    circle = tdmp.Circle(center=(1.0, -2.0), radius=1.5)
    t = np.linspace(0, 2 * np.pi, 40_000, endpoint=False)
    boundary = np.array(circle.center) + 1.5 * np.stack([np.cos(t), np.sin(t)], axis=1)
    points = rng.uniform(-4, 4, size=(300, 2))
    inside = lambda p: np.linalg.norm(p - circle.center, axis=1) < 1.5  # noqa: E731
    np.testing.assert_allclose(circle.signed_distance(points),
                               brute_force_distance(boundary, inside, points), atol=1e-4)


def ellipse_inside(e):
    c, s = np.cos(e.angle), np.sin(e.angle)

    def inside(p):
        d = p - e.center
        u, v = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
        return (u / e.radii[0]) ** 2 + (v / e.radii[1]) ** 2 < 1.0

    return inside


def refined_ellipse_distance(e, points):
    """Brute force: the nearest of 40,000 boundary samples, then 2,001 around it."""
    coarse = ellipse_boundary(e)
    n = len(coarse)
    out = []
    for p in points:
        i = int(np.argmin(np.linalg.norm(coarse - p, axis=1)))
        t = np.linspace(2 * np.pi * (i - 1) / n, 2 * np.pi * (i + 1) / n, 2001)
        local = np.stack([e.radii[0] * np.cos(t), e.radii[1] * np.sin(t)], axis=1)
        c, s = np.cos(e.angle), np.sin(e.angle)
        fine = local @ np.array([[c, s], [-s, c]]) + e.center
        out.append(np.min(np.linalg.norm(fine - p, axis=1)))
    return np.where(ellipse_inside(e)(points), -np.array(out), np.array(out))


@pytest.mark.parametrize("radii, angle", [((3.0, 1.0), 0.0), ((1.2, 0.5), 0.7),
                                          ((0.5, 1.2), -2.0), ((1.0, 1.0), 0.3),
                                          ((20.0, 1.0), 0.1)])
def test_ellipse_distance_is_exact(rng, radii, angle):
    e = tdmp.Ellipse(center=(0.5, 1.0), radii=radii, angle=angle)
    big, small = max(radii), min(radii)
    c, s = np.cos(angle), np.sin(angle)
    major = np.array([c, s]) if radii[0] >= radii[1] else np.array([-s, c])
    minor = np.array([-major[1], major[0]])
    center = np.array(e.center)
    points = np.concatenate([
        center + rng.uniform(-2 * big, 2 * big, size=(150, 2)),
        center + rng.uniform(-1, 1, size=(80, 2)) * small,          # inside, near the center
        center + np.outer(rng.uniform(-1.5 * big, 1.5 * big, 40), major),   # on the axes,
        center + np.outer(rng.uniform(-1.5 * small, 1.5 * small, 20), minor),  # exactly
        center[None],
    ])
    np.testing.assert_allclose(e.signed_distance(points), refined_ellipse_distance(e, points),
                               atol=1e-9)
    # the case the old scaled-space bound got wrong by 0.26
    if radii == (1.2, 0.5):
        point = center + major * 2.0
        assert e.signed_distance(point) == pytest.approx(0.8, abs=1e-12)


def sphere_surface(center, radius, n=200_000):
    i = np.arange(n) + 0.5
    phi, theta = np.arccos(1 - 2 * i / n), np.pi * (1 + 5**0.5) * i
    unit = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)
    return np.asarray(center) + radius * unit


def box_surface(center, half, per_axis=121):
    grid = np.linspace(-1, 1, per_axis)
    a, b = np.meshgrid(grid, grid, indexing="ij")
    faces = []
    for axis in range(3):
        for side in (-1.0, 1.0):
            face = np.zeros(a.shape + (3,))
            others = [k for k in range(3) if k != axis]
            face[..., axis] = side
            face[..., others[0]], face[..., others[1]] = a, b
            faces.append(face.reshape(-1, 3))
    return np.asarray(center) + np.concatenate(faces) * np.asarray(half)


def nearest_sample(surface, points):
    return np.array([np.min(np.linalg.norm(surface - p, axis=1)) for p in points])


def test_sphere_matches_brute_force(rng):
    sphere = tdmp.Sphere(center=(0.2, -0.4, 1.0), radius=0.7)
    points = rng.uniform(-2, 2, size=(120, 3))
    inside = np.linalg.norm(points - sphere.center, axis=1) < 0.7
    brute = nearest_sample(sphere_surface(sphere.center, 0.7), points)
    np.testing.assert_allclose(sphere.signed_distance(points),
                               np.where(inside, -brute, brute), atol=5e-3)


def test_box_matches_brute_force_at_faces_edges_and_corners(rng):
    box = tdmp.Box(center=(0.5, 0.0, -0.3), half_extents=(0.4, 0.2, 0.6))
    points = np.concatenate([
        rng.uniform(-1.5, 1.5, size=(150, 3)),
        box.center + rng.uniform(-1, 1, size=(50, 3)) * np.array([0.4, 0.2, 0.6]),  # inside
        box.center + np.array([[0.9, 0.7, 0.0], [0.9, 0.7, 1.5], [-0.41, 0.0, 0.0]]),
    ])
    half = np.array(box.half_extents)
    inside = np.all(np.abs(points - box.center) < half, axis=1)
    brute = nearest_sample(box_surface(box.center, half), points)
    spacing = 2 * half.max() / 120
    np.testing.assert_allclose(box.signed_distance(points), np.where(inside, -brute, brute),
                               atol=spacing)
    # the closed forms at a corner and an edge
    corner = np.array(box.center) + half + np.array([0.3, 0.4, 0.0])
    assert box.signed_distance(corner) == pytest.approx(0.5, abs=1e-6)
    edge = np.array(box.center) + np.array([0.4 + 0.6, 0.2 + 0.8, 0.1])
    assert box.signed_distance(edge) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("obstacle", [
    tdmp.Circle(center=(0.3, -0.2), radius=0.8),
    tdmp.Ellipse(center=(1.0, 2.0), radii=(2.0, 0.5), angle=0.4),
    tdmp.Ellipse(center=(-0.5, 0.0), radii=(0.3, 1.5), angle=-1.1),
    tdmp.Sphere(center=(0.3, -0.2, 0.5), radius=0.8),
    tdmp.Box(center=(0.1, 0.2, -0.3), half_extents=(1.0, 0.5, 0.7)),
    tdmp.Box(center=(0.1, 0.2, -0.3), half_extents=(1.0, 0.5, 0.7),
             rotation=(0.8, 0.2, -0.4, np.sqrt(1 - 0.84))),
    tdmp.Box(center=(0.4, -0.1), half_extents=(1.2, 0.3)),
    tdmp.Box(center=(0.4, -0.1), half_extents=(1.2, 0.3), angle=0.7),
    tdmp.Capsule(start=(-0.5, 0.2), end=(1.0, 0.8), radius=0.4),
    tdmp.Capsule(start=(-0.5, 0.2, 0.1), end=(1.0, 0.8, -0.6), radius=0.4),
])
def test_gradient_matches_finite_differences_and_casadi(rng, obstacle):
    dim = obstacle.dim
    points = rng.uniform(-3, 3, size=(60, dim))
    grad = obstacle.gradient(points)
    h = 1e-6
    for j in range(dim):
        step = np.zeros(dim)
        step[j] = h
        fd = (obstacle.signed_distance(points + step) - obstacle.signed_distance(points - step))
        np.testing.assert_allclose(grad[:, j], fd / (2 * h), atol=1e-6)
    coords = [ca.SX.sym(f"x{i}") for i in range(dim)]
    dist = obstacle.signed_distance_casadi(*coords)
    f = ca.Function("f", coords, [dist, ca.jacobian(dist, ca.vertcat(*coords))])
    for p, g in zip(points, grad):
        value, jac = f(*p)
        assert float(value) == pytest.approx(float(obstacle.signed_distance(p)), abs=1e-12)
        np.testing.assert_allclose(np.asarray(jac).ravel(), g, atol=1e-9)
    # on the boundary the gradient is the outward unit normal, in CasADi as in numpy
    assert np.allclose(np.linalg.norm(grad, axis=1), 1.0, atol=1e-6)


def test_min_signed_distance_over_several_obstacles():
    obstacles = [tdmp.Circle((0, 0), 1.0), tdmp.Circle((5, 0), 1.0)]
    points = np.array([[2.0, 0.0], [4.5, 0.0], [10.0, 0.0]])
    np.testing.assert_allclose(tdmp.min_signed_distance(obstacles, points), [1.0, -0.5, 4.0],
                               atol=1e-6)
    assert np.all(np.isinf(tdmp.min_signed_distance([], points)))


def test_rotated_rectangle_matches_brute_force(rng):
    """The rectangle's distance against its boundary sampled every 5e-5, inside and out;
    the rotation as an angle or as the matrix gives the same box."""
    half, angle = np.array([1.2, 0.3]), 0.7
    box = tdmp.Box(center=(0.4, -0.1), half_extents=half, angle=angle)
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, -s], [s, c]])
    same = tdmp.Box(center=(0.4, -0.1), half_extents=half, rotation=rotation)
    t = np.linspace(-1, 1, 48_001)
    edges = [np.stack([np.full_like(t, side), t], 1) if axis == 0 else
             np.stack([t, np.full_like(t, side)], 1) for axis in (0, 1) for side in (-1, 1)]
    boundary = np.concatenate(edges) * half @ rotation.T + box.center
    points = np.concatenate([rng.uniform(-2.5, 2.5, size=(300, 2)),
                             box.center + rng.uniform(-1, 1, size=(80, 2)) * half @ rotation.T])

    def inside(p):
        local = (p - box.center) @ rotation
        return np.all(np.abs(local) < half, axis=1)

    expected = brute_force_distance(boundary, inside, points)
    np.testing.assert_allclose(box.signed_distance(points), expected, atol=1e-4)
    np.testing.assert_allclose(same.signed_distance(points), expected, atol=1e-4)


def test_capsule_matches_brute_force(rng):
    """The distance to a segment sampled every 1e-5 of its length, minus the radius."""
    capsule = tdmp.Capsule(start=(-0.5, 0.2, 0.1), end=(1.0, 0.8, -0.6), radius=0.4)
    a, b = np.array(capsule.start), np.array(capsule.end)
    segment = a + np.linspace(0, 1, 100_001)[:, None] * (b - a)
    points = rng.uniform(-2, 2, size=(200, 3))
    brute = np.array([np.min(np.linalg.norm(segment - p, axis=1)) for p in points]) - 0.4
    np.testing.assert_allclose(capsule.signed_distance(points), brute, atol=2e-5)
    assert capsule.center == pytest.approx((0.25, 0.5, -0.25))


@needs_robots
def test_3d_distances_match_coal(rng):
    """Sphere, rotated boxes and capsules against coal's GJK/EPA distances (a sphere of
    radius 0.05 at each point: its distance plus 0.05), outside and inside."""
    import coal
    from scipy.spatial.transform import Rotation

    def coal_distance(shape, rotation, translation, point):
        return 0.05 + coal.distance(shape, coal.Transform3s(rotation, translation),
                                    coal.Sphere(0.05), coal.Transform3s(np.eye(3), point),
                                    coal.DistanceRequest(), coal.DistanceResult())

    turn = Rotation.from_euler("xyz", [0.3, -0.5, 0.8])
    x, y, z, w = turn.as_quat()
    a, b = np.array([0.1, -0.3, 0.2]), np.array([0.5, 0.6, -0.4])
    axis = (b - a) / np.linalg.norm(b - a)
    onto = Rotation.align_vectors([axis], [[0.0, 0.0, 1.0]])[0].as_matrix()
    cases = [
        (tdmp.Sphere((0.2, -0.1, 0.3), 0.6), coal.Sphere(0.6), np.eye(3), (0.2, -0.1, 0.3)),
        (tdmp.Box((0.1, 0.2, -0.3), (0.5, 0.2, 0.3), rotation=(w, x, y, z)),
         coal.Box(1.0, 0.4, 0.6), turn.as_matrix(), (0.1, 0.2, -0.3)),
        (tdmp.Box((0.1, 0.2, -0.3), (0.5, 0.2, 0.3), rotation=turn.as_matrix()),
         coal.Box(1.0, 0.4, 0.6), turn.as_matrix(), (0.1, 0.2, -0.3)),
        (tdmp.Capsule(a, b, 0.25), coal.Capsule(0.25, float(np.linalg.norm(b - a))), onto,
         (a + b) / 2),
    ]
    points = np.concatenate([rng.uniform(-1.5, 1.5, size=(150, 3)),
                             rng.uniform(-0.1, 0.1, size=(20, 3)) + (a + b) / 2])
    for obstacle, shape, rotation, translation in cases:
        expected = [coal_distance(shape, rotation, np.asarray(translation), p) for p in points]
        np.testing.assert_allclose(obstacle.signed_distance(points), expected, atol=2e-6)


@pytest.mark.parametrize("make, match", [
    (lambda: tdmp.Box((0, 0, 0), (1, 1, 1), rotation=(1.0, 0.5, 0.0, 0.0)), "unit norm"),
    (lambda: tdmp.Box((0, 0, 0), (1, 1, 1), rotation=np.diag([1.0, 1.0, -1.0])),
     "not a rotation"),
    (lambda: tdmp.Box((0, 0, 0), (1, 1, 1), angle=0.3), "angle"),
    (lambda: tdmp.Box((0, 0), (1, 1), angle=0.3, rotation=np.eye(2)), "not both"),
    (lambda: tdmp.Box((0, 0), (1, 1), rotation=np.eye(3)), "2x2"),
    (lambda: tdmp.Box((0, 0, 0, 0), (1, 1, 1, 1)), "Box center"),
    (lambda: tdmp.Capsule((0, 0), (0, 0), 1.0), "zero length"),
    (lambda: tdmp.Capsule((0, 0), (1, 0, 0), 1.0), "Capsule end"),
    (lambda: tdmp.Capsule((0, 0), (1, 0), 0.0), "Capsule radius"),
    (lambda: tdmp.Capsule((0, 0, 0), (1, 0, 0), 1.0).signed_distance(np.zeros(2)), "points"),
])
def test_bad_new_shapes(make, match):
    with pytest.raises(tdmp.TdmpError, match=match):
        make()


def test_obstacles_of_one_dimension_per_task():
    from tdmp.geometry.distances import check_obstacles

    planar = [tdmp.Circle((0, 0), 1), tdmp.Box((2, 0), (1, 1)), tdmp.Capsule((0, 3), (1, 3), 1)]
    assert check_obstacles(planar, None) == planar
    with pytest.raises(tdmp.TdmpError, match=r"obstacles\[1\]: expected a planar .* got a "
                                             r"3-D Box .*all be planar or all 3-D"):
        check_obstacles([tdmp.Circle((0, 0), 1), tdmp.Box((2, 0, 0), (1, 1, 1))], None)
    with pytest.raises(tdmp.TdmpError, match=r"obstacles\[0\]: expected a 3-D .* got Ellipse"):
        check_obstacles([tdmp.Ellipse((0, 0), (1, 2))], 3)
    with pytest.raises(tdmp.TdmpError, match="4-D"):
        check_obstacles([tdmp.Circle((0, 0), 1)], 4)


@pytest.mark.parametrize("make, match", [
    (lambda: tdmp.Circle((0, 0), -1), "Circle radius"),
    (lambda: tdmp.Circle((0, 0, 0), 1), "Circle center"),
    (lambda: tdmp.Ellipse((0, 0), (1, 0)), "Ellipse radii"),
    (lambda: tdmp.Ellipse((0, np.nan), (1, 1)), "Ellipse center"),
    (lambda: tdmp.Circle((0, 0), 1).signed_distance(np.zeros(3)), "points"),
    (lambda: tdmp.Sphere((0, 0), 1), "Sphere center"),
    (lambda: tdmp.Box((0, 0, 0), (1, 0, 1)), "Box half_extents"),
    (lambda: tdmp.Box((0, 0, 0), (1, 1, 1)).signed_distance(np.zeros(2)), "points"),
    (lambda: tdmp.min_signed_distance([tdmp.Circle((0, 0), 1), tdmp.Sphere((0, 0, 0), 1)],
                                      np.zeros(2)), "mixed"),
])
def test_bad_obstacles(make, match):
    with pytest.raises(tdmp.TdmpError, match=match):
        make()


@pytest.mark.parametrize("shape", [(7, 1), (1, 5), (3, 4)])
def test_ellipse_casadi_distance_is_elementwise_with_the_inline_graphs_derivatives(rng, shape):
    """The ellipse's mapped SX function on MX arguments of any shape gives numpy's distance
    elementwise, and its gradient and Hessian are those of the Newton steps written out in
    the MX graph (the base class's signed_distance_casadi)."""
    ellipse = tdmp.Ellipse(center=(1.0, 2.0), radii=(0.4, 2.0), angle=0.4)
    x, y = ca.MX.sym("x", *shape), ca.MX.sym("y", *shape)
    mapped = ellipse.signed_distance_casadi(x, y)
    inline = tdmp.Obstacle.signed_distance_casadi(ellipse, x, y)
    assert mapped.shape == shape
    variables = ca.vertcat(ca.vec(x), ca.vec(y))
    weights = rng.normal(size=shape)
    derivatives = ca.Function("d", [x, y], [
        expr for d in (mapped, inline)
        for expr in (d, ca.gradient(ca.dot(ca.DM(weights), d), variables),
                     ca.hessian(ca.dot(ca.DM(weights), d), variables)[0])])
    px, py = rng.uniform(-2, 4, size=shape), rng.uniform(-1, 5, size=shape)
    values = [np.asarray(v) for v in derivatives(px, py)]
    expected = ellipse.signed_distance(np.stack([px, py], axis=-1))
    np.testing.assert_allclose(values[0], expected, atol=1e-12)
    for ours, theirs in zip(values[:3], values[3:]):
        np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9)


def test_batched_distances_are_the_per_obstacle_ones(rng):
    """min_signed_distance_each (ellipses of all paths in one pass) and
    distance_and_gradient (one pass for both) give exactly what one obstacle and one path
    at a time give."""
    from tdmp.geometry.distances import min_signed_distance_each

    # Half-axes whose ratio squared rounds differently by pow and by x * x (a reviewer's
    # find: the batch once squared an array, one obstacle a float).
    lists = [[tdmp.Ellipse((0.0, 0.0), (6.957038037755682, 1.0))]]
    for _ in range(29):
        obstacles = []
        for _ in range(rng.integers(0, 3)):
            if rng.random() < 0.6:
                obstacles.append(tdmp.Ellipse(rng.normal(size=2), rng.uniform(0.1, 3, size=2),
                                              rng.normal()))
            else:
                obstacles.append(tdmp.Circle(rng.normal(size=2), rng.uniform(0.1, 2)))
        lists.append(obstacles)
    paths = rng.normal(size=(30, 25, 2)) * 2
    expected = np.stack([tdmp.min_signed_distance(o, p) for o, p in zip(lists, paths)])
    np.testing.assert_array_equal(min_signed_distance_each(lists, paths), expected)
    for obstacle in [o for group in lists for o in group][:10]:
        distance, gradient = obstacle.distance_and_gradient(paths)
        np.testing.assert_array_equal(distance, obstacle.signed_distance(paths))
        np.testing.assert_array_equal(gradient, obstacle.gradient(paths))


def test_stacked_balls_give_each_balls_own_distance_and_gradient(rng):
    """Ball.stacked (the certificate's moving circles and spheres, one call per batch): row
    b is exactly what ball b gives at its own points; a mixed or empty list is refused."""
    for kind, dim in ((tdmp.Circle, 2), (tdmp.Sphere, 3)):
        balls = [kind(tuple(rng.normal(size=dim)), float(rng.uniform(0.1, 2)))
                 for _ in range(7)]
        points = rng.normal(size=(7, 11, dim)) * 2
        points[3, 4] = balls[3].center                  # at a center: the smoothed gradient
        distance, gradient = kind.stacked(balls).distance_and_gradient(points)
        for b, ball in enumerate(balls):
            own_distance, own_gradient = ball.distance_and_gradient(points[b])
            np.testing.assert_array_equal(distance[b], own_distance)
            np.testing.assert_array_equal(gradient[b], own_gradient)
            assert np.allclose(own_distance,
                               np.linalg.norm(points[b] - ball.center, axis=1) - ball.radius)
    with pytest.raises(tdmp.TdmpError, match="Circle.stacked"):
        tdmp.Circle.stacked([tdmp.Circle((0, 0), 1.0), tdmp.Sphere((0, 0, 0), 1.0)])
    with pytest.raises(tdmp.TdmpError, match="Sphere.stacked"):
        tdmp.Sphere.stacked([])


def test_batched_distances_refuse_what_they_cannot_pair_and_keep_subclasses_own_distance():
    from tdmp.geometry.distances import min_signed_distance_each

    ellipse = tdmp.Ellipse((0.0, 0.0), (2.0, 1.0))
    with pytest.raises(tdmp.TdmpError, match="min_signed_distance_each"):
        min_signed_distance_each([[ellipse]], np.zeros((2, 5, 2)))
    with pytest.raises(tdmp.TdmpError, match="min_signed_distance_each"):
        min_signed_distance_each([[ellipse]] * 3, np.zeros((3, 2)))
    with pytest.raises(tdmp.TdmpError, match="points"):
        min_signed_distance_each([[ellipse]], np.full((1, 5, 2), np.nan))
    with pytest.raises(tdmp.TdmpError, match=r"obstacle_lists\[0\]"):
        min_signed_distance_each([["rock"]], np.zeros((1, 5, 2)))

    class Padded(tdmp.Ellipse):
        def distance_with(self, coords, ops):
            return super().distance_with(coords, ops) - 0.5

    padded = Padded((0.0, 0.0), (2.0, 1.0))
    point = np.array([[[3.0, 0.0]]])
    assert padded.signed_distance(point[0, 0]) == pytest.approx(0.5)
    assert min_signed_distance_each([[padded]], point)[0, 0] == pytest.approx(0.5)
    assert padded.distance_and_gradient(point)[0][0, 0] == pytest.approx(0.5)
    assert float(padded.signed_distance_casadi(3.0, 0.0)) == pytest.approx(0.5)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=1,
                max_size=4))
def test_obstacle_fields_from_python_floats_are_checked_as_from_arrays(values):
    """The fast path for tuples and lists of floats (what obstacle functions build on every
    grid query) accepts and refuses exactly what the array path does, with its messages."""
    def outcome(center):
        try:
            return tdmp.Circle(center=center, radius=1.0)
        except tdmp.TdmpError as exc:
            return str(exc)

    from_array = outcome(np.array(values))
    assert outcome(tuple(values)) == from_array
    assert outcome(list(values)) == from_array
    assert outcome(tuple(np.float64(v) for v in values)) == from_array
