import cvxpy as cp
import numpy as np
import pytest
from helpers import CIRCLE, brute_clearance, dense_clearance, straight_problem
from helpers import REFINEMENT_TIMES as TIMES

import tdmp
from tdmp.app.cli import main
from tdmp.refine.demo_cost import DemoCost, cost_normalisation
from tdmp.refine.demonstrations import make_refiner, refine_demonstrations
from tdmp.refine.pi2 import PI2
from tdmp.refine.qp import QPRefinement, line_search


def arm_problem():
    """A two-link arm (DMP in joint space) reaching a task-space goal past a circle."""
    arm = tdmp.PlanarArm(link_lengths=(1.0, 1.0))
    times = np.linspace(0.0, 1.0, 80)
    start = arm.inverse(np.array([0.2, 1.5]), elbow="up")
    queries = np.array([[0.8], [1.1]])
    joints = np.stack([np.unwrap(arm.inverse(tdmp.line_path(np.array([0.2, 1.5]),
                                                            np.array([q[0], 0.4]), times),
                                             elbow="up"), axis=0) for q in queries])
    cost = tdmp.TaskCost(acceleration=1.0, proximity=0.5, proximity_margin=0.6,
                         task_goal=lambda q: np.array([q[0], 0.4]), task_goal_weight=10.0)
    task = tdmp.Task(start=start, goal=None, obstacles=[tdmp.Circle((0.9, 1.0), 0.15)],
                     query_bounds=[(0.8, 1.1)], task_space=arm, clearance=0.02, cost=cost)
    return tdmp.Problem(tdmp.DMP(n_basis=8), task,
                        tdmp.Demonstrations(queries, joints, times))


@pytest.mark.parametrize("which", ["planar", "arm"])
def test_linearisation_matches_numpy_cost_and_finite_differences(which):
    """The QP's model (residuals, distances, Jacobians chained through the rollout map, the
    arm and the obstacles) against the numpy evaluation used by reports and PI2."""
    problem = (straight_problem(cost=tdmp.TaskCost(proximity=1.0, proximity_margin=2.0,
                                                   via_points=[(0.5, (2.0, 5.0))]))
               if which == "planar" else arm_problem())
    norm = cost_normalisation(problem)
    cost = DemoCost(problem, 1, norm, beta=0.6)
    linearisation = cost.linearisation()
    rng = np.random.default_rng(0)
    scale = 5.0 if which == "planar" else 0.3
    w = cost.demo_weights.ravel() + rng.normal(scale=scale, size=cost.demo_weights.size)
    point = linearisation.evaluate(w)
    values = cost.evaluate(w.reshape(cost.shape)[None])
    # ||e||^2 is beta R; the distances are the numpy signed distances; the proximity term
    # is on (the movement comes within the margin), so de/dz reads the distances.
    assert values["task"][0] > 0
    # The arrival term A from its definition: end-point error and final velocity of the
    # rollout, over the DMP-space path length (the demonstrations' mean).
    positions, velocities, _ = problem.dmp.rollout(w.reshape(cost.shape), cost.start, cost.goal,
                                                   problem.times, derivatives=True)
    length = np.mean(np.linalg.norm(np.diff(problem.demos.trajectories, axis=1),
                                    axis=2).sum(axis=1))
    duration = problem.times[-1] - problem.times[0]
    weights = cost.arrival
    arrival = (weights.end_weight * np.sum((positions[-1] - cost.goal) ** 2)
               + weights.end_velocity_weight * np.sum((duration * velocities[-1]) ** 2)
               ) / length**2
    assert weights.end_weight > 0 and arrival > 0
    assert values["arrival"][0] == pytest.approx(arrival, rel=1e-9)
    assert np.sum(point["e"] ** 2) == pytest.approx(cost.beta * values["task"][0] + arrival,
                                                    rel=1e-9)
    assert point["cost"] == pytest.approx(values["cost"][0], rel=1e-9)
    # The linearisation's rows are the samples' distances; the cost's (PI2's penalty and
    # the reported clearance) are the least of each segment, between samples too.
    at_samples = cost.rows.values(positions)
    np.testing.assert_allclose(point["distances"], at_samples.ravel(), atol=1e-12)
    assert np.all(values["distances"][0] <= at_samples + 1e-12)
    if which == "planar":   # an arm's rows are its samples' (the swept motion is checked)
        np.testing.assert_allclose(values["distances"][0].min(axis=1),
                                   cost.problem.task.constraint_profile(
                                       cost.query[None], positions[None]).min(), atol=1e-12)
    assert np.any(values["distances"][0] < cost.problem.task.cost.proximity_margin)
    jacobians = linearisation.jacobians(point)
    je, jd = jacobians["residuals"], jacobians["distances"]
    np.testing.assert_allclose(jacobians["gram"], je.T @ je, rtol=1e-12, atol=1e-12)
    # Gauss-Newton gradient 2 J'e (+ regulariser) vs central differences of the numpy cost.
    spread = norm.weight_spread
    gradient = 2 * je.T @ point["e"] + 2 * cost.alpha * (w - cost.demo_weights.ravel()) / spread
    h = 1e-5
    for i in rng.choice(w.size, 8, replace=False):
        step = np.zeros_like(w)
        step[i] = h
        up = cost.evaluate((w + step).reshape(cost.shape)[None])
        down = cost.evaluate((w - step).reshape(cost.shape)[None])
        assert gradient[i] == pytest.approx((up["cost"][0] - down["cost"][0]) / (2 * h),
                                            rel=1e-4, abs=1e-8)
        # Distance Jacobian vs finite differences of the numpy distances at the samples.
        def sample_distances(weights):
            moved = problem.dmp.rollout(weights.reshape(cost.shape), cost.start, cost.goal,
                                        problem.times)
            return cost.rows.values(moved).ravel()

        np.testing.assert_allclose(jd[:, i], (sample_distances(w + step)
                                              - sample_distances(w - step)) / (2 * h),
                                   atol=1e-6)
        # Task-space path Jacobian (x at every sample, then y).
        path_up, path_down = up["paths"][0].T.ravel(), down["paths"][0].T.ravel()
        np.testing.assert_allclose(jacobians["path"][:, i], (path_up - path_down) / (2 * h),
                                   atol=1e-6)


