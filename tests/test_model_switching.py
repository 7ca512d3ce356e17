import numpy as np
import pytest

import tdmp
from tdmp.app.cli import main
from tdmp.models import load_model
from tdmp.switching.em import likelihood, local_support_prior, run_em
from tdmp.switching.model_switching import ModelSwitching

TIMES = np.linspace(0.0, 1.0, 100)
S = TIMES**3 * (10 - 15 * TIMES + 6 * TIMES**2)
BUMP = np.sin(np.pi * S) ** 2
CIRCLE = tdmp.Circle(center=(0.0, 4.0), radius=1.0)


def side_path(q, side=None):
    """Goal (q, 8); the bump takes the path round the circle on the side of q."""
    side = np.sign(q) if side is None else side
    return np.stack([q * S + side * 1.6 * BUMP, 8.0 * S], axis=1)


def singular_problem(queries=(-2.0, -1.5, -1.0, -0.5, 0.5, 1.0, 1.5, 2.0), outlier=None):
    queries = np.asarray(queries, dtype=float)
    paths = [side_path(q) for q in queries]
    if outlier is not None:                       # a straight line through the circle
        paths[outlier] = np.stack([queries[outlier] * S, 8.0 * S], axis=1)
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 8.0]),
                     obstacles=[CIRCLE], query_bounds=[(-2.0, 2.0)], clearance=0.05)
    return tdmp.Problem(tdmp.DMP(n_basis=10), task,
                        tdmp.Demonstrations(queries[:, None], np.stack(paths), TIMES))


@pytest.fixture(scope="module")
def singular():
    """The singular problem and model switching fitted on it, shared by the tests that only
    read the fitted model."""
    problem = singular_problem()
    return problem, ModelSwitching().fit(problem)


def brute_clearance(paths):
    return (np.min(np.linalg.norm(paths - np.array(CIRCLE.center), axis=-1), axis=-1)
            - CIRCLE.radius)


def test_prior_matches_brute_force():
    rng = np.random.default_rng(0)
    for k in (1, 2, 3):
        centers = rng.uniform(size=(4, k))
        queries = rng.uniform(-0.5, 1.5, size=(50, k))
        allowed = local_support_prior(queries, centers)
        for i, q in enumerate(queries):
            for m, c_m in enumerate(centers):
                blocked = any(float(np.dot(q - c_j, c_m - c_j)) < 0
                              for j, c_j in enumerate(centers) if j != m)
                assert allowed[i, m] == (not blocked)
    # A model is always allowed at its own center, and with one model everywhere.
    assert np.all(np.diag(local_support_prior(centers, centers)))
    assert np.all(local_support_prior(queries, centers[:1]))


def test_likelihood_is_eq22_divided_by_its_peak():
    """The paper's eq. 22, 1 / (sqrt(2 pi) sigma) exp(-c / 2 sigma), over its value at c = 0;
    and the squared form, the Gaussian density of c over its peak."""
    costs = np.array([0.0, 0.5, 1.0, 3.0])
    sigma = 0.5
    paper = np.exp(-costs / (2 * sigma)) / (np.sqrt(2 * np.pi) * sigma)
    np.testing.assert_allclose(likelihood(costs, sigma), paper * np.sqrt(2 * np.pi) * sigma)
    density = np.exp(-costs**2 / (2 * sigma**2)) / (np.sqrt(2 * np.pi) * sigma)
    np.testing.assert_allclose(likelihood(costs, sigma, "squared"),
                               density * np.sqrt(2 * np.pi) * sigma)
    # p_min = 0.5 with sigma = 0.5: c <= ln 2 (the paper's form), c <= 0.589 (squared)
    assert likelihood(np.log(2.0), 0.5) == pytest.approx(0.5)
    with pytest.raises(tdmp.TdmpError, match="likelihood form"):
        likelihood(costs, sigma, "cubic")


def cluster_e_step(values, sigma=1.0, centre=np.mean):
    """Synthetic E-step: a model is its samples' centre; cost = distance to it."""
    def e_step(labels):
        k = labels.max() + 1
        centres = np.array([centre(values[labels == g]) for g in range(k)])
        return likelihood(np.abs(values[:, None] - centres[None]), sigma, "squared")
    return e_step


