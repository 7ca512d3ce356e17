"""Boundary of the training queries (paper Fig. 2).

Kernel regression averages only the samples on one side of a query near the boundary of the
training set and is biased there; LWR is not. The goals (q, 8) lie left of a circle at (4, 4),
so every demonstration bends left around it, more for larger q: a smooth, non-linear map.

Numbers chosen here: start (0, 0), circle of radius 1.2 at (4, 4), clearance 0.1, 8 regularly
spaced training queries 0, 0.75, ..., 5.25; the paper's test queries {0.4, 1.2, 2.5, 3.7, 5.0};
1 s sampled at 200 points. Run ``python boundary.py`` to regenerate ``boundary.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 1.0, 200)
TRAIN_QUERIES = np.arange(8)[:, None] * 0.75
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
