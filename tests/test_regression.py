import casadi as ca  # noqa: F401  (imported early: CasADi objective tests below)
import numpy as np
import pytest
from helpers import rewrite_model_file

import tdmp
from tdmp.models import load_model
from tdmp.regression.kernel import KernelRegression, tricube
from tdmp.regression.model_file import MODEL_VERSION
from tdmp.regression.rbf import (
    _LATTICE_SIZE,
    _LOG_PRECISION_BOUNDS,
    RBFRegression,
    _farthest_point_centers,
    leave_one_out_residuals,
    rbf_features,
)
from tdmp.regression.rbf_casadi import LooObjective, newton_finish

TIMES = np.linspace(0.0, 1.0, 100)


def true_path(q):
    """A smooth, non-linear map from a 1-D query to a rest-to-rest movement."""
    u = TIMES
    s = u**3 * (10 - 15 * u + 6 * u**2)
    bump = np.sin(np.pi * s) ** 2
    return np.stack([q * s + 0.8 * np.sin(q) * bump, 4.0 * s + 0.3 * q**2 * bump], axis=1)


def make_problem(queries, goal_given=True):
    queries = np.asarray(queries, dtype=float).reshape(-1, 1)
    demos = tdmp.Demonstrations(queries, np.stack([true_path(q[0]) for q in queries]), TIMES)
    task = tdmp.Task(start=np.zeros(2),
                     goal=(lambda q: true_path(q[0])[-1]) if goal_given else None,
                     query_bounds=[(float(queries.min()), float(queries.max()))])
    return tdmp.Problem(tdmp.DMP(n_basis=15), task, demos)


def test_tricube_kernel():
    np.testing.assert_allclose(tricube(np.array([0.0, 0.5, -0.5, 1.0, 2.0])),
                               [1.0, (1 - 0.125) ** 3, (1 - 0.125) ** 3, 0.0, 0.0])


def test_kernel_regression_equals_brute_force_average(rng):
    problem = make_problem(rng.uniform(0, 3, 9))
    model = KernelRegression(bandwidth=1.1).fit(problem)
    weights = problem.demo_weights()
    for q in rng.uniform(0, 3, 20):
        numerator, denominator = 0.0, 0.0
        for qk, wk in zip(problem.demos.queries[:, 0], weights):
            d = abs(q - qk) / 1.1
            k = (1 - d**3) ** 3 if d < 1 else 0.0
            numerator, denominator = numerator + k * wk, denominator + k
        np.testing.assert_allclose(model.regression_weights([[q]]).weights[0],
                                   numerator / denominator,
                                   rtol=1e-10)


def test_kernel_regression_outside_bandwidth():
    problem = make_problem([0.0, 1.0, 2.0])
    near = KernelRegression(bandwidth=0.5).fit(problem)
    np.testing.assert_allclose(near.regression_weights([[10.0]]).weights[0],
                               near.demo_weights_[2])
    assert list(near.covered([[0.1], [10.0]])) == [True, False]
    strict = KernelRegression(bandwidth=0.5, outside="error").fit(problem)
    with pytest.raises(tdmp.TdmpError, match=r"no training query within the bandwidth"):
        strict.predict_weights([[10.0]])


def test_kernel_regression_default_bandwidth_rule():
    queries = np.array([[0.0, 5.0], [1.0, 5.0], [3.0, 5.0]])
    np.testing.assert_allclose(KernelRegression.default_bandwidth(queries, 2.0), [4.0, 1.0])


def test_kernel_regression_loo_equals_refitting(rng):
    queries = rng.uniform(0, 3, 7)
    problem = make_problem(queries)
    model = KernelRegression(bandwidth=1.5).fit(problem)
    loo = model.leave_one_out()
    for i in range(7):
        rest = make_problem(np.delete(queries, i))
        refit = KernelRegression(bandwidth=1.5).fit(rest)
        np.testing.assert_allclose(loo[i], refit.predict_targets(queries[[i], None])[0],
                                   rtol=1e-9, atol=1e-9)


def test_rbf_loo_closed_form_equals_refitting(rng):
    queries = rng.uniform(size=(10, 2))
    targets = rng.normal(size=(10, 4))
    centers, precisions = rng.uniform(size=(4, 2)), rng.uniform(5, 20, size=(4, 2))
    features = rbf_features(queries, centers, precisions)
    _, loo = leave_one_out_residuals(features, targets, ridge=1e-3)
    for i in range(10):
        keep = np.arange(10) != i
        eta, _ = leave_one_out_residuals(features[keep], targets[keep], ridge=1e-3)
        np.testing.assert_allclose(loo[i], targets[i] - features[i] @ eta, rtol=1e-8)


