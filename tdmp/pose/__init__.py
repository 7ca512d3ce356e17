"""Cartesian poses: position plus unit quaternion, and the pose DMP of Ude et al. (2014).

Quaternions are (w, x, y, z), scalar first, everywhere in this room. ``quaternion`` holds the
vectorised quaternion algebra (product, conjugate, log and exp maps, rotation matrices,
angles, sign continuity); ``quaternion_dmp`` holds :class:`QuaternionDMP` (orientation),
``cartesian_dmp`` :class:`CartesianDMP` (position through :class:`tdmp.DMP` plus orientation,
on one phase).
"""

from ..geometry.quaternion import (
                         as_quaternions,
                         from_rotation_matrix,
                         from_rotation_vector,
                         normalise,
                         orientation_angle,
                         quaternion_conjugate,
                         quaternion_exp,
                         quaternion_log,
                         quaternion_product,
                         rotation_matrix,
                         rotation_vector,
                         sign_continuous,
)
from .cartesian_dmp import CartesianDMP
from .quaternion_dmp import QuaternionDMP

__all__ = ["CartesianDMP", "QuaternionDMP", "as_quaternions", "from_rotation_matrix",
           "from_rotation_vector", "normalise", "orientation_angle", "quaternion_conjugate",
           "quaternion_exp", "quaternion_log", "quaternion_product", "rotation_matrix",
           "rotation_vector", "sign_continuous"]
