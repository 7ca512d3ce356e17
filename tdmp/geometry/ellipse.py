"""The ellipse in the plane: its exact signed distance (the closest point by safeguarded Newton
steps on the foot-point equation), in numpy and in CasADi, and its tangent bounds.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..util.validation import TdmpError, as_float_array
from .shapes import (
    EPS,
    NUMPY_OPS,
    Obstacle,
    as_lengths,
    as_points,
    as_vector,
    casadi_ops,
    recording,
)

__all__ = ["ELLIPSE_NEWTON_STEPS", "Ellipse", "ellipse_frame_function"]


#: Safeguarded Newton steps on the ellipse's closest-point equation: 12 reach 1e-12 at axis
#: ratios up to 10 and 1e-9 at 100 outside the ellipse and away from its major axis
#: (tests/test_geometry.py); 16 leave room. Inside, within about b^2 / a of the major axis
#: of an ellipse more elongated than 100:1 the steps can stop short: the depth is then
#: overstated (by 1.5e-6 at 100:1, up to 18 % at 1000:1), never understated.
ELLIPSE_NEWTON_STEPS = 16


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
        if recording():
            return
        object.__setattr__(self, "center", as_vector(self.center, "Ellipse center", 2))
        object.__setattr__(self, "radii", as_lengths(self.radii, "Ellipse radii", 2))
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
        points = as_points(points, self.dim)
        coords = [points[..., 0], points[..., 1]]
        a, b, r = self.half_axes()
        with np.errstate(divide="ignore", invalid="ignore"):
            u, v = self._local(coords)
            t = self.closest_angle(np.abs(u), np.abs(v), a, b, r, NUMPY_OPS)
            distance = self.frame_distance(u, v, a, b, r, NUMPY_OPS, angle=t)
            parts = self._frame_gradient(u, v, t)
        return distance, np.stack(np.broadcast_arrays(*parts), axis=-1)

    @staticmethod
    def batch_distance(ellipses, points) -> np.ndarray:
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
        IPOPT's exact Hessian of a task-oriented NLP an order of magnitude slower to build
        (docs/benchmarks-history.md).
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
        function = ellipse_frame_function(ELLIPSE_NEWTON_STEPS)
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
def ellipse_frame_function(steps: int):
    """``(u, v, a, b, r) -> signed distance`` of :meth:`Ellipse.frame_distance` on SX
    scalars, with ``steps`` Newton steps."""
    import casadi as ca

    u, v, a, b, r = (ca.SX.sym(name) for name in ("u", "v", "a", "b", "r"))
    return ca.Function("ellipse_frame_distance", [u, v, a, b, r],
                       [Ellipse.frame_distance(u, v, a, b, r, casadi_ops(), steps=steps)])
