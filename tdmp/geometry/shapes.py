"""Obstacles with exact signed distances for numpy and CasADi from one definition.

Each obstacle writes its distance once, in :meth:`Obstacle.distance_with`, with elementwise
arithmetic only and the few nonlinear functions taken from an ``ops`` namespace
(:data:`NUMPY_OPS` or :data:`CASADI_OPS`). The numpy methods and the CasADi method call the
same code, so the cost and constraints the solvers see are the function that the checks and
reports use. Gradients are analytic in numpy (tests pin them to CasADi's automatic derivative,
to finite differences and the distances to brute-force sampling).

Planar obstacles (:class:`Circle`, :class:`Ellipse`) have ``dim = 2``, :class:`Sphere`
``dim = 3``; a :class:`Box` (a rectangle or a cuboid) and a :class:`Capsule` take the dimension
of their coordinates. Every distance here is the exact Euclidean signed
distance (negative inside) up to the tiny constant ``EPS`` inside square roots, which keeps
gradients finite where the distance is not differentiable and moves distances by less than
1e-6.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import ClassVar

import numpy as np

from ..util.validation import (
    MAX_MAGNITUDE,
    TdmpError,
    as_float_array,
    check_magnitude,
    check_positive,
)
from .quaternion import raw_matrix

__all__ = ["Box", "Capsule", "Circle", "Ellipse", "Obstacle", "Sphere", "check_obstacles",
           "min_signed_distance", "min_signed_distance_each", "recording_fields"]

EPS = 1e-12
#: Safeguarded Newton steps on the ellipse's closest-point equation: 12 reach 1e-12 at axis
#: ratios up to 10 and 1e-9 at 100 outside the ellipse and away from its major axis
#: (tests/test_geometry.py); 16 leave room. Inside, within about b^2 / a of the major axis
#: of an ellipse more elongated than 100:1 the steps can stop short: the depth is then
#: overstated (by 1.5e-6 at 100:1, up to 18 % at 1000:1), never understated.
ELLIPSE_NEWTON_STEPS = 16
#: How far from a rotation (a unit quaternion's norm from 1, R^T R from I) a box's given
#: rotation may be: values typed to four digits pass, and are made exact.
ROTATION_TOLERANCE = 1e-3

NUMPY_OPS = SimpleNamespace(sqrt=np.sqrt, fabs=np.abs, fmax=np.maximum, fmin=np.minimum,
                            atan2=np.arctan2, cos=np.cos, sin=np.sin, where=np.where)


#: Set while :mod:`tdmp.problem.tracing` runs a task's obstacle function on a symbolic query:
#: the shapes made then keep their fields as given (CasADi expressions), unchecked, for the
#: tracer to read how they depend on the query. Only the tracer sees those shapes.
_RECORDING = contextvars.ContextVar("tdmp_recording_shapes", default=False)


@contextlib.contextmanager
def recording_fields():
    """Within it, obstacles keep their fields as given, unvalidated (see ``_RECORDING``)."""
    token = _RECORDING.set(True)
    try:
        yield
    finally:
        _RECORDING.reset(token)


def _casadi_ops():
    import casadi as ca

    return SimpleNamespace(sqrt=ca.sqrt, fabs=ca.fabs, fmax=ca.fmax, fmin=ca.fmin,
                           atan2=ca.atan2, cos=ca.cos, sin=ca.sin, where=ca.if_else)


class Obstacle:
    """Base class: a closed region of the plane (``dim = 2``) or of space (``dim = 3``) with
    a signed distance (negative inside)."""

    dim: ClassVar[int] = 2

    def distance_with(self, coords, ops):
        """Signed distance at coordinates ``coords`` (``dim`` arrays or expressions)."""
        raise TypeError(f"{type(self).__name__} does not define a distance")

    def _gradient(self, coords) -> list:
        raise TypeError(f"{type(self).__name__} does not define a gradient")

    @property
    def depth(self) -> float:
        """The largest depth inside: the radius of the largest ball it contains (the most
        negative signed distance, negated). :mod:`tdmp.problem.passing` measures by it how
        far a blend of two movements cuts into the obstacle."""
        raise TypeError(f"{type(self).__name__} does not define a depth")

    def signed_distance(self, points) -> np.ndarray:
        """Signed distance of ``points`` (shape (..., dim)); negative inside the obstacle."""
        points = _as_points(points, self.dim)
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.distance_with([points[..., i] for i in range(self.dim)], NUMPY_OPS)

    def gradient(self, points) -> np.ndarray:
        """Gradient of :meth:`signed_distance` with respect to the points: (..., dim)."""
        points = _as_points(points, self.dim)
        with np.errstate(divide="ignore", invalid="ignore"):
            parts = self._gradient([points[..., i] for i in range(self.dim)])
        return np.stack(np.broadcast_arrays(*parts), axis=-1)

    def distance_and_gradient(self, points) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`signed_distance` and :meth:`gradient` of the same points (the same
        formulas on the same coordinates, the points checked once)."""
        points = _as_points(points, self.dim)
        coords = [points[..., i] for i in range(self.dim)]
        with np.errstate(divide="ignore", invalid="ignore"):
            distance = self.distance_with(coords, NUMPY_OPS)
            parts = self._gradient(coords)
        return distance, np.stack(np.broadcast_arrays(*parts), axis=-1)

    def signed_distance_casadi(self, *coords):
        """The same signed distance on CasADi expressions, one per coordinate (elementwise)."""
        if len(coords) != self.dim:
            raise TdmpError(f"{type(self).__name__}: expected {self.dim} coordinates, got "
                            f"{len(coords)}")
        return self.distance_with(list(coords), _casadi_ops())


