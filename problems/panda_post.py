"""The Franka Panda reaching to targets behind a post, passing it left or right (needs
``tdmp[robots]``).

A round post (a vertical tdmp.Capsule) stands between the arm in its home pose and a row of
targets behind it, higher than the Panda reaches (1.19 m), so that the arm cannot go over
it. The query is the target's lateral position y; the hand's tool point must end at
(0.68, y, 0.35). A tall post in front of a base-mounted arm splits the ways to a target
behind it in two: the whole arm, not only the hand, passes it on the left (y > 0) or on the
right, and the arm's final configuration wraps round it on that side. The demonstrations for
targets on the left pass the post on its left, those on the right on its right; at y = 0,
the singular query, both sides reach the target, and a blend of the two movements (or of
their end configurations) drives the arm into the post: no single continuous model serves
both sides.

The goal is regressed (``goal=None``, the target the cost's ``task_goal``): the end
configuration is not a function of the target alone, it depends on the side. The
demonstrations are planned by :func:`tdmp.plan_demonstrations` through three waypoints of
the tip on the target's side (in front of the post, beside it, then behind it), which choose
the side.

Numbers chosen here: post radius 6 cm, its axis at (0.5, 0), from z = -0.1 to z = 1.5;
targets at x = 0.68, z = 0.35, y in [-0.25, 0.25]; clearance 2 cm; 10 training targets
evenly spaced over y (5 per side, the nearest 2.8 cm from the singular query); waypoints at
(0.33, +-0.15, 0.5), (0.5, +-0.23, 0.48) and (0.64, +-max(0.17, |y|), 0.43); 2 s at 100
samples; demonstrations planned with 1 cm more than the clearance; the task cost's
``task_goal_weight`` 1000. The home pose is 6.2 cm
from the post (the sphere model).
Run ``python panda_post.py`` to regenerate ``panda_post.npz``.
"""

from pathlib import Path

import numpy as np

import tdmp
from tdmp.robots.panda import panda

DEMOS = Path(__file__).with_suffix(".npz")
TIMES = np.linspace(0.0, 2.0, 100)
ARM = panda()
POST_X, POST_RADIUS = 0.5, 0.06
POST = tdmp.Capsule(start=(POST_X, 0.0, -0.1), end=(POST_X, 0.0, 1.5), radius=POST_RADIUS)
TARGET_X, TARGET_Z = 0.68, 0.35
BOUNDS = [(-0.25, 0.25)]
TRAIN_QUERIES = np.linspace(*BOUNDS[0], 10)[:, None]
TEST_QUERIES = np.array([[-0.2], [-0.06], [-0.01], [0.01], [0.06], [0.2]])
#: The tip's waypoints on the left (y > 0); the right's are their mirror images.
WAYPOINTS = ((0.33, 0.15, 0.5), (POST_X, 0.23, 0.48), (0.64, 0.17, 0.43))


def task_goal(q) -> np.ndarray:
    """The hand's target for query ``q``: behind the post at lateral position y = q[0]."""
    return np.array([TARGET_X, q[0], TARGET_Z])


def side(q) -> float:
    """The side on which the demonstration for query ``q`` passes the post: +1 left (y > 0),
    -1 right."""
    return 1.0 if q[0] > 0 else -1.0


def waypoints(q) -> list:
    """The tip's waypoints on the side of the target: in front of the post, beside it, then
    behind it, the last no nearer the middle than the target itself."""
    points = [(x, side(q) * y, z) for x, y, z in WAYPOINTS]
    x, y, z = points[-1]
    points[-1] = (x, side(q) * max(abs(y), abs(q[0])), z)
    return points


task = tdmp.Task(
    start=ARM.home,
    # Regressed: the end configuration wraps round the post on the target's side.
    goal=None,
    obstacles=[POST],
    query_bounds=BOUNDS,
    clearance=0.02,
    task_space=ARM,
    # The tip's miss at the end weighs 1000 per m^2: with 1, the acceleration term wins and
    # the regressed goals miss the targets by 1-3 cm; with 1000, by under a millimetre.
    cost=tdmp.TaskCost(acceleration=1.0, task_goal=task_goal, task_goal_weight=1000.0),
)


def make_demonstrations(queries=TRAIN_QUERIES) -> tdmp.Demonstrations:
    """Joint-space movements planned past the post on the side of their target."""
    return tdmp.plan_demonstrations(task, queries, TIMES, waypoints=waypoints, margin=0.01,
                                    progress=True)


if __name__ == "__main__":
    make_demonstrations().save(DEMOS)
    print(f"wrote {DEMOS}")
else:
    problem = tdmp.Problem(dmp=tdmp.DMP(n_basis=15), task=task,
                           demos=tdmp.Demonstrations.load(DEMOS))
