"""The arm experiments (Figs. 7-10) on the paper's terms: a task cost the paper would write.

The problem files ``arm_approach.py`` and ``arm_circles.py`` state task costs that contain
the answer (the straight line to the goal; the circle of the queried radius), and
``arm_approach`` imposes them over the test queries' range. Here the same demonstrations are
fitted under what the paper gives: the approach's task-space goal and low joint
acceleration (``TaskCost(task_goal=...)``, weight 1e4 by :class:`tdmp.TaskCost`'s convention),
the circles' low joint acceleration alone, each over its training range, tested at the
paper's test queries (outside that range too). Every method of :mod:`.task` and model
switching; columns as :mod:`.comparison`'s, with the imitation error.

Usage::

    tdmp experiment paper-terms [--out DIR] [--docs docs]
"""

from __future__ import annotations

import dataclasses

import tdmp

from . import comparison, task

__all__ = ["COLUMNS", "METHODS", "SCENARIOS", "paper_problem", "run"]

SCENARIOS = ("arm_approach", "arm_circles")
METHODS = task.METHODS + ("switching",)
COLUMNS = [("imitation_deviation", "imitation max dev. (mean)", "{:.3f}"),
           ("test_deviation", "test max dev. (mean)", "{:.3f}"),
           ("goal_error", "task goal error (max)", "{:.4f}"),
           ("shape_error", "straightness / radius error (max)", "{}"),
           ("fit_seconds", "fit s", "{:.2f}")]
#: The task-space goal's weight (TaskCost's convention: a miss of 1 % of the path length
#: costs as much as the demonstrations' acceleration).
TASK_GOAL_WEIGHT = 1e4


def paper_problem(module) -> tdmp.Problem:
    """The scenario's demonstrations under the paper's terms: the training range as the
    query space; for the approach, the task-space goal and the acceleration, for the circles
    the acceleration alone."""
    problem = module["problem"]
    queries = problem.demos.queries
    bounds = [(float(low), float(high)) for low, high in zip(queries.min(axis=0),
                                                             queries.max(axis=0))]
    if "task_goal" in module:
        cost = tdmp.TaskCost(acceleration=1.0, task_goal=module["task_goal"],
                             task_goal_weight=TASK_GOAL_WEIGHT)
    else:
        cost = tdmp.TaskCost(acceleration=1.0)
    task_terms = dataclasses.replace(problem.task, cost=cost, query_bounds=bounds)
    return tdmp.Problem(dmp=problem.dmp, task=task_terms, demos=problem.demos)


def run(out, scenarios=None) -> dict:
    """Evaluate ``scenarios`` (default both); figures ``paper_terms_SCENARIO.png``."""
    return comparison.run(out, scenarios or SCENARIOS, methods=METHODS, columns=COLUMNS,
                          prefix="paper_terms", change_problem=paper_problem)

