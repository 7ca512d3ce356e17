"""Benchmark: sensor noise on the demonstrations, and what reaches the generated movements.

Six generated planar problems (``tdmp.families.random_problem``, seeds 0-5, 1-D and 2-D
queries). Each gets white noise of 0.3 % of the demonstrations' mean path length on every
inner sample of its planned demonstrations. LWR and the task-oriented fit are fitted on the
clean and on the noisy demonstrations, the latter given as they are (``Demonstrations``) and,
where this tdmp has it, as recordings (``Demonstrations.from_recordings``: smoothed, its
default; on the same samples and nothing trimmed, so that only the smoothing differs).
Printed per problem and method: the largest second difference of the movements generated
over a query grid (the issue's measure) and their RMS, noisy over clean (1 = the noise does
not show).

Usage::

    python scripts/bench_noise.py [--noise 0.003] [--seeds 0,1,2,3,4,5]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

import tdmp
from tdmp.problem.families import random_problem
from tdmp.util.grid import query_grid


def second_differences(model, problem) -> np.ndarray:
    """The largest and the RMS second difference of the movements of a query grid."""
    k = problem.task.query_dim
    grid = query_grid(problem.task.query_bounds, 21 if k == 1 else 6)
    paths = model.generate(grid, problem).trajectories
    second = np.diff(paths, 2, axis=1)
    return np.array([np.abs(second).max(), np.sqrt(np.mean(second**2))])


def noisy(problem, level: float, seed: int):
    demos = problem.demos
    paths = demos.trajectories.copy()
    length = float(np.mean(np.linalg.norm(np.diff(paths, axis=1), axis=2).sum(axis=1)))
    rng = np.random.default_rng(seed)
    paths[:, 1:-1] += rng.normal(scale=level * length, size=paths[:, 1:-1].shape)
    variants = {"as given": tdmp.Demonstrations(demos.queries, paths, demos.times)}
    if hasattr(tdmp.Demonstrations, "from_recordings"):
        # the same samples and duration (nothing trimmed): only the smoothing differs
        variants["as recordings"] = tdmp.Demonstrations.from_recordings(
            demos.queries, list(paths), [demos.times] * len(paths),
            samples=demos.times.size, trim=0.0)
    return variants


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noise", type=float, default=0.003)
    parser.add_argument("--seeds", default="0,1,2,3,4,5")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    print("| problem | method | demonstrations | largest 2nd difference, noisy / clean | RMS "
          "2nd difference, noisy / clean |")
    print("|---|---|---|---|---|")
    for seed in (int(s) for s in args.seeds.split(",")):
        item = random_problem(seed, query_dim=1 + seed % 2, n_times=100, n_basis=12)
        problem = item.problem
        for method in ("lwr", "task"):
            clean = second_differences(tdmp.make_estimator(method).fit(problem), problem)
            for label, demos in noisy(problem, args.noise, seed).items():
                task = problem.task
                noisy_problem = tdmp.Problem(problem.dmp, task, demos)
                try:
                    model = tdmp.make_estimator(method).fit(noisy_problem)
                    ratios = second_differences(model, noisy_problem) / clean
                    ratio = f"{ratios[0]:.2f} | {ratios[1]:.2f}"
                except tdmp.TdmpError as exc:
                    ratio = f"failed ({str(exc)[:60]}) |"
                print(f"| {item.name} | {method} | {label} | {ratio} |", flush=True)


if __name__ == "__main__":
    main()