def test_rbf_features_are_a_stable_softmax():
    centers = np.array([[0.0], [1.0]])
    precisions = np.array([[1e6], [1e6]])
    far = rbf_features(np.array([[1e3], [-1e3], [0.5]]), centers, precisions)
    assert np.all(np.isfinite(far))
    np.testing.assert_allclose(far.sum(axis=1), 1.0)
    np.testing.assert_allclose(far[:2], [[0.0, 1.0], [1.0, 0.0]])


def test_rbf_with_one_sample_per_tiny_kernel_cannot_predict_left_out_samples():
    """N = M - 1 kernels at training queries with tiny spreads: features become one-hot, the
    fit reproduces each kernel's samples, and a sample alone under its kernel has leverage ~1:
    left out, nothing is known of it, so it is predicted as 0 (the ridge's pull) and its
    leave-one-out error is its whole value (the over-fitting the paper warns about)."""
    queries = np.linspace(0, 1, 6)[:, None]
    targets = np.arange(6.0)[:, None] ** 2
    centers = queries[:5]
    features = rbf_features(queries, centers, np.full((5, 1), 1e8))
    expected = np.zeros((6, 5))
    expected[np.arange(5), np.arange(5)] = 1.0
    expected[5, 4] = 1.0  # the last query's nearest center
    np.testing.assert_allclose(features, expected, atol=1e-12)
    eta, loo = leave_one_out_residuals(features, targets, ridge=1e-10)
    np.testing.assert_allclose(eta[:4, 0], targets[:4, 0], rtol=1e-8)
    assert eta[4, 0] == pytest.approx((16 + 25) / 2)       # mean of the two it covers
    np.testing.assert_allclose(loo[:4], targets[:4], rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(np.abs(loo[4:, 0]), [9.0, 9.0])  # each predicted by the other


def test_casadi_loo_objective_matches_numpy_and_finite_differences(rng):
    z = rng.uniform(size=(8, 2))
    targets = rng.normal(size=(8, 3))
    model = RBFRegression(ridge=1e-4)
    x = rng.uniform(0.0, 1.0, size=2 * 3 * 2)
    x[6:] = rng.uniform(1.0, 3.0, 6)
    objective = LooObjective(8, 3, 2, 3, 1e-4)
    value, gradient = objective(x, z, targets)
    assert value == pytest.approx(model._weight_loo(x, z, targets, 3), rel=1e-10)
    h = 1e-6
    loo = model._weight_loo
    fd = [(loo(x + h * e, z, targets, 3) - loo(x - h * e, z, targets, 3)) / (2 * h)
          for e in np.eye(x.size)]
    np.testing.assert_allclose(gradient, fd, rtol=1e-4, atol=1e-8)


def test_lwr_beats_kr_at_new_queries_on_irregular_nonlinear_problem():
    train = np.array([0.0, 0.15, 0.3, 0.45, 0.6, 0.75, 1.8, 3.0])
    problem = make_problem(train)
    test = np.array([0.4, 1.2, 2.0, 2.5, 2.9])
    truth = np.stack([true_path(q) for q in test])
    errors = {}
    for model in (KernelRegression(), RBFRegression()):
        generated = model.fit(problem).generate(test[:, None])
        errors[model.method] = np.abs(generated.trajectories - truth).max(axis=(1, 2)).mean()
    assert errors["lwr"] < 0.25 * errors["kr"]


def test_lwr_loo_search_improves_on_initial_placement():
    problem = make_problem(np.linspace(0, 3, 10))
    fitted = RBFRegression(optimise=True).fit(problem)
    plain = RBFRegression().fit(problem)
    assert fitted.loo_error_ <= plain.loo_error_
    assert 1 <= fitted.n_kernels_ < 10
    refined = [v for v in fitted.search_.values() if "optimised" in v]
    assert refined and all(v["optimised"] <= v["initial"] for v in refined)
    best = {n: min(v.values()) for n, v in fitted.search_.items()}
    lowest = min(best.values())
    assert fitted.loo_error_ <= lowest + fitted.tolerance
    assert fitted.n_kernels_ == min(n for n, v in best.items() if v <= lowest + fitted.tolerance)
    exact = RBFRegression(optimise=True, tolerance=0.0).fit(problem)
    assert exact.loo_error_ == pytest.approx(lowest)


def _dtw(a: np.ndarray, b: np.ndarray) -> float:
    """Dynamic time warping by its recurrence: sqrt of the least sum of squared point
    distances along a monotone alignment (the distance dtaidistance computes)."""
    cost = np.sum((a[:, None, :] - b[None, :, :]) ** 2, axis=2)
    total = np.full((len(a) + 1, len(b) + 1), np.inf)
    total[0, 0] = 0.0
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            total[i, j] = cost[i - 1, j - 1] + min(total[i - 1, j], total[i, j - 1],
                                                    total[i - 1, j - 1])
    return float(np.sqrt(total[-1, -1]))


def test_trajectory_criterion_uses_dtw():
    """loo_error_ of criterion="trajectory" is eq. 17: the squared DTW distances between the
    leave-one-out rollouts and the demonstrations, over those of the mean prediction,
    recomputed here by DTW's recurrence (and not eq. 16's weight-space error)."""
    problem = make_problem(np.linspace(0, 3, 6))
    model = RBFRegression(criterion="trajectory", max_iterations=20).fit(problem)
    assert "trajectory" in model.summary()
    demos = problem.demos.trajectories[:, ::4]
    times = problem.demos.times[::4]
    assert len(times) < len(problem.demos.times)  # the DTW below is O(T^2) in Python

    def rollouts(targets):
        weights = targets.reshape(len(targets), 2, 15)
        return problem.dmp.rollout(weights, problem.demos.trajectories[:, 0],
                                   problem.demos.trajectories[:, -1], problem.demos.times)

    targets = model.targets_
    loo = rollouts(model.leave_one_out())[:, ::4]
    mean = rollouts(np.repeat(targets.mean(axis=0, keepdims=True), len(targets), 0))[:, ::4]
    # The model's criterion on the same subsampled times, through its own DTW.
    from tdmp.regression.rbf import _sum_dtw

    ours = _sum_dtw(loo, demos) / _sum_dtw(mean, demos)
    brute = (sum(_dtw(a, b) ** 2 for a, b in zip(loo, demos))
             / sum(_dtw(a, b) ** 2 for a, b in zip(mean, demos)))
    assert ours == pytest.approx(brute, rel=1e-9)
    # On the full sampling: what the fit reports (its optimiser's value, at the point it
    # stored to within the last digits of Powell's search).
    full_loo = rollouts(model.leave_one_out())
    full_mean = rollouts(np.repeat(targets.mean(axis=0, keepdims=True), len(targets), 0))
    full = problem.demos.trajectories
    assert model.loo_error_ == pytest.approx(
        _sum_dtw(full_loo, full) / _sum_dtw(full_mean, full), rel=1e-3)
    weight_error = (np.sum((targets - model.leave_one_out()) ** 2)
                    / np.sum((targets - targets.mean(axis=0)) ** 2))
    assert abs(model.loo_error_ - weight_error) > 1e-3 * weight_error


def test_goals_are_regressed_when_the_task_leaves_them_out():
    problem = make_problem(np.linspace(0, 3, 8), goal_given=False)
    model = RBFRegression().fit(problem)
    weights, goals = model.predict([[1.5]])
    assert weights.shape == (1, 2, 15) and goals.shape == (1, 2)
    np.testing.assert_allclose(goals[0], true_path(1.5)[-1], atol=0.05)
    generated = model.generate([[1.5]])
    np.testing.assert_allclose(generated.trajectories[0, -1], true_path(1.5)[-1], atol=0.05)


@pytest.mark.parametrize("make", [KernelRegression, RBFRegression])
def test_model_file_round_trip(tmp_path, make):
    problem = make_problem(np.linspace(0, 3, 7))
    model = make().fit(problem)
    path = model.save(tmp_path / "model.npz")
    loaded = load_model(path)
    queries = np.linspace(-0.5, 3.5, 9)[:, None]       # two of them beyond the bounds
    np.testing.assert_allclose(loaded.regression_weights(queries).weights,
                               model.regression_weights(queries).weights)
    with tdmp.regression.base.extrapolation_expected():
        np.testing.assert_allclose(loaded.predict_weights(queries, problem),
                                   model.predict_weights(queries))
    with pytest.raises(tdmp.TdmpError, match="pass the problem"):
        loaded.generate(queries)
    with pytest.raises(tdmp.TdmpError, match=r"^predict: this model was loaded from a file; "
                                              r"pass the problem"):
        loaded.predict(queries)
    with pytest.warns(tdmp.ExtrapolationWarning):
        a = loaded.generate(queries, problem=problem)
        b = model.generate(queries)
    np.testing.assert_allclose(a.trajectories, b.trajectories)
    other = tdmp.Problem(tdmp.DMP(n_basis=10), problem.task, problem.demos)
    with pytest.raises(tdmp.TdmpError, match="was fitted on another problem: it has DMP"):
        loaded.generate(queries, problem=other)


def test_model_file_errors(tmp_path):
    problem = make_problem(np.linspace(0, 3, 5))
    path = RBFRegression().fit(problem).save(tmp_path / "m.npz")
    data = dict(np.load(path))
    meta = str(data["meta"])
    current = f'"version": {MODEL_VERSION}'
    for name, change, match in [
        ("version", meta.replace(current, '"version": 99'), "format version 99"),
        ("format", meta.replace("tdmp-model", "other"), "not a tdmp model"),
        ("json", "{broken", "not a readable model file"),
    ]:
        bad = tmp_path / f"{name}.npz"
        np.savez(bad, **(data | {"meta": np.array(change)}))
        with pytest.raises(tdmp.TdmpError, match=match):
            load_model(bad)
    assert current in meta
    # an unknown method behind a matching digest (a writer of another program)
    rewrite_model_file(path, tmp_path / "method.npz",
                       lambda meta, arrays: meta.update(method="magic"))
    with pytest.raises(tdmp.TdmpError, match="unknown method 'magic'"):
        load_model(tmp_path / "method.npz")
    # an array missing: refused by the digest, and (with the digest made to match, as a
    # writer that got the structure wrong would) by the structural check behind it
    missing = tmp_path / "missing.npz"
    np.savez(missing, **{k: v for k, v in data.items() if k != "fitted_centers"})
    with pytest.raises(tdmp.TdmpError, match="edited after it was written"):
        load_model(missing)
    rewrite_model_file(path, missing, lambda meta, arrays: arrays.pop("fitted_centers"))
    with pytest.raises(tdmp.TdmpError, match="corrupt model file"):
        load_model(missing)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"PK\x03\x04garbage")
    with pytest.raises(tdmp.TdmpError, match="not a readable model file"):
        load_model(garbage)


