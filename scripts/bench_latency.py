"""Benchmark: single-query latency of ``predict`` and ``generate`` (issue 32).

On a robot a model answers one query at a time inside a control loop. This script fits every
method (kr, lwr, task, switching) on one generated one-sided planar problem (a 2-D query,
200 samples; :func:`tdmp.families.problem_family`), and model switching also on a two-sided
one (a singular query mid-domain: several local models; the task fit refuses such a
problem). It draws held-out queries inside the query box (none of them a training query),
and times ``predict`` and ``generate`` for one query at
a time: the median of ``--calls`` calls, each on the next held-out query. The baseline is one
bare :meth:`tdmp.DMP.rollout` of the same size (one movement, the problem's sample times, its
map cached), called in the same loop as the method's calls, one each per round; the table
gives every figure also as a multiple of the baseline timed beside it. Model switching is
timed with both selections (``selection="query"``, the default, and ``"checked"``) where the
code has the setting.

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


def interleaved_ms(functions: dict, arguments, repeats: int) -> dict:
    """Median wall time in ms of each ``function(argument)`` over ``repeats`` rounds; in each
    round every function is called once, on the round's argument (cycling through
    ``arguments``), so that the load of the shared machine hits them alike. One warm-up
    round is not counted."""
    samples = {name: [] for name in functions}
    for i in range(repeats + 1):
        argument = arguments[i % len(arguments)]
        for name, function in functions.items():
            started = time.perf_counter()
            function(argument)
            samples[name].append(time.perf_counter() - started)
    return {name: 1e3 * float(np.median(values[1:])) for name, values in samples.items()}


def held_out_queries(problem, count: int, seed: int) -> np.ndarray:
    """``count`` queries drawn uniformly in the inner 80 % of the query box (seeded)."""
    bounds = np.asarray(problem.task.query_bounds, dtype=float)
    low, high = bounds[:, 0], bounds[:, 1]
    margin = 0.1 * (high - low)
    rng = np.random.default_rng(seed)
    return rng.uniform(low + margin, high - margin, size=(count, len(low)))


def checked_clearance(model) -> float:
    """The checked selection's worst grid clearance (``verified_min_clearance_`` is the rule
    in effect's; code from before the query rule had only the checked one)."""
    return getattr(model, "checked_selection_min_clearance_", model.verified_min_clearance_)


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
    names = ", ".join(f.name for f in families.values())
    print(f"problems {names}: {times.size} samples, {problem.demos.dim}-D DMP, "
          f"{dmp.n_basis} basis functions, {len(problem.demos.queries)} demonstrations")

    def bare(_):
        return dmp.rollout(weights, start, goal, times)

    rows, notes, bare_times, steps = [], [], [], []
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
        extra = (f", {len(model.models_)} local models" if hasattr(model, "models_") else "")
        settings = [("", None)]
        if "selection" in model.get_params():
            settings.append((', selection="checked"', "checked"))
        for label, selection in settings:
            if selection is not None:
                model.set_params(selection=selection)
            timed = interleaved_ms({"bare": bare, "generate": model.generate,
                                    "predict": model.predict}, single, args.calls)
            bare_times.append(timed["bare"])
            rows.append((f"{method}, {families[sides].name}{label} (fit {fit:.1f} s{extra})",
                         timed))
        if method == "kr" and hasattr(model, "executor"):
            run = model.executor(single[0][0])
            timed = interleaved_ms({"bare": bare, "step": lambda _, run=run: run.step()},
                                   single, args.calls)
            steps.append((f"one `{method}` executor step (`model.executor(q).step()`)",
                          timed))
        if hasattr(model, "selection_agreement_"):
            notes.append(f"{method} on {families[sides].name}: the query selection chooses "
                         f"the checked selection's model at "
                         f"{100 * model.selection_agreement_:.1f} % of the "
                         f"{len(model.verification_grid_)} verification grid queries; worst "
                         f"grid clearance {model.query_selection_min_clearance_:.4g} (query) "
                         f"and {checked_clearance(model):.4g} (checked), needed "
                         f"{problem.task.clearance:g}")
    print(f"\nmedian of {args.calls} single-query calls (held-out queries), each method's "
          f"interleaved with a bare rollout; ratios to the bare rollout timed beside it")
    print("| method | `generate` | `predict` |")
    print("|---|---|---|")
    low, high = min(bare_times), max(bare_times)
    print(f"| one bare DMP.rollout of that size | {low:.3f}-{high:.3f} ms (1x) | — |")
    for name, timed in rows:
        ratio = {key: timed[key] / timed["bare"] for key in ("generate", "predict")}
        print(f"| {name} | {timed['generate']:.3f} ms ({ratio['generate']:.1f}x) | "
              f"{timed['predict']:.3f} ms ({ratio['predict']:.2f}x) |")
    for name, timed in steps:
        print(f"{name}: {timed['step']:.3f} ms ({timed['step'] / timed['bare']:.2f}x the bare "
              f"rollout of the whole movement)")
    for note in notes:
        print(note)


if __name__ == "__main__":
    main()