@pytest.mark.parametrize("which", ["planar", "arm"])
def test_batched_cost_equals_cost_of_each_movement(which):
    """DemoCost.evaluate runs the whole batch through TaskCost.residuals at once; each row
    must equal the task cost of that movement alone (raw_terms, one movement at a time)."""
    problem = (straight_problem(cost=tdmp.TaskCost(proximity=1.0, proximity_margin=2.0,
                                                   via_points=[(0.5, (2.0, 5.0)),
                                                               (0.5, (2.5, 5.0))]))
               if which == "planar" else arm_problem())
    norm = cost_normalisation(problem)
    cost = DemoCost(problem, 0, norm, beta=0.6)
    rng = np.random.default_rng(1)
    batch = cost.demo_weights + rng.normal(scale=0.3, size=(5,) + cost.shape)
    values = cost.evaluate(batch)
    times = problem.times
    for k in range(len(batch)):
        positions, _, accelerations = problem.dmp.rollout(batch[k], cost.start, cost.goal,
                                                          times, derivatives=True)
        path = problem.task.to_task_space(positions)
        distances = [o.signed_distance(path) for o in cost.obstacles]
        terms = problem.task.cost.raw_terms(cost.query, times, accelerations,
                                            lambda idx, path=path: path[idx], distances)
        expected = problem.task.cost.combine(terms, norm.scales)
        assert values["task"][k] == pytest.approx(expected, rel=1e-12)
        assert values["steps"][k].sum() == pytest.approx(
            cost.beta * expected + values["arrival"][k], rel=1e-12)
        assert values["cost"][k] == pytest.approx(
            values["regulariser"][k] + cost.beta * expected + values["arrival"][k], rel=1e-12)
        if which == "arm":
            np.testing.assert_allclose(values["distances"][k], np.stack(distances), atol=0)
            continue
        # each sample's value: the least distance on its segment to the next sample (the
        # last sample's own), against the segment sampled densely
        s = np.linspace(0.0, 1.0, 2001)[:, None, None]
        dense = path[:-1] + s * (path[1:] - path[:-1])                     # (S, T-1, 2)
        for o, obstacle in enumerate(cost.obstacles):
            expected = np.append(obstacle.signed_distance(dense).min(axis=0), distances[o][-1])
            found = values["distances"][k][o]
            assert np.all(found <= expected + 1e-12)
            np.testing.assert_allclose(found, expected, atol=1e-6)