def _as_points(points, dim: int = 2) -> np.ndarray:
    points = as_float_array(points, "points")
    if points.ndim < 1 or points.shape[-1] != dim:
        raise TdmpError(f"points: expected shape (..., {dim}), got {points.shape}")
    return points


def _as_vector(value, name: str, dim: int) -> tuple[float, ...]:
    # The common case, a tuple or list of floats (an obstacle function builds one on every
    # query of a grid): the same checks without numpy, which cost more than the rest of the
    # obstacle
    if type(value) in (tuple, list) and len(value) == dim and all(
            isinstance(v, float) for v in value):
        numbers = tuple(float(v) for v in value)
        if all(abs(v) <= MAX_MAGNITUDE for v in numbers):   # False for nan
            return numbers
    value = check_magnitude(as_float_array(value, name, shape=(dim,)), name)
    return tuple(float(v) for v in value)


def _as_lengths(value, name: str, dim: int) -> tuple[float, ...]:
    lengths = _as_vector(value, name, dim)
    if min(lengths) <= 1e-100:
        raise TdmpError(f"{name}: must be > 0 (and above 1e-100), got {lengths}")
    return lengths


class Ball(Obstacle):
    """||p - center|| - radius, exact, in any dimension (``dim`` of the subclass)."""

    def __post_init__(self):
        if _RECORDING.get():
            return
        name = type(self).__name__
        object.__setattr__(self, "center", _as_vector(self.center, f"{name} center", self.dim))
        object.__setattr__(self, "radius", check_positive(self.radius, f"{name} radius"))

    def distance_with(self, coords, ops):
        total = EPS
        for x, c in zip(coords, self.center):
            total = total + (x - c) * (x - c)
        return ops.sqrt(total) - self.radius

    @property
    def depth(self) -> float:
        return self.radius

    def _gradient(self, coords):
        diffs = [x - c for x, c in zip(coords, self.center)]
        norm = np.sqrt(EPS + sum(d * d for d in diffs))
        return [d / norm for d in diffs]

    @classmethod
    def stacked(cls, balls: Sequence[Ball]) -> Ball:
        """One ball of this type whose center coordinates and radius are columns (B, 1), row
        b those of ``balls[b]``: its :meth:`distance_and_gradient` of points (B, T, dim) is
        each ball's own at its row of points, by the same formulas, in one call. Only for
        that call (its fields are arrays: it is neither validated nor hashable)."""
        if not balls or any(type(ball) is not cls for ball in balls):
            raise TdmpError(f"{cls.__name__}.stacked: expected a non-empty list of "
                            f"{cls.__name__}s")
        centers = np.array([ball.center for ball in balls], dtype=float)
        with recording_fields():
            return cls(center=tuple(centers[:, i, None] for i in range(cls.dim)),
                       radius=np.array([ball.radius for ball in balls], dtype=float)[:, None])


