"""Planar obstacles with signed distances for numpy and CasADi from one definition.

Each obstacle writes its distance once, in :meth:`Obstacle._distance`, with elementwise
arithmetic only and the square root passed in. The numpy methods call it with ``numpy.sqrt``,
the CasADi method with ``casadi.sqrt``, so the cost and constraints the solvers see are the same
function that the checks and reports use. Gradients are analytic in numpy (tests pin them to
CasADi's automatic derivative and to finite differences).

A tiny constant (``EPS``) inside each square root keeps the gradient finite at the center; it
moves distances by less than 1e-6.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .validation import TdmpError, as_float_array, check_magnitude, check_positive

__all__ = ["Circle", "Ellipse", "Obstacle", "min_signed_distance"]

EPS = 1e-12


class Obstacle:
    """Base class: a closed region of the plane with a signed distance (negative inside)."""

    def _distance(self, x, y, sqrt):
        """Signed distance at coordinates ``x, y`` (arrays or CasADi expressions)."""
        raise TypeError(f"{type(self).__name__} does not define a distance")

    def _gradient(self, x, y):
        raise TypeError(f"{type(self).__name__} does not define a gradient")

    def signed_distance(self, points) -> np.ndarray:
        """Signed distance of ``points`` (shape (..., 2)); negative inside the obstacle."""
        points = _as_points(points)
        return self._distance(points[..., 0], points[..., 1], np.sqrt)

    def gradient(self, points) -> np.ndarray:
        """Gradient of :meth:`signed_distance` with respect to the points: shape (..., 2)."""
        points = _as_points(points)
        gx, gy = self._gradient(points[..., 0], points[..., 1])
        return np.stack([gx, gy], axis=-1)

    def signed_distance_casadi(self, x, y):
        """The same signed distance on CasADi expressions ``x`` and ``y`` (elementwise)."""
        import casadi as ca

        return self._distance(x, y, ca.sqrt)


def _as_points(points) -> np.ndarray:
    points = as_float_array(points, "points")
    if points.ndim < 1 or points.shape[-1] != 2:
        raise TdmpError(f"points: expected shape (..., 2), got {points.shape}")
    return points


def _as_center(center, where: str) -> tuple[float, float]:
    center = check_magnitude(as_float_array(center, f"{where} center", shape=(2,)),
                             f"{where} center")
    return float(center[0]), float(center[1])


@dataclass(frozen=True)
class Circle(Obstacle):
    """A disc. The signed distance ||p - center|| - radius is exact.

    Parameters
    ----------
    center : (float, float)
    radius : float
    """

    center: Sequence[float]
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "center", _as_center(self.center, "Circle"))
        object.__setattr__(self, "radius", check_positive(self.radius, "Circle radius"))

    def _distance(self, x, y, sqrt):
        dx, dy = x - self.center[0], y - self.center[1]
        return sqrt(dx * dx + dy * dy + EPS) - self.radius

    def _gradient(self, x, y):
        dx, dy = x - self.center[0], y - self.center[1]
        norm = np.sqrt(dx * dx + dy * dy + EPS)
        return dx / norm, dy / norm


@dataclass(frozen=True)
class Ellipse(Obstacle):
    """An ellipse with half-axes ``radii`` rotated by ``angle`` (radians).

    The signed distance is the scaled-space form ``min(radii) * (s - 1)`` with
    ``s = ||diag(1/radii) R(angle)^T (p - center)||``. It is **a bound, not the exact
    distance**: its sign is exact (negative inside, zero on the boundary), and outside it is a
    lower bound on the true Euclidean distance (the scaling is Lipschitz with constant
    1 / min(radii)), exact along the minor axis and too small by at most the factor
    min(radii) / max(radii) along the major axis. A clearance met in this measure is met in
    the true distance.

    Parameters
    ----------
    center : (float, float)
    radii : (float, float)
        Half-axes along the ellipse's own x and y axes.
    angle : float
        Rotation of the ellipse's x axis from the world x axis, in radians.
    """

    center: Sequence[float]
    radii: Sequence[float]
    angle: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "center", _as_center(self.center, "Ellipse"))
        radii = check_magnitude(as_float_array(self.radii, "Ellipse radii", shape=(2,)),
                                "Ellipse radii")
        if np.any(radii <= 1e-100):
            raise TdmpError(f"Ellipse radii: must be > 0 (and above 1e-100), got "
                            f"{tuple(float(r) for r in radii)}")
        object.__setattr__(self, "radii", (float(radii[0]), float(radii[1])))
        angle = as_float_array(self.angle, "Ellipse angle", shape=())
        object.__setattr__(self, "angle", float(angle))

    def _scaled(self, x, y):
        c, s = math.cos(self.angle), math.sin(self.angle)
        dx, dy = x - self.center[0], y - self.center[1]
        u, v = c * dx + s * dy, -s * dx + c * dy
        return u / self.radii[0], v / self.radii[1]

    def _distance(self, x, y, sqrt):
        su, sv = self._scaled(x, y)
        return min(self.radii) * (sqrt(su * su + sv * sv + EPS) - 1.0)

    def _gradient(self, x, y):
        su, sv = self._scaled(x, y)
        scale = min(self.radii) / np.sqrt(su * su + sv * sv + EPS)
        du, dv = scale * su / self.radii[0], scale * sv / self.radii[1]
        c, s = math.cos(self.angle), math.sin(self.angle)
        return c * du - s * dv, s * du + c * dv


def min_signed_distance(obstacles: Sequence[Obstacle], points) -> np.ndarray:
    """Smallest signed distance of each point to any obstacle: shape ``points.shape[:-1]``.

    With no obstacles the result is +inf everywhere.
    """
    points = _as_points(points)
    result = np.full(points.shape[:-1], np.inf)
    if isinstance(obstacles, (str, bytes)) or not all(
            isinstance(o, Obstacle) for o in obstacles):
        raise TdmpError("min_signed_distance: expected a list of tdmp obstacles")
    for obstacle in obstacles:
        np.minimum(result, obstacle.signed_distance(points), out=result)
    return result
