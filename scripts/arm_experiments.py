"""The paper's two-link arm experiments per method: radius and goal errors, before and after.

For ``arm_circles`` (Figs. 9, 10): the worst radius error (largest |distance of the hand from
the center - radius| along the circle) at the paper's interpolated test radius 0.6 and over
39 radii strictly between the training radii 0.3 and 0.7. For ``arm_approach`` (Figs. 7, 8):
the distance of the hand's end point from the task-space goal at the paper's test queries
0.4, 0.9 and 1.4. The hand is the problem's arm (``task.to_task_space``).

Usage::

    python scripts/arm_experiments.py [--before DIR]

prints a markdown table for the shipped problem files; with ``--before`` (a folder holding
older ``arm_circles.py`` and ``arm_approach.py``, with their ``.npz`` beside them) a second
row per method gives their numbers (docs/experiments.md, "The arm experiments").
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import tdmp
from tdmp.problem.files import load_problem_file

METHODS = {"kr": "KR", "lwr": "LWR", "task": "task-oriented", "switching": "switching"}
#: Radii strictly between the training radii 0.3 and 0.7 (the interpolated ones).
INTERIOR_RADII = np.linspace(0.3, 0.7, 41)[1:-1]
TEST_RADIUS = 0.6
APPROACH_QUERIES = np.array([0.4, 0.9, 1.4])


def radius_errors(module, model, radii) -> np.ndarray:
    """Worst radius error along each generated circle."""
    tips = module["problem"].task.to_task_space(model.generate(radii[:, None]).trajectories)
    distances = np.linalg.norm(tips - module["CENTER"], axis=2)
    return np.max(np.abs(distances - radii[:, None]), axis=1)


def goal_errors(module, model, queries) -> np.ndarray:
    """Distance of each movement's end from its task-space goal."""
    ends = module["problem"].task.to_task_space(
        model.generate(queries[:, None]).trajectories)[:, -1]
    goals = np.stack([module["task_goal"](np.array([q])) for q in queries])
    return np.linalg.norm(ends - goals, axis=1)


def measure(folder: Path) -> dict:
    """method -> [error at radius 0.6, worst interior radius error, goal errors...]."""
    circles = load_problem_file(folder / "arm_circles.py")
    approach = load_problem_file(folder / "arm_approach.py")
    rows = {}
    for method in METHODS:
        circle_model = tdmp.make_estimator(method).fit(circles["problem"])
        approach_model = tdmp.make_estimator(method).fit(approach["problem"])
        rows[method] = [radius_errors(circles, circle_model, np.array([TEST_RADIUS]))[0],
                        radius_errors(circles, circle_model, INTERIOR_RADII).max(),
                        *goal_errors(approach, approach_model, APPROACH_QUERIES)]
    return rows


def table(after: dict, before: dict | None) -> str:
    header = ["method", "problems", "radius error at 0.6", "worst radius error in (0.3, 0.7)",
              *[f"goal error at {q:g}" for q in APPROACH_QUERIES]]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for method, label in METHODS.items():
        for name, rows in (("before", before), ("after", after)):
            if rows is None:
                continue
            lines.append("| " + " | ".join([label, name, *[f"{v:.4f}" for v in rows[method]]])
                         + " |")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", type=Path, help="folder with older arm problem files")
    args = parser.parse_args(argv)
    shipped = tdmp.scenarios.scenario_path("arm_circles").parent
    before = measure(args.before) if args.before else None
    print(table(measure(shipped), before))


if __name__ == "__main__":
    main()
