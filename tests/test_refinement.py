import cvxpy as cp
import numpy as np
import pytest

import tdmp
from tdmp.cli import main
from tdmp.pi2 import PI2
from tdmp.qp_refinement import QPRefinement, line_search
from tdmp.refinement import make_refiner, refine_demonstrations
from tdmp.refinement_cost import DemoCost, cost_normalisation

TIMES = np.linspace(0.0, 1.0, 120)
CIRCLE = tdmp.Circle(center=(0.5, 5.0), radius=1.5)


def straight_problem(obstacles=(CIRCLE,), cost=None, clearance=0.1, queries=(-4, -1.5, 1, 3.5)):
    """Straight-line demos to (q, 10): the middle ones pass through the circle."""
    queries = np.asarray(queries, dtype=float)[:, None]
    paths = np.stack([tdmp.line_path(np.zeros(2), np.array([q[0], 10.0]), TIMES)
                      for q in queries])
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 10.0]),
                     obstacles=list(obstacles), query_bounds=[(-4.0, 3.5)],
                     clearance=clearance, cost=cost)
    return tdmp.Problem(tdmp.DMP(n_basis=12), task, tdmp.Demonstrations(queries, paths, TIMES))


def brute_clearance(paths, circle):
    return np.min(np.linalg.norm(paths - np.array(circle.center), axis=-1), axis=-1) - circle.radius


def test_cost_linearisation_matches_numpy_cost():
    """CasADi residuals/Jacobians (QP) vs the numpy evaluation (reports, PI2)."""
    problem = straight_problem(cost=tdmp.TaskCost(proximity=1.0, proximity_margin=2.0,
                                                  via_points=[(0.5, (2.0, 5.0))]))
    norm = cost_normalisation(problem)
    cost = DemoCost(problem, 1, norm, beta=0.6)
    function, _ = cost.linearisation()
    rng = np.random.default_rng(0)
    w = cost.demo_weights.ravel() + rng.normal(scale=5.0, size=cost.demo_weights.size)
    e, je, dist, jd = function(w, cost.start, cost.goal)
    values = cost.evaluate(w.reshape(cost.shape)[None])
    # ||e||^2 is beta R; the distances are the numpy signed distances.
    assert np.sum(e**2) == pytest.approx(cost.beta * values["task"][0], rel=1e-9)
    np.testing.assert_allclose(dist, values["distances"][0].ravel(), atol=1e-9)
    # Gauss-Newton gradient 2 J'e (+ regulariser) vs central differences of the numpy cost.
    spread = norm.weight_spread
    gradient = 2 * je.T @ e + 2 * cost.alpha * (w - cost.demo_weights.ravel()) / spread
    h = 1e-4
    for i in rng.choice(w.size, 6, replace=False):
        step = np.zeros_like(w)
        step[i] = h
        up = cost.evaluate((w + step).reshape(cost.shape)[None])["cost"][0]
        down = cost.evaluate((w - step).reshape(cost.shape)[None])["cost"][0]
        assert gradient[i] == pytest.approx((up - down) / (2 * h), rel=1e-4, abs=1e-8)
    # Distance Jacobian vs finite differences of the numpy distances.
    for i in rng.choice(w.size, 4, replace=False):
        step = np.zeros_like(w)
        step[i] = h
        up = cost.evaluate((w + step).reshape(cost.shape)[None])["distances"][0].ravel()
        down = cost.evaluate((w - step).reshape(cost.shape)[None])["distances"][0].ravel()
        np.testing.assert_allclose(jd[:, i], (up - down) / (2 * h), atol=1e-6)


def test_step_qp_satisfies_kkt_and_matches_cvxpy():
    problem = straight_problem()
    refiner = QPRefinement(beta=0.5, osqp={"eps_abs": 1e-9, "eps_rel": 1e-9,
                                           "max_iter": 200000})
    step = refiner.step_qp(problem, 1, delta=50.0)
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
    # The same step written independently in cvxpy from the cost's definition, in weights:
    # alpha ||w - w_d||^2 / s + ||e + J_e dw||^2 s.t. d + J_d dw >= c (chosen rows).
    norm = cost_normalisation(problem)
    cost = DemoCost(problem, 1, norm, beta=0.5)
    function, _ = cost.linearisation()
    e, je, dist, _ = function(cost.demo_weights.ravel(), cost.start, cost.goal)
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


def test_qp_refinement_repairs_movements_through_the_obstacle():
    problem = straight_problem()
    before = brute_clearance(problem.demos.trajectories, CIRCLE)
    assert (before < 0).sum() >= 2
    refined = refine_demonstrations(problem, QPRefinement())
    # Independent check on the refined movements: distance to the circle at every sample.
    after = brute_clearance(refined.demos.trajectories, CIRCLE)
    assert np.all(after >= problem.task.clearance - 1e-9)
    np.testing.assert_allclose(after, refined.min_clearance, atol=1e-9)
    # Starts are kept; the refined weights reproduce the saved movements.
    np.testing.assert_allclose(refined.demos.trajectories[:, 0], problem.demos.trajectories[:, 0])
    demos = problem.demos.trajectories
    np.testing.assert_allclose(problem.dmp.rollout(refined.weights, demos[:, 0], demos[:, -1],
                                                   TIMES), refined.demos.trajectories)
    assert refined.feasible.all()


def test_qp_cost_no_higher_than_pi2():
    problem = straight_problem()
    qp = refine_demonstrations(problem, QPRefinement())
    pi2 = refine_demonstrations(problem, PI2(n_updates=40, seed=3))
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


@pytest.mark.parametrize("variant", ["pi2", "pibb"])
def test_pi2_lowers_via_point_cost_from_a_bad_start(variant):
    problem = via_point_problem()
    result = PI2(variant=variant, beta=0.9, n_updates=60, seed=7).refine(problem, 0)
    start_cost = result.history[0][1]
    assert result.cost < 0.75 * start_cost
    # Same seed, same run.
    again = PI2(variant=variant, beta=0.9, n_updates=60, seed=7).refine(problem, 0)
    np.testing.assert_array_equal(result.weights, again.weights)
    # Rollouts: K per update plus one noise-free evaluation per update and at the start.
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
    with pytest.raises(tdmp.TdmpError, match="unknown refinement method"):
        make_refiner("sgd")
    with pytest.raises(TypeError):
        QPRefinement(trust=1.0)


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
