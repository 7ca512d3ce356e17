"""Singular obstacle (paper Figs. 1 and 6).

A circular obstacle sits on the straight line from the start to the goals; the query is the
goal's x coordinate. Demonstrations with goals left of the obstacle pass left of it, those
right of it pass right, so the query-to-movement map jumps at the singular query q = 0.

Numbers chosen here (the paper gives none): start (0, 0), goals (q, 10), a circle of radius
1.5 at (0, 5), clearance 0.1, queries in [-5, 5], 12 training queries (none at 0), 1 s
sampled at 200 points. Demonstrations keep 0.3 more than the clearance.
Run ``python singular_obstacle.py`` to regenerate ``singular_obstacle.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 1.0, 200)
TRAIN_QUERIES = np.array([-5, -4, -3, -2, -1, -0.5, 0.5, 1, 2, 3, 4, 5], dtype=float)[:, None]
TEST_QUERIES = np.array([-4.5, -2.5, -1.5, -0.25, -0.02, 0.02, 0.25, 1.5, 2.5, 4.5])[:, None]

task = tdmp.Task(
    start=np.zeros(2),
    goal=tdmp.AffineMap([[1.0], [0.0]], [0.0, 10.0]),   # (q0, 10), declared affine
    obstacles=[tdmp.Circle(center=(0.0, 5.0), radius=1.5)],
    query_bounds=[(-5.0, 5.0)],
    clearance=0.1,
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Plan demonstrations that pass the obstacle on the side of their goal."""
    side = lambda q: [(2.5 if q[0] >= 0 else -2.5, 5.0)]  # noqa: E731
    return tdmp.plan_demonstrations(task, queries, TIMES, waypoints=side, margin=0.3)


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=20), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
