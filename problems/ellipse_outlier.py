"""2-D query with an ellipse whose half-width is part of the query, and one outlier (Figs. 4, 5).

The query is (goal x, ellipse half-width). The movements start below the ellipse's center and
go round its right end to goals above it. One demonstration, chosen at random in the paper and
fixed here, was altered to cut through the ellipse: an outlier for the regression to survive.

Numbers chosen here: start (0, 0), goals (q0, 40), ellipse at (0, 20) with half-axes (q1, 2.5);
goal x in {12, 14, 16, 18, 20} times half-width in {7, 8, 9, 10, 11} (25 demonstrations, the
paper's half-widths); clearance 0.2; the outlier is the demonstration at query (16, 9): a
minimum-jerk line to its goal bent 6 units to the left at mid-height, so that it crosses the
ellipse deep inside. 1 s at 200 points. Run ``python ellipse_outlier.py`` to regenerate.
"""

from pathlib import Path

import numpy as np

import tdmp

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 1.0, 200)
GOAL_X = np.array([12.0, 14.0, 16.0, 18.0, 20.0])
HALF_WIDTH = np.array([7.0, 8.0, 9.0, 10.0, 11.0])
TRAIN_QUERIES = np.array([(x, w) for x in GOAL_X for w in HALF_WIDTH])
OUTLIER_QUERY = np.array([16.0, 9.0])
TEST_QUERIES = np.array([(x, w) for x in (13.0, 17.0, 19.0) for w in (7.5, 9.5, 10.5)])

task = tdmp.Task(
    start=np.zeros(2),
    goal=tdmp.AffineMap([[1.0, 0.0], [0.0, 0.0]], [0.0, 40.0]),   # (q0, 40), declared affine
    # the half-width is q1: the boundary (so every signed distance) moves by at most |dq1|
    obstacles=tdmp.Lipschitz(lambda q: [tdmp.Ellipse(center=(0.0, 20.0), radii=(q[1], 2.5))],
                             1.0),
    query_bounds=[(12.0, 20.0), (7.0, 11.0)],
    clearance=0.2,
)


def make_demonstrations(queries=TRAIN_QUERIES, outlier: bool = True) -> tdmp.Demonstrations:
    """Plan demonstrations round the ellipse's right end; the outlier's cuts through it."""
    demos = tdmp.plan_demonstrations(task, queries, TIMES,
                                     waypoints=lambda q: [(q[1] + 3.0, 20.0)], margin=0.5)
    if outlier:
        bend = np.sin(np.pi * tdmp.min_jerk_profile(TIMES)) ** 2
        for i, q in enumerate(demos.queries):
            if np.allclose(q, OUTLIER_QUERY):
                line = tdmp.line_path(task.start_for(q), task.goal_for(q), TIMES)
                demos.trajectories[i] = line - 6.0 * bend[:, None] * np.array([1.0, 0.0])
    return demos


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    # The outlier demonstration runs through the ellipse on purpose (the scenario is about
    # fitting past it): no DemonstrationWarning about it on every load.
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=20), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS), warn=False)
