import casadi as ca
import numpy as np
import pytest
from conftest import smooth_demo
from scipy.integrate import solve_ivp

import tdmp


def ode_rollout(dmp, weights, start, goal, times, tau):
    """Independent reference: integrate eq. 1 with a tight-tolerance adaptive solver."""
    d = start.size

    def rhs(t, state):
        x = np.exp(-dmp.alpha * (t - times[0]) / tau)
        phi = np.exp(-dmp.widths * (x - dmp.centers) ** 2)
        scale = (goal - start) if dmp.goal_scaling else 1.0
        forcing = scale * x * (weights @ phi) / phi.sum()
        y, z = state[:d], state[d:]
        acceleration = dmp.stiffness * (goal - y) - dmp.resolved_damping * z + forcing
        return np.concatenate([z, acceleration]) / tau

    sol = solve_ivp(rhs, (times[0], times[-1]), np.concatenate([start, np.zeros(d)]),
                    t_eval=times, rtol=1e-11, atol=1e-12, method="DOP853")
    return sol.y[:d].T, sol.y[d:].T / tau


@pytest.mark.parametrize("goal_scaling", [False, True])
def test_rollout_matches_fine_ode_solve(rng, goal_scaling):
    dmp = tdmp.DMP(n_basis=15, goal_scaling=goal_scaling)
    times = np.linspace(0.0, 2.0, 400)
    w = rng.normal(size=(2, 15)) * 30
    y0, g = np.array([0.5, -1.0]), np.array([2.0, 1.5])
    y, yd, _ = dmp.rollout(w, y0, g, times, derivatives=True)
    y_ref, yd_ref = ode_rollout(dmp, w, y0, g, times, tau=2.0)
    span = np.abs(y_ref).max()
    assert np.abs(y - y_ref).max() < 1e-4 * span
    assert np.abs(yd - yd_ref).max() < 1e-3 * np.abs(yd_ref).max()


def test_rollout_error_shrinks_quadratically_with_substeps(rng):
    times = np.linspace(0.0, 1.0, 50)
    w = rng.normal(size=(1, 10)) * 50
    y0, g = np.zeros(1), np.ones(1)
    ref, _ = ode_rollout(tdmp.DMP(n_basis=10), w, y0, g, times, tau=1.0)
    errors = [np.abs(tdmp.DMP(n_basis=10, substeps=s).rollout(w, y0, g, times) - ref).max()
              for s in (1, 2, 4)]
    assert errors[0] / errors[1] > 3.0 and errors[1] / errors[2] > 3.0


def test_nonuniform_times_match_ode(rng):
    times = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0, 1, 300)]))
    dmp = tdmp.DMP(n_basis=10, substeps=2)
    w = rng.normal(size=(2, 10)) * 20
    y0, g = np.zeros(2), np.array([1.0, -1.0])
    ref, _ = ode_rollout(dmp, w, y0, g, times, tau=1.0)
    assert np.abs(dmp.rollout(w, y0, g, times) - ref).max() < 1e-3


def test_fixed_point_and_convergence(rng):
    dmp = tdmp.DMP(n_basis=10, tau=1.0)
    times = np.linspace(0.0, 6.0, 3000)
    at_rest = dmp.rollout(np.zeros((3, 10)), np.ones(3), np.ones(3), times)
    np.testing.assert_allclose(at_rest, 1.0, atol=1e-12)
    w = rng.normal(size=(3, 10)) * 100
    g = np.array([1.0, -2.0, 3.0])
    y, yd, ydd = dmp.rollout(w, np.zeros(3), g, times, derivatives=True)
    np.testing.assert_allclose(y[-1], g, atol=1e-6)
    assert np.abs(yd[-1]).max() < 1e-5 and np.abs(ydd[-1]).max() < 1e-4


def test_derivatives_are_consistent(rng):
    dmp = tdmp.DMP(n_basis=12, substeps=4)
    times = np.linspace(0.0, 1.0, 2001)
    w = rng.normal(size=(2, 12)) * 20
    y, yd, ydd = dmp.rollout(w, np.zeros(2), np.ones(2), times, derivatives=True)
    dt = times[1] - times[0]
    np.testing.assert_allclose(np.gradient(y, dt, axis=0)[5:-5], yd[5:-5], atol=2e-3)
    np.testing.assert_allclose(np.gradient(yd, dt, axis=0)[5:-5], ydd[5:-5],
                               atol=2e-3 * np.abs(ydd).max())


