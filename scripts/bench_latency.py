"""Benchmark: single-query latency of ``predict`` and ``generate`` (issue 32).

On a robot a model answers one query at a time inside a control loop. This script fits every
method (kr, lwr, task, switching) on one generated one-sided planar problem (a 2-D query,
200 samples; :func:`tdmp.families.problem_family`), and model switching also on a two-sided
one (a singular query mid-domain: several local models; the task fit refuses such a
problem). It draws held-out queries inside the query box (none of them a training query),
and times ``predict`` and ``generate`` for one query at
a time: the median of ``--calls`` calls, each on the next held-out query. The baseline is one
bare :meth:`tdmp.DMP.rollout` of the same size (one movement, the problem's sample times, its
map cached), timed in the same run; the table gives every figure also as a multiple of it.

The script only uses the public interface, so the same file runs against an older checkout
(``--before``: a path whose ``tdmp`` package is imported instead of the installed one).

Usage::

    python scripts/bench_latency.py [--calls 300] [--seed 3] [--before /path/to/checkout]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np


def median_ms(function, arguments, repeats: int) -> float:
    """Median wall time in ms of ``function(argument)`` over ``repeats`` calls, cycling
    through ``arguments`` (the first call of each is a warm-up, not counted)."""
    function(arguments[0])
    samples = []
    for i in range(repeats):
        argument = arguments[i % len(arguments)]
        started = time.perf_counter()
        function(argument)
        samples.append(time.perf_counter() - started)
    return 1e3 * float(np.median(samples))


def held_out_queries(problem, count: int, seed: int) -> np.ndarray:
    """``count`` queries drawn uniformly in the inner 80 % of the query box (seeded)."""
    bounds = np.asarray(problem.task.query_bounds, dtype=float)
    low, high = bounds[:, 0], bounds[:, 1]
    margin = 0.1 * (high - low)
    rng = np.random.default_rng(seed)
    return rng.uniform(low + margin, high - margin, size=(count, len(low)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=300)
    parser.add_argument("--seed", type=int, default=3, help="the family problem's seed")
    parser.add_argument("--methods", default="kr,lwr,task,switching")
    parser.add_argument("--before", help="import tdmp from this checkout instead")
    args = parser.parse_args()
    if args.before:
        sys.path.insert(0, args.before)
    from tdmp.families import problem_family

    import tdmp

    print(f"tdmp from {tdmp.__file__}")
    families = {sides: problem_family(1, random_state=args.seed, sides=sides,
                                      query_dims=(2,))[0] for sides in ("one", "two")}
    family = families["one"]
    problem = family.problem
    queries = held_out_queries(problem, 50, seed=12345)
    start, goal = problem.starts(queries[:1])[0], problem.goals(queries[:1])[0]
    weights = problem.demo_weights()[0]
    times = problem.times
    dmp = problem.dmp
    bare = median_ms(lambda _: dmp.rollout(weights, start, goal, times), [None],
                     args.calls)
    names = ", ".join(f.name for f in families.values())
    print(f"problems {names}: {times.size} samples, {problem.demos.dim}-D DMP, "
          f"{dmp.n_basis} basis functions, {len(problem.demos.queries)} demonstrations")
    rows = [("one bare DMP.rollout of that size", bare, None)]
    notes = []
    runs = [(method, "one") for method in args.methods.split(",")]
    if "switching" in args.methods.split(","):
        runs.append(("switching", "two"))
    for method, sides in runs:
        problem = families[sides].problem
        started = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = tdmp.make_estimator(method).fit(problem)
        fit = time.perf_counter() - started
        single = [q[None] for q in held_out_queries(problem, 50, seed=12345)]
        generate = median_ms(model.generate, single, args.calls)
        predict = median_ms(model.predict, single, args.calls)
        extra = (f", {len(model.models_)} local models" if hasattr(model, "models_") else "")
        rows.append((f"{method}, {families[sides].name} (fit {fit:.1f} s{extra})", generate,
                     predict))
        if hasattr(model, "selection_agreement_"):
            notes.append(f"{method} on {families[sides].name}: the query selection chooses "
                         f"the checked selection's model at "
                         f"{100 * model.selection_agreement_:.1f} % of the "
                         f"{len(model.verification_grid_)} verification grid queries; worst "
                         f"grid clearance {model.query_selection_min_clearance_:.4g} (query) "
                         f"and {model.verified_min_clearance_:.4g} (checked), needed "
                         f"{problem.task.clearance:g}")
            model.set_params(selection="checked")
            rows.append((f"{method}, {families[sides].name}, selection=\"checked\"",
                         median_ms(model.generate, single, args.calls),
                         median_ms(model.predict, single, args.calls)))
    print(f"\nmedian of {args.calls} single-query calls (held-out queries); ratios to the "
          f"bare rollout of the same run")
    print("| method | `generate` | `predict` |")
    print("|---|---|---|")
    for name, generate, predict in rows:
        cell = f"{generate:.3f} ms ({generate / bare:.1f}x)"
        other = "—" if predict is None else f"{predict:.3f} ms ({predict / bare:.2f}x)"
        print(f"| {name} | {cell} | {other} |")
    for note in notes:
        print(note)


if __name__ == "__main__":
    main()
