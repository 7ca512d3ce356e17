"""A wall seen from the side: a turned rectangle on the way (planar, tdmp.Box in the plane).

Walls, tables and shelves seen from the side are rectangles, whose corners an ellipse would
round off. The movement goes from the origin to goals (q, 9) past a wall (a rectangle turned
by 0.3 rad) whose right end the straight lines to the nearest goals cut through; every
demonstration passes round that end, so one smooth model exists.

Numbers chosen here: start (0, 0); goals (q, 9), q in [0.5, 5]; a rectangle of half-extents
(1.6, 0.35) at (-0.4, 4.5) turned by 0.3 rad; a circle of radius 0.6 at (4.2, 6.8);
clearance 0.1; 10 training queries evenly spaced; 1 s at 200 points.
Run ``python rectangle_wall.py`` to regenerate ``rectangle_wall.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 1.0, 200)
TRAIN_QUERIES = np.linspace(0.5, 5.0, 10)[:, None]
TEST_QUERIES = np.array([0.7, 1.6, 2.4, 3.3, 4.1, 4.9])[:, None]

task = tdmp.Task(
    start=np.zeros(2),
    goal=tdmp.AffineMap([[1.0], [0.0]], [0.0, 9.0]),    # (q0, 9), declared affine
    obstacles=[tdmp.Box(center=(-0.4, 4.5), half_extents=(1.6, 0.35), angle=0.3),
               tdmp.Circle(center=(4.2, 6.8), radius=0.6)],
    query_bounds=[(0.5, 5.0)],
    clearance=0.1,
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Plan demonstrations round the wall's right end, left of the circle."""
    return tdmp.plan_demonstrations(task, queries, TIMES, margin=0.03,
                                    waypoints=lambda q: [(1.8, 5.1), (3.0, 6.8)])


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=20), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