def test_batch_equals_loop_and_broadcasts(rng):
    dmp = tdmp.DMP(n_basis=8)
    times = np.linspace(0, 1, 60)
    w = rng.normal(size=(4, 3, 2, 8))
    y0 = rng.normal(size=(3, 2))          # broadcasts over the first axis
    g = rng.normal(size=(4, 1, 2))
    batch = dmp.rollout(w, y0, g, times)
    assert batch.shape == (4, 3, 60, 2)
    for i in range(4):
        for j in range(3):
            np.testing.assert_allclose(batch[i, j], dmp.rollout(w[i, j], y0[j], g[i, 0], times),
                                       rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("goal_scaling", [False, True])
def test_casadi_mirror_equals_numpy(rng, goal_scaling):
    dmp = tdmp.DMP(n_basis=6, goal_scaling=goal_scaling)
    times = np.linspace(0, 1, 40)
    w_num, y0, g = rng.normal(size=(2, 6)), rng.normal(size=2), rng.normal(size=2)
    w_sym = ca.SX.sym("w", 2, 6)
    expected = dmp.rollout(w_num, y0, g, times, derivatives=True)
    for order in (0, 1, 2):
        for kind in (ca.SX, ca.MX):
            w_s, y0_s, g_s = kind.sym("w", 2, 6), kind.sym("y0", 2), kind.sym("g", 2)
            f = ca.Function("f", [w_s, y0_s, g_s],
                            [dmp.rollout_casadi(w_s, y0_s, g_s, times, order=order)])
            np.testing.assert_allclose(np.asarray(f(w_num, y0, g)), expected[order],
                                       rtol=1e-12, atol=1e-12)
    # constant start/goal as numpy arrays are accepted too
    f = ca.Function("f", [w_sym], [dmp.rollout_casadi(w_sym, y0, g, times)])
    np.testing.assert_allclose(np.asarray(f(w_num)), expected[0], atol=1e-12)


@pytest.mark.parametrize("n_basis", [20, 25])
def test_imitation_reproduces_own_smooth_demos(rng, n_basis):
    times = np.linspace(0.0, 1.5, 300)
    demos = np.stack([smooth_demo(rng, times) for _ in range(20)])
    dmp = tdmp.DMP(n_basis=n_basis)
    w = dmp.imitate(times, demos)
    assert w.shape == (20, 2, n_basis)
    y = dmp.rollout(w, demos[:, 0], demos[:, -1], times)
    length = np.linalg.norm(np.diff(demos, axis=1), axis=2).sum(axis=1)
    assert np.all(np.abs(y - demos).max(axis=(1, 2)) < 0.01 * length)
    assert np.all(np.linalg.norm(y[:, -1] - demos[:, -1], axis=1) < 0.01 * length)


def test_imitation_recovers_weights_when_goal_is_reached(rng):
    dmp = tdmp.DMP(n_basis=10, tau=1.0, regularization=0.0)
    times = np.linspace(0, 5, 1000)
    w = rng.normal(size=(2, 10)) * 40
    g = np.array([1.0, 2.0])
    y = dmp.rollout(w, np.zeros(2), g, times)
    np.testing.assert_allclose(y[-1], g, atol=1e-8)
    np.testing.assert_allclose(dmp.imitate(times, y), w, rtol=1e-5, atol=1e-5)
    assert dmp.imitate(times, np.stack([y, y])).shape == (2, 2, 10)


def test_goal_scaling_round_trip_and_degenerate_goal(rng):
    dmp = tdmp.DMP(n_basis=20, goal_scaling=True)
    times = np.linspace(0, 1, 200)
    demo = smooth_demo(rng, times)
    w = dmp.imitate(times, demo)
    np.testing.assert_allclose(dmp.rollout(w, demo[0], demo[-1], times), demo, atol=0.01)
    closed = demo.copy()
    closed[-1] = closed[0]
    with pytest.raises(tdmp.TdmpError, match="goal == start"):
        dmp.imitate(times, closed)


@pytest.mark.parametrize("kwargs, match", [
    ({"n_basis": 0}, "n_basis"), ({"n_basis": 2.5}, "n_basis"), ({"stiffness": -1}, "stiffness"),
    ({"alpha": float("nan")}, "alpha"), ({"tau": 0}, "tau"), ({"goal_scaling": "yes"}, "goal_"),
    ({"substeps": 0}, "substeps"),
])
def test_bad_settings(kwargs, match):
    with pytest.raises(tdmp.TdmpError, match=match):
        tdmp.DMP(**kwargs)


def test_unknown_setting_is_rejected():
    with pytest.raises(TypeError, match="n_basi"):
        tdmp.DMP(n_basi=3)


def test_bad_inputs_name_the_argument():
    dmp = tdmp.DMP(n_basis=5)
    t = np.linspace(0, 1, 10)
    with pytest.raises(tdmp.TdmpError, match="times: must be strictly increasing"):
        dmp.imitate(t[::-1], np.zeros((10, 2)))
    with pytest.raises(tdmp.TdmpError, match="times: need at least 2"):
        dmp.imitate([0.0], np.zeros((1, 2)))
    with pytest.raises(tdmp.TdmpError, match="trajectories: contains NaN"):
        dmp.imitate(t, np.full((10, 2), np.nan))
    with pytest.raises(tdmp.TdmpError, match="trajectories: has 9 samples"):
        dmp.imitate(t, np.zeros((9, 2)))
    with pytest.raises(tdmp.TdmpError, match="weights: expected shape"):
        dmp.rollout(np.zeros((2, 4)), np.zeros(2), np.zeros(2), t)
    with pytest.raises(tdmp.TdmpError, match="goal: expected shape"):
        dmp.rollout(np.zeros((2, 5)), np.zeros(2), np.zeros(3), t)
    with pytest.raises(tdmp.TdmpError, match="do not broadcast"):
        dmp.rollout(np.zeros((3, 2, 5)), np.zeros((4, 2)), np.zeros(2), t)
    with pytest.raises(tdmp.TdmpError, match="start: expected numbers"):
        dmp.rollout(np.zeros((2, 5)), "ab", np.zeros(2), t)


@pytest.mark.parametrize("goal_scaling", [False, True])
def test_arrive_ends_at_rest_at_the_goal_with_the_least_change_of_the_path(rng, goal_scaling):
    """DMP.arrive against an independent solve: the KKT system of min sum_t |y_t - y'_t|^2
    subject to y'_T = g and v'_T = 0, with the end state from the ODE reference."""
    dmp = tdmp.DMP(n_basis=12, goal_scaling=goal_scaling, regularization=0.0)
    times = np.linspace(0.0, 1.0, 120)
    weights = rng.normal(size=(3, 2, 12)) * 200
    start, goal = rng.normal(size=(3, 2)), rng.normal(size=(3, 2)) + 3.0
    arrived = dmp.arrive(weights, start, goal, times)
    positions, velocities = dmp.rollout(arrived, start, goal, times, derivatives=True)[:2]
    np.testing.assert_allclose(positions[:, -1], goal, atol=1e-10)
    np.testing.assert_allclose(velocities[:, -1], 0.0, atol=1e-9)
    # the end state of the ODE itself (not the map's), to the map's discretisation error
    # (second order in the step): arrival is a property of the movement
    y, v = ode_rollout(dmp, arrived[0], start[0], goal[0], times, 1.0)
    extent = np.abs(y).max()
    assert np.abs(y[-1] - goal[0]).max() < 1e-4 * extent
    assert np.abs(v[-1]).max() < 1e-3 * np.abs(v).max()
    # least change: KKT of the equality-constrained least squares, per movement and dimension
    # responses to unit (scaled) weights: the same DMP without the scaling
    plain = tdmp.DMP(n_basis=12, regularization=0.0)
    basis = np.array([plain.rollout(np.eye(12)[i][None], np.zeros(1), np.zeros(1), times)[:, 0]
                      for i in range(12)]).T                      # (T, n): position per weight
    speed = np.array([plain.rollout(np.eye(12)[i][None], np.zeros(1), np.zeros(1), times,
                                    derivatives=True)[1][-1, 0] for i in range(12)])
    rows = np.stack([basis[-1], speed])
    for m in range(3):
        for j in range(2):
            scale = goal[m, j] - start[m, j] if goal_scaling else 1.0
            raw_position, raw_velocity = dmp.rollout(weights[m], start[m], goal[m], times,
                                                     derivatives=True)[:2]
            miss = np.array([goal[m, j] - raw_position[-1, j], -raw_velocity[-1, j]])
            kkt = np.block([[basis.T @ basis, rows.T], [rows, np.zeros((2, 2))]])
            change = np.linalg.solve(kkt, np.concatenate([np.zeros(12), miss]))[:12]
            np.testing.assert_allclose(arrived[m, j] - weights[m, j], change / scale,
                                       rtol=1e-6, atol=1e-6 * np.abs(change).max())
    # weights that already arrive are kept
    np.testing.assert_allclose(dmp.arrive(arrived, start, goal, times), arrived,
                               rtol=1e-10, atol=1e-8)


def test_arrive_broadcasts_as_rollout_and_leaves_a_degenerate_scaled_dimension(rng):
    dmp = tdmp.DMP(n_basis=6, goal_scaling=True)
    times = np.linspace(0.0, 1.0, 50)
    weights = rng.normal(size=(4, 2, 6))
    start = np.array([0.0, 1.0])
    goal = np.array([2.0, 1.0])            # no movement in dimension 1: forcing has no effect
    arrived = dmp.arrive(weights, start, goal, times)
    assert arrived.shape == (4, 2, 6)
    np.testing.assert_array_equal(arrived[:, 1], weights[:, 1])
    np.testing.assert_allclose(dmp.rollout(arrived, start, goal, times)[:, -1, 0], 2.0,
                               atol=1e-10)
    with pytest.raises(tdmp.TdmpError, match="weights: expected shape"):
        dmp.arrive(np.zeros((2, 5)), start, goal, times)
    with pytest.raises(tdmp.TdmpError, match="start: expected shape"):
        dmp.arrive(weights, np.zeros(3), goal, times)