@dataclass(frozen=True)
class Circle(Ball):
    """A disc. The signed distance ||p - center|| - radius is exact.

    Parameters
    ----------
    center : (float, float)
    radius : float
    """

    center: Sequence[float]
    radius: float


@dataclass(frozen=True)
class Sphere(Ball):
    """A ball in 3-D. The signed distance ||p - center|| - radius is exact.

    Parameters
    ----------
    center : (float, float, float)
    radius : float
    """

    dim: ClassVar[int] = 3
    center: Sequence[float]
    radius: float


def _rotation_matrix(rotation, angle, dim: int, name: str):
    """A rotation (``dim`` x ``dim`` tuple of rows) from a matrix, a unit quaternion
    (w, x, y, z) in 3-D or an angle in the plane; ``None`` for no rotation."""
    if angle is not None and rotation is not None:
        raise TdmpError(f"{name}: give angle (the plane) or rotation, not both")
    if angle is not None:
        if dim != 2:
            raise TdmpError(f"{name} angle: a rotation angle is for a rectangle in the plane; "
                            f"in 3-D give rotation (a 3x3 matrix or a quaternion w, x, y, z)")
        angle = float(check_magnitude(as_float_array(angle, f"{name} angle", shape=()),
                                      f"{name} angle"))
        c, s = math.cos(angle), math.sin(angle)
        return None if angle == 0.0 else ((c, -s), (s, c))
    if rotation is None:
        return None
    value = check_magnitude(as_float_array(rotation, f"{name} rotation"), f"{name} rotation")
    if dim == 3 and value.shape == (4,):
        norm = float(np.linalg.norm(value))
        if abs(norm - 1.0) > ROTATION_TOLERANCE:
            raise TdmpError(f"{name} rotation: a quaternion (w, x, y, z) must have unit norm, "
                            f"got norm {norm:.6g}")
        value = raw_matrix(value / norm)
    if value.shape != (dim, dim):
        wanted = "a 3x3 matrix or a quaternion (w, x, y, z)" if dim == 3 else "a 2x2 matrix"
        raise TdmpError(f"{name} rotation: expected {wanted}, got shape {value.shape}")
    error = float(np.max(np.abs(value.T @ value - np.eye(dim))))
    if error > ROTATION_TOLERANCE or np.linalg.det(value) < 0:
        raise TdmpError(f"{name} rotation: not a rotation matrix (R^T R - I up to "
                        f"{error:.3g}, det {np.linalg.det(value):.3g})")
    # The nearest rotation (polar factor), so that values typed to a few digits are exact.
    u, _, vt = np.linalg.svd(value)
    value = u @ vt
    return tuple(tuple(float(v) for v in row) for row in value)


