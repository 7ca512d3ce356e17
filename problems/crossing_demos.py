"""Demonstrations that cut through the obstacle (refinement, Algorithm 1 step 1).

Hand-recorded demonstrations are often drawn without regard to an obstacle that the task adds
later. Here every demonstration is the straight minimum-jerk line from the start to its goal,
and the circle sits on or near most of these lines: seven of the ten demonstrations collide
(one passes almost through the center). No regression of them can be collision-free; the
refinement step (``tdmp refine``) has to repair them first.

Numbers chosen here: start (0, 0), goals (q, 10) for q in [-4, 4], a circle of radius 1.5 at
(0.5, 5), clearance 0.1, 10 training queries, 1 s sampled at 200 points, 20 basis functions.
The demonstrations are computed, not stored (no npz).
"""

import numpy as np

import tdmp

TIMES = np.linspace(0.0, 1.0, 200)
TRAIN_QUERIES = np.linspace(-4.0, 4.0, 10)[:, None]
TEST_QUERIES = np.array([-3.5, -1.0, 0.3, 0.6, 2.2, 3.8])[:, None]

task = tdmp.Task(
    start=np.zeros(2),
    goal=lambda q: np.array([q[0], 10.0]),
    obstacles=[tdmp.Circle(center=(0.5, 5.0), radius=1.5)],
    query_bounds=[(-4.0, 4.0)],
    clearance=0.1,
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Straight lines from the start to each goal, ignoring the obstacle."""
    paths = np.stack([tdmp.line_path(task.start_for(q), task.goal_for(q), TIMES)
                      for q in np.atleast_2d(queries)])
    return tdmp.Demonstrations(np.atleast_2d(queries), paths, TIMES)


# The demonstrations cut through the obstacle on purpose (what refinement repairs): no
# DemonstrationWarning about them on every load.
problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=20), task=task, demos=make_demonstrations(),
                       warn=False)
