"""Obstacles and their exact signed distances, written once for numpy and CasADi.

:mod:`.shapes`: :class:`Circle`, :class:`Ellipse` (the plane), :class:`Sphere` (space),
:class:`Box` and :class:`Capsule` (either), :func:`min_signed_distance`.
:mod:`.quaternion`: unit quaternions (w, x, y, z), scalar first: the algebra of rotations that
the rotated boxes, the arm's orientation and the pose DMP share.
"""

from .shapes import Box, Capsule, Circle, Ellipse, Obstacle, Sphere, min_signed_distance

__all__ = ["Box", "Capsule", "Circle", "Ellipse", "Obstacle", "Sphere", "min_signed_distance"]
