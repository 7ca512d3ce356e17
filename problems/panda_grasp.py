"""The Franka Panda reaching to grasp with a queried turn of the hand (needs ``tdmp[robots]``).

A pose target for an arm: the hand must end 12 cm above a point on a table, pointing down,
turned about the vertical by the query's angle (a grasp whose approach depends on the
object's orientation). The DMP runs in the Panda's 7-D joint space; the goal configuration
is the inverse kinematics of the whole pose, position and orientation
(``tdmp.InverseKinematicsGoal(..., orientation=...)``, started from the Panda's home pose), so
every generated movement ends with the hand exactly at the queried pose (``DMP.arrive``).

Numbers chosen here: the table and sphere of ``panda_table.py`` (a 0.5 x 0.8 x 0.2 m table, its
top at z = 0.2; a sphere of radius 8 cm at (0.3, -0.4, 0.6)); the arm starts in the home pose
turned a quarter to the right; targets (q0, 0.05, 0.32) with q0 in [0.45, 0.7]; the hand's
turn q1 in [-0.8, 0.8] rad about the vertical from its home orientation (pointing down);
clearance 2 cm; a 3 x 3 grid of training queries; 2 s at 100 samples. Demonstrations are
planned by :func:`tdmp.plan_demonstrations` with 1 cm more than the clearance. Run
``python panda_grasp.py`` to regenerate ``panda_grasp.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp
from tdmp.pose import from_rotation_vector, quaternion_product
from tdmp.robots.panda import panda

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 2.0, 100)
ARM = panda()
TABLE_TOP = 0.2
TABLE = tdmp.Box(center=(0.55, 0.0, TABLE_TOP / 2), half_extents=(0.25, 0.4, TABLE_TOP / 2))
BALL = tdmp.Sphere(center=(0.3, -0.4, 0.6), radius=0.08)
START = ARM.home + np.array([-np.pi / 2, 0, 0, 0, 0, 0, 0])
#: The hand's orientation in the home pose: pointing straight down.
DOWN = ARM.tip_orientation(ARM.home)
BOUNDS = [(0.45, 0.7), (-0.8, 0.8)]
TRAIN_QUERIES = np.array([[x, a] for x in np.linspace(*BOUNDS[0], 3)
                          for a in np.linspace(*BOUNDS[1], 3)])
TEST_QUERIES = np.array([[0.5, -0.5], [0.55, 0.3], [0.65, -0.1], [0.68, 0.7]])


def task_goal(q) -> np.ndarray:
    """The hand's target position for query ``q``."""
    return np.array([q[0], 0.05, TABLE_TOP + 0.12])


def hand_orientation(q) -> np.ndarray:
    """The hand's orientation at the target: pointing down, turned by q1 about the vertical."""
    return quaternion_product(from_rotation_vector([0.0, 0.0, q[1]]), DOWN)


task = tdmp.Task(
    start=START,
    goal=tdmp.InverseKinematicsGoal(ARM, task_goal, orientation=hand_orientation),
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
