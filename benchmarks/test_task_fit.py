"""The task-oriented fit (eq. 18) end to end: the LWR start with its leave-one-out search,
the solves (QPs of the feasibility-first strategy, IPOPT where it falls back), the check of the
whole movement over the dense verification grid, and any further rounds.

Problems: a one-sided obstacle (goals q in [0.5, 5] beyond a circle, 12 planned
demonstrations, 200 samples) and the shipped ellipse-outlier scenario (25 demonstrations,
2-D queries, one of them bent into the ellipse), with the number of kernels by leave-one-out
and fixed at 10.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import describe, once, scenario

import tdmp


def one_sided_problem() -> tdmp.Problem:
    times = np.linspace(0.0, 1.0, 200)
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 10.0]),
                     obstacles=[tdmp.Circle(center=(0.0, 5.0), radius=1.5)],
                     query_bounds=[(0.5, 5.0)], clearance=0.1)
    queries = np.linspace(0.5, 5.0, 12)[:, None]
    demos = tdmp.plan_demonstrations(task, queries, times, waypoints=lambda q: [(2.5, 5.0)],
                                     margin=0.3)
    return tdmp.Problem(tdmp.DMP(n_basis=20), task, demos)


CASES = {"one-sided circle, 1-D query": (one_sided_problem, 3, 3),
         "ellipse outlier, 2-D query, N by leave-one-out": (
             lambda: scenario("ellipse_outlier"), None, 1),
         "ellipse outlier, 2-D query, N = 10": (lambda: scenario("ellipse_outlier"), 10, 1)}


@pytest.mark.parametrize("case", list(CASES))
def test_task_fit(benchmark, case):
    make_problem, n_kernels, rounds = CASES[case]
    problem = make_problem()

    def fit():
        return tdmp.TaskOrientedRegression(n_kernels=n_kernels).fit(problem)

    model = (once(benchmark, fit) if rounds == 1 else
             benchmark.pedantic(fit, rounds=rounds, iterations=1, warmup_rounds=0))
    counts = model.solve_counts()
    describe(benchmark, case, M=problem.demos.n_demos, N=model.n_kernels_,
             solves=counts["nlp_solves"], QPs=counts["qp_solves"],
             **{"IPOPT iterations": counts["ipopt_iterations"], "verified": model.verified_,
                "verified min clearance": round(float(model.verified_min_clearance_), 4),
                "required": problem.task.clearance,
                "grid queries": len(model.verification_grid_)})
    assert model.verified_
