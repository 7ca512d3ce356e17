"""KR vs LWR vs task-oriented regression on Figs. 4/5 (ellipse + outlier) and Fig. 11.

The table and figures of ``docs/task.md``: :mod:`.comparison`'s evaluation without model
switching, with the imitation error at the training queries (largest deviation from each
demonstration, the planted outlier excluded) beside the error at the test queries; and the
task-oriented fit with eq. 18's cost as the paper writes it (``effort="absolute"``) beside
tdmp's default.

Usage::

    tdmp experiment task [--out DIR] [--docs docs]
"""

from __future__ import annotations

from . import comparison

#: The scenarios of docs/task.md.
SCENARIOS = ("ellipse_outlier", "several_obstacles")
#: tdmp's LWR and task-oriented fit beside the paper's forms: LWR with eq. 10's averaged
#: output weights, eq. 18's cost as the paper writes it (effort="absolute"), and eq. 18 over
#: the kernels with eta from the data and that cost (parameters="kernels").
METHODS = ("kr", "lwr", "lwr-average", "task", "task-absolute", "task-kernels")
COLUMNS = [("grid_queries", "grid queries", "{:d}"), ("grid_collisions", "collisions", "{:d}"),
           ("grid_below_clearance", "below clearance", "{:d}"),
           ("grid_min_clearance", "min clearance", "{:.3f}"),
           ("imitation_deviation", "imitation max dev. (mean)", "{:.3f}"),
           ("test_deviation", "test max dev. (mean)", "{:.3f}"),
           ("fit_seconds", "fit s", "{:.2f}")]


def run(out, scenarios=None) -> dict:
    """Evaluate ``scenarios`` (default both); figures ``task_SCENARIO.png``."""
    return comparison.run(out, scenarios or SCENARIOS, methods=METHODS, columns=COLUMNS,
                          prefix="task")
