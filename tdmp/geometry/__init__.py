"""Obstacles and their exact signed distances, written once for numpy and CasADi.

:mod:`.shapes`: :class:`Circle`, :class:`Ellipse` (the plane), :class:`Sphere`, :class:`Box`
(space), :func:`min_signed_distance`.
"""

from .shapes import Box, Circle, Ellipse, Obstacle, Sphere, min_signed_distance

__all__ = ["Box", "Circle", "Ellipse", "Obstacle", "Sphere", "min_signed_distance"]
