"""How a task's start, goal and obstacles depend on the query, declared: a constant, an affine
map, a function with a Lipschitz bound, an obstacle that moves affinely with the query (what
the clearance certificate bounds over a box of queries, tdmp.task.certificate);
constant_or_callable turns what a user gives into one of them or a plain function.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..util.validation import TdmpError, as_float_array, check_positive

__all__ = ["AffineMap", "AffineObstacle", "AffineObstacleList", "ConstantMap", "Lipschitz",
           "constant_or_callable"]


class ConstantMap:
    """A start or goal that does not depend on the query (a class, not a lambda, so that
    tasks and fitted models can be pickled)."""

    def __init__(self, value: np.ndarray):
        self.value = value

    def __call__(self, q) -> np.ndarray:
        return self.value


class AffineMap:
    """A start or goal that is affine in the query, ``matrix @ q + offset``, declared so.

    Use it where a task's start or goal is affine (a goal at (q0, 10): ``AffineMap([[1], [0]],
    [0, 10])``): the clearance certificate (:mod:`tdmp.task.certificate`) then bounds how the
    movement moves with the query exactly. A plain function gives the same movements, but no
    certificate.

    Parameters
    ----------
    matrix : array_like, shape (d, k)
    offset : array_like, shape (d,)
    """

    def __init__(self, matrix, offset):
        self.matrix = as_float_array(matrix, "AffineMap matrix", ndim=2)
        self.offset = as_float_array(offset, "AffineMap offset",
                                     shape=(self.matrix.shape[0],))

    def __call__(self, q) -> np.ndarray:
        q = as_float_array(q, "AffineMap query", shape=(self.matrix.shape[1],))
        return self.matrix @ q + self.offset

    def __repr__(self) -> str:
        return f"AffineMap(matrix={self.matrix.tolist()}, offset={self.offset.tolist()})"


class Lipschitz:
    """A function of the query with a declared Lipschitz constant, for the clearance
    certificate (:mod:`tdmp.task.certificate`).

    For a start or goal: ``|f(q) - f(q')| <= constant |q - q'|`` (Euclidean norms, query
    units). For the obstacles (a function of the query returning the same list of obstacles,
    in the same order, at every query): every obstacle's signed distance to every point moves
    by at most ``constant |q - q'|`` (a circle whose center moves by 1 per unit of q2 and
    whose radius grows by 1 per unit of q3: sqrt(2); an obstacle that turns with the query
    by w radians per unit moves its farthest point from the pivot, at distance r, by w r per
    unit, so that, not w, is its constant). The constant is the problem file's promise; the
    certificate is as good as it is.

    Parameters
    ----------
    function : callable
    constant : float
    """

    def __init__(self, function, constant: float):
        if not callable(function):
            raise TdmpError("Lipschitz function: expected a function of the query")
        self.function = function
        self.constant = check_positive(constant, "Lipschitz constant", allow_zero=True)

    def __call__(self, q):
        return self.function(q)

    def __repr__(self) -> str:
        return f"Lipschitz({self.function!r}, {self.constant:g})"


class AffineObstacle:
    """An obstacle that moves with the query, its center (and a circle's or sphere's
    radius) an affine function of it, declared so, for the clearance certificate.

    At query q it is ``shape`` with its center replaced by ``center(q)`` and, when given, its
    radius by ``radius(q)``. Its signed distance is then jointly convex in the point and the
    query (a convex shape's, moved affinely), so the certificate bounds it by tangent planes
    in both: second order in the query box, where a :class:`tdmp.Lipschitz` obstacle loses
    its constant times the box's size. Give a list of them (static obstacles may be mixed in)
    as the task's ``obstacles``.

    Parameters
    ----------
    shape : Circle, Sphere, Box or Ellipse
        The obstacle; its other fields (a box's size and orientation, an ellipse's radii)
        stay as they are.
    center : AffineMap, optional
        q -> the center, shape (dim,).
    radius : AffineMap, optional
        q -> the radius, shape (1,); circles and spheres only.

    Examples
    --------
    >>> import tdmp
    >>> moving = tdmp.AffineObstacle(tdmp.Circle(center=(0.0, 5.0), radius=1.0),
    ...                              center=tdmp.AffineMap([[1.0, 0.0], [0.0, 0.0]], [0.0, 5.0]),
    ...                              radius=tdmp.AffineMap([[0.0, 1.0]], [0.0]))
    >>> moving([0.5, 1.2])
    Circle(center=(0.5, 5.0), radius=1.2)
    """

    def __init__(self, shape, *, center: AffineMap | None = None,
                 radius: AffineMap | None = None):
        from ..geometry.ellipse import Ellipse
        from ..geometry.shapes import Box, Circle, Sphere

        if not isinstance(shape, (Circle, Sphere, Box, Ellipse)):
            raise TdmpError(f"AffineObstacle shape: expected a tdmp.Circle, Sphere, Box or "
                            f"Ellipse, got {type(shape).__name__}")
        for name, value, rows in (("center", center, shape.dim), ("radius", radius, 1)):
            if value is not None and not isinstance(value, AffineMap):
                raise TdmpError(f"AffineObstacle {name}: expected a tdmp.AffineMap or None, "
                                f"got {type(value).__name__}")
            if value is not None and value.matrix.shape[0] != rows:
                raise TdmpError(f"AffineObstacle {name}: the map gives "
                                f"{value.matrix.shape[0]} value(s), expected {rows}")
        if radius is not None and not isinstance(shape, (Circle, Sphere)):
            name = type(shape).__name__
            raise TdmpError(f"AffineObstacle radius: only a circle's or a sphere's radius can "
                            f"move, not {'an' if name[0] in 'AEIOU' else 'a'} {name}'s")
        if center is None and radius is None:
            raise TdmpError("AffineObstacle: give a center or a radius map (a fixed obstacle "
                            "goes into the list as it is)")
        dims = {m.matrix.shape[1] for m in (center, radius) if m is not None}
        if len(dims) > 1:
            raise TdmpError(f"AffineObstacle: the center and radius maps take queries of "
                            f"different sizes ({sorted(dims)})")
        self.shape, self.center, self.radius = shape, center, radius
        self.query_dim = dims.pop()

    def __call__(self, q):
        import dataclasses

        changes = {}
        if self.center is not None:
            changes["center"] = tuple(float(v) for v in self.center(q))
        if self.radius is not None:
            changes["radius"] = float(self.radius(q)[0])
        return dataclasses.replace(self.shape, **changes)

    def query_gradient(self, normals) -> np.ndarray:
        """d sd / d q at points whose signed-distance gradients are ``normals`` (..., dim):
        the center moves the distance by -n . dcenter/dq, the radius by -dradius/dq."""
        normals = np.asarray(normals, dtype=float)
        out = np.zeros(normals.shape[:-1] + (self.query_dim,))
        if self.center is not None:
            out -= normals @ self.center.matrix
        if self.radius is not None:
            out -= self.radius.matrix[0]
        return out

    def smallest_radius(self, bounds) -> float | None:
        """The radius map's smallest value over the query box ``bounds`` (k, 2) (an affine
        map's is at a corner), or None without one."""
        if self.radius is None:
            return None
        bounds = np.asarray(bounds, dtype=float)
        row = self.radius.matrix[0]
        return float(self.radius.offset[0]
                     + np.sum(np.minimum(row * bounds[:, 0], row * bounds[:, 1])))

    @property
    def lipschitz(self) -> float:
        """How fast its signed distance at a fixed point can move with the query."""
        return sum(float(np.linalg.norm(m.matrix, 2)) for m in (self.center, self.radius)
                   if m is not None)

    def __repr__(self) -> str:
        return (f"AffineObstacle({self.shape!r}, center={self.center!r}, "
                f"radius={self.radius!r})")


class AffineObstacleList:
    """A task's obstacle list with :class:`AffineObstacle` entries, as a function of the
    query (static entries stay as they are)."""

    def __init__(self, items):
        self.items = list(items)
        self.constant = max((it.lipschitz for it in self.items
                             if isinstance(it, AffineObstacle)), default=0.0)

    def __call__(self, q):
        return [it(q) if isinstance(it, AffineObstacle) else it for it in self.items]

    def query_gradient(self, index: int, normals) -> np.ndarray | None:
        """d sd / d q of obstacle ``index`` at points with these gradients (None: static)."""
        item = self.items[index]
        return item.query_gradient(normals) if isinstance(item, AffineObstacle) else None

    def __repr__(self) -> str:
        return repr(self.items)


def constant_or_callable(value, name: str) -> Callable:
    if value is None or callable(value):
        return value
    return ConstantMap(as_float_array(value, f"Task {name}", ndim=1))
