"""A cup carried over a bar and tipped to pour into a glass (Cartesian pose task).

The movement is the cup's pose: its position (a 3-D point, no arm) and its orientation, a
unit quaternion (w, x, y, z). It starts upright at (0, 0, 0.3), above a table, passes over a
bar lying across the table (too long to go round, too near the table to pass under) and
ends at a glass at (0.8, q0, 0.3), tipped towards the glass by the angle q1: the goal
orientation turns by q1 about the horizontal axis across the direction to the glass, so it
depends on both query dimensions. The demonstrations' orientations are recorded-looking, not
planned: the tipping lags behind the position (a person tips once the cup is on its way) and
the cup sways about the vertical on the way (a swing that vanishes at both ends).

Numbers chosen here: start (0, 0, 0.3), upright (1, 0, 0, 0); goals (0.8, q0, 0.3) with
q0 in [-0.3, 0.3]; tipping angle q1 in [0.6, 1.4] rad; the table top at z = 0.2 (a box of
half-extents (0.7, 0.9, 0.1) centred at (0.4, 0, 0.1)); the bar a capsule of radius 0.05
from (0.4, -0.8, 0.28) to (0.4, 0.8, 0.28); clearance 0.03; 16 training queries on a 4 x 4
grid; 1 s at 120 points. Run
``python pose_pour.py`` to regenerate ``pose_pour.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp
from tdmp.pose import from_rotation_vector, quaternion_product, rotation_vector

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 1.0, 120)
START = np.array([0.0, 0.0, 0.3])
UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])
TRAIN_QUERIES = np.array([(a, b) for a in np.linspace(-0.3, 0.3, 4)
                          for b in np.linspace(0.6, 1.4, 4)])
TEST_QUERIES = np.array([(-0.25, 0.7), (-0.1, 1.3), (0.05, 0.9), (0.2, 1.1), (0.28, 0.65)])


def goal(q) -> np.ndarray:
    return np.array([0.8, q[0], 0.3])


def goal_orientation(q) -> np.ndarray:
    """Tipped by q1 towards the glass: about the horizontal axis across the direction to it."""
    direction = goal(q) - START
    direction /= np.linalg.norm(direction)
    axis = np.array([-direction[1], direction[0], 0.0])
    # turning about `axis` by -q1 tips the cup's top (its z axis) towards `direction`
    return from_rotation_vector(-q[1] * axis)


task = tdmp.Task(
    start=START,
    goal=goal,
    start_orientation=UPRIGHT,
    goal_orientation=goal_orientation,
    obstacles=[tdmp.Box(center=(0.4, 0.0, 0.1), half_extents=(0.7, 0.9, 0.1)),
               tdmp.Capsule(start=(0.4, -0.8, 0.28), end=(0.4, 0.8, 0.28), radius=0.05)],
    query_bounds=[(-0.3, 0.3), (0.6, 1.4)],
    clearance=0.03,
)


def recorded_orientations(q, times=TIMES) -> np.ndarray:
    """The demonstrator's orientations (T, 4): the tipping lags the position's minimum-jerk
    timing, and a sway about the vertical (0.15 rad at most) comes and goes on the way."""
    u = (times - times[0]) / (times[-1] - times[0])
    lagged = u ** 1.6
    s = lagged**3 * (10.0 - 15.0 * lagged + 6.0 * lagged**2)
    turn = rotation_vector(goal_orientation(q))
    sway = 0.15 * np.sin(np.pi * u) ** 2 * np.sin(2.0 * np.pi * u + q[0])
    steps = from_rotation_vector(np.outer(s, turn))
    return quaternion_product(from_rotation_vector(np.outer(sway, [0.0, 0.0, 1.0])), steps)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Positions planned over the bar; the recorded-looking orientations beside them."""
    planned = tdmp.plan_demonstrations(task, queries, TIMES, margin=0.02,
                                       waypoints=lambda q: [(0.4, 0.5 * q[0], 0.42)])
    poses = planned.trajectories.copy()
    poses[..., 3:] = np.stack([recorded_orientations(q) for q in planned.queries])
    return tdmp.Demonstrations(planned.queries, poses, planned.times)


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=20), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
