"""Several obstacles, 1-D goal query (paper Fig. 11).

Two circles leave a gap that every movement must pass through, whatever its goal, and a third
sits off to the side of the upper half: the demonstrations show via-point-like behaviour that a
plain average of weights does not keep.

Numbers chosen here: start (0, 0), goals (q, 10), q in [-4, 4]; circles of radius 1.3 at
(-2.2, 4) and (2.2, 4) (a gap of width 1.8 around x = 0) and of radius 1.0 at (3.2, 7.5);
clearance 0.1; 9 training queries -4, -3, ..., 4; 1 s at 200 points.
Run ``python several_obstacles.py`` to regenerate ``several_obstacles.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 1.0, 200)
TRAIN_QUERIES = np.arange(-4.0, 4.5, 1.0)[:, None]
TEST_QUERIES = np.array([-3.5, -2.5, -1.5, -0.5, 0.5, 1.5, 2.5, 3.5])[:, None]

task = tdmp.Task(
    start=np.zeros(2),
    goal=tdmp.AffineMap([[1.0], [0.0]], [0.0, 10.0]),   # (q0, 10), declared affine
    obstacles=[tdmp.Circle(center=(-2.2, 4.0), radius=1.3),
               tdmp.Circle(center=(2.2, 4.0), radius=1.3),
               tdmp.Circle(center=(3.2, 7.5), radius=1.0)],
    query_bounds=[(-4.0, 4.0)],
    clearance=0.1,
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Plan demonstrations through the gap, left of the third circle."""
    return tdmp.plan_demonstrations(task, queries, TIMES,
                                    waypoints=lambda q: [(0.0, 4.0), (1.5, 7.5)], margin=0.2)


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=20), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
