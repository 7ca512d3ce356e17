"""Obstacles with exact signed distances for numpy and CasADi from one definition.

Each obstacle writes its distance once, in :meth:`Obstacle.distance_with`, with elementwise
arithmetic only and the few nonlinear functions taken from an ``ops`` namespace (:data:`NUMPY_OPS`,
or CasADi's from :func:`casadi_ops`). The numpy methods and the CasADi method call the same code, so
the cost and constraints the solvers see are the function that the checks and reports use. Gradients
are analytic in numpy (tests pin them to CasADi's automatic derivative, to finite differences and
the distances to brute-force sampling).

Planar obstacles (:class:`Circle`, :class:`tdmp.geometry.ellipse.Ellipse`) have ``dim = 2``,
:class:`Sphere`
``dim = 3``; a :class:`Box` (a rectangle or a cuboid) and a :class:`Capsule` take the dimension
of their coordinates. Every distance here is the exact Euclidean signed
distance (negative inside) up to the tiny constant ``EPS`` inside square roots, which keeps
gradients finite where the distance is not differentiable and moves distances by less than
1e-6. Lists of obstacles (a task's) are checked and measured in
:mod:`tdmp.geometry.distances`.
"""

from __future__ import annotations

import contextlib
import contextvars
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

__all__ = ["EPS", "NUMPY_OPS", "Box", "Capsule", "Circle", "Obstacle", "Sphere", "as_lengths",
           "as_points", "as_vector", "casadi_ops", "recording", "recording_fields"]

EPS = 1e-12
#: How far from a rotation (a unit quaternion's norm from 1, R^T R from I) a box's given
#: rotation may be: values typed to four digits pass, and are made exact.
ROTATION_TOLERANCE = 1e-3

NUMPY_OPS = SimpleNamespace(sqrt=np.sqrt, fabs=np.abs, fmax=np.maximum, fmin=np.minimum,
                            atan2=np.arctan2, cos=np.cos, sin=np.sin, where=np.where)


#: Set while :mod:`tdmp.problem.tracing` runs a task's obstacle function on a symbolic query:
#: the shapes made then keep their fields as given (CasADi expressions), unchecked, for the
#: tracer to read how they depend on the query. Only the tracer sees those shapes.
_RECORDING = contextvars.ContextVar("tdmp_recording_shapes", default=False)


def recording() -> bool:
    """Whether obstacles made now keep their fields as given (inside
    :func:`recording_fields`)."""
    return _RECORDING.get()


@contextlib.contextmanager
def recording_fields():
    """Within it, obstacles keep their fields as given, unvalidated (see ``_RECORDING``)."""
    token = _RECORDING.set(True)
    try:
        yield
    finally:
        _RECORDING.reset(token)


def casadi_ops():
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
        points = as_points(points, self.dim)
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.distance_with([points[..., i] for i in range(self.dim)], NUMPY_OPS)

    def gradient(self, points) -> np.ndarray:
        """Gradient of :meth:`signed_distance` with respect to the points: (..., dim)."""
        points = as_points(points, self.dim)
        with np.errstate(divide="ignore", invalid="ignore"):
            parts = self._gradient([points[..., i] for i in range(self.dim)])
        return np.stack(np.broadcast_arrays(*parts), axis=-1)

    def distance_and_gradient(self, points) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`signed_distance` and :meth:`gradient` of the same points (the same
        formulas on the same coordinates, the points checked once)."""
        points = as_points(points, self.dim)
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
        return self.distance_with(list(coords), casadi_ops())


def as_points(points, dim: int = 2) -> np.ndarray:
    points = as_float_array(points, "points")
    if points.ndim < 1 or points.shape[-1] != dim:
        raise TdmpError(f"points: expected shape (..., {dim}), got {points.shape}")
    return points


def as_vector(value, name: str, dim: int) -> tuple[float, ...]:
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


def as_lengths(value, name: str, dim: int) -> tuple[float, ...]:
    lengths = as_vector(value, name, dim)
    if min(lengths) <= 1e-100:
        raise TdmpError(f"{name}: must be > 0 (and above 1e-100), got {lengths}")
    return lengths


class Ball(Obstacle):
    """||p - center|| - radius, exact, in any dimension (``dim`` of the subclass)."""

    def __post_init__(self):
        if _RECORDING.get():
            return
        name = type(self).__name__
        object.__setattr__(self, "center", as_vector(self.center, f"{name} center", self.dim))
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
        object.__setattr__(self, "center", as_vector(center, "Box center", dim))
        object.__setattr__(self, "half_extents",
                           as_lengths(self.half_extents, "Box half_extents", dim))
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
        object.__setattr__(self, "start", as_vector(start, "Capsule start", dim))
        object.__setattr__(self, "end", as_vector(self.end, "Capsule end", dim))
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