def test_em_recovers_two_clusters_from_a_mixed_start():
    values = np.array([0.0, 0.2, 0.4, 5.0, 5.2, 5.4])
    result = run_em([0, 1, 0, 1, 0, 1], cluster_e_step(values, sigma=3.0), p_min=0.05,
                    num_min=2)
    assert result.stop_reason.startswith("converged")
    np.testing.assert_array_equal(result.labels, [0, 0, 0, 1, 1, 1])


def test_em_creates_a_model_from_the_unsorted_set():
    values = np.array([0.0, 0.1, 0.2, 0.3, 6.0, 6.1])
    result = run_em(np.zeros(6, dtype=int), cluster_e_step(values, sigma=0.5, centre=np.median),
                    p_min=0.1, num_min=2)
    np.testing.assert_array_equal(result.labels, [0, 0, 0, 0, 1, 1])
    assert result.rounds[0]["created"] == 1 and result.n_models == 2


def test_guard_stops_a_create_remove_cycle():
    """Samples 4 and 5 fit no model, not even their own: without the guard, a model would
    be created from them and removed again forever."""
    def e_step(labels):
        k = labels.max() + 1
        probabilities = np.zeros((6, k))
        for g in range(k):
            probabilities[labels == g, g] = 1.0
        probabilities[4, :] = 0.01
        probabilities[5, :] = 0.02
        return probabilities

    result = run_em([0, 0, 0, 0, 0, 0], e_step, p_min=0.5, num_min=2, max_rounds=20)
    assert result.stop_reason.startswith("converged")
    assert len(result.rounds) <= 5
    np.testing.assert_array_equal(result.labels, [0, 0, 0, 0, -1, -1])
    assert any(r.get("dropped") for r in result.rounds)


def test_singular_problem_two_models_collision_free_near_the_singular_point(singular):
    problem, model = singular
    assert len(model.models_) >= 2
    assert model.outliers_.size == 0
    # Dense grid with queries within 0.02 of the singular point q = 0.
    grid = np.concatenate([np.linspace(-2, 2, 401), np.linspace(-0.02, 0.02, 41)])[:, None]
    generated = model.generate(grid)
    assert brute_clearance(generated.task_trajectories).min() >= problem.task.clearance - 1e-9
    assert set(np.unique(generated.model_index)) == set(range(len(model.models_)))
    # Closer to the ground truth (the family the demonstrations come from) than KR.
    tests = np.array([-1.75, -0.75, -0.25, -0.02, 0.02, 0.25, 0.75, 1.75])[:, None]
    truth = np.stack([side_path(q[0]) for q in tests])
    kr = tdmp.KernelRegression().fit(problem).generate(tests)
    ours = model.generate(tests)
    error = np.max(np.linalg.norm(ours.task_trajectories - truth, axis=2), axis=1)
    kr_error = np.max(np.linalg.norm(kr.task_trajectories - truth, axis=2), axis=1)
    assert error.mean() < kr_error.mean()
    assert brute_clearance(kr.task_trajectories).min() < 0      # KR does collide near 0


def test_outlier_demonstration_is_flagged_and_only_it():
    problem = singular_problem(queries=(0.6, 0.9, 1.2, 1.5, 1.8, 2.1), outlier=2)
    problem = tdmp.Problem(problem.dmp, tdmp.Task(
        start=np.zeros(2), goal=lambda q: np.array([q[0], 8.0]), obstacles=[CIRCLE],
        query_bounds=[(0.6, 2.1)], clearance=0.05), problem.demos)
    assert brute_clearance(problem.demos.trajectories)[2] < 0
    model = ModelSwitching(refine="none").fit(problem)
    np.testing.assert_array_equal(model.outliers_, [2])
    assert len(model.models_) == 1
    # With refinement every movement is repaired first; the outlier may still be flagged
    # (its repair can pass the circle on the other side), the others are not.
    repaired = ModelSwitching(refine="qp").fit(problem)
    assert set(repaired.outliers_.tolist()) <= {2}
    assert brute_clearance(repaired.refined_.demos.trajectories).min() >= 0.05