@dataclass(frozen=True)
class Box(Obstacle):
    """A box: a rectangle in the plane (2-D ``center``) or a cuboid in 3-D, axis-aligned or
    rotated, ``|u_i| <= half_extents_i`` for ``u = R^T (p - center)``.

    The signed distance is exact everywhere. With ``q_i = |u_i| - h_i``, outside it is
    ``||max(q, 0)||``: the distance to the nearest face, edge or corner (where one, two or
    three ``q_i`` are positive), continuously differentiable outside the box. Inside it is
    ``max_i q_i`` (minus the distance to the nearest face), which has a kink where two faces
    are equally near; its gradient there is that of one of them. The ``EPS`` under the
    outside part's square root makes the gradient fade within about 1e-6 outside the
    surface (to 0 on it), in numpy and CasADi alike; solvers meet a clearance above that.

    Parameters
    ----------
    center : (float, float) or (float, float, float)
        The dimension of the box (2: a rectangle, 3: a cuboid).
    half_extents : sequence of float
        Half the side lengths, along the box's own axes.
    angle : float, optional
        A rectangle's rotation from the world x axis, radians (the plane only).
    rotation : array_like, optional
        The box's axes in the world: a rotation matrix (its columns are the box's axes) or,
        in 3-D, a unit quaternion (w, x, y, z), stored as the matrix. Neither ``angle`` nor
        ``rotation``: axis-aligned.

    Attributes
    ----------
    rotation_axes : tuple of tuples of float, or None
        The rotation matrix the box's coordinates are taken in (from ``angle`` or
        ``rotation``; its columns are the box's axes), None for an axis-aligned box.
    """

    center: Sequence[float]
    half_extents: Sequence[float]
    angle: float | None = None
    rotation: Sequence[Sequence[float]] | None = None

    def __post_init__(self):
        if _RECORDING.get():
            return
        center = as_float_array(self.center, "Box center")
        if center.shape not in ((2,), (3,)):
            raise TdmpError(f"Box center: expected shape (2,) (a rectangle) or (3,), got "
                            f"{center.shape}")
        dim = center.size
        object.__setattr__(self, "center", _as_vector(center, "Box center", dim))
        object.__setattr__(self, "half_extents",
                           _as_lengths(self.half_extents, "Box half_extents", dim))
        axes = _rotation_matrix(self.rotation, self.angle, dim, "Box")
        if self.angle is not None:
            object.__setattr__(self, "angle", float(self.angle))
        else:
            object.__setattr__(self, "rotation", axes)
        # Derived from the fields (so equality and hashing by fields still hold).
        object.__setattr__(self, "rotation_axes", axes)

    @property
    def dim(self) -> int:
        return len(self.center)

    @property
    def depth(self) -> float:
        return min(self.half_extents)

    def _local(self, coords):
        """Coordinates along the box's axes, relative to its center."""
        offsets = [x - c for x, c in zip(coords, self.center)]
        if self.rotation_axes is None:
            return offsets
        return [sum(self.rotation_axes[j][i] * offsets[j] for j in range(self.dim))
                for i in range(self.dim)]

    def _excess(self, coords, ops):
        return [ops.fabs(u) - h for u, h in zip(self._local(coords), self.half_extents)]

    def distance_with(self, coords, ops):
        q = self._excess(coords, ops)
        outside = EPS
        for qi in q:
            positive = ops.fmax(qi, 0.0)
            outside = outside + positive * positive
        largest = q[0]
        for qi in q[1:]:
            largest = ops.fmax(largest, qi)
        # sqrt(EPS) is subtracted so that the outside part is exactly zero inside.
        return ops.sqrt(outside) - math.sqrt(EPS) + ops.fmin(largest, 0.0)

    def _gradient(self, coords):
        local = self._local(coords)
        q = self._excess(coords, NUMPY_OPS)
        signs = [np.where(u >= 0, 1.0, -1.0) for u in local]
        positive = [np.maximum(qi, 0.0) for qi in q]
        norm = np.sqrt(EPS + sum(v * v for v in positive))
        stacked = np.stack(np.broadcast_arrays(*q), axis=0)
        nearest = np.argmax(stacked, axis=0)
        inside = np.max(stacked, axis=0) < 0
        parts = [s * (v / norm + np.where(inside & (nearest == i), 1.0, 0.0))
                 for i, (s, v) in enumerate(zip(signs, positive))]
        if self.rotation_axes is None:
            return parts
        return [sum(self.rotation_axes[i][j] * parts[j] for j in range(self.dim))
                for i in range(self.dim)]