def test_residual_jacobian_is_shared_between_demonstrations_only_when_valid():
    """Via-point positions differ between queries but not the Jacobian; via times do."""
    problem = straight_problem(cost=tdmp.TaskCost(
        via_points=lambda q: [(0.5, (q[0], 5.0))], via_weight=10.0))
    norm = cost_normalisation(problem)
    first, second = (DemoCost(problem, i, norm, beta=0.5) for i in (0, 2))
    assert first.signature() == second.signature()
    shared = first.residual_jacobian()
    w = second.demo_weights.ravel() + 0.5
    point = second.linearisation(shared).evaluate(w)
    own = second.linearisation().jacobians(second.linearisation().evaluate(w))
    np.testing.assert_allclose(second.linearisation(shared).jacobians(point)["residuals"],
                               own["residuals"], atol=1e-12)
    moved = straight_problem(cost=tdmp.TaskCost(
        via_points=lambda q: [(0.3 if q[0] < 0 else 0.6, (q[0], 5.0))], via_weight=10.0))
    norm = cost_normalisation(moved)
    assert (DemoCost(moved, 0, norm, beta=0.5).signature()
            != DemoCost(moved, 2, norm, beta=0.5).signature())


@pytest.mark.parametrize("index, delta, box_active", [(1, 50.0, False), (2, 3.0, True)])
def test_step_qp_satisfies_kkt_and_matches_cvxpy(index, delta, box_active):
    """Solved without the box when its minimiser stays inside (1), with it otherwise (2)."""
    problem = straight_problem()
    refiner = QPRefinement(beta=0.5, osqp={"eps_abs": 1e-9, "eps_rel": 1e-9,
                                           "max_iter": 200000})
    step = refiner.step_qp(problem, index, delta=delta)
    P, g, rows, lower, delta = (step[k] for k in ("hessian", "gradient", "rows", "row_lower",
                                                   "delta"))
    u, y = step["u"], step["dual"]
    assert np.isfinite(lower).any(), "the demo crosses the circle: rows must be on"
    A = np.vstack([rows, np.eye(len(u))])
    lo = np.concatenate([lower, np.full(len(u), -delta)])
    hi = np.concatenate([np.full(len(lower), np.inf), np.full(len(u), delta)])
    # KKT: stationarity, primal feasibility, sign and complementarity of the multipliers.
    scale = 1 + np.abs(g).max()
    assert np.linalg.norm(P @ u + g + A.T @ y) <= 1e-6 * scale
    values = A @ u
    assert np.all(values >= lo - 1e-3) and np.all(values <= hi + 1e-3)
    assert np.all(y[:len(lower)] <= 1e-6 * scale)          # only lower bounds on the rows
    active = values[:len(lower)] - lower
    assert np.all(np.abs(y[:len(lower)] * np.where(np.isfinite(active), active, 0)) < 1e-3)
    box = y[len(lower):]
    assert np.all(np.abs(box * (np.abs(u) - delta)) < 1e-3 * scale)
    if box_active:
        assert np.max(np.abs(u)) == pytest.approx(delta) and np.abs(box).max() > 1e-3
    else:
        assert np.max(np.abs(u)) < delta and np.all(box == 0)
    # The same step written independently in cvxpy from the cost's definition, in weights:
    # alpha ||w - w_d||^2 / s + ||e + J_e dw||^2 s.t. d + J_d dw >= c (chosen rows).
    norm = cost_normalisation(problem)
    cost = DemoCost(problem, index, norm, beta=0.5)
    linearisation = cost.linearisation()
    point = linearisation.evaluate(cost.demo_weights.ravel())
    e, dist = point["e"], point["distances"]
    je = linearisation.jacobians(point)["residuals"]
    # The constraint rows the QP used (inside the obstacle: pushed to one side).
    jd = step["jacobian"]
    sigma, chosen = step["sigma"], step["samples"]
    dw = cp.Variable(len(u))
    objective = (cost.alpha * cp.sum_squares(dw) / norm.weight_spread
                 + cp.sum_squares(e + je @ dw))
    clearance = problem.task.clearance + refiner.safety_margin * norm.length
    keep = np.isfinite(lower)
    constraints = [dist[chosen][keep] + jd[chosen][keep] @ dw >= clearance,
                   cp.abs(dw) <= sigma * delta]
    qp = cp.Problem(cp.Minimize(objective), constraints)
    qp.solve(solver=cp.CLARABEL)  # an interior-point solver: independent of OSQP
    assert qp.status == cp.OPTIMAL
    # The QP model in u equals the cvxpy objective minus its constant part.
    constant = float(np.sum(e**2))
    osqp_value = 0.5 * u @ P @ u + g @ u
    assert osqp_value == pytest.approx(qp.value - constant, rel=1e-6)
    np.testing.assert_allclose(sigma * u, dw.value, atol=1e-3 * np.abs(dw.value).max())


