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
    dmp = tdmp.DMP(n_basis=10, tau=1.0, regularisation=0.0)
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
    dmp = tdmp.DMP(n_basis=12, goal_scaling=goal_scaling, regularisation=0.0)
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
    plain = tdmp.DMP(n_basis=12, regularisation=0.0)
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


def _scipy_rollout_matrix(dmp, times):
    """The rollout map as tdmp built it until issue 31: scipy.linalg.expm for the
    discretisation, the input response by scipy.signal.lfilter of ss2tf's transfer function."""
    from scipy.linalg import expm
    from scipy.signal import lfilter, ss2tf

    from tdmp import dmp as module

    def discretise(stiffness, damping, tau, step):
        system = np.zeros((3, 3))
        system[:2, :2] = np.array([[0.0, 1.0], [-stiffness, -damping]]) / tau
        system[1, 2] = 1.0 / tau
        transition = expm(system * step)
        return transition[:2, :2], transition[:2, 2]

    def simulate(transition, gain, initial, inputs):
        n = inputs.shape[0]
        numerators, denominator = ss2tf(transition, gain[:, None], np.eye(2), np.zeros((2, 1)))
        padded = np.vstack([inputs, np.zeros((1, inputs.shape[1]))])
        forced = np.stack([lfilter(numerators[r], denominator, padded, axis=0)
                           for r in range(2)], axis=1)
        powers = np.stack([np.linalg.matrix_power(transition, k) for k in range(n + 1)])
        return forced + powers @ initial

    saved = module.discretise, module._simulate_uniform
    module.discretise, module._simulate_uniform = discretise, simulate
    try:
        return tdmp.DMP(**dmp.get_params()).rollout_map(times).matrix
    finally:
        module.discretise, module._simulate_uniform = saved


def _extended_precision_matrix(dmp, times):
    """The rollout map from the same discretisation (tdmp's ``discretise``), the recursion
    s_{k+1} = A s_k + b u_k run step by step in long double, velocities and accelerations
    from it as :meth:`tdmp.DMP._build_map` forms them: the map without the rounding of any
    fast method."""
    from tdmp import dmp as module

    rel = times - times[0]
    tau, n, sub = dmp.tau_for(times), dmp.n_basis, dmp.substeps
    stiffness, damping = dmp.stiffness, dmp.resolved_damping
    step = float(rel[1] - rel[0]) / sub
    midpoints = (rel[:-1, None] + (np.arange(sub) + 0.5) * step).ravel()
    inputs = np.zeros((midpoints.size, n + 2))
    inputs[:, 1] = stiffness
    inputs[:, 2:] = dmp.forcing_basis(np.exp(-dmp.alpha * midpoints / tau))
    transition, gain = module.discretise(stiffness, damping, tau, step)
    a, b = transition.astype(np.longdouble), gain.astype(np.longdouble)
    state = np.zeros((2, n + 2), dtype=np.longdouble)
    state[0, 0] = 1.0
    states = [state]
    for u in inputs.astype(np.longdouble):
        states.append(a @ states[-1] + b[:, None] * u[None, :])
    states = np.stack(states)[::sub]
    position, velocity = states[:, 0], states[:, 1]
    forcing = np.zeros((times.size, n + 2), dtype=np.longdouble)
    forcing[:, 1] = stiffness
    forcing[:, 2:] = dmp.forcing_basis(np.exp(-dmp.alpha * rel / tau))
    acceleration = (forcing - stiffness * position - damping * velocity) / (tau * tau)
    stacked = np.stack([position, velocity / tau, acceleration])
    return np.concatenate([stacked[:, :, 2:], stacked[:, :, :2]], axis=2)


#: DMP settings and sample counts: the shipped problems' (20 basis functions, 120-200
#: samples), stiff ones, undamped ones with substeps, and long horizons.
MAP_CASES = [({"n_basis": 20}, 200), ({"n_basis": 20}, 120), ({"n_basis": 15}, 150),
             ({"n_basis": 10, "stiffness": 1e4, "substeps": 2}, 60),
             ({"n_basis": 5, "damping": 0.0, "substeps": 3}, 101), ({"n_basis": 25}, 1000),
             ({"n_basis": 30, "stiffness": 25.0, "damping": 3.0, "tau": 2.0}, 5000)]


@pytest.mark.parametrize("settings, steps", MAP_CASES)
def test_rollout_map_is_the_recursion_to_rounding(settings, steps):
    """Built with numpy alone (a fresh process no longer imports scipy.signal and
    scipy.linalg for it, issue 31): every derivative order within 1e-13 of its largest
    entry of the recursion in long double, up to 5000 samples."""
    dmp = tdmp.DMP(**settings)
    times = np.linspace(0.0, settings.get("tau", 1.0), steps)
    ours, exact = dmp.rollout_map(times).matrix, _extended_precision_matrix(dmp, times)
    for order in range(3):
        scale = float(np.abs(exact[order]).max())
        assert float(np.abs(ours[order] - exact[order]).max()) <= 1e-13 * scale


@pytest.mark.parametrize("settings, steps", MAP_CASES)
def test_rollout_map_is_scipys_within_scipys_own_error(settings, steps):
    """The map scipy built (lfilter of ss2tf's transfer function, expm) and this one agree
    to 1e-12 of the largest entry, or where they differ more (1.1e-12 to 2.5e-12 on the
    shipped problems' sizes, 6e-11 at 1000 samples, 4e-9 at 5000), by scipy's own error
    against the long-double recursion, not this map's."""
    dmp = tdmp.DMP(**settings)
    times = np.linspace(0.0, settings.get("tau", 1.0), steps)
    ours, theirs = dmp.rollout_map(times).matrix, _scipy_rollout_matrix(dmp, times)
    exact = _extended_precision_matrix(dmp, times)
    for order in range(3):
        scale = float(np.abs(exact[order]).max())
        difference = float(np.abs(ours[order] - theirs[order]).max()) / scale
        theirs_off = float(np.abs(theirs[order] - exact[order]).max()) / scale
        assert difference <= max(1e-12, theirs_off + 1e-13)


@pytest.mark.parametrize("stiffness, damping, step", [
    (100.0, 20.0, 1e-3), (100.0, 20.0, 1 / 199), (1e4, 200.0, 1 / 118), (1e4, 200.0, 0.05),
    (25.0, 0.0, 0.3), (400.0, 40.0, 0.02), (1e6, 2000.0, 0.01)])
def test_discretisation_is_scipys(stiffness, damping, step):
    """The exact discretisation by a numpy matrix exponential (Taylor, scaling and
    squaring) is scipy.linalg.expm's to 1e-12, stiff systems included."""
    from scipy.linalg import expm

    from tdmp.dmp import _expm

    matrix = np.array([[0.0, 1.0, 0.0], [-stiffness, -damping, 1.0], [0.0, 0.0, 0.0]]) * step
    expected = expm(matrix)
    assert np.abs(_expm(matrix) - expected).max() <= 1e-12 * np.abs(expected).max()
