"""Online execution (issue 32): tdmp.Executor against the rollout map and a reference loop,
the goal filter's bound on the acceleration's jump, model executors against generate, and the
query selection of model switching against the checked one."""

import numpy as np
import pytest
import scipy.linalg

import tdmp
from tdmp.switching.model_switching import ModelSwitching
from tdmp.util.grid import query_grid

RNG = np.random.default_rng(7)
UNIFORM = np.linspace(0.0, 1.0, 151)
IRREGULAR = np.concatenate([[0.0], np.cumsum(RNG.uniform(0.003, 0.012, 120))])


def reference_step(dmp, y, z, goal, weights, t0, t1, tau, basis_at):
    """One control period by scipy's matrix exponential, a plain loop over sub-intervals
    (an independent reference of the executor's discretisation, goal fixed)."""
    K, D = dmp.stiffness, dmp.resolved_damping
    h = (t1 - t0) / dmp.substeps
    system = np.array([[0.0, 1.0, 0.0], [-K, -D, 1.0], [0.0, 0.0, 0.0]]) / tau
    transition = scipy.linalg.expm(system * h)
    A, b = transition[:2, :2], transition[:2, 2]
    state = np.stack([y, z])
    for j in range(dmp.substeps):
        basis = basis_at(t0 + (j + 0.5) * h)
        state = A @ state + np.outer(b, K * goal + weights @ basis)
    return state[0], state[1]


@pytest.mark.parametrize("times", [UNIFORM, IRREGULAR], ids=["uniform", "irregular"])
@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("goal_scaling", [False, True])
def test_stepping_reproduces_the_rollout(times, substeps, goal_scaling):
    dmp = tdmp.DMP(n_basis=12, substeps=substeps, goal_scaling=goal_scaling)
    weights = RNG.normal(scale=40.0, size=(2, 12))
    start, goal = np.array([0.2, -0.3]), np.array([1.1, 0.8])
    positions, velocities, accelerations = dmp.rollout(weights, start, goal, times,
                                                       derivatives=True)
    run = tdmp.Executor(dmp, weights, start, goal, times)
    stepped_times, p, v, a = run.run()
    assert run.done and run.index == times.size - 1
    np.testing.assert_array_equal(stepped_times, times)
    assert np.abs(p - positions).max() < 1e-12
    assert np.abs(v - velocities).max() < 1e-12
    assert np.abs(a - accelerations).max() < 1e-12 * max(1.0, np.abs(accelerations).max())


def test_a_push_continues_from_the_perturbed_state():
    dmp = tdmp.DMP(n_basis=10, substeps=2)
    weights = RNG.normal(scale=30.0, size=(2, 10))
    start, goal = np.zeros(2), np.array([1.0, 2.0])
    tau = float(UNIFORM[-1] - UNIFORM[0])
    run = tdmp.Executor(dmp, weights, start, goal, UNIFORM)
    run.run(40)
    pushed_y, pushed_v = run.position + [0.05, -0.1], run.velocity + [0.5, 0.2]
    run.push(position=pushed_y, velocity=pushed_v)
    np.testing.assert_array_equal(run.position, pushed_y)
    y, z = pushed_y, pushed_v * tau
    for k in range(40, 80):
        state = run.step()
        y, z = reference_step(dmp, y, z, goal, weights, UNIFORM[k], UNIFORM[k + 1], tau,
                              lambda t: dmp.forcing_basis(np.exp(-dmp.alpha * t / tau)))
        assert np.abs(state.position - y).max() < 1e-12
        assert np.abs(state.velocity - z / tau).max() < 1e-10
    # the pushed movement differs from the unpushed one, and still ends near the goal
    assert np.abs(run.position - dmp.rollout(weights, start, goal, UNIFORM)[80]).max() > 1e-3
    run.run(300)
    assert np.abs(run.position - goal).max() < 1e-3