def test_fixed_pattern_qp_falls_back_to_the_box_when_unbounded_without_it():
    from tdmp.refine.osqp_qp import FixedPatternQP

    qp = FixedPatternQP(2, 1, settings={"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6,
                                         "polishing": False, "max_iter": 20000,
                                         "warm_starting": True})
    # min u0 - u1 subject to nothing but |u| <= 2: unbounded without the box.
    u = qp.solve(np.zeros((2, 2)), np.array([1.0, -1.0]), np.array([[1.0, 1.0]]),
                 np.array([-np.inf]), 2.0)
    np.testing.assert_allclose(u, [-2.0, 2.0], atol=1e-5)
    assert qp.solves == {"unconstrained": 0, "relaxed": 1, "boxed": 1}   # P singular


def test_fixed_pattern_qp_skips_osqp_only_when_the_unconstrained_minimiser_is_feasible():
    """min 1/2 u'Pu + g'u, P = diag(2, 4), g = (-2, -4): the unconstrained minimiser is
    (1, 1). With the row u0 + u1 >= 1 it is the answer (no OSQP); with u0 + u1 >= 3 the row
    is active and the KKT conditions give u = (1, 1) + P^-1 a (3 - 2) / (a' P^-1 a) =
    (1 + 2/3, 1 + 1/3)."""
    from tdmp.refine.osqp_qp import OSQP_DEFAULTS, FixedPatternQP

    P, g, a = np.diag([2.0, 4.0]), np.array([-2.0, -4.0]), np.array([[1.0, 1.0]])
    qp = FixedPatternQP(2, 1, settings=OSQP_DEFAULTS | {"eps_abs": 1e-8, "eps_rel": 1e-8})
    np.testing.assert_allclose(qp.solve(P, g, a, np.array([1.0]), 5.0), [1.0, 1.0], rtol=1e-14)
    assert qp.solves == {"unconstrained": 1, "relaxed": 0, "boxed": 0}
    assert qp.seconds == [] and qp.relaxed.solver is None      # no OSQP set up
    np.testing.assert_array_equal(qp.dual, 0.0)
    # The same minimiser outside the box: OSQP with the box, |u_i| <= 0.5.
    np.testing.assert_allclose(qp.solve(P, g, a, np.array([-np.inf]), 0.5), [0.5, 0.5],
                               atol=1e-6)
    u = qp.solve(P, g, a, np.array([3.0]), 5.0)
    np.testing.assert_allclose(u, [5.0 / 3.0, 4.0 / 3.0], atol=1e-6)
    assert qp.solves == {"unconstrained": 1, "relaxed": 2, "boxed": 1}
    assert len(qp.seconds) == 3 and all(t > 0 for t in qp.seconds)


def test_qp_refinement_repairs_movements_through_the_obstacle():
    problem = straight_problem()
    before = brute_clearance(problem.demos.trajectories, CIRCLE)
    assert (before < 0).sum() >= 2
    refined = refine_demonstrations(problem, QPRefinement())
    # Independent check on the refined movements: distance to the circle at every sample.
    after = brute_clearance(refined.demos.trajectories, CIRCLE)
    assert np.all(after >= problem.task.clearance - 1e-9)
    # the reported clearance is the whole movement's: its segments between samples too
    dense = dense_clearance(problem.task, problem.demos.queries, refined.demos.trajectories)
    assert np.all(refined.min_clearance <= dense + 1e-12)
    np.testing.assert_allclose(refined.min_clearance, dense, atol=1e-5)
    assert np.all(refined.min_clearance >= problem.task.clearance - 1e-9)
    # Starts are kept; the refined weights reproduce the saved movements.
    np.testing.assert_allclose(refined.demos.trajectories[:, 0], problem.demos.trajectories[:, 0])
    demos = problem.demos.trajectories
    np.testing.assert_allclose(problem.dmp.rollout(refined.weights, demos[:, 0], demos[:, -1],
                                                   TIMES), refined.demos.trajectories)
    assert refined.feasible.all()