def test_estimator_settings_are_validated():
    with pytest.raises(tdmp.TdmpError, match="criterion"):
        RBFRegression(criterion="dtw")
    with pytest.raises(tdmp.TdmpError, match="n_kernels"):
        RBFRegression(n_kernels=0)
    with pytest.raises(TypeError, match="n_kernel"):
        RBFRegression(n_kernel=3)
    with pytest.raises(tdmp.TdmpError, match="outside"):
        KernelRegression(outside="extrapolate")
    with pytest.raises(tdmp.TdmpError, match="N >= M interpolates"):
        RBFRegression(n_kernels=5).fit(make_problem(np.linspace(0, 1, 5)))
    with pytest.raises(tdmp.TdmpError, match="not fitted"):
        RBFRegression().predict([[0.0]])
    model = KernelRegression().fit(make_problem(np.linspace(0, 1, 3)))
    with pytest.raises(tdmp.TdmpError, match="expected 1 value"):
        model.predict([[0.0, 1.0]])


def test_global_stage_takes_the_best_shared_precision_of_the_lattice():
    """The screened error of each N is the lowest of the brute-force lattice of shared
    log-precisions at the farthest-point centers, recomputed here in numpy."""
    problem = make_problem(np.linspace(0, 3, 9))
    model = RBFRegression().fit(problem)
    z = (model.queries_ - model.queries_.min(0)) / np.ptp(model.queries_, axis=0)
    for n, entry in model.search_.items():
        centers = _farthest_point_centers(z, n)
        values = []
        for log_precision in np.linspace(*_LOG_PRECISION_BOUNDS, _LATTICE_SIZE):
            features = rbf_features(z, centers, np.full_like(centers, np.exp(log_precision)))
            _, loo = leave_one_out_residuals(features, model.targets_, model.ridge)
            centered = model.targets_ - model.targets_.mean(0)
            values.append(np.sum(loo**2) / np.sum(centered**2))
        assert entry["initial"] == pytest.approx(min(values), rel=1e-9)


