import casadi as ca
import numpy as np
import pytest

import tdmp


@pytest.mark.parametrize("elbow", ["up", "down"])
def test_two_link_ik_round_trip(rng, elbow):
    arm = tdmp.PlanarArm(link_lengths=(1.0, 0.7))
    radius = rng.uniform(0.35, 1.65, 500)
    angle = rng.uniform(-np.pi, np.pi, 500)
    points = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    q = arm.inverse(points, elbow=elbow)
    np.testing.assert_allclose(arm.forward(q), points, atol=1e-10)
    assert np.all(q[:, 1] <= 0) if elbow == "up" else np.all(q[:, 1] >= 0)


def test_forward_is_the_sum_of_links():
    arm = tdmp.PlanarArm(link_lengths=(2.0, 1.0, 0.5))
    np.testing.assert_allclose(arm.forward([0.0, 0.0, 0.0]), [3.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(arm.forward([np.pi / 2, -np.pi / 2, np.pi]), [0.5, 2.0],
                               atol=1e-12)


def test_joint_positions_are_the_links_ends(rng):
    """The drawing's polyline: the base, each joint, the end effector; every link as long
    as it is, the last point the forward kinematics."""
    arm = tdmp.PlanarArm(link_lengths=(2.0, 1.0, 0.5))
    np.testing.assert_allclose(arm.joint_positions([np.pi / 2, -np.pi / 2, np.pi]),
                               [[0.0, 0.0], [0.0, 2.0], [1.0, 2.0], [0.5, 2.0]], atol=1e-12)
    q = rng.uniform(-np.pi, np.pi, size=(4, 6, 3))
    points = arm.joint_positions(q)
    assert points.shape == (4, 6, 4, 2)
    np.testing.assert_allclose(points[..., -1, :], arm.forward(q), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.diff(points, axis=-2), axis=-1),
                               np.broadcast_to([2.0, 1.0, 0.5], (4, 6, 3)), atol=1e-12)


def test_jacobian_matches_finite_differences_and_casadi(rng):
    arm = tdmp.PlanarArm(link_lengths=(1.0, 0.8, 0.3))
    q = rng.uniform(-np.pi, np.pi, size=(20, 3))
    jac = arm.jacobian(q)
    h = 1e-6
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        np.testing.assert_allclose(jac[..., k], (arm.forward(q + step) - arm.forward(q - step))
                                   / (2 * h), atol=1e-8)
    sym = ca.SX.sym("q", 1, 3)
    x, y = arm.forward_casadi(sym)
    f = ca.Function("f", [sym], [ca.vertcat(x, y), ca.jacobian(ca.vertcat(x, y), sym)])
    for qi, ji in zip(q, jac):
        pos, j = f(qi)
        np.testing.assert_allclose(np.asarray(pos).ravel(), arm.forward(qi), atol=1e-12)
        np.testing.assert_allclose(np.asarray(j), ji, atol=1e-12)


def test_numeric_ik_for_three_links():
    arm = tdmp.PlanarArm(link_lengths=(1.0, 1.0, 0.5))
    target = np.array([[1.2, 0.9], [0.3, 1.8]])
    q = arm.inverse(target, initial=[0.3, 0.5, 0.2])
    np.testing.assert_allclose(arm.forward(q), target, atol=1e-9)
    with pytest.raises(tdmp.TdmpError, match="needs `initial`"):
        arm.inverse(target)


def test_ik_errors():
    arm = tdmp.PlanarArm(link_lengths=(1.0, 1.0))
    with pytest.raises(tdmp.TdmpError, match="out of reach"):
        arm.inverse([[1.0, 0.0], [3.0, 0.0]])
    with pytest.raises(tdmp.TdmpError, match="elbow"):
        arm.inverse([1.0, 0.0], elbow="sideways")
    with pytest.raises(tdmp.TdmpError, match="link_lengths"):
        tdmp.PlanarArm(link_lengths=(1.0, -1.0))
    with pytest.raises(tdmp.TdmpError, match="joint angles"):
        arm.forward(np.zeros(3))
