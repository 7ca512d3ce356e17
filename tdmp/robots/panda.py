"""Robots with their URDFs from ``example-robot-data`` (the ``tdmp[robots]`` extra).

``example-robot-data`` ships data only (URDFs and meshes under the environment's
``cmeel.prefix/share/example-robot-data``), no Python module; :func:`robot_data_dir` finds it.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np

from ..util.validation import TdmpError
from .serial_arm import SerialArm

__all__ = ["PANDA_HOME", "panda", "panda_urdf", "robot_data_dir"]

#: The Panda's "ready" pose (Franka's own default): elbow up, hand pointing down.
PANDA_HOME = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
#: Spheres per link: 2 give radii of 5-11 cm on links 0-7 and the hand (3 give 5-10 cm at
#: 1.5x the spheres to check); each finger gets one (3.1 cm, against 1.5-2.2 cm for two:
#: the whole-arm check is 10 % faster with 20 spheres than with 22).
PANDA_SPHERES_PER_LINK = 2
_PANDA_URDF = "robots/panda_description/urdf/panda.urdf"


def robot_data_dir() -> Path:
    """The ``share`` folder that holds ``example-robot-data`` (for ``package://`` names)."""
    for entry in [*sys.path, sys.prefix]:
        for share in (Path(entry) / "cmeel.prefix" / "share",
                      Path(entry) / "share"):
            if (share / "example-robot-data" / _PANDA_URDF).is_file():
                return share
    raise TdmpError("example-robot-data is not installed: pip install \"tdmp[robots]\"")


def panda_urdf() -> Path:
    """Path of the Panda's URDF in example-robot-data."""
    return robot_data_dir() / "example-robot-data" / _PANDA_URDF


@functools.lru_cache(maxsize=1)
def _panda() -> SerialArm:
    return SerialArm.from_urdf(panda_urdf(), "panda_link0", "panda_hand_tcp",
                               package_dirs=[robot_data_dir()],
                               frozen={"panda_finger_joint1": 0.0,
                                       "panda_finger_joint2": 0.0},
                               home=PANDA_HOME, max_spheres=PANDA_SPHERES_PER_LINK,
                               spheres_per_link={"panda_leftfinger": 1,
                                                 "panda_rightfinger": 1})


def panda() -> SerialArm:
    """The Franka Emika Panda: 7 joints (panda_joint1..7), base ``panda_link0``, tip
    ``panda_hand_tcp`` (between the fingertips), fingers fixed closed (0 m).

    Collision model: spheres fitted to the URDF's collision geometry of every link (the 10
    STL meshes of links 0-7 and the hand, the 8 boxes of the fingers, which join the hand's
    model), by :func:`tdmp.robots.spheres.fit_link_spheres`: every triangle lies inside one
    sphere, so sphere clearance implies mesh clearance. 20 spheres: two per link and the
    hand, one per finger (:data:`PANDA_SPHERES_PER_LINK`). ``home`` is :data:`PANDA_HOME`.
    """
    return _panda()