@dataclass(frozen=True)
class Capsule(Obstacle):
    """A segment with a radius, in the plane or in 3-D: posts, pipes, a forearm.

    The signed distance ``||p - c(p)|| - radius`` is exact, ``c(p)`` the closest point of the
    segment: ``start + t (end - start)`` with ``t`` the projection clipped to [0, 1]. Its
    gradient is the unit vector from ``c(p)`` to ``p`` (the clip's kinks cancel: the
    distance to the segment is differentiable off the segment).

    Parameters
    ----------
    start, end : sequence of float
        The segment's ends (2 or 3 coordinates, the same for both; not the same point: use a
        Circle or Sphere for that).
    radius : float
    """

    start: Sequence[float]
    end: Sequence[float]
    radius: float

    def __post_init__(self):
        if _RECORDING.get():
            return
        start = as_float_array(self.start, "Capsule start")
        if start.shape not in ((2,), (3,)):
            raise TdmpError(f"Capsule start: expected shape (2,) or (3,), got {start.shape}")
        dim = start.size
        object.__setattr__(self, "start", _as_vector(start, "Capsule start", dim))
        object.__setattr__(self, "end", _as_vector(self.end, "Capsule end", dim))
        object.__setattr__(self, "radius", check_positive(self.radius, "Capsule radius"))
        length = math.dist(self.start, self.end)
        if length <= 1e-9 * max(1.0, *map(abs, self.start)):
            raise TdmpError(f"Capsule start and end: the same point {self.start}; a segment "
                            f"of zero length is a Circle or a Sphere")

    @property
    def dim(self) -> int:
        return len(self.start)

    @property
    def depth(self) -> float:
        return self.radius

    @property
    def center(self) -> tuple[float, ...]:
        """The segment's midpoint (where a path's side of the capsule is measured from)."""
        return tuple(0.5 * (a + b) for a, b in zip(self.start, self.end))

    def _offsets(self, coords, ops):
        """``p - c(p)`` per coordinate."""
        axis = [b - a for a, b in zip(self.start, self.end)]
        length_squared = sum(v * v for v in axis)
        relative = [x - a for x, a in zip(coords, self.start)]
        t = 0.0
        for r, v in zip(relative, axis):
            t = t + r * v
        t = ops.fmin(ops.fmax(t / length_squared, 0.0), 1.0)
        return [r - t * v for r, v in zip(relative, axis)]

    def distance_with(self, coords, ops):
        total = EPS
        for offset in self._offsets(coords, ops):
            total = total + offset * offset
        return ops.sqrt(total) - self.radius

    def _gradient(self, coords):
        offsets = self._offsets(coords, NUMPY_OPS)
        norm = np.sqrt(EPS + sum(o * o for o in offsets))
        return [o / norm for o in offsets]


