"""Cartesian poses: position plus unit quaternion, and the pose DMP of Ude et al. (2014).

Quaternions are (w, x, y, z), scalar first, everywhere in this room. The vectorised
quaternion algebra (product, conjugate, log and exp maps, rotation matrices, angles, sign
continuity) is :mod:`tdmp.geometry.quaternion`, whose public functions this room re-exports;
``quaternion_dmp`` holds :class:`QuaternionDMP` (orientation), ``cartesian_dmp``
:class:`CartesianDMP` (position through :class:`tdmp.DMP` plus orientation, on one phase).
"""

from ..geometry import quaternion as _algebra
from ..geometry.quaternion import *  # noqa: F403 (the algebra, by its own __all__)
from .cartesian_dmp import CartesianDMP
from .quaternion_dmp import QuaternionDMP

__all__ = ["CartesianDMP", "QuaternionDMP", *_algebra.__all__]