def test_farthest_point_ties_go_to_the_first_candidate_whatever_the_rounding(rng):
    # A regular grid: every farthest-point choice after the first is a tie; rounding-level
    # perturbations of the queries must not change which training queries become centers.
    grid = np.linspace(0.0, 1.0, 9)[:, None]
    reference = _farthest_point_centers(grid, 5)
    for _ in range(20):
        noisy = grid * (1 + 1e-13 * rng.standard_normal(grid.shape))
        np.testing.assert_allclose(_farthest_point_centers(noisy, 5), reference, atol=1e-12)


def test_newton_finish_reaches_the_bounded_minimum_of_a_quadratic():
    """Against the closed form: the minimum of 1/2 x'Ax - b'x over a box, where one variable
    ends on its bound (found by brute force over which bounds are active)."""
    a = np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]])
    b = np.array([1.0, -8.0, 2.0])
    bounds = np.array([[-1.5, 1.5], [-1.0, 1.0], [-1.5, 1.5]])

    def evaluate(x):
        return 0.5 * x @ a @ x - b @ x, a @ x - b, a

    # x2 would be below -1 unconstrained: it sits on its lower bound -1, the others solve the rest
    fixed = np.array([0.0, -1.0, 0.0])
    free = [0, 2]
    rest = np.linalg.solve(a[np.ix_(free, free)], b[free] - a[np.ix_(free, [1])] @ [-1.0])
    expected = fixed.copy()
    expected[free] = rest
    assert np.all((expected >= bounds[:, 0]) & (expected <= bounds[:, 1]))
    assert (a @ expected - b)[1] > 0     # the bound holds x2 back: KKT
    start = np.clip(expected + np.array([0.3, 0.0, -0.2]), bounds[:, 0], bounds[:, 1])
    start[1] = -1.0
    np.testing.assert_allclose(newton_finish(start, evaluate, bounds), expected, atol=1e-13)