def _accelerations(run, steps, goal=None):
    return np.stack([run.step(goal=goal if k == 0 else None).acceleration
                     for k in range(steps)])


@pytest.mark.parametrize("substeps", [1, 3])
def test_a_goal_changed_halfway_is_reached_within_the_filters_bound(substeps):
    dmp = tdmp.DMP(n_basis=12, substeps=substeps)
    weights = RNG.normal(scale=40.0, size=(2, 12))
    start, goal, new_goal = np.zeros(2), np.array([1.0, 0.7]), np.array([1.6, 0.1])
    kept, changed = (tdmp.Executor(dmp, weights, start, goal, UNIFORM) for _ in range(2))
    kept.run(75)
    changed.run(75)
    bound = changed.jump_bound(new_goal - goal)
    tau = float(UNIFORM[-1] - UNIFORM[0])
    alpha_g, dt = changed.goal_filter, UNIFORM[1] - UNIFORM[0]
    # B = K |dg| (1 - exp(-alpha_g dt / tau)) / tau^2, below its first-order form
    np.testing.assert_allclose(bound, dmp.stiffness * np.abs(new_goal - goal)
                               * (1 - np.exp(-alpha_g * dt / tau)) / tau**2)
    assert np.all(bound <= dmp.stiffness * alpha_g * np.abs(new_goal - goal) * dt / tau**3)
    difference = _accelerations(changed, 300, new_goal) - _accelerations(kept, 300)
    increments = np.diff(np.vstack([np.zeros(2), difference]), axis=0)
    assert np.all(np.abs(increments) <= bound * (1 + 1e-9))
    assert np.all(np.abs(increments[0]) > 0.5 * bound)        # the bound is near tight
    # reached smoothly: at the new goal, at rest
    assert np.abs(changed.position - new_goal).max() < 1e-3
    assert np.abs(changed.velocity).max() < 1e-2
    np.testing.assert_allclose(changed.filtered_goal, new_goal, atol=1e-12)


def test_without_the_filter_the_acceleration_jumps_past_the_bound():
    dmp = tdmp.DMP(n_basis=12)
    weights = RNG.normal(scale=40.0, size=(2, 12))
    start, goal, new_goal = np.zeros(2), np.array([1.0, 0.7]), np.array([1.6, 0.1])
    filtered = tdmp.Executor(dmp, weights, start, goal, UNIFORM)
    bound = filtered.jump_bound(new_goal - goal)
    kept, raw = (tdmp.Executor(dmp, weights, start, goal, UNIFORM, goal_filter=None)
                 for _ in range(2))
    kept.run(75)
    raw.run(75)
    jump = _accelerations(raw, 1, new_goal)[0] - _accelerations(kept, 1)[0]
    assert np.all(np.abs(jump) > 5 * bound)
    # at the change itself: K dg / tau^2 at once
    np.testing.assert_allclose(raw.jump_bound(new_goal - goal),
                               dmp.stiffness * np.abs(new_goal - goal))


def test_an_unchanged_goal_changes_nothing():
    dmp = tdmp.DMP(n_basis=8)
    weights = RNG.normal(scale=20.0, size=(1, 8))
    a = tdmp.Executor(dmp, weights, [0.0], [1.0], UNIFORM)
    b = tdmp.Executor(dmp, weights, [0.0], [1.0], UNIFORM, goal_filter=3.0)
    for _ in range(20):
        a.step()
        b.step(goal=[1.0])
    np.testing.assert_array_equal(a.position, b.position)


