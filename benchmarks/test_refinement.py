"""Refinement of every demonstration of a problem (Algorithm 1, step 1): the QP in OSQP
against the sampling methods PI2, PI^BB and PI^BB-CMA (100 updates x 10 rollouts, their
defaults, seed 0).

Figures: how many refined movements keep the clearance along their whole length, the mean
task cost r of the refined weights (the same cost for every method: lower is better), and
the rollouts each method spent.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import describe, scenario

import tdmp

SCENARIOS = ["crossing_demos", "singular_obstacle", "several_obstacles"]
REFINERS = {"qp": lambda: tdmp.QPRefinement(),
            "pi2": lambda: tdmp.PI2(variant="pi2", random_state=0),
            "pibb": lambda: tdmp.PI2(variant="pibb", random_state=0),
            "pibb-cma": lambda: tdmp.PI2(variant="pibb-cma", random_state=0)}


@pytest.mark.parametrize("method", list(REFINERS))
@pytest.mark.parametrize("name", SCENARIOS)
def test_refine(benchmark, name, method):
    problem = scenario(name)
    rounds = 3 if method == "qp" else 1
    refined = benchmark.pedantic(lambda: tdmp.refine_demonstrations(problem, REFINERS[method]()),
                                 rounds=rounds, iterations=1, warmup_rounds=0)
    describe(benchmark, f"{method}, {name}", baseline=f"qp, {name}",
             **{"feasible": f"{int(refined.feasible.sum())} of {len(refined.feasible)}",
                "mean cost": round(float(np.mean(refined.cost)), 4),
                "rollouts": int(np.sum(refined.rollouts))})
