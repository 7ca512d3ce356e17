"""Eq. 18 as the paper writes its parameters (``TaskOrientedRegression(parameters="kernels")``):
the kernels optimised, eta following from the data. Checked against independent numpy
computations of eqs. 8-10 and 14."""

import casadi as ca
import numpy as np
import pytest
from helpers import brute_clearance, planar_problem

import tdmp
from tdmp.regression.rbf import averaged_output_weights, leave_one_out_residuals, rbf_features
from tdmp.regression.rbf_casadi import casadi_output_weights


@pytest.mark.parametrize("mode", ["least-squares", "average"])
def test_casadi_output_weights_equal_the_numpy_ones(mode):
    rng = np.random.default_rng(3)
    queries, centers = rng.random((7, 2)), rng.random((3, 2))
    log_precisions, targets = rng.normal(2.0, 1.0, (3, 2)), rng.normal(size=(7, 4))
    eta, residuals = (np.array(ca.evalf(value)) for value in casadi_output_weights(
        ca.DM(queries), ca.DM(centers), ca.DM(log_precisions), ca.DM(targets), mode, 1e-8))
    precisions = np.exp(log_precisions)
    if mode == "average":
        expected = averaged_output_weights(queries, centers, precisions, targets)
    else:
        expected = leave_one_out_residuals(rbf_features(queries, centers, precisions),
                                           targets, 1e-8)
    np.testing.assert_allclose(eta, expected[0], atol=1e-12)
    np.testing.assert_allclose(residuals, expected[1], atol=1e-12)
    # leave-one-out by brute force: refit without each sample
    for j in range(len(queries)):
        others = np.delete(np.arange(len(queries)), j)
        if mode == "average":
            weights = np.exp(-0.5 * np.einsum("nik,ik->in", (queries[others, None] - centers)
                                              ** 2, precisions))
            left_out = (weights @ targets[others]) / weights.sum(axis=1, keepdims=True)
        else:
            features = rbf_features(queries[others], centers, precisions)
            left_out = np.linalg.solve(features.T @ features + 1e-8 * np.eye(3),
                                       features.T @ targets[others])
        prediction = rbf_features(queries[j:j + 1], centers, precisions) @ left_out
        np.testing.assert_allclose(residuals[j], targets[j] - prediction[0], atol=1e-9)


def test_without_a_task_the_kernels_minimise_the_leave_one_out_error():
    """beta = 0, nothing to avoid, no pull towards LWR's kernels: eq. 18 over the kernels is
    eq. 16 over them. Measured with numpy on the fitted network: its leave-one-out error is
    below that of LWR's lattice search at the same N, no small move of a center or a spread
    lowers it (a local minimum), and eta is eq. 9's least squares of the data."""
    problem = planar_problem(np.linspace(0, 3, 8), None)
    lwr = tdmp.RBFRegression(n_kernels=4).fit(problem)
    model = tdmp.TaskOrientedRegression(parameters="kernels", n_kernels=4, beta=0.0,
                                        kernel_proximity=0.0,
                                        weight_basis="demos").fit(problem)
    assert model.verified_ and model.n_kernels_ == 4
    assert [phase["name"] for phase in model.phases_] == ["kernels"]
    targets = model.targets_

    def loo(centers, precisions):
        features = rbf_features(model.queries_, centers, precisions)
        return float(np.sum(leave_one_out_residuals(features, targets, 1e-8)[1] ** 2))

    found = loo(model.centers_, model.precisions_)
    assert found < loo(lwr.centers_, lwr.precisions_)
    for i in range(4):
        for step in (-1e-3, 1e-3):
            centers, precisions = model.centers_.copy(), model.precisions_.copy()
            centers[i] += step * 3.0      # the query range is 3
            assert loo(centers, model.precisions_) >= found * (1 - 1e-6)
            precisions[i] *= np.exp(step)
            assert loo(model.centers_, precisions) >= found * (1 - 1e-6)
    # the least squares of the targets' deviations from their mean (the ridge shrinks
    # towards the mean)
    mean = targets.mean(axis=0)
    eta, _ = leave_one_out_residuals(rbf_features(model.queries_, model.centers_,
                                                  model.precisions_), targets - mean, 1e-8)
    scale = np.abs(targets).max()
    np.testing.assert_allclose(model.output_weights_, mean + eta, atol=1e-6 * scale)