def test_executor_inputs_are_checked():
    dmp = tdmp.DMP(n_basis=8)
    with pytest.raises(tdmp.TdmpError, match="expected shape"):
        tdmp.Executor(dmp, np.zeros((2, 7)), [0, 0], [1, 1], UNIFORM)
    with pytest.raises(tdmp.TdmpError, match="expected 2 values"):
        tdmp.Executor(dmp, np.zeros((2, 8)), [0, 0], [1, 1, 1], UNIFORM)
    with pytest.raises(tdmp.TdmpError, match="goal_filter"):
        tdmp.Executor(dmp, np.zeros((2, 8)), [0, 0], [1, 1], UNIFORM, goal_filter=-1.0)
    with pytest.raises(tdmp.TdmpError, match="goal_filter: expected a number"):
        tdmp.Executor(dmp, np.zeros((2, 8)), [0, 0], [1, 1], UNIFORM, goal_filter="fast")
    with pytest.raises(tdmp.TdmpError, match="OrientationExecutor"):
        tdmp.Executor(tdmp.QuaternionDMP(n_basis=8), np.zeros((3, 8)), [1, 0, 0, 0],
                      [1, 0, 0, 0], UNIFORM)
    run = tdmp.Executor(dmp, np.zeros((2, 8)), [0, 0], [1, 1], UNIFORM)
    with pytest.raises(tdmp.TdmpError, match="expected 2 values"):
        run.step(position=[0.0])


def test_the_cached_map_is_found_by_bytes_and_bad_times_still_fail():
    dmp = tdmp.DMP(n_basis=8)
    first = dmp.rollout_map(UNIFORM)
    assert dmp.rollout_map(UNIFORM.copy()) is first
    with pytest.raises(tdmp.TdmpError, match="strictly increasing"):
        dmp.rollout_map(UNIFORM[::-1].copy())


# ---------------------------------------------------------------------- models
def _problem():
    return tdmp.families.problem_family(1, random_state=3, sides="one", query_dims=(2,),
                                        n_times=80)[0].problem


@pytest.mark.parametrize("method", ["kr", "lwr"])
def test_a_models_executor_reproduces_generate(method):
    problem = _problem()
    model = tdmp.make_estimator(method).fit(problem)
    query = np.asarray(problem.task.query_bounds).mean(axis=1)
    generated = model.generate(query[None])
    run = model.executor(query)
    _, p, v, a = run.run()
    positions, velocities, accelerations = problem.dmp.rollout(
        generated.weights[0], generated.starts[0], generated.goals[0], problem.times,
        derivatives=True)
    np.testing.assert_array_equal(positions, generated.trajectories[0])
    assert np.abs(p - positions).max() < 1e-12
    assert np.abs(v - velocities).max() < 1e-12
    assert np.abs(a - accelerations).max() < 1e-12 * max(1.0, np.abs(accelerations).max())
    # a new query mid-movement: its weights and goal from then on, reached at the end
    other = np.asarray(problem.task.query_bounds)[:, 1] * 0.8 + query * 0.2
    run = model.executor(query)
    run.run(40)
    run.step(query=other)
    run.run(400)
    target = model.generate(other[None])
    np.testing.assert_array_equal(run.weights, target.weights[0])
    assert np.abs(run.position - target.goals[0]).max() < 1e-3


def test_an_arm_models_executor_steps_in_joint_space():
    problem = tdmp.load_problem(tdmp.scenarios.scenario_path("arm_approach"))
    assert problem.task.task_space is not None
    model = tdmp.KernelRegression().fit(problem)
    query = np.asarray(problem.task.query_bounds).mean(axis=1)
    generated = model.generate(query[None])
    _, joints, _, _ = model.executor(query).run()
    assert np.abs(joints - generated.trajectories[0]).max() < 1e-12
    # the task-space path of the stepped joints is generate's
    np.testing.assert_allclose(problem.task.to_task_space(joints[None])[0],
                               generated.task_trajectories[0], atol=1e-12)


def test_generate_measures_clearance_on_demand_with_the_same_values():
    problem = _problem()
    model = tdmp.KernelRegression().fit(problem)
    queries = query_grid(problem.task.query_bounds, 4)
    generated = model.generate(queries)
    np.testing.assert_array_equal(generated.min_clearance,
                                  problem.task.min_clearance(queries, generated.trajectories))
    np.testing.assert_array_equal(generated.task_trajectories, generated.trajectories)
    assert generated.limit_margin is None


