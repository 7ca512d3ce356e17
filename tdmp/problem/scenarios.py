"""Where the paper's scenarios (the problem files in the repository's ``problems/``) live.

A plain install ships them as ``tdmp/problems/``; in a source checkout they are the
``problems/`` folder beside ``tdmp/``.
"""

from __future__ import annotations

from pathlib import Path

from ..util.validation import TdmpError

__all__ = ["SCENARIOS", "load_scenario", "scenario_path"]

#: Scenario name -> the paper's figures it reproduces.
SCENARIOS = {
    "singular_obstacle": "Figs. 1, 6: obstacle on the line to the goals, singular query 0",
    "boundary": "Fig. 2: regular training queries, tests near the boundary",
    "irregular": "Fig. 3: irregularly spaced training queries",
    "ellipse_outlier": "Figs. 4, 5: 2-D query (goal x, ellipse half-width), one outlier demo",
    "arm_approach": "Figs. 7, 8: two-link arm, joint-space DMP, task-space goal query",
    "arm_circles": "Figs. 9, 10: two-link arm drawing circles, radius query",
    "several_obstacles": "Fig. 11: 1-D goal query, several obstacles",
    "crossing_demos": "refinement: straight-line demonstrations that cut through the obstacle",
    "rectangle_wall": "planar rectangle (tdmp.Box in the plane): a turned wall on the way",
    "point_post": "3-D point task: past a slanted post (capsule) and a turned box, 2-D query",
    "pillar_3d": "3-D point task past a pillar too tall to pass over: a singular query in space",
    "pose_pour": "Cartesian pose task: a cup carried over a sphere and tipped to pour; the "
                 "goal orientation depends on the 2-D query",
    "panda_table": "Franka Panda (tdmp[robots]): targets on a table past a sphere, whole arm",
    "panda_shelf": "Franka Panda (tdmp[robots]): reaching into a shelf of boxes, whole arm",
    "panda_post": "Franka Panda (tdmp[robots]): targets behind a post, passed left or right "
                  "(singular query 0), whole arm",
    "panda_grasp": "Franka Panda (tdmp[robots]): a pose goal, the hand turned by the query "
                   "about the vertical (inverse kinematics of position and orientation)",
}

#: The folder of the tdmp package (this module is in its problem/ subpackage).
_PACKAGE = Path(__file__).resolve().parent.parent


def scenario_path(name: str) -> Path:
    """Path of scenario ``name``'s problem file."""
    if not isinstance(name, str) or name not in SCENARIOS:
        raise TdmpError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    for folder in (_PACKAGE / "problems", _PACKAGE.parent / "problems"):
        candidate = folder / f"{name}.py"
        if candidate.is_file():
            return candidate
    raise TdmpError(f"scenario {name!r}: problem file not found in the installation; "
                    f"reinstall tdmp")


def load_scenario(name: str) -> dict:
    """Scenario ``name``'s problem file, executed once: its namespace, with ``problem``,
    ``TEST_QUERIES`` and ``make_demonstrations`` (see ``docs/contract.md``)."""
    from .definition import load_problem_file

    return load_problem_file(scenario_path(name))