def test_model_file_round_trip(singular, tmp_path):
    problem, model = singular
    model.save(tmp_path / "switching.npz")
    loaded = load_model(tmp_path / "switching.npz")
    queries = np.linspace(-2, 2, 37)[:, None]
    a, b = model.generate(queries), loaded.generate(queries, problem=problem)
    np.testing.assert_allclose(a.trajectories, b.trajectories)
    np.testing.assert_array_equal(a.model_index, b.model_index)
    # the default selection needs no problem: a loaded model predicts as the fitted one
    fresh = load_model(tmp_path / "switching.npz")
    np.testing.assert_array_equal(fresh.regression_weights(queries).weights,
                                  model.regression_weights(queries).weights)
    np.testing.assert_array_equal(fresh.query_scale_, model.query_scale_)
    # the checked selection rolls out every model's movement on the problem
    with pytest.raises(tdmp.TdmpError, match="needs the problem"):
        fresh.set_params(selection="checked").regression_weights(queries)
    # generate(problem=...) does not leave the problem behind in the model.
    with pytest.raises(tdmp.TdmpError, match="pass the problem"):
        loaded.generate(queries)
    assert not hasattr(loaded, "problem_")


def test_em_merges_linked_models_whose_union_explains_itself():
    """Two models of one cluster (linked) merge; the other cluster, not linked to them and
    far off, stays its own model."""
    values = np.array([0.0, 0.1, 0.2, 0.3, 6.0, 6.1])
    adjacency = np.zeros((6, 6), dtype=bool)
    for i, j in ((0, 1), (1, 2), (2, 3), (4, 5)):
        adjacency[i, j] = adjacency[j, i] = True

    def union_scores(union):
        spread = values[union].max() - values[union].min()
        return np.full(len(union), np.exp(-spread))

    result = run_em([0, 0, 1, 1, 2, 2], cluster_e_step(values, sigma=0.5), p_min=0.5,
                    num_min=2, adjacency=adjacency, merge_scores=union_scores)
    np.testing.assert_array_equal(result.labels, [0, 0, 0, 0, 1, 1])
    assert result.rounds[0]["merged"] == 1


def test_a_small_unsorted_group_grows_with_its_nearest_linked_samples():
    """Sample 3 leaves model 0 alone (below num_min = 2): it takes its nearest linked
    sample (2, not the farther 1) and the two become a model."""
    values = np.array([0.0, 0.1, 0.2, 0.3])

    def e_step(labels):
        k = labels.max() + 1
        probabilities = np.zeros((4, k))
        for g in range(k):
            probabilities[labels == g, g] = 1.0
        if k == 1:
            probabilities[3, 0] = 0.0       # the first model serves sample 3 badly
        return probabilities

    adjacency = np.ones((4, 4), dtype=bool) & ~np.eye(4, dtype=bool)
    distances = np.abs(values[:, None] - values[None])
    result = run_em([0, 0, 0, 0], e_step, p_min=0.5, num_min=2, adjacency=adjacency,
                    distances=distances)
    np.testing.assert_array_equal(result.labels, [0, 0, 1, 1])
    assert result.rounds[0]["grown"] == 1
    with pytest.raises(tdmp.TdmpError, match="distances"):
        run_em([0, 0, 0, 0], e_step, p_min=0.5, num_min=2, distances=distances)