def test_lwr_reaches_the_same_model_from_data_changed_by_rounding(rng):
    """The same N and the same arrays to 1e-7 (relative) when every query and trajectory
    value is multiplied by 1 + 1e-12 N(0, 1): the search does not amplify rounding (the
    L-BFGS-B search over every center and spread of earlier versions changed N on a third
    of generated problems). One 1-D and one 2-D generated problem, and a regular grid."""
    from tdmp.problem.families import random_problem

    problems = [random_problem(seed, query_dim=k).problem for seed, k in ((502, 1), (503, 2))]
    problems.append(make_problem(np.linspace(0, 3, 11)))
    for problem in problems:
        reference = RBFRegression().fit(problem)
        for _ in range(2):
            demos = problem.demos
            noisy = tdmp.Demonstrations(
                demos.queries * (1 + 1e-12 * rng.standard_normal(demos.queries.shape)),
                demos.trajectories * (1 + 1e-12 * rng.standard_normal(
                    demos.trajectories.shape)), demos.times)
            model = RBFRegression().fit(tdmp.Problem(dmp=problem.dmp, task=problem.task,
                                                     demos=noisy))
            assert model.n_kernels_ == reference.n_kernels_
            for name in ("centers_", "precisions_", "output_weights_"):
                mine, theirs = getattr(model, name), getattr(reference, name)
                assert np.abs(mine - theirs).max() <= 1e-7 * np.abs(theirs).max(), name


def test_the_papers_averaged_output_weights_and_their_leave_one_out():
    """RBFRegression(output_weights="average"), eqs. 8-10: each kernel's eta the
    psi-weighted average of the targets; its leave-one-out residuals against refitting by
    hand without each sample; every prediction a convex combination of the targets."""
    from tdmp.regression.rbf import averaged_output_weights

    problem = make_problem(np.linspace(0, 3, 7))
    model = RBFRegression(output_weights="average").fit(problem)
    assert 1 <= model.n_kernels_ <= 7
    queries = (problem.demos.queries - model.query_offset_) / model.query_scale_
    centers = (model.centers_ - model.query_offset_) / model.query_scale_
    precisions = model.precisions_ * model.query_scale_**2
    targets = model.targets_

    def by_hand(q, c, p, t):
        psi = np.exp(-0.5 * np.sum((q[:, None] - c[None]) ** 2 * p[None], axis=2))  # (M, N)
        eta = (psi.T @ t) / psi.sum(axis=0)[:, None]
        return eta

    np.testing.assert_allclose(model.output_weights_, by_hand(queries, centers, precisions,
                                                              targets), rtol=1e-9, atol=1e-9)
    _, loo = averaged_output_weights(queries, centers, precisions, targets)
    for j in range(len(targets)):
        keep = np.delete(np.arange(len(targets)), j)
        eta = by_hand(queries[keep], centers, precisions, targets[keep])
        psi = np.exp(-0.5 * np.sum((queries[j] - centers) ** 2 * precisions, axis=1))
        np.testing.assert_allclose(loo[j], targets[j] - (psi / psi.sum()) @ eta, rtol=1e-9,
                                   atol=1e-9)
    predicted = model.regression_weights([[1.3]]).weights.reshape(-1)
    low, high = targets.min(axis=0), targets.max(axis=0)
    assert np.all(predicted >= low - 1e-9) and np.all(predicted <= high + 1e-9)
    with pytest.raises(tdmp.TdmpError, match="keep optimise=False"):
        RBFRegression(output_weights="average", optimise=True)
