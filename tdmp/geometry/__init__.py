"""Obstacles and their exact signed distances, written once for numpy and CasADi.

:mod:`.shapes`: :class:`Circle` (the plane), :class:`Sphere` (space), :class:`Box` and
:class:`Capsule` (either); :mod:`.ellipse`: :class:`Ellipse` (the plane); :mod:`.distances`:
lists of obstacles, checked, and :func:`min_signed_distance` to any of them.
:mod:`.quaternion`: unit quaternions (w, x, y, z), scalar first: the algebra of rotations that
the rotated boxes, the arm's orientation and the pose DMP share.
"""

from .distances import min_signed_distance
from .ellipse import Ellipse
from .shapes import Box, Capsule, Circle, Obstacle, Sphere

__all__ = ["Box", "Capsule", "Circle", "Ellipse", "Obstacle", "Sphere", "min_signed_distance"]