@dataclass(frozen=True)
class Ellipse(Obstacle):
    """An ellipse with half-axes ``radii`` rotated by ``angle`` (radians).

    The signed distance is the exact Euclidean one, inside and outside. In the ellipse's frame,
    folded into the first quadrant (|u|, |v|) with the major axis first, the closest boundary
    point solves Eberly's equation G(s) = (r z0 / (s + r))^2 + (z1 / (s + 1))^2 - 1 = 0
    (z = the point in units of the half-axes, r = (a / b)^2). G is convex and decreasing on
    s > -1, so Newton's method from s0 = max(z1 - 1, r z0 - r), where G(s0) >= 0, climbs to
    the root monotonically; :data:`ELLIPSE_NEWTON_STEPS` steps are taken, each clipped to stay
    at or above s0. The closest point's angle t on the boundary follows, and the signed
    distance is (p - e(t)) . n(t), n the boundary's outward unit normal at e(t): exact at the
    root, in error only to second order in t elsewhere, and with gradient n(t) (the
    envelope theorem), which CasADi's derivative of the same expression reproduces. A point
    on the major axis inside the ellipse, whose closest point is off the axis (the root is at
    the pole s = -1), takes that point's closed form. Exact to 1e-9 outside at any axis ratio
    and everywhere up to 100:1; deep inside very elongated ellipses see
    :data:`ELLIPSE_NEWTON_STEPS`.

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
        if _RECORDING.get():
            return
        object.__setattr__(self, "center", _as_vector(self.center, "Ellipse center", 2))
        object.__setattr__(self, "radii", _as_lengths(self.radii, "Ellipse radii", 2))
        angle = as_float_array(self.angle, "Ellipse angle", shape=())
        object.__setattr__(self, "angle", float(angle))

    def _local(self, coords):
        """Coordinates along the major axis and the minor axis."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        dx, dy = coords[0] - self.center[0], coords[1] - self.center[1]
        u, v = c * dx + s * dy, -s * dx + c * dy
        return (u, v) if self.radii[0] >= self.radii[1] else (v, -u)

    @staticmethod
    def closest_angle(y0, y1, a, b, r, ops, steps=None):
        """Angle t of the closest boundary point (a cos t, b sin t) of (y0, y1) >= 0, for
        half-axes a >= b and r = (a / b)^2 (given, so that every caller rounds it alike);
        ``steps`` Newton steps (default :data:`ELLIPSE_NEWTON_STEPS`)."""
        z0, z1 = y0 / a, y1 / b
        lowest = ops.fmax(z1 - 1.0, r * z0 - r)
        s = lowest
        for _ in range(ELLIPSE_NEWTON_STEPS if steps is None else steps):
            shifted0, shifted1 = ops.fmax(s + r, EPS), ops.fmax(s + 1.0, EPS)
            p0 = r * z0 / shifted0
            p1 = z1 / shifted1
            p0_squared, p1_squared = p0 * p0, p1 * p1
            g = p0_squared + p1_squared - 1.0
            slope = 2.0 * (p0_squared / shifted0 + p1_squared / shifted1)
            s = ops.fmax(s + g / ops.fmax(slope, EPS), lowest)
        p0 = r * z0 / ops.fmax(s + r, EPS)
        p1 = z1 / ops.fmax(s + 1.0, EPS)
        # On (or within rounding of) the major axis inside the ellipse the root sits at the
        # pole s = -1, where G stays negative: the closest point is off the axis, its x is
        # still p0, and it lies on the boundary.
        stuck = p0 * p0 + p1 * p1 < 1.0 - 1e-9
        p1 = ops.where(stuck, ops.sqrt(ops.fmax(1.0 - p0 * p0, 0.0) + EPS), p1)
        return ops.atan2(p1, p0)

    @staticmethod
    def frame_distance(u, v, a, b, r, ops, angle=None, steps=None):
        """The signed distance of (u, v) in the ellipse's frame (major axis first, a >= b,
        r = (a / b)^2); ``angle``: the closest point's, if known."""
        y0, y1 = ops.fabs(u), ops.fabs(v)
        t = (Ellipse.closest_angle(y0, y1, a, b, r, ops, steps) if angle is None
             else angle)
        cos_t, sin_t = ops.cos(t), ops.sin(t)
        n0, n1 = cos_t / a, sin_t / b
        norm = ops.sqrt(n0 * n0 + n1 * n1)
        return ((y0 - a * cos_t) * n0 + (y1 - b * sin_t) * n1) / norm

    @property
    def depth(self) -> float:
        return min(self.radii)

    def half_axes(self) -> tuple[float, float, float]:
        """a >= b and r = (a / b)^2, as Python floats."""
        a, b = max(self.radii), min(self.radii)
        return a, b, (a / b) ** 2

    def distance_with(self, coords, ops):
        return self.frame_distance(*self._local(coords), *self.half_axes(), ops)

    def uses_ellipse_distance(self) -> bool:
        """Whether this obstacle's distance is Ellipse's own (a subclass may redefine it;
        the batched and compiled forms below are of Ellipse's)."""
        return type(self).distance_with is Ellipse.distance_with

    def distance_and_gradient(self, points):
        """:meth:`signed_distance` and :meth:`gradient` together, the Newton steps once."""
        if not self.uses_ellipse_distance():
            return super().distance_and_gradient(points)
        points = _as_points(points, self.dim)
        coords = [points[..., 0], points[..., 1]]
        a, b, r = self.half_axes()
        with np.errstate(divide="ignore", invalid="ignore"):
            u, v = self._local(coords)
            t = self.closest_angle(np.abs(u), np.abs(v), a, b, r, NUMPY_OPS)
            distance = self.frame_distance(u, v, a, b, r, NUMPY_OPS, angle=t)
            parts = self._frame_gradient(u, v, t)
        return distance, np.stack(np.broadcast_arrays(*parts), axis=-1)

    @staticmethod
    def _batch_distance(ellipses, points) -> np.ndarray:
        """Signed distances of ``points[i]`` (shape (K, T, 2)) to ``ellipses[i]``, in one
        pass of the Newton steps for all K (the same arithmetic as :meth:`distance_with`)."""
        parameters = np.array([(*e.center, math.cos(e.angle), math.sin(e.angle),
                                *e.half_axes(), e.radii[0] < e.radii[1])
                               for e in ellipses])[:, :, None]
        cx, cy, c, s, a, b, r, swapped = parameters.transpose(1, 0, 2)
        dx, dy = points[..., 0] - cx, points[..., 1] - cy
        u, v = c * dx + s * dy, -s * dx + c * dy
        u, v = np.where(swapped > 0, v, u), np.where(swapped > 0, -u, v)
        with np.errstate(divide="ignore", invalid="ignore"):
            return Ellipse.frame_distance(u, v, a, b, r, NUMPY_OPS)

    def signed_distance_casadi(self, *coords):
        """The same signed distance on CasADi expressions, one per coordinate (elementwise).

        The Newton steps are one SX :class:`casadi.Function` shared by every ellipse (its
        half-axes are inputs), mapped over the points: written out in an MX graph they made
        IPOPT's exact Hessian of a task-oriented NLP take 10 s to build where the calls take
        1 s (docs/benchmarks.md).
        """
        import casadi as ca

        if len(coords) != self.dim:
            raise TdmpError(f"Ellipse: expected 2 coordinates, got {len(coords)}")
        if not self.uses_ellipse_distance():
            return super().signed_distance_casadi(*coords)
        u, v = (w if isinstance(w, (ca.SX, ca.MX)) else ca.DM(w) for w in self._local(coords))
        a, b, r = self.half_axes()
        rows, columns = u.shape
        count = rows * columns
        function = _ellipse_frame_function(ELLIPSE_NEWTON_STEPS)
        if count == 0:
            return 0 * u
        if count == 1:
            return function(u, v, a, b, r)
        mapped = function.map(count)(ca.reshape(u, 1, count), ca.reshape(v, 1, count), a, b,
                                     r)
        return ca.reshape(mapped, rows, columns)

    def _gradient(self, coords):
        a, b, r = self.half_axes()
        u, v = self._local(coords)
        return self._frame_gradient(u, v, self.closest_angle(np.abs(u), np.abs(v), a, b, r,
                                                              NUMPY_OPS))

    def _frame_gradient(self, u, v, t):
        """The world-frame gradient at frame coordinates (u, v) whose closest boundary point
        is at angle ``t``."""
        a, b, _ = self.half_axes()
        n0, n1 = np.cos(t) / a, np.sin(t) / b
        norm = np.sqrt(n0 * n0 + n1 * n1)
        gu = np.where(u >= 0, 1.0, -1.0) * n0 / norm
        gv = np.where(v >= 0, 1.0, -1.0) * n1 / norm
        if self.radii[0] < self.radii[1]:   # undo the swap of _local: (u, v) = (v', -u')
            gu, gv = -gv, gu
        c, s = math.cos(self.angle), math.sin(self.angle)
        return [c * gu - s * gv, s * gu + c * gv]


