"""Problems shared by several test modules (imported as ``helpers``; pytest puts tests/ on
the path)."""

import numpy as np

import tdmp

TASK_TIMES = np.linspace(0.0, 1.0, 100)
REFINEMENT_TIMES = np.linspace(0.0, 1.0, 120)


def planar_problem(queries, obstacle, clearance=0.05, n_basis=10, goal_y=8.0,
                   make_path=None, cost=None):
    """Straight-ish minimum-jerk demos to goals (q, goal_y), bent by a smooth bump."""
    s = TASK_TIMES**3 * (10 - 15 * TASK_TIMES + 6 * TASK_TIMES**2)
    bump = np.sin(np.pi * s) ** 2

    def path(q):
        return np.stack([q * s - 0.8 * bump, goal_y * s], axis=1)

    make_path = make_path or path
    queries = np.asarray(queries, dtype=float).reshape(-1, 1)
    demos = tdmp.Demonstrations(queries, np.stack([make_path(q[0]) for q in queries]), TASK_TIMES)
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], goal_y]),
                     obstacles=[obstacle] if obstacle is not None else [],
                     query_bounds=[(float(queries.min()), float(queries.max()))],
                     clearance=clearance, cost=cost)
    return tdmp.Problem(tdmp.DMP(n_basis=n_basis), task, demos)


CIRCLE = tdmp.Circle(center=(0.5, 5.0), radius=1.5)


def straight_problem(obstacles=(CIRCLE,), cost=None, clearance=0.1, queries=(-4, -1.5, 1, 3.5)):
    """Straight-line demos to (q, 10): the middle ones pass through the circle."""
    queries = np.asarray(queries, dtype=float)[:, None]
    paths = np.stack([tdmp.line_path(np.zeros(2), np.array([q[0], 10.0]), REFINEMENT_TIMES)
                      for q in queries])
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 10.0]),
                     obstacles=list(obstacles), query_bounds=[(-4.0, 3.5)],
                     clearance=clearance, cost=cost)
    demos = tdmp.Demonstrations(queries, paths, REFINEMENT_TIMES)
    return tdmp.Problem(tdmp.DMP(n_basis=12), task, demos)


def brute_clearance(paths, circle):
    return np.min(np.linalg.norm(paths - np.array(circle.center), axis=-1), axis=-1) - circle.radius


def segment_circle_clearance(paths, center, radius):
    """The smallest distance of polylines (..., T, 2 or 3) to a circle or sphere, in closed
    form: per segment, the distance of its point nearest the center (the projection,
    clipped to the segment) minus the radius."""
    paths = np.asarray(paths, dtype=float)
    a, b = paths[..., :-1, :], paths[..., 1:, :]
    c = np.asarray(center, dtype=float)
    direction = b - a
    length = np.maximum(np.sum(direction**2, axis=-1), 1e-300)
    t = np.clip(np.sum((c - a) * direction, axis=-1) / length, 0.0, 1.0)
    nearest = a + t[..., None] * direction
    return np.min(np.linalg.norm(nearest - c, axis=-1), axis=-1) - radius


def dense_clearance(task, queries, trajectories, per_segment=400):
    """The smallest clearance of each movement (n,) on its straight segments between
    samples (in DMP space: joint angles for an arm), sampled ``per_segment`` times each and
    measured at those points only: independent of tdmp.geometry.polyline and
    tdmp.robots.swept, an upper bound on the true minimum within the sampling's error."""
    trajectories = np.asarray(trajectories, dtype=float)
    queries = np.atleast_2d(np.asarray(queries, dtype=float))
    s = np.linspace(0.0, 1.0, per_segment + 1)[None, None, :, None]
    dense = (trajectories[:, :-1, None] + s * (trajectories[:, 1:, None]
                                              - trajectories[:, :-1, None]))
    dense = dense.reshape(len(trajectories), -1, trajectories.shape[-1])
    return task.clearance_profile(queries, dense, between_samples=False).min(axis=1)




def _have_robots() -> bool:
    import importlib.util

    if any(importlib.util.find_spec(m) is None for m in ("pinocchio", "coal")):
        return False
    from tdmp.robots.panda import robot_data_dir

    try:
        robot_data_dir()
    except tdmp.TdmpError:
        return False
    return True


HAVE_ROBOTS = _have_robots()
#: Tests of the Panda: skipped, with the reason, without the robots extra.
needs_robots = __import__("pytest").mark.skipif(
    not HAVE_ROBOTS, reason="needs the robots extra: pip install \"tdmp[robots]\" "
                            "(pin, example-robot-data)")


def continuous_clearance(model, problem, queries, per_interval=8):
    """The movements between samples by scipy's ODE solver from each sample's state, with
    the forcing held per sub-interval as tdmp integrates it (independent of the rollout
    map's matrix exponential), and their smallest clearance."""
    from scipy.integrate import solve_ivp

    dmp, times, task = problem.dmp, problem.times, problem.task
    generated = model.generate(queries, problem)
    tau, K, D = dmp.tau_for(times), dmp.stiffness, dmp.resolved_damping
    rel = times - times[0]
    worst = np.inf
    y_all, v_all = dmp.rollout(generated.weights, generated.starts, generated.goals, times,
                               derivatives=True)[:2]
    for i, q in enumerate(queries):
        w, g = generated.weights[i], generated.goals[i]
        obstacles = task.obstacles_for(q)
        for j in range(len(times) - 1):
            middle = 0.5 * (rel[j] + rel[j + 1])
            f = dmp.forcing_basis(np.exp(-dmp.alpha * middle / tau)) @ w.T     # (d,)

            def rhs(_, state, g=g, f=f):
                y, z = state[:len(g)], state[len(g):]
                return np.concatenate([z / tau, (K * (g - y) - D * z + f) / tau])

            state = np.concatenate([y_all[i, j], tau * v_all[i, j]])
            inner = np.linspace(times[j], times[j + 1], per_interval + 1)
            path = solve_ivp(rhs, (times[j], times[j + 1]), state, t_eval=inner,
                             rtol=1e-10, atol=1e-12).y[:len(g)].T
            worst = min(worst, min(float(np.min(o.signed_distance(path))) for o in obstacles))
    return worst


def rewrite_model_file(source, target, change, digest=True):
    """Write ``target`` as the model file ``source`` with ``change(meta, arrays)`` applied to
    its metadata (a dict) and arrays (a dict, without ``meta``); with ``digest``, the digest
    made to match again, as a writer that got the structure wrong would, so that the checks
    behind the digest's are what a load reaches."""
    import json

    from tdmp.regression.model_file import model_digest
    from tdmp.util.io import from_json

    with np.load(source, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files if key != "meta"}
        meta = json.loads(str(data["meta"]))
    change(meta, arrays)
    if digest:
        meta.pop("digest", None)
        meta["digest"] = model_digest(from_json(meta), arrays)
    np.savez(target, meta=np.array(json.dumps(meta)), **arrays)
    return target
