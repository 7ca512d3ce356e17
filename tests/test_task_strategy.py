"""The task-oriented fit's solve strategy (tdmp.task.strategy) and the problem families."""

import dataclasses
import os
import signal
import subprocess
import sys
import textwrap
import time

import casadi as ca
import numpy as np
import pytest

import tdmp
from tdmp.geometry.distances import min_signed_distance
from tdmp.problem.families import problem_family, random_problem
from tdmp.problem.passing import demonstration_sides
from tdmp.task import strategy as task_strategy
from tdmp.task.fixed_kernel_scp import FixedKernelSCP
from tdmp.task.nlp import TaskNLP
from tdmp.util.grid import query_grid


def capture_strategy(monkeypatch):
    """Keep every TaskFitStrategy that runs (to inspect its context and phases)."""
    captured = []
    original = task_strategy.TaskFitStrategy.run

    def run(self):
        captured.append(self)
        self.outcome = original(self)
        return self.outcome

    monkeypatch.setattr(task_strategy.TaskFitStrategy, "run", run)
    return captured


def dense_min_clearance(problem, model, per_axis):
    """Smallest signed distance over every sample of a dense query grid, from scratch."""
    grid = query_grid(problem.task.query_bounds, per_axis)
    weights, goals = model.predict(grid)     # the movement generate gives
    goals = problem.goals(grid) if goals is None else goals
    paths = problem.dmp.rollout(weights, problem.starts(grid), goals, problem.times)
    return min(float(min_signed_distance(problem.task.obstacles_for(q), path).min())
               for q, path in zip(grid, paths))


@pytest.fixture(scope="module")
def small_one_sided():
    return random_problem(3, query_dim=1, n_demos=8, outlier=True, grazing=1, n_times=100,
                          n_basis=12)


@pytest.mark.parametrize("effort", ["relative", "absolute"])
def test_scp_objective_is_the_nlps_and_its_optimum_matches_ipopt(monkeypatch,
                                                                  small_one_sided, effort):
    """The numpy objective of the fixed-kernel SCP equals the CasADi NLP's at the same point,
    and the SCP's converged point is a local optimum IPOPT cannot improve: IPOPT, started from
    it on the same constrained queries with the kernels fixed, ends at the same objective."""
    problem = small_one_sided.problem
    captured = capture_strategy(monkeypatch)
    model = tdmp.TaskOrientedRegression(optimise_kernels=False, effort=effort).fit(problem)
    assert model.verified_ and model.rounds_[-1]["status"] == "SCP converged"
    strategy = captured[-1]
    context, items = strategy.context, strategy.outcome.items
    assert all((item.reference is not None) == (effort == "relative") for item in items)
    centers, log_precisions, eta = strategy.outcome.solution
    scp = FixedKernelSCP(context, centers, log_precisions, sides=strategy.sides)
    ours = scp._terms(eta, items, scp.features(items), False)["value"]
    nlp = TaskNLP(problem, items, context.n_kernels, context.mean, context.basis,
                  dataclasses.replace(context.settings, optimise_kernels=False))
    objective = ca.Function("f", [nlp.nlp["x"]], [nlp.nlp["f"]])
    lifted = nlp.initial_lifted(centers, log_precisions, eta)
    x = np.concatenate([np.ravel(v, order="F") for v in (centers, log_precisions, eta,
                                                          lifted)])
    kernel_pull = context.settings.kernel_proximity * (
        np.sum((centers - context.initial[0]) ** 2)
        + np.sum((log_precisions - context.initial[1]) ** 2) / 10.0)
    assert float(objective(x)) == pytest.approx(ours + kernel_pull, rel=1e-9, abs=1e-12)
    solution = nlp.solve(centers, log_precisions, eta)
    # the SCP stops once a step changes its merit by less than 1e-5 of it: within a few
    # 1e-3 of the optimum (relative effort's objective is the smaller, so the same gap is
    # a larger part of it)
    tolerance = 2e-3 if effort == "absolute" else 3e-3
    assert solution.objective == pytest.approx(ours + kernel_pull, rel=tolerance)
    assert solution.objective >= (ours + kernel_pull) * (1 - tolerance)


def test_one_sided_family_fits_verify_without_ipopt(monkeypatch):
    """Small one-sided problems (1-D and 2-D queries, outliers, grazing demos): every fit
    verifies, the dense grid is clear by an independent check, and the fixed-kernel phase
    was enough."""
    family = problem_family(4, random_state=20, n_times=100, n_basis=12,
                            n_demos=10)
    for item in family:
        problem = item.problem
        model = tdmp.TaskOrientedRegression().fit(problem)
        assert model.verified_, item.name
        per_axis = 301 if problem.task.query_dim == 1 else 25
        clearance = dense_min_clearance(problem, model, per_axis)
        assert clearance >= problem.task.clearance - 1e-6, item.name
        assert [p["name"] for p in model.phases_] == ["sides", "feasibility"], item.name


