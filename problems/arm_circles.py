"""Two-joint planar arm drawing circles of a queried radius (paper Figs. 9, 10).

The DMP runs in joint space; the query is the circle's radius. Each demonstration draws one
full counter-clockwise circle, starting and ending at its rightmost point, timed by a
minimum-jerk profile of the angle and mapped to joint angles by inverse kinematics.

Numbers chosen here: links (1, 1); circle center (1.1, 0.0); the paper's training radii
{0.3, 0.5, 0.7} and test radii {0.2, 0.6, 0.8} (0.2 and 0.8 outside ``query_bounds``).
No obstacles. 1 s at 200 points. Run ``python arm_circles.py`` to regenerate.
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


task = tdmp.Task(
    start=circle_start,
    goal=circle_start,
    query_bounds=[(0.3, 0.7)],
    task_space=ARM,
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Full circles in task space, mapped to joint space."""
    queries = np.asarray(queries, dtype=float)
    joints = [np.unwrap(ARM.inverse(tdmp.circle_path(CENTER, q[0], TIMES), elbow="up"), axis=0)
              for q in queries]
    return tdmp.Demonstrations(queries, np.stack(joints), TIMES)


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=25), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