@pytest.fixture(scope="module")
def two_sided():
    problem = tdmp.families.problem_family(1, random_state=3, sides="two", query_dims=(1,),
                                           n_times=80)[0].problem
    return problem, ModelSwitching().fit(problem)


def test_query_selection_against_the_checked_one(two_sided):
    problem, model = two_sided
    assert len(model.models_) >= 2
    grid = model.verification_grid_
    checked = model.set_params(selection="checked").model_index(grid)
    by_query = model.set_params(selection="query").model_index(grid)
    assert model.selection_agreement_ == pytest.approx(np.mean(checked == by_query))
    assert model.selection_agreement_ >= 0.95
    # brute force: the model of the nearest training query among those eq. 24 allows
    from tdmp.switching.em import local_support_prior

    def normalise(queries):
        low, high = model.bounds_[:, 0], model.bounds_[:, 1]
        return (queries - low) / (high - low)

    z = normalise(grid)
    allowed = local_support_prior(z, model.centers_)
    for i, q in enumerate(z):
        best = min((np.linalg.norm((q - p) * model.query_scale_), g)
                   for g, m in enumerate(model.models_) if allowed[i, g]
                   for p in normalise(m.queries_))
        assert by_query[i] == best[1]
    # one query at a time (the control loop's shortcuts) chooses as the batch does
    np.testing.assert_array_equal([model.model_index(q[None])[0] for q in grid], by_query)
    # the query selection's movements keep the clearance on the grid
    generated = model.generate(grid)
    assert generated.min_clearance.min() == pytest.approx(
        model.query_selection_min_clearance_)


def test_switching_executor_keeps_its_local_model_when_the_query_changes(two_sided):
    problem, model = two_sided
    low, high = np.asarray(problem.task.query_bounds)[0]
    left, right = np.array([low + 0.1 * (high - low)]), np.array([high - 0.1 * (high - low)])
    first, second = model.model_index(left[None])[0], model.model_index(right[None])[0]
    assert first != second
    run = model.executor(left)
    assert run.model_index == first
    generated = model.generate(left[None])
    _, p, _, _ = run.run()
    assert np.abs(p - generated.trajectories[0]).max() < 1e-12
    run = model.executor(left)
    run.run(20)
    run.step(query=right)
    assert run.model_index == first
    targets = model.models_[first].predict_targets(right[None])
    weights, _, _ = model.movement_parameters(problem, right[None], targets)
    np.testing.assert_array_equal(run.weights, weights[0])


# ---------------------------------------------------------------------- orientation
@pytest.mark.parametrize("times", [UNIFORM, IRREGULAR], ids=["uniform", "irregular"])
@pytest.mark.parametrize("substeps", [1, 2])
@pytest.mark.parametrize("goal_scaling", [False, True])
def test_orientation_stepping_reproduces_the_quaternion_rollout(times, substeps, goal_scaling):
    from tdmp.pose import from_rotation_vector

    dmp = tdmp.QuaternionDMP(n_basis=10, substeps=substeps, goal_scaling=goal_scaling)
    weights = RNG.normal(scale=20.0, size=(3, 10))
    start = from_rotation_vector([0.1, 0.2, -0.3])
    goal = from_rotation_vector([0.8, -0.4, 0.5])
    quaternions, omega, alpha = dmp.rollout(weights, start, goal, times, derivatives=True)
    _, q, w, a = tdmp.OrientationExecutor(dmp, weights, start, goal, times).run()
    assert np.abs(q - quaternions).max() < 1e-12
    assert np.abs(w - omega).max() < 1e-12
    assert np.abs(a - alpha).max() < 1e-12 * max(1.0, np.abs(alpha).max())


