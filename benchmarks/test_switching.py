"""Model switching (Algorithm 1) in one process: the refinement, the EM rounds, the final
local task models and the check of the whole query domain.

The singular-obstacle scenario (Figs. 1, 6: a singular query, two local models) and the
ellipse outlier (Figs. 4, 5: 2-D queries, one demonstration bent into the ellipse).
"""

from __future__ import annotations

import pytest
from conftest import describe, once, scenario

import tdmp


@pytest.mark.parametrize("name", ["singular_obstacle", "ellipse_outlier"])
def test_switching_fit(benchmark, name):
    problem = scenario(name)
    model = once(benchmark, lambda: tdmp.ModelSwitching().fit(problem))
    split = {f"{part} s": round(seconds, 2) for part, seconds in model.fit_seconds_.items()}
    describe(benchmark, name, M=problem.demos.n_demos, **{
        "local models": len(model.models_), "verified": model.verified_,
        "verified min clearance": round(float(model.verified_min_clearance_), 4),
        "required": problem.task.clearance}, **split)
    assert model.verified_