@pytest.mark.parametrize("make", [singular_problem, "pillar"])
def test_em_from_one_model_discovers_one_model_per_side(make):
    """Algorithm 1's start (every sample in one model): EM splits the singular problem
    into its two sides, the same models as the passing graph's components give; the side
    of each demonstration is its goal's sign by construction. The 3-D pillar too."""
    if make == "pillar":
        from tdmp.scenarios import load_scenario

        problem = load_scenario("pillar_3d")["problem"]
    else:
        problem = make()
    single = ModelSwitching(init="single").fit(problem)
    sides = ModelSwitching(init="sides").fit(problem)
    assert single.em_history_[0]["models"] == 1
    assert single.initial_labels_.tolist() == [0] * problem.demos.n_demos
    np.testing.assert_array_equal(single.labels_, sides.labels_)
    goal_side = np.sign(problem.demos.queries[:, 0])
    assert len(single.models_) == 2
    for g in range(2):
        assert len(set(goal_side[single.labels_ == g].tolist())) == 1
    grid = np.linspace(*problem.task.query_bounds[0], 801)[:, None]
    clearance = problem.task.min_clearance(grid, single.generate(grid).trajectories)
    assert clearance.min() >= problem.task.clearance - 1e-9


def test_settings_are_validated():
    with pytest.raises(tdmp.TdmpError, match="init: expected one of 'single', 'sides'"):
        ModelSwitching(init="one")
    with pytest.raises(tdmp.TdmpError, match="refine"):
        ModelSwitching(refine="sgd")
    with pytest.raises(tdmp.TdmpError, match="task_options"):
        ModelSwitching(task_options={"kernels": 3})
    with pytest.raises(tdmp.TdmpError, match="p_min"):
        ModelSwitching(p_min=2.0)


def test_cli_fit_switching_on_the_singular_scenario(tmp_path, capsys):
    path = tdmp.scenarios.scenario_path("singular_obstacle")
    out = tmp_path / "model.npz"
    assert main(["fit", str(path), "--method", "switching", "--out", str(out)]) == 0
    assert "2 model(s)" in capsys.readouterr().out
    queries = tmp_path / "q.csv"
    queries.write_text("\n".join(str(q) for q in np.linspace(-0.1, 0.1, 21)) + "\n")
    generated = tmp_path / "gen.npz"
    assert main(["generate", str(path), str(out), "--queries", str(queries),
                 "--out", str(generated)]) == 0
    data = np.load(generated)
    assert np.all(data["min_clearance"] >= 0.1 - 1e-9)
    assert set(data["model_index"].tolist()) == {0, 1}


def test_refinement_inside_the_loop_and_with_pi2():
    problem = singular_problem()
    grid = np.linspace(-2, 2, 201)[:, None]
    for model in (ModelSwitching(refine_in_loop=True),
                  ModelSwitching(refine="pi2", random_state=1)):
        model.fit(problem)
        assert len(model.models_) == 2
        assert brute_clearance(model.generate(grid).task_trajectories).min() >= 0.05 - 1e-9


def test_a_model_that_shrinks_below_num_min_is_removed():
    """Model 1 = {3, 4} loses sample 3 (which fits nothing): a one-sample model regresses
    nothing, so it is dissolved and sample 4 returns to D instead of staying a model."""
    def e_step(labels):
        k = labels.max() + 1
        p = np.full((5, k), 0.1)
        p[:3, 0] = 0.9                          # samples 0-2 belong to model 0
        if labels[4] >= 0:
            p[4, labels[4]] = 0.9               # sample 4 fits only the model it is in
        return p

    result = run_em([0, 0, 0, 1, 1], e_step, p_min=0.5, num_min=2, max_rounds=10)
    assert result.rounds[0]["dissolved"] == 1
    for entry in result.rounds:
        sizes = np.bincount([g for g in entry["labels"] if g >= 0])
        assert sizes.min() >= 2
    np.testing.assert_array_equal(result.labels, [0, 0, 0, -1, -1])


def test_unsorted_samples_far_apart_are_outliers_not_a_model():
    """Two deviant samples with good ones between them: with an adjacency of neighbours
    they are two outliers; without one they become a model (the paper's rule)."""
    values = np.array([0.0, 0.1, 3.0, 0.2, 0.3, 3.1, 0.4])

    def e_step(labels):
        k = labels.max() + 1
        p = np.full((7, k), 0.1)
        for g in range(k):
            close = np.abs(values - np.median(values[labels == g])) < 1.0
            p[close, g] = 1.0
        return p

    chain = np.zeros((7, 7), dtype=bool)
    for i in range(6):                          # neighbours along the query axis
        chain[i, i + 1] = chain[i + 1, i] = True
    paper = run_em(np.zeros(7, dtype=int), e_step, p_min=0.5, num_min=2)
    assert paper.n_models == 2
    local = run_em(np.zeros(7, dtype=int), e_step, p_min=0.5, num_min=2, adjacency=chain)
    assert local.n_models == 1
    np.testing.assert_array_equal(local.outliers, [2, 5])


