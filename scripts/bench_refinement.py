"""Benchmark: QP refinement against sampling, and where the QP's time goes (issue 32).

Problems: the shipped scenarios of ``tdmp experiment refinement`` and a held-out-style
generated family (:func:`tdmp.problem.families.random_problem`: 22 demonstrations, one bent
through the main obstacle, circle / ellipse / rectangle, one- and two-sided, seeds from
``--seed``). Each round refines every demonstration of a group once with PI2, PI^BB and
PI^BB-CMA (100 updates x 10 rollouts, their defaults, seed = the round) and three times with
a fresh :class:`tdmp.QPRefinement` (the first pays the residual Jacobian build), interleaved
per problem so that all see the same machine load; totals are medians over the rounds.

Then one instrumented pass (not timed against the samplers) splits the QP's wall time per
demonstration: OSQP's own time (``info.setup_time + update_time + solve_time`` of every
solve, summed), the rest of the OSQP call (data assembly, the wrapper, the solution check),
the linearisation (:meth:`Linearisation.jacobians`: the distance and residual Jacobians,
CasADi's evaluation), rollouts (:meth:`Linearisation.evaluate`: movement, distances,
residuals, cost), the QP's assembly around the Jacobians, the per-demonstration set-up
(cost, Linearisation), and what is left (the SCP loop in Python). It works on any version of
the package that has these methods (to measure a checkout of an earlier commit with this
script).

Usage::

    python scripts/bench_refinement.py [--rounds 3] [--seed 900] [--seeds 2]
        [--scenarios crossing_demos ...] [--no-family]
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np

import tdmp
from tdmp.problem.families import random_problem
from tdmp.refine import linearisation as linearisation_module
from tdmp.refine import osqp_qp as osqp_module
from tdmp.refine import qp as qp_module

SCENARIOS = ["crossing_demos", "singular_obstacle", "several_obstacles", "ellipse_outlier",
             "arm_approach", "arm_circles"]
SAMPLERS = ("pi2", "pibb", "pibb-cma")
KINDS = ("circle", "ellipse", "rectangle")


def family(seed: int, seeds: int) -> list:
    """Held-out-style problems: 22 demonstrations, one through the obstacle."""
    return [random_problem(s, sides=side, n_demos=22, outlier=True, obstacle=kind).problem
            for s in range(seed, seed + seeds) for side in ("one", "two") for kind in KINDS]


def timed_rounds(problems: list, rounds: int) -> dict:
    """Wall seconds per method (medians over rounds of the group's total), QP results."""
    totals = {m: [] for m in ("qp",) + SAMPLERS}
    costs = {m: [] for m in totals}
    feasible = {m: 0 for m in totals}
    for round_ in range(rounds):
        round_totals = dict.fromkeys(totals, 0.0)
        for problem in problems:
            for variant in SAMPLERS:
                started = time.perf_counter()
                refined = tdmp.refine_demonstrations(
                    problem, tdmp.PI2(variant=variant, random_state=round_))
                round_totals[variant] += time.perf_counter() - started
                if round_ == 0:
                    costs[variant].extend(refined.cost)
                    feasible[variant] += int(refined.feasible.sum())
            qp_times = []
            for _ in range(3):
                started = time.perf_counter()
                refined = tdmp.refine_demonstrations(problem, tdmp.QPRefinement())
                qp_times.append(time.perf_counter() - started)
            round_totals["qp"] += float(np.median(qp_times))
            if round_ == 0:
                costs["qp"].extend(refined.cost)
                feasible["qp"] += int(refined.feasible.sum())
        for method, value in round_totals.items():
            totals[method].append(value)
    return {"seconds": {m: float(np.median(v)) for m, v in totals.items()},
            "cost": {m: float(np.mean(v)) for m, v in costs.items()}, "feasible": feasible}


class Split:
    """Wall time inside named methods, by wrapping them (exclusive of nested wrapped calls)."""

    def __init__(self):
        self.seconds = collections.defaultdict(float)
        self.calls = collections.defaultdict(int)
        self.osqp = []          # OSQP's own time of each solve
        self._stack = []
        self._undo = []

    def wrap(self, owner, name: str, label: str):
        original = getattr(owner, name, None)
        if original is None:
            return
        split = self

        def timed(*args, **kwargs):
            split._stack.append(0.0)
            started = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - started
                nested = split._stack.pop()
                split.seconds[label] += elapsed - nested
                split.calls[label] += 1
                if split._stack:
                    split._stack[-1] += elapsed

        setattr(owner, name, timed)
        self._undo.append((owner, name, original))

    def record_osqp(self, info):
        self.osqp.append(info.setup_time + info.update_time + info.solve_time)

    def __enter__(self):
        self.wrap(qp_module.QPRefinement, "_context", "set-up (cost, Linearisation)")
        self.wrap(qp_module.QPRefinement, "_step_model", "QP assembly")
        self.wrap(linearisation_module.Linearisation, "jacobians", "linearisation (Jacobians)")
        self.wrap(linearisation_module.Linearisation, "evaluate", "rollouts (evaluate)")
        self.wrap(osqp_module.PatternedOSQP, "solve", "OSQP call")
        if "solver_seconds" not in tdmp.RefinementResult.__dataclass_fields__:
            # Earlier versions: OSQP's time from osqp.OSQP.solve's info (this version calls
            # OSQP's extension directly and reports it in RefinementResult.solver_seconds).
            import osqp

            original, split = osqp.OSQP.solve, self

            def solve(solver, *args, **kwargs):
                result = original(solver, *args, **kwargs)
                split.record_osqp(result.info)
                return result

            osqp.OSQP.solve = solve
            self._undo.append((osqp.OSQP, "solve", original))
        return self

    def __exit__(self, *exc):
        for owner, name, original in reversed(self._undo):
            setattr(owner, name, original)


def split_pass(problems: list) -> dict:
    """Per demonstration: where the QP's wall time goes (ms), and per-QP OSQP time."""
    demos, wall, qps = 0, 0.0, 0
    with Split() as split:
        for problem in problems:
            refined = tdmp.refine_demonstrations(problem, tdmp.QPRefinement())
            demos += problem.demos.n_demos
            wall += float(refined.seconds.sum())
            for result in refined.results:
                split.osqp.extend(getattr(result, "solver_seconds", []))
                qps += result.iterations
    parts = {label: 1000 * s / demos for label, s in split.seconds.items()}
    osqp_ms = 1000 * sum(split.osqp) / demos
    parts["OSQP call"] = parts.get("OSQP call", 0.0) - osqp_ms
    parts = {"OSQP (its own time)": osqp_ms} | parts
    parts["rest (SCP loop)"] = 1000 * wall / demos - sum(parts.values())
    return {"wall_ms": 1000 * wall / demos, "parts": parts,
            "qp_ms": 1000 * float(np.median(split.osqp)) if split.osqp else 0.0,
            "qps": qps / demos, "osqp_solves": len(split.osqp) / demos}


def report(name: str, problems: list, rounds: int) -> dict:
    for problem in problems:   # imitation, first calls into CasADi and OSQP: untimed
        tdmp.refine_demonstrations(problem, tdmp.QPRefinement())
    timed = timed_rounds(problems, rounds)
    split = split_pass(problems)
    seconds, qp = timed["seconds"], timed["seconds"]["qp"]
    best = min(SAMPLERS, key=lambda m: seconds[m])
    demos = sum(p.demos.n_demos for p in problems)
    print(f"{name}: {len(problems)} problem(s), {demos} demonstrations, "
          f"{split['qps']:.2f} QPs per demonstration, {split['osqp_solves']:.2f} of them "
          f"through OSQP")
    print(f"  QP {1000 * qp / demos:.2f} ms per demonstration (total {qp:.3f} s); "
          + ", ".join(f"{m} {seconds[m]:.2f} s = {seconds[m] / qp:.1f}x" for m in SAMPLERS)
          + f"; fastest sampler {best}: {seconds[best] / qp:.1f}x")
    print("  mean cost " + ", ".join(f"{m} {c:.4f}" for m, c in timed["cost"].items())
          + "; feasible " + ", ".join(f"{m} {n}/{demos}" for m, n in timed["feasible"].items()))
    print(f"  per QP: OSQP {split['qp_ms']:.3f} ms (median); per demonstration (instrumented) "
          f"{split['wall_ms']:.2f} ms: " + ", ".join(
              f"{label} {ms:.2f}" for label, ms in split["parts"].items()))
    return {"timed": timed, "split": split, "best": best, "ratio": seconds[best] / qp}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=900)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--scenarios", nargs="*", default=SCENARIOS)
    parser.add_argument("--no-family", action="store_true")
    args = parser.parse_args()
    groups = {name: [tdmp.load_problem(tdmp.scenarios.scenario_path(name))]
              for name in args.scenarios}
    if not args.no_family:
        groups[f"family (seeds {args.seed}-{args.seed + args.seeds - 1}, 22 demos, "
               f"{len(KINDS)} kinds x 2 sides)"] = family(args.seed, args.seeds)
    ratios = {name: report(name, problems, args.rounds)["ratio"]
              for name, problems in groups.items()}
    print("fastest sampler / QP: " + ", ".join(f"{n.split(' (')[0]} {r:.1f}x"
                                                for n, r in ratios.items()))


if __name__ == "__main__":
    main()