@functools.cache
def _ellipse_frame_function(steps: int):
    """``(u, v, a, b, r) -> signed distance`` of :meth:`Ellipse.frame_distance` on SX
    scalars, with ``steps`` Newton steps."""
    import casadi as ca

    u, v, a, b, r = (ca.SX.sym(name) for name in ("u", "v", "a", "b", "r"))
    return ca.Function("ellipse_frame_distance", [u, v, a, b, r],
                       [Ellipse.frame_distance(u, v, a, b, r, _casadi_ops(), steps=steps)])


#: The obstacles the solvers take, by dimension (their distances written for numpy and
#: CasADi alike, with gradients).
_KINDS = {2: ((Circle, Ellipse, Box, Capsule),
              "a planar obstacle (tdmp.Circle, tdmp.Ellipse, or a tdmp.Box or tdmp.Capsule "
              "with 2-D coordinates)"),
          3: ((Sphere, Box, Capsule),
              "a 3-D obstacle (tdmp.Sphere, or a tdmp.Box or tdmp.Capsule with 3-D "
              "coordinates)")}


def _describe(obstacle) -> str:
    name = type(obstacle).__name__
    dim = getattr(obstacle, "dim", None) if isinstance(obstacle, Obstacle) else None
    return f"a {dim}-D {name}" if isinstance(obstacle, (Box, Capsule)) else name


