import casadi as ca
import numpy as np
import pytest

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


@pytest.mark.parametrize("angle", [0.0, 0.7, -2.0])
def test_ellipse_is_a_lower_bound_with_exact_sign(rng, angle):
    e = tdmp.Ellipse(center=(0.5, 1.0), radii=(3.0, 1.0), angle=angle)
    boundary = ellipse_boundary(e)
    c, s = np.cos(angle), np.sin(angle)

    def inside(p):
        d = p - e.center
        u, v = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
        return (u / 3.0) ** 2 + v**2 < 1.0

    points = rng.uniform(-6, 6, size=(200, 2))
    bound, exact = e.signed_distance(points), brute_force_distance(boundary, inside, points)
    assert np.all(np.sign(bound) == np.sign(exact))
    outside = exact > 0
    assert np.all(bound[outside] <= exact[outside] + 1e-4)
    # exact along the minor axis, too small by min/max radius along the major axis
    minor = e.center + np.array([-s, c]) * 2.5
    major = e.center + np.array([c, s]) * 4.5
    assert e.signed_distance(minor) == pytest.approx(1.5, abs=1e-6)
    assert e.signed_distance(major) == pytest.approx(1.5 / 3.0, abs=1e-6)


@pytest.mark.parametrize("obstacle", [
    tdmp.Circle(center=(0.3, -0.2), radius=0.8),
    tdmp.Ellipse(center=(1.0, 2.0), radii=(2.0, 0.5), angle=0.4),
])
def test_gradient_matches_finite_differences_and_casadi(rng, obstacle):
    points = rng.uniform(-3, 3, size=(50, 2))
    grad = obstacle.gradient(points)
    h = 1e-6
    for j in range(2):
        step = np.zeros(2)
        step[j] = h
        fd = (obstacle.signed_distance(points + step) - obstacle.signed_distance(points - step))
        np.testing.assert_allclose(grad[:, j], fd / (2 * h), atol=1e-6)
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    dist = obstacle.signed_distance_casadi(x, y)
    f = ca.Function("f", [x, y], [dist, ca.jacobian(dist, ca.vertcat(x, y))])
    for p, g in zip(points, grad):
        value, jac = f(p[0], p[1])
        assert float(value) == pytest.approx(float(obstacle.signed_distance(p)), abs=1e-12)
        np.testing.assert_allclose(np.asarray(jac).ravel(), g, atol=1e-12)


def test_min_signed_distance_over_several_obstacles():
    obstacles = [tdmp.Circle((0, 0), 1.0), tdmp.Circle((5, 0), 1.0)]
    points = np.array([[2.0, 0.0], [4.5, 0.0], [10.0, 0.0]])
    np.testing.assert_allclose(tdmp.min_signed_distance(obstacles, points), [1.0, -0.5, 4.0],
                               atol=1e-6)
    assert np.all(np.isinf(tdmp.min_signed_distance([], points)))


@pytest.mark.parametrize("make, match", [
    (lambda: tdmp.Circle((0, 0), -1), "Circle radius"),
    (lambda: tdmp.Circle((0, 0, 0), 1), "Circle center"),
    (lambda: tdmp.Ellipse((0, 0), (1, 0)), "Ellipse radii"),
    (lambda: tdmp.Ellipse((0, np.nan), (1, 1)), "Ellipse center"),
    (lambda: tdmp.Circle((0, 0), 1).signed_distance(np.zeros(3)), "points"),
])
def test_bad_obstacles(make, match):
    with pytest.raises(tdmp.TdmpError, match=match):
        make()
