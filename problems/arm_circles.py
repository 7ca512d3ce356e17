"""Two-joint planar arm drawing circles of a queried radius (paper Figs. 9, 10).

The DMP runs in joint space; the query is the circle's radius. Each demonstration draws one
full counter-clockwise circle, starting and ending at its rightmost point, timed by a
minimum-jerk profile of the angle and mapped to joint angles by inverse kinematics.

The task cost says what the task is: follow the circle of the queried radius in task space
(``task_path``, through the arm's forward kinematics), besides low joint acceleration. The
paper gives no cost for this experiment; with the acceleration term alone the task-oriented
fit drew smaller circles than every demonstration (a smaller circle needs less joint
acceleration): docs/equations.md, "The arm experiments".

Numbers chosen here: links (1, 1); circle center (1.1, 0.0); the paper's training radii
{0.3, 0.5, 0.7} and test radii {0.2, 0.6, 0.8} (0.2 and 0.8 outside ``query_bounds``);
task-path weight 1e4 (TaskCost's convention: a deviation of 1 % of the path length all along
the movement costs as much as the demonstrations' acceleration). No obstacles. 1 s at 200
points. Run ``python arm_circles.py`` to regenerate.
"""

from pathlib import Path

import numpy as np

import tdmp

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 1.0, 200)
TRAIN_QUERIES = np.array([0.3, 0.5, 0.7])[:, None]
TEST_QUERIES = np.array([0.2, 0.6, 0.8])[:, None]
ARM = tdmp.PlanarArm(link_lengths=(1.0, 1.0))
CENTER = np.array([1.1, 0.0])


def circle_start(q) -> np.ndarray:
    """Joint angles at the circle's rightmost point (start and goal of the movement)."""
    return ARM.inverse(CENTER + np.array([q[0], 0.0]), elbow="up")


def circle(q) -> np.ndarray:
    """The task-space circle of radius ``q[0]`` at the sample times (T, 2)."""
    return tdmp.circle_path(CENTER, q[0], TIMES)


task = tdmp.Task(
    start=circle_start,
    goal=circle_start,
    query_bounds=[(0.3, 0.7)],
    task_space=ARM,
    # The task-oriented cost: draw the queried circle, smoothly.
    cost=tdmp.TaskCost(acceleration=1.0, task_path=circle, task_path_weight=1e4),
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Full circles in task space, mapped to joint space."""
    queries = np.asarray(queries, dtype=float)
    joints = [np.unwrap(ARM.inverse(circle(q), elbow="up"), axis=0) for q in queries]
    return tdmp.Demonstrations(queries, np.stack(joints), TIMES)


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=25), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