def check_obstacles(obstacles, dim: int | None, where: str = "obstacles",
                    dim_reason: str = "") -> list[Obstacle]:
    """A task's obstacles as a list, each of the kinds the solvers take in ``dim``
    dimensions: circles, ellipses, rectangles (:class:`Box`) and capsules in the plane;
    spheres, boxes and capsules in 3-D.

    ``dim=None`` takes the first obstacle's dimension (2 or 3) and requires the same of the
    rest. ``dim_reason`` (why ``dim`` is what it is) is added to the message about an
    obstacle of the other dimension. Only these kinds: the solvers rely on their distances
    being written for numpy and CasADi alike, with gradients.
    """
    if isinstance(obstacles, (str, bytes, Obstacle)):
        raise TdmpError(f"{where}: expected a list of obstacles, got "
                        f"{type(obstacles).__name__}")
    try:
        obstacles = list(obstacles)
    except TypeError:
        raise TdmpError(f"{where}: expected a list of obstacles, got "
                        f"{type(obstacles).__name__}") from None
    if not obstacles:
        return obstacles
    inferred = dim is None and isinstance(obstacles[0], Obstacle)
    if inferred:
        dim = obstacles[0].dim
    if dim is not None and dim not in _KINDS:
        raise TdmpError(f"{where}: obstacles are planar or 3-D; this movement is {dim}-D")
    allowed, wanted = _KINDS[2 if dim is None else dim]
    for i, obstacle in enumerate(obstacles):
        if not isinstance(obstacle, allowed) or obstacle.dim != dim:
            reason = ""
            if isinstance(obstacle, (Circle, Ellipse, Sphere, Box, Capsule)):
                reason = (" (the task's obstacles must all be planar or all 3-D)" if inferred
                          else f" ({dim_reason})" if dim_reason else "")
            raise TdmpError(f"{where}[{i}]: expected {wanted}, got {_describe(obstacle)}"
                            f"{reason}")
    return obstacles


def min_signed_distance_each(obstacle_lists: Sequence[Sequence[Obstacle]],
                             paths: np.ndarray) -> np.ndarray:
    """``min_signed_distance(obstacle_lists[i], paths[i])`` for every i: shape (K, T).

    For obstacles that differ between paths (a task whose obstacles depend on the query):
    the ellipses of all paths go through the Newton steps together, once, instead of once
    per path and ellipse (whose numpy overhead was most of a verification grid's time).
    """
    paths = _as_points(paths, np.shape(paths)[-1] if np.ndim(paths) else 2)
    if paths.ndim != 3 or len(obstacle_lists) != len(paths):
        raise TdmpError(f"min_signed_distance_each: expected paths of shape (K, T, dim) for "
                        f"K = {len(obstacle_lists)} obstacle lists, got {paths.shape}")
    result = np.full(paths.shape[:-1], np.inf)
    ellipses, rows = [], []
    for i, obstacles in enumerate(obstacle_lists):
        for obstacle in check_obstacles(obstacles, paths.shape[-1], f"obstacle_lists[{i}]"):
            if isinstance(obstacle, Ellipse) and obstacle.uses_ellipse_distance():
                ellipses.append(obstacle)
                rows.append(i)
            else:
                np.minimum(result[i], obstacle.signed_distance(paths[i]), out=result[i])
    if ellipses:
        distances = Ellipse._batch_distance(ellipses, paths[rows])
        for distance, i in zip(distances, rows):
            np.minimum(result[i], distance, out=result[i])
    return result


def min_signed_distance(obstacles: Sequence[Obstacle], points) -> np.ndarray:
    """Smallest signed distance of each point to any obstacle: shape ``points.shape[:-1]``.

    With no obstacles the result is +inf everywhere.
    """
    if (isinstance(obstacles, (str, bytes, Obstacle)) or not hasattr(obstacles, "__iter__")
            or not all(isinstance(o, Obstacle) for o in obstacles)):
        raise TdmpError("min_signed_distance: expected a list of tdmp obstacles")
    obstacles = list(obstacles)
    dims = {o.dim for o in obstacles}
    if len(dims) > 1:
        raise TdmpError("min_signed_distance: planar and 3-D obstacles mixed")
    points = _as_points(points, dims.pop() if dims else as_float_array(points, "points").shape[-1]
                        if np.ndim(points) else 2)
    result = np.full(points.shape[:-1], np.inf)
    for obstacle in obstacles:
        np.minimum(result, obstacle.signed_distance(points), out=result)
    return result