def test_a_new_model_must_explain_its_own_samples():
    """D = {outlier, good neighbour}: they are adjacent, but neither predicts the other, so
    no model is made of them; the least probable (the outlier) is dropped and the
    neighbour rejoins the model."""
    outlier = 4

    def e_step(labels):
        k = labels.max() + 1
        p = np.ones((5, k))
        for g in range(k):
            if np.sum(labels == g) and outlier in np.flatnonzero(labels == g):
                p[3, g] = 0.3                   # the outlier drags the model at its neighbour
        p[outlier] = 0.1
        return p

    def self_scores(group):
        return np.where(np.isin(group, [outlier]), 0.1, 0.2)

    chain = np.ones((5, 5), dtype=bool)
    result = run_em(np.zeros(5, dtype=int), e_step, p_min=0.5, num_min=2, adjacency=chain,
                    self_scores=self_scores)
    np.testing.assert_array_equal(result.labels, [0, 0, 0, 0, -1])
    assert result.rounds[0].get("incoherent") == 1
    assert all(r["created"] == 0 for r in result.rounds)
    without = run_em(np.zeros(5, dtype=int), e_step, p_min=0.5, num_min=2, adjacency=chain)
    assert without.rounds[0]["created"] == 1          # the paper's rule makes {3, 4} a model


def test_task_m_step_runs_eq18_inside_em_and_records_each_round(singular, tmp_path):
    problem, model = singular
    assert model.m_step == "task"
    history = model.em_history_
    assert history and all(r["nlp_solves"] >= 1 or r["reused"] >= 1 for r in history)
    assert history[0]["nlp_solves"] >= 1 and history[0]["fits"] == len(model.models_)
    for entry in history:
        assert isinstance(entry["models"], int) and isinstance(entry["seconds"], float)
        assert isinstance(entry["ipopt_iterations"], int)
        assert len(entry["labels"]) == problem.demos.n_demos
    np.testing.assert_array_equal(history[-1]["labels"], model.labels_)
    # The final models are fitted on their cells (EM's on the boxes of their samples), each
    # once, or reused where the two coincide.
    assert (model.task_model_fits_["fits"] + model.task_model_fits_["reused"]
            == len(model.models_))
    assert "task M-step" in model.summary() and "NLP solve" in model.summary()
    rounds = ", ".join(f"{entry['seconds']:.2f}" for entry in history)
    assert f"rounds of {rounds} s)" in model.summary()
    model.save(tmp_path / "switching.npz")
    assert load_model(tmp_path / "switching.npz").em_history_ == history


def test_m_step_options_are_validated():
    with pytest.raises(tdmp.TdmpError, match="m_step"):
        ModelSwitching(m_step="nlp")
    with pytest.raises(tdmp.TdmpError, match="num_min"):
        ModelSwitching(num_min=1)
    lwr = ModelSwitching(m_step="lwr").fit(singular_problem())
    assert all(r["nlp_solves"] == 0 and r["fits"] == 0 for r in lwr.em_history_)
    assert "LWR M-step" in lwr.summary()


