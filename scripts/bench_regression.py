"""Benchmark: fitting and predicting with KR and RBF-LWR.

Fits on the ellipse-outlier scenario (M = 25 demonstrations, 2-D queries, 20 basis functions,
2-D DMP) with the full leave-one-out hyperparameter search (every N from 1 to 24, each with a
lattice of 25 shared precisions, in closed form), then predicts weights for 10,000 random
queries.

The first LWR fit in a process is reported separately (first-call costs: imports, the DMP's
rollout map).

Usage::

    python scripts/bench_regression.py [--repeats 5] [--queries 10000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import tdmp


def timed(function):
    started = time.perf_counter()
    result = function()
    return time.perf_counter() - started, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--queries", type=int, default=10_000)
    args = parser.parse_args()

    problem = tdmp.load_problem(tdmp.scenarios.scenario_path("ellipse_outlier"))
    bounds = problem.task.query_bounds
    rng = np.random.default_rng(0)
    queries = rng.uniform(bounds[:, 0], bounds[:, 1], size=(args.queries, bounds.shape[0]))
    print(f"ellipse_outlier: M = {problem.demos.n_demos}, {problem.demos.query_dim}-D queries, "
          f"{problem.dmp.n_basis} basis functions x {problem.demos.dim} dimensions")

    first, model = timed(lambda: tdmp.RBFRegression().fit(problem))
    print(f"  LWR fit, first in process (first-call costs): {first:.3f} s "
          f"-> {model.summary()}")
    for method in ("kr", "lwr"):
        fits = [timed(lambda m=method: tdmp.make_estimator(m).fit(problem)) for _ in
                range(args.repeats)]
        model = fits[-1][1]
        fit_s = float(np.median([seconds for seconds, _ in fits]))
        predicts = [timed(lambda m=model: m.predict_weights(queries))[0]
                    for _ in range(args.repeats)]
        print(f"  {method:>3}: fit {fit_s * 1e3:8.1f} ms (median of {args.repeats}), predict "
              f"{args.queries} queries {np.median(predicts) * 1e3:6.1f} ms")


if __name__ == "__main__":
    main()
