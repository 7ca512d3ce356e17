"""The Franka Panda reaching into a shelf of boxes (needs ``tdmp[robots]``).

The shelf stands in front of the robot: a solid lower part (its top at z = 0.25), an upper
board (its underside at z = 0.75), a back wall and two side walls, all tdmp.Box. The query is
the target's (x, y) inside the compartment; the hand's tool point must end at z = 0.35, the
joint-space goal being the inverse kinematics of the target from the home pose. The arm
starts in the home pose, in front of the shelf: straight joint-space movements to the targets
would sweep the forearm into the upper board (by 1.2 cm at worst), while every target pose is
at least 5 cm clear.

Numbers chosen here: compartment x in [0.45, 0.85], y in [-0.45, 0.45], walls 4 cm thick;
targets x in [0.5, 0.65], y in [-0.2, 0.2]; clearance 2 cm; a 3 x 3 grid of training
targets; 2 s at 100 samples; demonstrations planned by :func:`tdmp.plan_demonstrations` with
1 cm more than the clearance. Run ``python panda_shelf.py`` to regenerate ``panda_shelf.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp
from tdmp.robots.panda import panda

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 2.0, 100)
ARM = panda()
FRONT, BACK, HALF_Y, WALL = 0.45, 0.85, 0.45, 0.02
LOWER_TOP, UPPER_BOTTOM = 0.25, 0.75
DEPTH, MIDDLE, HEIGHT = (BACK - FRONT) / 2, (FRONT + BACK) / 2, (UPPER_BOTTOM - LOWER_TOP) / 2
SHELF = [
    tdmp.Box(center=(MIDDLE, 0.0, LOWER_TOP / 2), half_extents=(DEPTH, HALF_Y, LOWER_TOP / 2)),
    tdmp.Box(center=(MIDDLE, 0.0, UPPER_BOTTOM + WALL), half_extents=(DEPTH, HALF_Y, WALL)),
    tdmp.Box(center=(BACK + WALL, 0.0, LOWER_TOP + HEIGHT),
             half_extents=(WALL, HALF_Y, HEIGHT + 2 * WALL)),
    tdmp.Box(center=(MIDDLE, HALF_Y + WALL, LOWER_TOP + HEIGHT),
             half_extents=(DEPTH, WALL, HEIGHT + 2 * WALL)),
    tdmp.Box(center=(MIDDLE, -HALF_Y - WALL, LOWER_TOP + HEIGHT),
             half_extents=(DEPTH, WALL, HEIGHT + 2 * WALL)),
]
TARGET_Z = 0.35
BOUNDS = [(0.5, 0.65), (-0.2, 0.2)]
TRAIN_QUERIES = np.array([[x, y] for x in np.linspace(*BOUNDS[0], 3)
                          for y in np.linspace(*BOUNDS[1], 3)])
TEST_QUERIES = np.array([[0.52, -0.15], [0.58, 0.05], [0.63, -0.02], [0.6, 0.18]])


def task_goal(q) -> np.ndarray:
    """The hand's target for query ``q``: inside the compartment at (x, y)."""
    return np.array([q[0], q[1], TARGET_Z])


task = tdmp.Task(
    start=ARM.home,
    # The joint-space goal: inverse kinematics of the target from the home pose.
    goal=tdmp.InverseKinematicsGoal(ARM, task_goal),
    obstacles=SHELF,
    query_bounds=BOUNDS,
    clearance=0.02,
    task_space=ARM,
    cost=tdmp.TaskCost(acceleration=1.0),
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Joint-space movements planned into the compartment, clear of every board."""
    return tdmp.plan_demonstrations(task, queries, TIMES, margin=0.01, progress=True)


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=15), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