def test_qp_cost_no_higher_than_pi2():
    problem = straight_problem()
    qp = refine_demonstrations(problem, QPRefinement())
    pi2 = refine_demonstrations(problem, PI2(n_updates=40, random_state=3))
    assert qp.cost.mean() <= pi2.cost.mean()
    assert qp.rollouts.sum() < pi2.rollouts.sum()


def via_point_problem():
    times = np.linspace(0.0, 1.0, 100)
    queries = np.array([[0.0], [1.0]])
    paths = np.stack([tdmp.line_path(np.zeros(2), np.array([10.0 + q[0], 0.0]), times)
                      for q in queries])
    cost = tdmp.TaskCost(acceleration=0.01, via_points=[(0.5, (5.0, 3.0))], via_weight=100.0)
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([10.0 + q[0], 0.0]),
                     obstacles=[], query_bounds=[(0.0, 1.0)], clearance=0.0, cost=cost)
    return tdmp.Problem(tdmp.DMP(n_basis=10), task, tdmp.Demonstrations(queries, paths, times))


@pytest.mark.parametrize("variant", ["pi2", "pibb", "pibb-cma"])
def test_pi2_lowers_via_point_cost_from_a_bad_start(variant):
    problem = via_point_problem()
    result = PI2(variant=variant, beta=0.9, n_updates=60, random_state=7).refine(problem, 0)
    start_cost = result.initial_cost
    assert start_cost == pytest.approx(
        DemoCost(problem, 0, cost_normalisation(problem), beta=0.9).evaluate(
            problem.demo_weights()[:1])["cost"][0], rel=1e-12)
    assert result.cost < 0.75 * start_cost
    # Same seed, same run.
    again = PI2(variant=variant, beta=0.9, n_updates=60, random_state=7).refine(problem, 0)
    np.testing.assert_array_equal(result.weights, again.weights)
    # Rollouts: K per update plus one noise-free evaluation per update, and the last mean.
    assert result.rollouts == 60 * 11 + 1
    # The QP reaches a cost at least as low on the same task.
    assert QPRefinement(beta=0.9).refine(problem, 0).cost <= result.cost + 1e-9


def test_line_search_stays_on_segment_and_feasible():
    problem = straight_problem()
    weights = problem.demo_weights()
    target = QPRefinement().refine(problem, 1).weights   # a collision-free w_hat
    result = line_search(problem, 1, target, beta=0.5)
    lam = float(result.status.split("=")[1])
    np.testing.assert_allclose(result.weights, weights[1] + lam * (target - weights[1]))
    demos = problem.demos.trajectories
    path = problem.dmp.rollout(result.weights, demos[1, 0], demos[1, -1], TIMES)
    assert brute_clearance(path, CIRCLE) >= problem.task.clearance
    assert 0 < lam <= 1 and result.feasible


def test_refiner_settings_are_validated():
    with pytest.raises(tdmp.TdmpError, match="unknown OSQP setting"):
        QPRefinement(osqp={"eps_absolute": 1e-3})
    with pytest.raises(tdmp.TdmpError, match="variant"):
        PI2(variant="pi3")
    with pytest.raises(tdmp.TdmpError, match="refinement method: expected one of 'qp'"):
        make_refiner("sgd")
    with pytest.raises(TypeError):
        QPRefinement(trust=1.0)
    problem = straight_problem()
    for refiner in (QPRefinement(), PI2(n_updates=2, random_state=0)):
        with pytest.raises(tdmp.TdmpError, match="demonstration index: expected an integer"):
            refiner.refine(problem, 1.5)
        with pytest.raises(tdmp.TdmpError, match="demonstration index"):
            refiner.refine(problem, 4)
        with pytest.raises(tdmp.TdmpError, match=r"initial weights: expected shape \(2, 12\)"):
            refiner.refine(problem, 0, initial=np.zeros(3))
    with pytest.raises(tdmp.TdmpError, match="underflows"):
        PI2(exploration=1e-320, random_state=0)
    with pytest.raises(tdmp.TdmpError, match="at least 2"):
        line_search(problem, 0, problem.demo_weights()[1], samples=1)
    with pytest.raises(tdmp.TdmpError, match="random_state"):
        PI2(random_state=-1)


