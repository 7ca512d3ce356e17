"""Two-joint planar arm approaching task-space goals (paper Figs. 7, 8).

The DMP runs in joint space; the query is the x coordinate of the task-space goal. Every
demonstration is a straight task-space line from a fixed start, timed by a minimum-jerk
profile and mapped to joint angles by inverse kinematics (elbow up). The joint-space goal is
left to the regression (``goal=None``): from a task-space query it is not known in advance.

The task cost says what the task is: reach the task-space goal (``task_goal``) along the
straight task-space line to it (``task_path``), both through the arm's forward kinematics,
besides low joint acceleration. ``query_bounds`` covers the paper's test queries, [0.4, 1.4]
(the paper states no query space; its training queries span [0.6, 1.2]): the task cost is
imposed there, so the test goals 0.4 and 1.4 are reached by the task-oriented fit rather
than left to extrapolation (docs/equations.md, "The arm experiments"). Both choices tell
the fit the answer; ``tdmp experiment paper-terms`` fits the same demonstrations under the
task-space goal alone, over the training range (docs/experiments.md).

Numbers chosen here: links (1, 1); start point (0.2, 1.5); goals (q, 0.4); the paper's
training queries {0.6, 0.8, 1.0, 1.2} and test queries {0.4, 0.9, 1.4}; task-goal and
task-path weights 1e4 (TaskCost's convention: an error of 1 % of the path length costs as
much as the demonstrations' acceleration). No obstacles. 1 s at 200 points.
Run ``python arm_approach.py`` to regenerate ``arm_approach.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 1.0, 200)
TRAIN_QUERIES = np.array([0.6, 0.8, 1.0, 1.2])[:, None]
TEST_QUERIES = np.array([0.4, 0.9, 1.4])[:, None]
ARM = tdmp.PlanarArm(link_lengths=(1.0, 1.0))
START_POINT = np.array([0.2, 1.5])
GOAL_Y = 0.4
START_JOINTS = ARM.inverse(START_POINT, elbow="up")


def task_goal(q) -> np.ndarray:
    """The task-space goal of query ``q``."""
    return np.array([q[0], GOAL_Y])


def approach_line(q) -> np.ndarray:
    """The straight task-space line to the goal of query ``q`` at the sample times (T, 2)."""
    return tdmp.line_path(START_POINT, task_goal(q), TIMES)


task = tdmp.Task(
    start=START_JOINTS,
    goal=None,
    query_bounds=[(0.4, 1.4)],
    task_space=ARM,
    # The task-oriented cost: reach the task-space goal along a straight line, smoothly.
    cost=tdmp.TaskCost(acceleration=1.0, task_goal=task_goal, task_goal_weight=1e4,
                       task_path=approach_line, task_path_weight=1e4),
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Straight task-space lines, mapped to joint space."""
    queries = np.asarray(queries, dtype=float)
    joints = [np.unwrap(ARM.inverse(approach_line(q), elbow="up"), axis=0) for q in queries]
    return tdmp.Demonstrations(queries, np.stack(joints), TIMES)


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=20), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