def test_an_orientation_goal_changed_halfway_is_reached_within_the_bound():
    from tdmp.pose import from_rotation_vector, orientation_angle

    dmp = tdmp.QuaternionDMP(n_basis=10)
    weights = RNG.normal(scale=20.0, size=(3, 10))
    start, goal = from_rotation_vector([0.1, 0.2, -0.3]), from_rotation_vector([0.8, -0.4, 0.5])
    new_goal = from_rotation_vector([0.2, 0.9, 0.1])
    kept, changed, raw = (tdmp.OrientationExecutor(dmp, weights, start, goal, UNIFORM,
                                                   goal_filter=f)
                          for f in ("default", "default", None))
    for run in (kept, changed, raw):
        run.run(75)
    first = [run.step(goal=new_goal if run is not kept else None).acceleration
             for run in (kept, changed, raw)]
    tau, dt = 1.0, UNIFORM[1] - UNIFORM[0]
    # the position bound with the angle between the goals for |Delta g|
    bound = (dmp.stiffness * orientation_angle(goal, new_goal)
             * -np.expm1(-changed.goal_filter * dt / tau) / tau**2)
    assert np.linalg.norm(first[1] - first[0]) <= bound
    assert np.linalg.norm(first[2] - first[0]) > 3 * bound      # no filter: a jump
    changed.run(300)
    assert orientation_angle(changed.orientation, new_goal) < 1e-4
    assert np.abs(changed.angular_velocity).max() < 1e-3


def test_a_pose_models_executor_reproduces_generate():
    from test_pose_tasks import _demos, _task

    problem = tdmp.Problem(tdmp.DMP(n_basis=10), _task(), _demos())
    model = tdmp.KernelRegression().fit(problem)
    query = np.array([0.13])
    generated = model.generate(query[None])
    run = model.executor(query)
    _, poses, velocities, accelerations = run.run()
    dmp = tdmp.CartesianDMP(**problem.dmp.get_params())
    reference = dmp.rollout(generated.weights[0], generated.starts[0], generated.goals[0],
                            problem.times, derivatives=True)
    np.testing.assert_array_equal(reference[0], generated.trajectories[0])
    for stepped, rolled in zip((poses, velocities, accelerations), reference):
        assert stepped.shape == rolled.shape
        assert np.abs(stepped - rolled).max() < 1e-12 * max(1.0, np.abs(rolled).max())
    # a new query: both parts take its weights and goals
    run = model.executor(query)
    run.run(20)
    run.step(query=[-0.3])
    other = model.generate(np.array([[-0.3]]))
    np.testing.assert_array_equal(run.weights, other.weights[0, :3])
    np.testing.assert_array_equal(run.orientation.weights, other.weights[0, 3:])
    np.testing.assert_allclose(run.orientation.goal, other.goals[0, 3:], atol=1e-15)


def test_a_models_executor_checks_its_queries_as_generate_does():
    """A query of the wrong size is one clear line (from the executor and from generate);
    outside the bounds it is executed with an ExtrapolationWarning, or refused with
    strict=True, at the start and at a later query."""
    problem = _problem()
    model = tdmp.make_estimator("kr").fit(problem)
    bounds = np.asarray(problem.task.query_bounds)
    inside, outside = bounds.mean(axis=1), bounds[:, 1] + 1.0
    short = np.ones(bounds.shape[0] + 1)
    for call in (lambda: model.executor(short), lambda: model.generate(short),
                 lambda: model.executor(inside).step(query=short)):
        with pytest.raises(tdmp.TdmpError, match=r"queries: expected \d value\(s\) per query"):
            call()
    with pytest.warns(tdmp.ExtrapolationWarning):
        model.executor(outside)
    with pytest.raises(tdmp.TdmpError, match="refused with strict=True"):
        model.executor(outside, strict=True)
    run = model.executor(inside, strict=True)
    with pytest.raises(tdmp.TdmpError, match="refused with strict=True"):
        run.step(query=outside)