def test_cli_refine_writes_contract_keys(tmp_path):
    out = tmp_path / "refined.npz"
    assert main(["refine", str(tdmp.scenarios.scenario_path("singular_obstacle")),
                 "--method", "qp", "--out", str(out)]) == 0
    data = np.load(out)
    problem = tdmp.load_problem(tdmp.scenarios.scenario_path("singular_obstacle"))
    m = problem.demos.n_demos
    assert data["trajectories"].shape == problem.demos.trajectories.shape
    assert data["weights"].shape == (m, 2, problem.dmp.n_basis)
    for key in ("cost", "min_clearance", "seconds"):
        assert data[key].shape == (m,)
    assert data["rollouts"].dtype.kind == "i"
    # initial_cost: r at the imitated demonstrations (regulariser 0), computed here directly.
    norm = cost_normalisation(problem)
    for i in (0, m - 1):
        expected = DemoCost(problem, i, norm, beta=0.5).evaluate(
            problem.demo_weights()[i:i + 1])["cost"][0]
        assert data["initial_cost"][i] == pytest.approx(expected, rel=1e-12)
    circle = problem.task.obstacles_for(problem.demos.queries[0])[0]
    assert np.all(brute_clearance(data["trajectories"], circle) >= problem.task.clearance)


def test_cli_refine_start_inside_obstacle_fails_cleanly(tmp_path, capsys):
    problem_file = tmp_path / "bad.py"
    problem_file.write_text(
        "import numpy as np, tdmp\n"
        "times = np.linspace(0, 1, 80)\n"
        "q = np.array([[0.0], [1.0]])\n"
        "paths = np.stack([tdmp.line_path(np.zeros(2), np.array([x[0], 10.0]), times)"
        " for x in q])\n"
        "task = tdmp.Task(start=np.zeros(2), goal=lambda x: np.array([x[0], 10.0]),\n"
        "    obstacles=[tdmp.Circle(center=(0.0, 0.5), radius=1.0)], query_bounds=[(0, 1)],\n"
        "    clearance=0.1)\n"
        "problem = tdmp.Problem(tdmp.DMP(n_basis=8), task, tdmp.Demonstrations(q, paths, times))\n")
    out = tmp_path / "refined.npz"
    assert main(["refine", str(problem_file), "--method", "qp", "--out", str(out)]) == 2
    message = capsys.readouterr().err.strip()
    assert "\n" not in message and "demonstration 0" in message and "start" in message
    assert not out.exists()


def test_qp_refinement_answer_does_not_depend_on_call_history():
    """One refiner used twice, demonstrations in reverse order, one demonstration alone: the
    same weights, bit for bit (no solver state carried from one demonstration to the next)."""
    problem = straight_problem()
    refiner = QPRefinement()
    first = refine_demonstrations(problem, refiner)
    assert max(r.iterations for r in first.results) > 1   # several QPs per demonstration
    second = refine_demonstrations(problem, refiner)
    np.testing.assert_array_equal(first.weights, second.weights)
    norm = cost_normalisation(problem)
    for i in reversed(range(problem.demos.n_demos)):
        np.testing.assert_array_equal(refiner.refine(problem, i, norm).weights,
                                      first.weights[i])
    alone = QPRefinement().refine(problem, 2)
    np.testing.assert_array_equal(alone.weights, first.weights[2])


def test_qp_refinement_answer_does_not_depend_on_other_problems_refined_before():
    """A refiner that has refined other problems (another obstacle, another cost, so other
    residual Jacobians and QP sizes) first gives a demonstration the same weights, bit for
    bit, as a fresh one; and the refinement leaves the caller's BLAS thread limit as it
    was (it runs with one thread)."""
    from threadpoolctl import threadpool_info

    problem = straight_problem()
    fresh = [QPRefinement().refine(problem, i).weights for i in range(problem.demos.n_demos)]
    refiner = QPRefinement()
    others = [straight_problem(obstacles=(tdmp.Circle((1.0, 4.0), 1.0),
                                          tdmp.Circle((-2.0, 7.0), 0.8))),
              straight_problem(cost=tdmp.TaskCost(acceleration=1.0, proximity=0.5,
                                                  proximity_margin=0.6))]
    threads = [info["num_threads"] for info in threadpool_info()]
    for i in reversed(range(problem.demos.n_demos)):
        other = others[i % 2]
        refine_demonstrations(other, refiner)
        np.testing.assert_array_equal(refiner.refine(problem, i).weights, fresh[i])
    assert [info["num_threads"] for info in threadpool_info()] == threads