def test_one_sided_family_gives_one_model_collision_free_and_no_good_demo_flagged():
    """Held-out one-sided problems (not the shipped scenarios): with the task M-step every
    one is served by a single model, collision-free on a dense grid, and no demonstration
    but the one bent through the obstacle is taken for an outlier.

    Whether the bent one of seed 10 is flagged is not asserted: after refinement it is clear
    of the obstacle, and its score straddles p_min (0.44 or 0.67) with the local optimum
    L-BFGS-B reaches for LWR's spreads (relative perturbations of 1e-12 of the targets
    reach either). test_outlier_demonstration_is_flagged_and_only_it pins a flagged one."""
    from tdmp.problem.families import random_problem
    from tdmp.util.grid import query_grid

    for seed in (6, 10):        # two grazing recordings; an outlier beside a good sample
        item = random_problem(seed, sides="one", query_dim=1)
        problem = item.problem
        model = ModelSwitching().fit(problem)
        assert len(model.models_) == 1, (seed, model.summary())
        bent = item.description["outlier"]
        assert set(model.outliers_.tolist()) <= ({bent} if bent is not None else set()), seed
        grid = query_grid(problem.task.query_bounds, 301)
        paths = model.generate(grid).task_trajectories
        worst = min(min(float(np.min(o.signed_distance(path)))
                        for o in problem.task.obstacles_for(q)) for q, path in zip(grid, paths))
        assert worst >= problem.task.clearance - 1e-9


def test_cells_overlap_so_no_strip_of_the_domain_is_left_unchecked(singular):
    """Neighbouring cells share at least a grid step; together they cover query_bounds."""
    problem, model = singular
    assert len(model.cells_) == 2
    (low_a, high_a), (low_b, high_b) = sorted(c[0].tolist() for c in model.cells_)
    step = 4.0 / (model._resolution() - 1)
    assert low_a == -2.0 and high_b == 2.0
    assert high_a - low_b >= step - 1e-12          # they overlap by at least one step
    for g, cell in enumerate(model.cells_):
        np.testing.assert_allclose(model.models_[g].problem_.task.query_bounds, cell)


def test_query_metric_is_the_linear_sensitivity_of_the_weights():
    """Against a closed form: weights w0 = z1 + 2 z2, w1 = 2 z1 (z the normalised queries)
    change by sqrt(5) per unit of z1 and by 2 per unit of z2."""
    from tdmp.problem.families import random_problem
    from tdmp.switching.cells import normalised, query_metric

    problem = random_problem(3, sides="one", query_dim=2, n_demos=12).problem
    z = normalised(problem.demos.queries, problem.task.query_bounds)
    weights = np.stack([0.3 + z[:, 0] + 2 * z[:, 1], 2 * z[:, 0] - 1], axis=1)
    np.testing.assert_allclose(query_metric(z, weights), [1.0, 2 / np.sqrt(5)], rtol=1e-10)
    weights = np.stack([z[:, 0], -z[:, 0]], axis=1)                    # z2 changes nothing
    np.testing.assert_allclose(query_metric(z, weights), [1.0, 1e-3])


def test_a_switching_model_file_without_em_history_asks_for_a_refit(singular, tmp_path):
    from helpers import rewrite_model_file

    def as_an_older_file(meta, arrays):                 # version 1: before the digest
        del meta["fitted"]["em_history"]
        meta["version"] = 1
        meta.pop("digest", None)

    path = singular[1].save(tmp_path / "switching.npz")
    rewrite_model_file(path, tmp_path / "old.npz", as_an_older_file, digest=False)
    with pytest.raises(tdmp.TdmpError, match="older tdmp.*refit"):
        load_model(tmp_path / "old.npz")


def test_task_options_are_checked_and_optimise_kernels_is_honoured():
    with pytest.raises(tdmp.TdmpError, match="task_options: expected a dict"):
        ModelSwitching(task_options="abc")
    with pytest.raises(tdmp.TdmpError, match="at least 2"):
        ModelSwitching(num_min=0)
    estimator = ModelSwitching(task_options={"n_kernels": 2})
    estimator.get_params()["task_options"]["n_kernels"] = 3     # a copy, not the estimator's
    assert estimator.task_options == {"n_kernels": 2}
    model = ModelSwitching(task_options={"optimise_kernels": True}).fit(singular_problem())
    assert all(m.kernels_optimised_ for m in model.models_)
    assert model.verified_


