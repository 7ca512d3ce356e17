"""The Franka Panda reaching targets on a table past a sphere (needs ``tdmp[robots]``).

The DMP runs in the Panda's 7-D joint space (panda_joint1..7); obstacles are measured
against the whole arm's collision spheres (:func:`tdmp.robots.panda`). The query is the
target's (x, y) on the table; the hand's tool point must end 12 cm above it, straight from
the inverse kinematics of the target (started from the Panda's home pose), so that the goal
in joint space is a function of the query.

Numbers chosen here: the table is a box 0.5 x 0.8 x 0.2 m, its top at z = 0.2, its near
edge 0.3 m in front of the base; the arm starts in the home pose turned a quarter to the
right (joint 1 at -pi/2); a sphere of radius 8 cm stands at (0.3, -0.4, 0.6), where the
straight joint-space movement to every target would sweep the arm through it (by 12 cm at
worst), while it is 5.7 cm from the arm at every target; targets x in [0.45, 0.7], y in
[-0.25, 0.25]; clearance 2 cm; a 3 x 3 grid of training targets; 2 s at 100 samples.
Demonstrations are planned by :func:`tdmp.plan_demonstrations` with 1 cm more than the
clearance. Run ``python panda_table.py`` to regenerate ``panda_table.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp
from tdmp.robots.panda import panda

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 2.0, 100)
ARM = panda()
TABLE_TOP = 0.2
TABLE = tdmp.Box(center=(0.55, 0.0, TABLE_TOP / 2), half_extents=(0.25, 0.4, TABLE_TOP / 2))
BALL = tdmp.Sphere(center=(0.3, -0.4, 0.6), radius=0.08)
#: The home pose turned a quarter to the right: the hand starts at (0, -0.31, 0.49).
START = ARM.home + np.array([-np.pi / 2, 0, 0, 0, 0, 0, 0])
HEIGHT = 0.12
BOUNDS = [(0.45, 0.7), (-0.25, 0.25)]
TRAIN_QUERIES = np.array([[x, y] for x in np.linspace(*BOUNDS[0], 3)
                          for y in np.linspace(*BOUNDS[1], 3)])
TEST_QUERIES = np.array([[0.5, -0.2], [0.55, 0.1], [0.65, -0.05], [0.68, 0.22]])


def task_goal(q) -> np.ndarray:
    """The hand's target for query ``q``: above the table at (x, y)."""
    return np.array([q[0], q[1], TABLE_TOP + HEIGHT])


task = tdmp.Task(
    start=START,
    # The joint-space goal: inverse kinematics of the target from the home pose.
    goal=tdmp.InverseKinematicsGoal(ARM, task_goal),
    obstacles=[TABLE, BALL],
    query_bounds=BOUNDS,
    clearance=0.02,
    task_space=ARM,
    cost=tdmp.TaskCost(acceleration=1.0),
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Joint-space movements planned around the sphere and clear of the table."""
    return tdmp.plan_demonstrations(task, queries, TIMES, margin=0.01, progress=True)


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=15), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
