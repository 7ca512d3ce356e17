"""Irregularly spaced training queries (paper Fig. 3).

The task of ``boundary.py`` with training queries crowded at the low end: kernel regression is
pulled towards the dense region, LWR much less.

Numbers chosen here: 8 training queries {0, 0.3, 0.6, 0.9, 1.2, 1.5, 3.5, 5.25} (six of them in
the first 30% of the domain); the paper's test queries; otherwise as in ``boundary.py``.
Run ``python irregular.py`` to regenerate ``irregular.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 1.0, 200)
TRAIN_QUERIES = np.array([0.0, 0.3, 0.6, 0.9, 1.2, 1.5, 3.5, 5.25])[:, None]
TEST_QUERIES = np.array([0.4, 1.2, 2.5, 3.7, 5.0])[:, None]

task = tdmp.Task(
    start=np.zeros(2),
    goal=lambda q: np.array([q[0], 8.0]),
    obstacles=[tdmp.Circle(center=(4.0, 4.0), radius=1.2)],
    query_bounds=[(0.0, 5.25)],
    clearance=0.1,
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Plan demonstrations that pass left of the circle."""
    return tdmp.plan_demonstrations(task, queries, TIMES, waypoints=lambda q: [(2.0, 4.0)],
                                    margin=0.3)


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=20), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