def test_two_sided_problem_fails_fast_and_names_both_sides():
    item = random_problem(5, sides="two", n_demos=8, n_times=100, n_basis=12, outlier=False,
                          grazing=0)
    sides = demonstration_sides(item.problem, item.problem.task.clearance)
    assert sides[0]["left"] and sides[0]["right"]
    # Independently: a demonstration passes on the obstacle's right iff its goal is right.
    for q in sides[0]["right"]:
        assert q[0] > 0
    for q in sides[0]["left"]:
        assert q[0] < 0
    started = time.perf_counter()
    with pytest.raises(tdmp.TdmpError, match=r"the movements at queries \(-[0-9.]+\) and "
                                             r"\([0-9.]+\) pass obstacle 0 different ways.*"
                                             r"switching"):
        tdmp.TaskOrientedRegression().fit(item.problem)
    assert time.perf_counter() - started < 30


def test_failure_message_says_what_was_tried_not_switching(small_one_sided):
    """A one-sided problem that cannot verify in the rounds allowed: the message lists the
    phases and does not send the user to model switching."""
    with pytest.raises(tdmp.TdmpError) as caught:
        tdmp.TaskOrientedRegression(n_kernels=1, fixed_rounds=1, max_rounds=1,
                                    max_iterations=30).fit(small_one_sided.problem)
    message = str(caught.value)
    assert "Tried: feasibility (1 round(s)" in message and "switching" not in message


def test_families_are_seeded_and_validated():
    a = random_problem(7, query_dim=2, n_demos=6, n_times=60)
    b = random_problem(7, query_dim=2, n_demos=6, n_times=60)
    np.testing.assert_array_equal(a.problem.demos.trajectories, b.problem.demos.trajectories)
    assert a.description == b.description
    assert a.name == "one-2d-7"
    for bad, match in (({"random_state": -1}, "random_state"), ({"sides": "three"}, "sides"),
                       ({"query_dim": 3}, "query_dim"), ({"obstacle": "box"}, "obstacle")):
        with pytest.raises(tdmp.TdmpError, match=match):
            random_problem(**bad)


def test_family_demonstrations_are_clear_except_outliers_and_grazing():
    for item in problem_family(6, random_state=40, n_times=80, n_basis=10):
        problem, info = item.problem, item.description
        clearances = problem.task.min_clearance(problem.demos.queries,
                                                problem.demos.trajectories)
        special = {int(i) for i in info["grazing"]} | (
            {info["outlier"]} if info["outlier"] is not None else set())
        for i, value in enumerate(clearances):
            if i in special:
                continue
            assert value >= problem.task.clearance, (item.name, i)
        if info["outlier"] is not None:
            assert clearances[info["outlier"]] < 0
        for i, value in info["grazing"].items():
            assert value < problem.task.clearance + 1e-9
            assert clearances[int(i)] == pytest.approx(value)
        assert demonstration_sides(problem, problem.task.clearance)[0]["left"] == []


FIT_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    import tdmp
    from tdmp.problem.families import random_problem
    item = random_problem(11, query_dim=1, n_demos=8, n_times=100, n_basis=12)
    model = tdmp.TaskOrientedRegression().fit(item.problem)
    np.save(sys.argv[1], np.concatenate([model.output_weights_.ravel(),
                                         model.centers_.ravel(), model.precisions_.ravel()]))
""")


def test_same_model_with_one_and_two_threads_and_on_a_rerun(tmp_path):
    processes, outputs = [], []
    for run, threads in enumerate(("1", "2", "2")):   # side by side: independent processes
        env = dict(os.environ, OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads,
                   MKL_NUM_THREADS=threads)
        outputs.append(tmp_path / f"run{run}.npy")
        processes.append(subprocess.Popen([sys.executable, "-c", FIT_SCRIPT,
                                           str(outputs[-1])], env=env))
    for process in processes:
        assert process.wait(timeout=300) == 0
    results = [np.load(out) for out in outputs]
    np.testing.assert_allclose(results[1], results[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(results[2], results[0], rtol=0, atol=1e-9)


INTERRUPT_SCRIPT = textwrap.dedent("""
    import signal
    import sys
    # Python ignores SIGINT when started with it ignored (a background job of a
    # non-interactive shell): Ctrl-C is what is being tested, so restore it.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    import tdmp
    from tdmp.task import nlp as task_nlp
    from tdmp.problem.families import random_problem
    item = random_problem(2, query_dim=2, n_demos=12, n_times=100, n_basis=12)
    original = task_nlp.TaskNLP.solve
    def solve(self, *args):
        print("ipopt", flush=True)
        return original(self, *args)
    task_nlp.TaskNLP.solve = solve
    try:
        tdmp.TaskOrientedRegression(n_kernels=6, optimise_kernels=True, fixed_rounds=1,
                                    max_iterations=100000).fit(item.problem)
    except KeyboardInterrupt:
        sys.exit(130)
    print("finished", flush=True)
