"""A point moving in 3-D past a pillar too tall to pass over: a singular query in space.

The 3-D counterpart of ``singular_obstacle.py``: from the origin to goals (q, 6, 0.4) on a
line across a vertical pillar (a capsule from far below to far above every movement) that
stands on the straight line to the goal q = 0. Demonstrations for goals left of the pillar
pass it on its left, those right of it on its right; near q = 0 no single continuous model
exists (a movement would have to jump from one side to the other), so model switching is
needed, and the side a movement takes is not a sign in the plane: the passing test of
:mod:`tdmp.problem.passing` tells the sides apart in space.

Numbers chosen here: start (0, 0, 0); goals (q, 6, 0.4), q in [-2.5, 2.5]; a pillar of
radius 0.6 from (0, 3, -4) to (0, 3, 4), leaning by nothing; clearance 0.1; 12 training
queries, six on each side, none closer than 0.3 to the singular query; 1 s at 150 samples;
demonstrations planned through a waypoint 1.5 beside the pillar on the goal's side. Run
``python pillar_3d.py`` to regenerate ``pillar_3d.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 1.0, 150)
TRAIN_QUERIES = np.array([-2.5, -2.0, -1.5, -1.0, -0.6, -0.3, 0.3, 0.6, 1.0, 1.5, 2.0,
                          2.5])[:, None]
TEST_QUERIES = np.array([-2.2, -1.2, -0.4, -0.05, 0.05, 0.4, 1.2, 2.2])[:, None]

task = tdmp.Task(
    start=np.zeros(3),
    goal=lambda q: np.array([q[0], 6.0, 0.4]),
    obstacles=[tdmp.Capsule(start=(0.0, 3.0, -4.0), end=(0.0, 3.0, 4.0), radius=0.6)],
    query_bounds=[(-2.5, 2.5)],
    clearance=0.1,
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Plan each demonstration round the pillar on its goal's side."""
    return tdmp.plan_demonstrations(
        task, queries, TIMES, margin=0.03,
        waypoints=lambda q: [(1.5 * np.sign(q[0]), 3.0, 0.2)])


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=20), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