def test_kernels_with_averaged_weights_keep_the_clearance_and_predict_combinations(tmp_path):
    queries = np.linspace(0, 3, 7)
    circle = tdmp.Circle(center=(1.2, 4.0), radius=0.3)
    problem = planar_problem(queries, circle, clearance=0.05)
    model = tdmp.TaskOrientedRegression(parameters="kernels", output_weights="average",
                                        kernel_candidates=2).fit(problem)
    assert model.verified_ and model.verified_min_clearance_ >= 0.05
    # N chosen by eq. 18's value among the verified candidates
    assert len(model.kernel_search_) == 2 and model.n_kernels_ in model.kernel_search_
    values = {n: v for n, v in model.kernel_search_.items() if not isinstance(v, str)}
    assert values[model.n_kernels_] == min(values.values())
    # eqs. 8-10: eta the Gaussian-weighted average of the training targets, so every
    # prediction is a convex combination of them
    eta, _ = averaged_output_weights(model.queries_, model.centers_, model.precisions_,
                                     model.targets_)
    np.testing.assert_allclose(model.output_weights_, eta,
                               atol=1e-6 * np.abs(model.targets_).max())
    dense = np.linspace(0, 3, 301)[:, None]
    assert brute_clearance(model.generate(dense).trajectories, circle).min() >= 0.05
    assert all(r["solver"] == "ipopt" and r["status"] in ("Solve_Succeeded",
                                                          "Solved_To_Acceptable_Level")
               for r in model.rounds_)
    loaded = tdmp.load_model(model.save(tmp_path / "kernels.npz"))
    assert loaded.kernel_search_ == model.kernel_search_
    assert loaded.get_params() == model.get_params()
    np.testing.assert_array_equal(loaded.predict(dense, problem).weights,
                                  model.predict(dense).weights)


@pytest.mark.parametrize("output_weights", ["least-squares", "average"])
def test_kernels_alone_cannot_leave_colliding_demonstrations_and_say_so(output_weights):
    """With eta from the data, a prediction is a combination of the training weights that
    only the kernels shape: where three neighbouring demonstrations run through the obstacle
    (the paper refines them first, eq. 19), no kernels make their queries clear, and the
    fit says so in one line instead of returning a colliding model."""
    queries = np.linspace(0, 3, 7)
    circle = tdmp.Circle(center=(0.4, 4.0), radius=0.5)   # on the q = 2, 2.5 and 3 demos
    problem = planar_problem(queries, circle, clearance=0.05)
    with pytest.raises(tdmp.TdmpError, match=r"IPOPT failed \(\w+\) after \d+ iterations; "
                                             r"worst constraint: query") as refused:
        tdmp.TaskOrientedRegression(parameters="kernels", output_weights=output_weights,
                                    n_kernels=3).fit(problem)
    # the demonstrations within the clearance are named, and what to do
    assert "demonstration(s) 3, 4, 5, 6 come within the clearance" in str(refused.value)
    assert "\n" not in str(refused.value)
    # without n_kernels: every N tried, and the same advice, once
    with pytest.raises(tdmp.TdmpError, match=r"verified for no N of \[\d+, \d+\] \(N = ")\
            as refused:
        tdmp.TaskOrientedRegression(parameters="kernels", output_weights=output_weights,
                                    kernel_candidates=2).fit(problem)
    assert str(refused.value).count("refine them first") == 1


def test_kernel_settings_are_checked():
    with pytest.raises(tdmp.TdmpError, match="parameters: expected one of"):
        tdmp.TaskOrientedRegression(parameters="kernel")
    with pytest.raises(tdmp.TdmpError, match="output_weights"):
        tdmp.TaskOrientedRegression(output_weights="mean")
    with pytest.raises(tdmp.TdmpError, match="kernel_candidates"):
        tdmp.TaskOrientedRegression(kernel_candidates=0)
    with pytest.raises(tdmp.TdmpError, match="choose one"):
        tdmp.TaskOrientedRegression(parameters="kernels", optimise_kernels=False)
    with pytest.raises(tdmp.TdmpError, match="one IPOPT phase over the kernels"):
        tdmp.TaskOrientedRegression(parameters="kernels", steps=("sides", "feasibility"))
    tdmp.TaskOrientedRegression(parameters="kernels",
                                steps=("feasibility", "weak-arrival", "free", "restart"))
    with pytest.raises(tdmp.TdmpError, match="n_kernels: 9 kernels for 8 demonstrations"):
        tdmp.TaskOrientedRegression(parameters="kernels", n_kernels=9).fit(
            tdmp.load_problem("irregular"))


def test_a_pose_task_over_the_kernels_keeps_its_orientation():
    """The search over N fits candidates on the positions; the pose problem's orientation
    regression is still this model's."""
    problem = tdmp.load_problem("pose_pour")
    model = tdmp.TaskOrientedRegression(parameters="kernels", kernel_candidates=1).fit(problem)
    assert model.pose_problem_ is problem and model.orientation_ is not None
    generated = model.generate(problem.demos.queries[:2])
    assert generated.trajectories.shape[-1] == 7