@pytest.mark.parametrize("variant", ["pi2", "pibb", "pibb-cma"])
def test_sampling_refinement_answer_does_not_depend_on_call_history(variant):
    problem = straight_problem()
    refiner = PI2(variant=variant, n_updates=5, random_state=11)
    first = refine_demonstrations(problem, refiner)
    np.testing.assert_array_equal(refine_demonstrations(problem, refiner).weights,
                                  first.weights)
    np.testing.assert_array_equal(PI2(variant=variant, n_updates=5, random_state=11).refine(
        problem, 3).weights, first.weights[3])
    other = PI2(variant=variant, n_updates=5, random_state=12).refine(problem, 3)
    assert not np.array_equal(other.weights, first.weights[3])


@pytest.mark.parametrize("variant", ["pi2", "pibb", "pibb-cma"])
def test_sampling_refinement_never_returns_worse_than_its_start(variant):
    """Exploration far too large for the problem: every update makes the mean worse, and the
    best so far is still the starting movement (or better), feasible where it was."""
    problem = straight_problem()
    norm = cost_normalisation(problem)
    # along the whole movement (a straight one through the circle's center: -radius)
    starts = dense_clearance(problem.task, problem.demos.queries, problem.demos.trajectories)
    for i in (0, 2):
        result = PI2(variant=variant, n_updates=4, exploration=50.0, random_state=0).refine(
            problem, i, norm)
        assert result.initial_min_clearance == pytest.approx(starts[i], abs=1e-2)  # imitated
        if i == 0:    # starts clear of the circle: never worse, still clear
            assert result.cost <= result.initial_cost and result.feasible
        else:         # starts inside: at least as clear as it was
            assert result.min_clearance >= result.initial_min_clearance
        if result.feasible:
            costs = [entry[1] for entry in result.history]
            assert costs == sorted(costs, reverse=True)   # best so far: never goes up
        assert result.history[-1][1] == result.cost
        # What it returns is what it reports.
        again = DemoCost(problem, i, norm, beta=0.5).evaluate(result.weights[None])
        assert again["cost"][0] == pytest.approx(result.cost, rel=1e-12)


def test_pibb_cma_covariance_update_matches_its_definition():
    """Sigma <- (1 - c) Sigma + c sum_k P_k eps_k eps_k', eigenvalues floored, per dimension;
    samples drawn with that covariance (empirical covariance of many draws)."""
    from tdmp.refine.pi2 import _Exploration

    rng = np.random.default_rng(0)
    d, n, std0, c, floor = 2, 4, 0.7, 0.3, 0.2
    exploration = _Exploration("pibb-cma", d, n, std0, 1.0, floor, c)
    probabilities = rng.dirichlet(np.ones(6))
    eps = rng.normal(size=(6, d, n)) * np.array([1.0, 0.01])[None, :, None]
    exploration.adapt(probabilities, eps)
    for j in range(d):
        expected = (1 - c) * std0**2 * np.eye(n) + c * sum(
            p * np.outer(e[j], e[j]) for p, e in zip(probabilities, eps))
        values, vectors = np.linalg.eigh(expected)
        expected = vectors @ np.diag(np.maximum(values, (floor * std0) ** 2)) @ vectors.T
        np.testing.assert_allclose(exploration.covariance[j], expected, rtol=1e-10,
                                   atol=1e-14)
    draws = exploration.sample(np.random.default_rng(1), 200000)
    for j in range(d):
        np.testing.assert_allclose(np.cov(draws[:, j].T), exploration.covariance[j],
                                   atol=0.02 * np.max(exploration.covariance[j]))


def test_arrival_term_brings_movements_to_their_goals():
    """A via point at the end and far off the line (and nothing else to pay for) pulls the end
    away from the goal; the arrival term (on by default) brings it back, for the QP and for
    PI^BB."""
    times = np.linspace(0.0, 1.0, 100)
    queries = np.array([[0.0], [1.0]])
    paths = np.stack([tdmp.line_path(np.zeros(2), np.array([10.0 + q[0], 0.0]), times)
                      for q in queries])
    cost = tdmp.TaskCost(acceleration=1e-4, via_points=[(0.99, (9.0, 4.0))], via_weight=1.0)
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([10.0 + q[0], 0.0]),
                     obstacles=[], query_bounds=[(0.0, 1.0)], clearance=0.0, cost=cost)
    problem = tdmp.Problem(tdmp.DMP(n_basis=10), task,
                           tdmp.Demonstrations(queries, paths, times))
    goal = paths[0, -1]

    def end_error(weights):
        positions = problem.dmp.rollout(weights, paths[0, 0], goal, times)
        return np.linalg.norm(positions[-1] - goal) / 10.0

    for refiner, loose in ((QPRefinement, {}), (PI2, {"variant": "pibb", "random_state": 0})):
        without = refiner(beta=1.0, end_weight=0.0, end_velocity_weight=0.0, **loose)
        with_arrival = refiner(beta=1.0, **loose)
        off = end_error(without.refine(problem, 0).weights)
        on = end_error(with_arrival.refine(problem, 0).weights)
        assert off > 0.015          # the via point drags the end away (QP: 40 %)
        assert on < 0.002