def test_history_has_the_final_scoring_when_em_stops_at_max_rounds():
    from tdmp.problem.families import random_problem

    problem = random_problem(700, sides="one").problem
    full = ModelSwitching().fit(problem)
    # EM needs 2 rounds here, and the guard drops a sample: one more run gives it its chance
    assert len(full.em_history_) == 3 and full.em_history_[0]["dropped"] == 1
    model = ModelSwitching(max_em_rounds=1).fit(problem)
    assert model.em_.stop_reason.startswith("max_rounds")
    assert len(model.em_history_) == 2 and model.em_history_[-1]["final_scoring"]
    np.testing.assert_array_equal(model.em_history_[-1]["labels"], model.labels_)
    # The final models were fitted in that last scoring, not after it.
    assert model.task_model_fits_["fits"] == 0


@pytest.mark.parametrize("field, value, message", [
    ("escalated", [7], "escalated is not a list of model indices"),
    ("escalated", ["0"], "escalated is not a list of model indices"),
    ("em_history", [["a", "b"]], "em_history is not a list of rounds"),
    ("em_history", [{"nlp_solves": "x"}], "round 0: nlp_solves is not a count"),
    ("stop_reason", 3, "stop_reason is not a string"),
])
def test_tampered_switching_fields_are_refused(singular, tmp_path, field, value, message):
    from helpers import rewrite_model_file

    path = singular[1].save(tmp_path / "m.npz")
    rewrite_model_file(path, tmp_path / "bad.npz",
                       lambda meta, arrays: meta["fitted"].update({field: value}))
    with pytest.raises(tdmp.TdmpError, match=message):
        load_model(tmp_path / "bad.npz")
    # without the digest made to match, the edit is what is refused
    rewrite_model_file(path, tmp_path / "edited.npz",
                       lambda meta, arrays: meta["fitted"].update({field: value}), digest=False)
    with pytest.raises(tdmp.TdmpError, match="edited after it was written"):
        load_model(tmp_path / "edited.npz")


def test_m_step_box_covers_its_side_and_stops_short_of_the_other(singular):
    """The EM M-step's task model is fitted over the box of the samples that pass on its
    side (its own and those cut off from it in the neighbour graph), never over the other
    side's queries (there a model of this side would have to bend round the obstacle)."""
    from tdmp.switching.fitting import SwitchingFit

    problem, model = singular
    fit = SwitchingFit(model, model._resolution())
    targets = model.targets_from(model.refined_.weights, problem.demos.trajectories[:, -1])
    fit.initial_labels(problem.demos.queries, targets)       # the fit's passing graph
    queries = problem.demos.queries[:, 0]
    for g in range(len(model.models_)):
        members = np.flatnonzero(model.labels_ == g)
        box = fit.member_box(members)[0]
        own = queries[members]
        other = queries[(model.labels_ >= 0) & (model.labels_ != g)]
        assert box[0] <= own.min() and box[1] >= own.max()
        assert not np.any((other >= box[0]) & (other <= box[1]))


def test_a_query_rule_that_comes_within_the_clearance_falls_back_to_the_checked_rule(
        monkeypatch):
    """Predictions only use the query rule where the fit's grid check holds for it: here a
    query rule made to pick the worst model at every query, which collides, so the fitted
    model predicts by checking every model, says so, and its verified clearance is the
    checked rule's (each movement then checked against an independent distance)."""
    from tdmp.refine.demo_cost import cost_normalisation
    from tdmp.switching.selection import LocalModels

    problem = singular_problem()
    model = ModelSwitching()
    scales = cost_normalisation(problem).scales

    def worst_model(self, queries):
        _, _, _, every = self.by_check(queries, model, problem, scales, every=True)
        return np.argmin(every, axis=0)

    monkeypatch.setattr(LocalModels, "by_query", worst_model)
    model.fit(problem)
    assert len(model.models_) >= 2
    assert model.query_selection_min_clearance_ < problem.task.clearance
    assert model.selection == "query" and model.selection_ == "checked"
    assert "predictions check every model" in model.summary()
    assert model.verified_ and model.verified_min_clearance_ >= problem.task.clearance
    grid = np.linspace(-2, 2, 201)[:, None]
    generated = model.generate(grid)
    assert np.array_equal(generated.model_index, model._checked_selection(grid)[1])
    assert brute_clearance(generated.task_trajectories).min() >= problem.task.clearance - 1e-9


