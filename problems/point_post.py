"""A point moving in 3-D past a slanted post and a turned box (3-D point task).

A movement of the hand in space, without an arm: from the origin to goals (q0, 8, q1) beyond
a post (a capsule from below to above every movement, leaning a little, so that no movement
can pass over it) and a box turned about two axes standing further on, right of the post. The
straight lines to the goals nearest the post cut into it; every demonstration passes right of
the post and left of the box, so one smooth model exists.

Numbers chosen here: start (0, 0, 0); goals (q0, 8, q1), q0 in [0.4, 3.0], q1 (the goal's
height) in [-1, 1]; a capsule of radius 0.7 from (-0.3, 3.8, -3) to (0.3, 4.2, 3); a box of
half-extents (0.5, 0.4, 0.8) at (3.6, 5.5, 0) turned by the quaternion (w, x, y, z)
(0.95, 0.1, 0.0, 0.296) (normalised); clearance 0.1; 16 training queries on a 4 x 4 grid;
1 s at 150 points. Run ``python point_post.py`` to regenerate ``point_post.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 1.0, 150)
TRAIN_QUERIES = np.array([(a, b) for a in np.linspace(0.4, 3.0, 4)
                          for b in np.linspace(-1.0, 1.0, 4)])
TEST_QUERIES = np.array([(0.5, 0.0), (1.1, -0.6), (1.7, 0.7), (2.3, -0.2), (2.9, 0.9)])
ROTATION = np.array([0.95, 0.1, 0.0, 0.296]) / np.linalg.norm([0.95, 0.1, 0.0, 0.296])

task = tdmp.Task(
    start=np.zeros(3),
    goal=tdmp.AffineMap([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]], [0.0, 8.0, 0.0]),  # (q0, 8, q1)
    obstacles=[tdmp.Capsule(start=(-0.3, 3.8, -3.0), end=(0.3, 4.2, 3.0), radius=0.7),
               tdmp.Box(center=(3.6, 5.5, 0.0), half_extents=(0.5, 0.4, 0.8),
                        rotation=ROTATION)],
    query_bounds=[(0.4, 3.0), (-1.0, 1.0)],
    clearance=0.1,
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Plan demonstrations right of the post, at the height of their straight line."""
    return tdmp.plan_demonstrations(
        task, queries, TIMES, margin=0.03,
        waypoints=lambda q: [(1.4, 4.0, 0.5 * q[1])])


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=20), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