def test_reach_reads_the_first_feasible_point_within_tolerance():
    from tdmp.app.experiments.refinement import _reach
    from tdmp.refine.demo_cost import RefinementResult

    history = [(11, 2.0, 0.5, 0.1), (22, 1.005, -0.1, 0.2), (33, 1.009, 0.3, 0.3),
               (44, 0.9, 0.3, 0.4)]
    result = RefinementResult(weights=np.zeros(1), cost=0.9, min_clearance=0.3, feasible=True,
                              rollouts=44, seconds=0.4, iterations=4, status="",
                              initial_cost=2.0, initial_min_clearance=0.5, history=history)
    assert _reach(result, 1.0, clearance=0.0) == (0.3, 33)   # 1.005 was infeasible
    assert _reach(result, 0.5, clearance=0.0) is None


def test_every_setting_round_trips_through_get_params():
    """get_params lists exactly the constructor's keyword arguments, and rebuilding from it
    gives an object with equal settings (non-default values included)."""
    import inspect

    objects = [tdmp.DMP(n_basis=7, stiffness=50.0), tdmp.KernelRegression(bandwidth=0.3),
               tdmp.RBFRegression(n_kernels=3, ridge=1e-6),
               tdmp.TaskOrientedRegression(beta=0.2, max_rounds=3),
               tdmp.ModelSwitching(num_min=3, task_options={"max_rounds": 2}),
               QPRefinement(osqp={"eps_abs": 1e-5}, end_weight=5.0),
               PI2(variant="pibb-cma", reuse=2, random_state=4)]
    for obj in objects:
        params = obj.get_params()
        signature = inspect.signature(type(obj).__init__).parameters
        assert set(params) == set(signature) - {"self"}, type(obj).__name__
        assert type(obj)(**params).get_params() == params
    assert QPRefinement(osqp={"eps_abs": 1e-5}).get_params()["osqp"]["eps_abs"] == 1e-5


def test_cli_refine_pibb_cma_reports_initial_and_final_cost(tmp_path, capsys):
    out = tmp_path / "refined.npz"
    assert main(["refine", str(tdmp.scenarios.scenario_path("arm_circles")), "--method",
                 "pibb-cma", "--seed", "3", "--out", str(out)]) == 0
    data = np.load(out)
    assert str(data["method"]) == "pibb-cma"
    assert np.all(data["cost"] <= data["initial_cost"])   # every demonstration starts clear
    line = capsys.readouterr().out
    assert (f"mean cost {data['initial_cost'].mean():.4g} -> {data['cost'].mean():.4g} "
            f"(lower on {int(np.sum(data['cost'] < data['initial_cost']))}") in line


@pytest.mark.parametrize("dim", [1, 3])
def test_refinement_of_movements_that_are_not_planar(dim):
    """Without obstacles or planar terms a movement may have any dimension; every refiner
    handles it (the QP's residual Jacobian once assumed a planar path)."""
    times = np.linspace(0.0, 1.0, 50)
    s = times**3 * (10 - 15 * times + 6 * times**2)
    queries = np.array([[0.0], [1.0]])
    paths = np.stack([np.outer(s, np.arange(1, dim + 1) + q[0]) + 0.2 * np.sin(np.pi * s)[:, None]
                      for q in queries])
    task = tdmp.Task(start=np.zeros(dim), goal=lambda q: np.arange(1, dim + 1) + q[0],
                     query_bounds=[(0.0, 1.0)])
    problem = tdmp.Problem(tdmp.DMP(n_basis=8), task, tdmp.Demonstrations(queries, paths, times))
    for method in ("qp", "pibb-cma"):
        refined = refine_demonstrations(problem, make_refiner(method, random_state=0))
        assert refined.weights.shape == (2, dim, 8)
        assert np.all(refined.cost <= refined.initial_cost + 1e-12)