def test_certify_bounds_each_local_model_over_its_cell(tmp_path):
    """A generated two-sided problem (declared goal and obstacles): with certify=True each
    local model's certificate holds over its own cell, the bound checked by an independent
    integration between samples at random queries of the cell; the grid's queries all get
    a model certified on a cell that holds them; the model file keeps the certificates."""
    from helpers import continuous_clearance

    from tdmp.problem.families import random_problem

    problem = random_problem(0, sides="two", query_dim=1).problem
    model = ModelSwitching(certify=True).fit(problem)
    assert len(model.models_) == 2
    rng = np.random.default_rng(0)
    for local, cell in zip(model.models_, model.cells_):
        found = local.certificate_
        assert found.certified, found.reason
        assert np.array_equal(local.problem_.task.query_bounds, cell)
        assert local.certified_clearance_ >= problem.task.clearance
        queries = rng.uniform(cell[:, 0], cell[:, 1], size=(3, 1))
        assert continuous_clearance(local, local.problem_, queries) >= found.bound
    assert model.certified_share_ == 1.0
    assert "2 of 2 local model(s) certified over their cells" in model.summary()
    model.save(tmp_path / "switching.json")
    loaded = load_model(tmp_path / "switching.json")
    assert loaded.certified_share_ == 1.0
    assert [m.certified_clearance_ for m in loaded.models_] == [
        m.certified_clearance_ for m in model.models_]
    plain = ModelSwitching().fit(problem)
    assert plain.certified_share_ is None and "certified over" not in plain.summary()


def test_the_checked_rule_is_lexicographic_per_query():
    """tdmp.switching.selection.checked_choice against the rule written out query by query:
    allowed and clear at the lowest cost, else clear at the lowest cost, else the most
    clearance."""
    from tdmp.switching.selection import checked_choice

    rng = np.random.default_rng(11)
    k, n, required = 4, 300, 0.1
    costs = rng.random((k, n))
    clearances = rng.uniform(-0.2, 0.3, (k, n))
    allowed = rng.random((n, k)) < 0.5
    expected = []
    for j in range(n):
        clear = [g for g in range(k) if clearances[g, j] >= required]
        ok = [g for g in clear if allowed[j, g]]
        pool = ok or clear
        expected.append(min(pool, key=lambda g: costs[g, j]) if pool
                        else int(np.argmax(clearances[:, j])))
    assert checked_choice(costs, clearances, allowed, required).tolist() == expected


def test_a_failed_fit_leaves_no_working_state_behind(monkeypatch):
    """The fit's shared fits, counters and progress live as long as the fit, also when it
    fails after EM (here: the final models' fit refuses)."""
    from tdmp.switching.fitting import SwitchingFit
    from tdmp.switching.local_fits import LocalFits

    def refuse(self, em, queries):
        raise tdmp.TdmpError("no final models")

    monkeypatch.setattr(SwitchingFit, "final_models", refuse)
    model = ModelSwitching(refine="none")
    with pytest.raises(tdmp.TdmpError, match="no final models"):
        model.fit(tdmp.load_problem("singular_obstacle"))
    # nothing of the failed fit's working state, nor a half-fitted model, stays behind
    assert not any(isinstance(value, (SwitchingFit, LocalFits))
                   for value in vars(model).values())
    assert not {"em_history_", "models_", "labels_"} & set(vars(model))


def test_the_selection_rules_read_the_fitted_arrays_in_effect(singular):
    """The rules' arrays are built once, and again when a fitted array they read is replaced
    (set by hand, or by loading): never a stale copy of the centers or the bounds."""
    import copy

    _, fitted = singular
    model = copy.deepcopy(fitted)
    grid = np.linspace(-2.0, 2.0, 41)[:, None]
    rules = model.local_models()
    assert model.local_models() is rules
    before = model.model_index(grid)
    model.centers_ = model.centers_[::-1].copy()       # the models' centers swapped
    assert model.local_models() is not rules and model.local_models().centers is model.centers_
    # with the centers swapped, eq. 24's prior allows each model where the other was
    assert not np.array_equal(model.model_index(grid), before)
