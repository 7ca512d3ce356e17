"""A held-out-style problem with a 4-D query (the goal's x and y, the circle's x position and
its radius; 40 demonstrations): the task fit's certificate, its time, and random queries
checked densely in time against the certified bound. ``--plain`` writes the task as a user
does, with lambdas (``tdmp.problem.tracing`` reads their structure); by default it is
declared (``tdmp.AffineMap``, ``tdmp.AffineObstacle``).

Usage::

    python scripts/check_certificate_4d.py [--demos 40] [--random 2000] [--plain]
        [--out results/cert4d]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import tdmp
from tdmp.util.io import atomic_write, ensure_directory

BOUNDS = [(0.5, 3.0), (8.0, 10.0), (-0.6, 0.2), (0.8, 1.2)]
CLEARANCE = 0.1


# the circle's center moves with q2 and its radius is q3, declared affine so that the
# certificate's tangent planes follow the circle exactly (tdmp.AffineObstacle)
CIRCLE = tdmp.AffineObstacle(tdmp.Circle(center=(0.0, 5.0), radius=1.0),
                             center=tdmp.AffineMap([[0, 0, 1, 0], [0, 0, 0, 0]], [0.0, 5.0]),
                             radius=tdmp.AffineMap([[0, 0, 0, 1]], [0.0]))
TASK = tdmp.Task(start=np.zeros(2),
                 goal=tdmp.AffineMap([[1, 0, 0, 0], [0, 1, 0, 0]], [0.0, 0.0]),
                 obstacles=[CIRCLE], query_bounds=BOUNDS, clearance=CLEARANCE)
TIMES = np.linspace(0.0, 1.0, 150)
#: The same task written with plain functions of the query.
PLAIN_TASK = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], q[1]]),
                       obstacles=lambda q: [tdmp.Circle(center=(q[2], 5.0), radius=q[3])],
                       query_bounds=BOUNDS, clearance=CLEARANCE)


def demonstrations(count: int, seed: int = 0) -> tdmp.Demonstrations:
    """Planned right of the circle (the goals are all right of it)."""
    from scipy.stats import qmc

    low, high = np.array(BOUNDS).T
    queries = qmc.scale(qmc.LatinHypercube(d=4, seed=seed).random(count), low, high)
    return tdmp.plan_demonstrations(
        TASK, queries, TIMES, margin=0.05,
        waypoints=lambda q: [(float(q[2]) + float(q[3]) + 0.4, 5.0)], progress=True)


def dense_clearance(model, problem, queries, per_interval: int = 8) -> np.ndarray:
    """Each query's smallest clearance between samples too: the movement integrated by
    scipy from every sample's state with the held forcing, ``per_interval`` points per
    interval (as tests/test_certificate.py)."""
    from scipy.integrate import solve_ivp

    dmp, times = problem.dmp, problem.times
    generated = model.generate(queries)
    y, v = dmp.rollout(generated.weights, generated.starts, generated.goals, times,
                       derivatives=True)[:2]
    tau, K, D = dmp.tau_for(times), dmp.stiffness, dmp.resolved_damping
    rel = times - times[0]
    held = dmp.forcing_basis(np.exp(-dmp.alpha * 0.5 * (rel[:-1] + rel[1:]) / tau))
    out = np.empty(len(queries))
    for i, q in enumerate(queries):
        w, g = generated.weights[i], generated.goals[i]
        (obstacle,) = problem.task.obstacles_for(q)
        worst = np.inf
        for j in range(len(times) - 1):
            f = held[j] @ w.T

            def rhs(_, state, f=f, g=g):
                return np.concatenate([state[2:] / tau, (K * (g - state[:2]) - D * state[2:]
                                                         + f) / tau])

            path = solve_ivp(rhs, (times[j], times[j + 1]),
                             np.concatenate([y[i, j], tau * v[i, j]]),
                             t_eval=np.linspace(times[j], times[j + 1], per_interval + 1),
                             rtol=1e-10, atol=1e-12).y[:2].T
            worst = min(worst, float(obstacle.signed_distance(path).min()))
        out[i] = worst
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, default=40)
    parser.add_argument("--random", type=int, default=2000)
    parser.add_argument("--dense", type=int, default=100,
                        help="of the random queries, how many are also integrated densely")
    parser.add_argument("--plain", action="store_true",
                        help="the task written with lambdas instead of declarations")
    parser.add_argument("--out", default="results/cert4d")
    args = parser.parse_args()
    out = ensure_directory(Path(args.out))
    cache = out / f"demos_{args.demos}.npz"
    if cache.exists():
        demos = tdmp.Demonstrations.load(cache)
    else:
        started = time.perf_counter()
        demos = demonstrations(args.demos)
        demos.save(cache)
        print(f"planned {args.demos} demonstrations in {time.perf_counter() - started:.0f} s")
    problem = tdmp.Problem(tdmp.DMP(n_basis=20), PLAIN_TASK if args.plain else TASK, demos)
    started = time.perf_counter()
    model = tdmp.TaskOrientedRegression(progress=True).fit(problem)
    fit_seconds = time.perf_counter() - started
    found = model.certificate_
    print(model.summary())
    print(f"fit (with the certificate) {fit_seconds:.1f} s; {found.describe()}")
    rng = np.random.default_rng(1)
    low, high = np.array(BOUNDS).T
    queries = rng.uniform(low, high, size=(args.random, 4))
    sampled = model.generate(queries).min_clearance
    dense = dense_clearance(model, problem, queries[:args.dense])
    result = {"task": "plain" if args.plain else "declared", "fit_seconds": fit_seconds,
              "certificate": found.to_json(),
              "grid_queries": len(model.verification_grid_),
              "random_queries": args.random, "random_min_sampled": float(sampled.min()),
              "dense_queries": args.dense, "dense_min": float(dense.min())}
    print(json.dumps(result, indent=1))
    if found.certified:
        assert sampled.min() >= found.bound and dense.min() >= found.bound
    atomic_write(out / f"result_{result['task']}.json",
                 lambda f: f.write(json.dumps(result, indent=1).encode()))


if __name__ == "__main__":
    main()
