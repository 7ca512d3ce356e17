"""``tdmp demo``: every method on the singular-obstacle scenario, a table and a figure.

The scenario of the paper's Figs. 1 and 6: goals left of the obstacle are demonstrated passing
left, goals right of it passing right. KR and LWR interpolate through the obstacle near the
singular query q = 0; no single task-oriented model exists (the demo gives it a small IPOPT
budget, so that it fails quickly and says so); model switching finds the two models.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..problem.files import load_problem
from ..problem.scenarios import scenario_path
from ..util.io import ensure_directory
from ..util.validation import TdmpError

__all__ = ["run_demo"]


def _estimators():
    from ..regression.kernel import KernelRegression
    from ..regression.rbf import RBFRegression
    from ..switching.model_switching import ModelSwitching
    from ..task.regression import TaskOrientedRegression

    return {"kr": KernelRegression(), "lwr": RBFRegression(),
            "task": TaskOrientedRegression(max_rounds=2, max_iterations=100),
            "switching": ModelSwitching()}


def run_demo(out: Path) -> dict:
    """Fit KR, LWR, one task-oriented model and model switching; write ``out/demo.png``.

    Returns
    -------
    dict
        Per method: collisions, queries below the clearance and the minimum clearance over
        a grid of 242 queries (41 of them within 0.02 of the singular query), or the error.
    """
    from .experiments.comparison import figure

    ensure_directory(out)
    problem = load_problem(scenario_path("singular_obstacle"))
    clearance = problem.task.clearance
    grid = np.concatenate([np.linspace(-5.0, 5.0, 201), np.linspace(-0.02, 0.02, 41)])[:, None]
    print(f"singular-obstacle scenario (paper Figs. 1, 6): {problem.demos.n_demos} "
          f"demonstrations, clearance {clearance:g}; {len(grid)} test queries, 41 within 0.02 "
          f"of the singular query 0")
    print(f"{'method':<10} {'collisions':>10} {'below clearance':>16} {'min clearance':>14} "
          f"{'fit s':>7}")
    results, models = {}, {}
    for name, estimator in _estimators().items():
        started = time.perf_counter()
        try:
            model = estimator.fit(problem)
        except TdmpError as exc:
            seconds = time.perf_counter() - started
            results[name] = {"error": str(exc), "fit_seconds": seconds}
            # The fit's own reason, not a guess at it: the task fit names the two
            # demonstrations that pass the obstacle different ways.
            print(f"{name:<10} {'fit failed':>49} {seconds:7.2f}\n{'':<10} {exc}")
            continue
        seconds = time.perf_counter() - started
        generated = model.generate(grid)
        results[name] = {"collisions": int(np.sum(generated.min_clearance < 0)),
                         "below_clearance": int(np.sum(generated.min_clearance < clearance)),
                         "min_clearance": float(generated.min_clearance.min()),
                         "fit_seconds": seconds}
        models[name] = model
        r = results[name]
        print(f"{name:<10} {r['collisions']:>10d} {r['below_clearance']:>16d} "
              f"{r['min_clearance']:>14.3f} {seconds:7.2f}")
    if "switching" in models:
        print(f"switching: {models['switching'].summary()}")
    tests = np.array([-4.5, -2.5, -1.5, -0.25, -0.02, 0.02, 0.25, 1.5, 2.5, 4.5])[:, None]
    target = figure("singular_obstacle", problem, tests, models, Path(out),
                    filename="demo.png", grid=grid)
    print(f"wrote {target}")
    return results