""")


def test_ctrl_c_inside_ipopt_stops_the_fit():
    process = subprocess.Popen([sys.executable, "-c", INTERRUPT_SCRIPT], stdout=subprocess.PIPE,
                               text=True)
    try:
        assert process.stdout.readline().strip() == "ipopt"
        time.sleep(1.0)
        sent = time.perf_counter()
        process.send_signal(signal.SIGINT)
        rest, _ = process.communicate(timeout=60)
        stopped = time.perf_counter() - sent
    finally:
        process.kill()
    assert process.returncode == 130, "the fit ended before the interrupt: make it longer"
    assert "finished" not in rest
    # Stopped at IPOPT's next iteration, not after the solve (minutes at this iteration
    # limit) or in a later phase.
    assert stopped < 20


@pytest.mark.parametrize("scale", [1.0, 1e-6, 1e6])
def test_elastic_qp_matches_its_closed_form(scale):
    """min 0.5 x'Hx + g'x over the box |x| <= 2 with the row x1 >= 3 given way: the least
    violation is 1, at x1 = 2; among such steps the objective puts x2 at -0.25. (One QP
    with a slack cost of 3e8 beside this Hessian gave x2 = -0.126, or DualInfeasible.)"""
    from tdmp.task.fixed_kernel_scp import FixedKernelSCP

    hessian = scale * np.array([[1.0, 0.0], [0.0, 2.0]])
    gradient = scale * np.array([-1.0, 0.5])
    rows = np.array([[1.0, 0.0], [0.5, 0.0]])          # the second row holds: 0.5 x1 >= 0.5
    step = FixedKernelSCP._solve_elastic_qp(hessian, gradient, rows, np.array([3.0, 0.5]),
                                            2.0)
    np.testing.assert_allclose(step, [2.0, -0.25], atol=1e-6)


@pytest.mark.parametrize("effort", ["absolute", "relative"])
def test_arrival_term_in_the_fit_is_the_closed_form_in_both_backends(monkeypatch,
                                                                      small_one_sided, effort):
    """The arrival term A (tdmp.problem.cost.Arrival) the fit adds to every constrained query's
    task cost, recomputed from a plain DMP rollout: end_weight ||y_T - g||^2 / L^2 +
    end_velocity_weight ||tau ydot_T||^2 / L^2, times beta / (constrained queries). Both the
    SCP's objective and the NLP's change by exactly that when A is switched off."""

    from tdmp.problem.cost import Arrival

    problem = small_one_sided.problem
    captured = capture_strategy(monkeypatch)
    model = tdmp.TaskOrientedRegression(optimise_kernels=False, end_weight=50.0,
                                        end_velocity_weight=3.0, effort=effort).fit(problem)
    strategy = captured[-1]
    context, items = strategy.context, strategy.outcome.items
    centers, log_precisions, eta = strategy.outcome.solution
    queries = np.stack([item.query for item in items])
    starts, goals = problem.starts(queries), problem.goals(queries)

    def ends(weights):
        positions, velocities = problem.dmp.rollout(weights, starts, goals, problem.times,
                                                    derivatives=True)[:2]
        return positions[:, -1] - goals, velocities[:, -1]

    missed, moving = ends(model.regression_weights(queries).weights)
    if effort == "relative":
        # what the movement misses its goal by and still moves at the end beyond what LWR's
        # own movement (the fit's reference) does
        reference_missed, reference_moving = ends(model.lwr_.regression_weights(queries).weights)
        missed, moving = missed - reference_missed, moving - reference_moving
    length = np.mean([np.sum(np.linalg.norm(np.diff(t, axis=0), axis=1))
                      for t in problem.demos.trajectories])
    tau = problem.times[-1] - problem.times[0]
    expected = context.settings.beta / len(items) * np.sum(
        50.0 * np.sum(missed ** 2, axis=1) / length**2
        + 3.0 * np.sum((tau * moving) ** 2, axis=1) / length**2)
    assert expected > 0
    without = dataclasses.replace(context, settings=dataclasses.replace(
        context.settings, arrival=Arrival(0.0, 0.0, length=length)))

    def scp_value(ctx):
        scp = FixedKernelSCP(ctx, centers, log_precisions, sides=strategy.sides)
        return scp._terms(eta, items, scp.features(items), False)["value"]

    def nlp_value(ctx):
        nlp = TaskNLP(problem, items, ctx.n_kernels, ctx.mean, ctx.basis,
                      dataclasses.replace(ctx.settings, optimise_kernels=False))
        lifted = nlp.initial_lifted(centers, log_precisions, eta)
        x = np.concatenate([np.ravel(v, order="F") for v in (centers, log_precisions, eta,
                                                              lifted)])
        return float(ca.Function("f", [nlp.nlp["x"]], [nlp.nlp["f"]])(x))

    assert scp_value(context) - scp_value(without) == pytest.approx(expected, rel=1e-6)
    assert nlp_value(context) - nlp_value(without) == pytest.approx(expected, rel=1e-6)


def test_task_fit_arrives_at_its_goals_across_the_domain(small_one_sided):
    """With the default arrival term every movement of a dense grid ends within 0.1 % of
    the path length of its goal and at under 2 % of the mean speed."""
    problem = small_one_sided.problem
    model = tdmp.TaskOrientedRegression().fit(problem)
    grid = query_grid(problem.task.query_bounds, 101)
    generated = model.generate(grid)
    length = np.mean([np.sum(np.linalg.norm(np.diff(t, axis=0), axis=1))
                      for t in problem.demos.trajectories])
    _, velocities = problem.dmp.rollout(generated.weights, generated.starts, generated.goals,
                                        problem.times, derivatives=True)[:2]
    tau = problem.times[-1] - problem.times[0]
    end_error = np.linalg.norm(generated.trajectories[:, -1] - generated.goals, axis=1)
    assert end_error.max() <= 1e-3 * length
    assert np.linalg.norm(velocities[:, -1], axis=1).max() * tau <= 0.02 * length


def test_unverified_fixed_kernels_retry_with_a_weak_arrival_term_before_ipopt(
        monkeypatch, small_one_sided):
    """When the fixed-kernel phase does not verify, it runs once more from the start with
    ARRIVAL_RETRY_FACTOR of the arrival weights, and that model is returned if it verifies
    (IPOPT is not reached); fixed kernels only (optimise_kernels=False) skip the retry."""
    calls = []
    original = task_strategy.TaskFitStrategy.feasibility

    def feasibility(self, items, context=None, name="feasibility"):
        outcome = original(self, items, context, name)
        calls.append((name, (context or self.context).settings.arrival))
        if len(calls) == 1:   # the first phase "fails"
            outcome.verified = False
        return outcome

    monkeypatch.setattr(task_strategy.TaskFitStrategy, "feasibility", feasibility)
    model = tdmp.TaskOrientedRegression(end_weight=2000.0, end_velocity_weight=30.0).fit(
        small_one_sided.problem)
    assert [name for name, _ in calls] == ["feasibility", "feasibility, weak arrival"]
    weak = calls[1][1]
    factor = task_strategy.ARRIVAL_RETRY_FACTOR
    assert (weak.end_weight, weak.end_velocity_weight) == pytest.approx((2000 * factor,
                                                                         30 * factor))
    assert model.verified_ and not model.kernels_optimised_
    assert [p["name"] for p in model.phases_][-1] == "feasibility, weak arrival"
    calls.clear()
    tdmp.TaskOrientedRegression(optimise_kernels=False, require_verified=False).fit(
        small_one_sided.problem)
    assert [name for name, _ in calls] == ["feasibility"]


def test_task_fit_reaches_the_same_model_from_data_changed_by_rounding():
    """Every query and trajectory value multiplied by 1 + 1e-12 N(0, 1): the same kernels,
    the same phases and constrained queries, output weights within 1e-5 (relative). The
    weight basis stops at directions of 1e-6 of the demonstrations' spread: with directions
    down to 1e-9 in it, such a change turned the basis and moved this model by 1e-2."""
    problem = random_problem(521, query_dim=1).problem
    reference = tdmp.TaskOrientedRegression().fit(problem)
    rng = np.random.default_rng(7)
    demos = problem.demos
    noisy = tdmp.Demonstrations(
        demos.queries * (1 + 1e-12 * rng.standard_normal(demos.queries.shape)),
        demos.trajectories * (1 + 1e-12 * rng.standard_normal(demos.trajectories.shape)),
        demos.times)
    model = tdmp.TaskOrientedRegression().fit(tdmp.Problem(dmp=problem.dmp, task=problem.task,
                                                           demos=noisy))
    assert model.verified_ and reference.verified_
    assert model.weight_basis_rank_ == reference.weight_basis_rank_
    assert [p["name"] for p in model.phases_] == [p["name"] for p in reference.phases_]
    assert [r["queries"] for r in model.rounds_] == [r["queries"] for r in reference.rounds_]
    # the centers are training queries: moved by the 1e-12 itself
    np.testing.assert_allclose(model.centers_, reference.centers_, rtol=1e-10)
    scale = np.abs(reference.output_weights_).max()
    assert np.abs(model.output_weights_ - reference.output_weights_).max() <= 1e-5 * scale
