"""Problem definition: demonstrations, the task, and the problem that binds them to a DMP.

Problem files (a Python file that defines a module-level ``problem``) and the shipped
scenarios are loaded by :mod:`tdmp.problem.files`.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..dmp import DMP
from ..geometry.distances import check_obstacles, min_signed_distance, min_signed_distance_each
from ..geometry.quaternion import as_quaternions
from ..geometry.shapes import Obstacle
from ..robots.planar_arm import PlanarArm
from ..robots.serial_arm import InverseKinematicsGoal, SerialArm
from ..util.io import read_npz, write_npz
from ..util.validation import (
    DemonstrationWarning,
    TdmpError,
    as_float_array,
    as_times,
    call_user_function,
    check_flag,
    check_magnitude,
    check_positive,
    format_point,
)
from .constraints import ConstraintRows, PointSpace, has_joint_limits
from .cost import TaskCost

__all__ = ["AffineMap", "Demonstrations", "Lipschitz", "Problem", "Task"]


@dataclass
class Demonstrations:
    """One demonstrated movement per query, sampled at shared times.

    Parameters
    ----------
    queries : array_like, shape (M, k)
    trajectories : array_like, shape (M, T, d)
    times : array_like, shape (T,)
    source : str
        How error messages name these demonstrations (a file name, say).
    durations : array_like, shape (M,), optional
        Each demonstration's own duration where it was recorded with one
        (:meth:`from_recordings`; saved and loaded with the file). Informative: every
        demonstration is on the shared ``times``.

    Recordings of their own lengths, rates and durations: :meth:`from_recordings`.
    """

    queries: np.ndarray
    trajectories: np.ndarray
    times: np.ndarray
    source: str = field(default="demonstrations", repr=False, compare=False)
    durations: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        src = self.source
        self.queries = check_magnitude(as_float_array(self.queries, f"{src}: queries", ndim=2),
                                       f"{src}: queries")
        self.trajectories = check_magnitude(
            as_float_array(self.trajectories, f"{src}: trajectories", ndim=3),
            f"{src}: trajectories")
        self.times = as_times(self.times, f"{src}: times")
        m, t = self.trajectories.shape[:2]
        if self.queries.shape[0] != m:
            raise TdmpError(f"{src}: {self.queries.shape[0]} queries but {m} trajectories; "
                            f"need one query per demonstration")
        if t != self.times.size:
            raise TdmpError(f"{src}: trajectories have {t} samples but times has "
                            f"{self.times.size}")
        if m == 0:
            raise TdmpError(f"{src}: contains no demonstrations")
        if self.trajectories.shape[2] == 0:
            raise TdmpError(f"{src}: trajectories have shape {self.trajectories.shape}: "
                            f"movements of zero dimensions")
        if self.queries.shape[1] == 0:
            raise TdmpError(f"{src}: queries have shape {self.queries.shape}: queries of zero "
                            f"dimensions")
        if self.durations is not None:
            self.durations = as_float_array(self.durations, f"{src}: durations", shape=(m,))
            if np.any(self.durations <= 0):
                raise TdmpError(f"{src}: durations must be > 0")

    @classmethod
    def from_recordings(cls, queries, trajectories, times, *, samples: int | None = None,
                        trim: float = 0.02, smoothing: str | None = "auto",
                        source: str = "recordings", names=None) -> Demonstrations:
        """Demonstrations from recordings as they come: each with its own length, rate,
        duration, irregular steps, repeated or dropped samples, rest before and after the
        motion, and noise.

        What is done to them (:func:`tdmp.problem.recordings.resample_recordings`): checked
        (finite samples, time never going back; repeated time stamps averaged), white sensor
        noise taken out (``smoothing``; clean recordings stay as they are), the rest at
        either end trimmed (``trim``), and put on one normalised time grid of ``samples``
        samples spanning the median duration (a DMP's duration changes its speed, not its
        path); each recording's own duration is kept in ``durations``.

        Parameters
        ----------
        queries : array_like, shape (M, k)
        trajectories : sequence of array_like, each (T_i, d)
        times : sequence of array_like, each (T_i,)
            Seconds, any origin.
        samples : int, optional
            Default: the recordings' median count, within 20 to 200.
        trim : float
            Below this fraction of its peak speed a recording's ends count as rest (default
            0.02; module docstring of :mod:`tdmp.problem.recordings`); 0 keeps every
            sample.
        smoothing : {"auto", None}
            ``"auto"``: white sensor noise taken out of each coordinate (the Whittaker-Eilers
            smoother, as strong as the noise the samples show); ``None``: the samples as
            recorded. Either way a cubic spline goes through them.
        source : str
            How messages name the demonstrations.
        names : sequence of str, optional
            How messages name each recording (default ``source[i]``).

        Returns
        -------
        Demonstrations
        """
        from .recordings import resample_recordings

        found = resample_recordings(trajectories, times, samples=samples, trim=trim,
                                    smoothing=smoothing, where=source, names=names)
        queries = as_float_array(queries, f"{source}: queries", ndim=2)
        if len(queries) != len(found.trajectories):
            raise TdmpError(f"{source}: {len(queries)} queries but "
                            f"{len(found.trajectories)} recordings; need one query per "
                            f"recording")
        return cls(queries, found.trajectories, found.times, source=source,
                   durations=found.durations)

    @property
    def n_demos(self) -> int:
        return self.trajectories.shape[0]

    @property
    def query_dim(self) -> int:
        return self.queries.shape[1]

    @property
    def dim(self) -> int:
        """Dimension d of the DMP space."""
        return self.trajectories.shape[2]

    def save(self, path, **extra) -> Path:
        """Write the contract's demonstrations npz (atomically); ``extra`` arrays are added
        (and ``durations``, where known)."""
        if self.durations is not None:
            extra = {"durations": self.durations} | extra
        return write_npz(path, queries=self.queries, trajectories=self.trajectories,
                         times=self.times, **extra)

    @classmethod
    def load(cls, path) -> Demonstrations:
        """Read a demonstrations npz, validating keys, shapes and values."""
        data = read_npz(path, {"queries": 2, "trajectories": 3, "times": 1},
                        optional={"durations": 1})
        return cls(data["queries"], data["trajectories"], data["times"], source=str(path),
                   durations=data.get("durations"))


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


def _constant_or_callable(value, name: str) -> Callable:
    if value is None or callable(value):
        return value
    return ConstantMap(as_float_array(value, f"Task {name}", ndim=1))


#: Queries whose obstacles a task remembers at most (:meth:`Task.obstacles_for`).
OBSTACLE_MEMORY = 65536


@dataclass
class Task:
    """What the movement must achieve, as functions of the query.

    Parameters
    ----------
    start : callable or array_like
        DMP start for query ``q`` (or a constant), shape (d,).
    goal : callable, array_like or None
        DMP goal for query ``q``; ``None`` means the goal is regressed with the weights.
    obstacles : list of Obstacle, or callable
        Obstacles of the task space, or a function of the query returning them: circles,
        ellipses, rectangles (:class:`tdmp.Box`) and capsules in the plane; spheres, boxes
        and capsules in 3-D (a :class:`tdmp.SerialArm`'s workspace, or a 3-D point movement
        without an arm). Entries of the list may be :class:`tdmp.AffineObstacle` (moving
        with the query, declared affine); for the clearance certificate a function is
        wrapped in :class:`tdmp.Lipschitz`.
    query_bounds : sequence of (low, high)
        The query domain, one pair per query dimension.
    clearance : float
        Required margin between the task-space path and every obstacle.
    task_space : PlanarArm or SerialArm, optional
        If given, the DMP runs in joint space. Without one the movement itself (2-D or 3-D)
        is what keeps clear of the obstacles. With a planar arm obstacles are measured on
        the end effector's path; with a serial arm against every collision sphere (the
        whole arm), and its joint limits are constraints too (:mod:`tdmp.problem.constraints`).
        Task-space goals and via-points are the tip's position either way.
    cost : TaskCost, optional
        The task-oriented cost R of eq. 18 (default: ``TaskCost()``, acceleration only).
    start_orientation, goal_orientation : callable or array_like, optional
        A *pose task*: the movement is a 3-D position (``start`` and ``goal``) and an
        orientation, the unit quaternion (w, x, y, z), scalar first, from
        ``start_orientation`` to ``goal_orientation`` (functions of the query or
        constants; normalised, a zero quaternion is an error). Give both or neither. The
        demonstrations are then poses (M, T, 7): position (x, y, z), then quaternion
        (w, x, y, z); the orientation is the quaternion DMP of Ude et al. 2014
        (:class:`tdmp.QuaternionDMP`, with the problem DMP's settings). Obstacles act on
        the position. For an arm, a pose target is the goal configuration instead:
        ``goal=tdmp.InverseKinematicsGoal(arm, target, orientation=...)``.
    """

    start: Callable | np.ndarray
    goal: Callable | np.ndarray | None = None
    obstacles: Sequence[Obstacle] | Callable = ()
    query_bounds: Sequence[tuple[float, float]] = ()
    clearance: float = 0.0
    task_space: PlanarArm | SerialArm | None = None
    cost: TaskCost | None = None
    start_orientation: Callable | np.ndarray | None = None
    goal_orientation: Callable | np.ndarray | None = None
    #: The DMP dimension d, set by the :class:`Problem` the task belongs to, so that a start
    #: or goal of the wrong length is refused at any query, not only at the demonstrations'.
    _dim: int | None = field(default=None, init=False, repr=False, compare=False)
    #: The obstacles of the queries seen, for obstacles given as a function (the function
    #: they came from, {query bytes: obstacles}): a fit asks for the same grid queries'
    #: obstacles in every check, and building them dominated its time on small problems.
    _obstacles_seen: tuple = field(default_factory=lambda: (None, {}), init=False,
                                   repr=False, compare=False)

    def __post_init__(self):
        if self.start is None:
            raise TdmpError("Task start: required (a function of the query or a constant)")
        self.start = _constant_or_callable(self.start, "start")
        self.goal = _constant_or_callable(self.goal, "goal")
        self._check_orientations()
        bounds = check_magnitude(as_float_array(self.query_bounds, "Task query_bounds", ndim=2),
                                 "Task query_bounds")
        if bounds.shape[1] != 2 or bounds.shape[0] == 0:
            raise TdmpError(f"Task query_bounds: expected one (low, high) pair per query "
                            f"dimension, got shape {bounds.shape}")
        if np.any(bounds[:, 0] >= bounds[:, 1]):
            i = int(np.argmax(bounds[:, 0] >= bounds[:, 1]))
            raise TdmpError(f"Task query_bounds: dimension {i} has low {bounds[i, 0]:g} >= "
                            f"high {bounds[i, 1]:g}")
        self.query_bounds = bounds
        self.clearance = check_positive(self.clearance, "Task clearance", allow_zero=True)
        if self.task_space is not None and not isinstance(self.task_space,
                                                          (PlanarArm, SerialArm)):
            raise TdmpError(f"Task task_space: expected a tdmp.PlanarArm, a tdmp.SerialArm "
                            f"or None, got {type(self.task_space).__name__}")
        if isinstance(self.obstacles, (list, tuple)) and any(
                isinstance(it, AffineObstacle) for it in self.obstacles):
            for i, item in enumerate(self.obstacles):
                if not isinstance(item, AffineObstacle):
                    continue
                if item.query_dim != self.query_dim:
                    raise TdmpError(f"Task obstacles[{i}]: the AffineObstacle's maps take "
                                    f"{item.query_dim} query value(s), the query has "
                                    f"{self.query_dim}")
                smallest = item.smallest_radius(self.query_bounds)
                if smallest is not None and smallest <= 0:
                    raise TdmpError(f"Task obstacles[{i}]: the AffineObstacle's radius comes "
                                    f"down to {smallest:.4g} within the query bounds; it "
                                    f"must stay > 0")
            self.obstacles = AffineObstacleList(self.obstacles)
        if not callable(self.obstacles):
            self.obstacles = self._check_obstacles(self.obstacles)
        if (isinstance(self.task_space, SerialArm) and not self.task_space.n_spheres
                and self.has_obstacles):
            raise TdmpError("Task: the serial arm has no collision spheres (its URDF gives no "
                            "collision geometry), so nothing of it can keep clear of the "
                            "obstacles")
        if self.cost is None:
            self.cost = TaskCost()
        elif not isinstance(self.cost, TaskCost):
            raise TdmpError(f"Task cost: expected a tdmp.TaskCost, got "
                            f"{type(self.cost).__name__}")

    def _check_orientations(self) -> None:
        given = [self.start_orientation is not None, self.goal_orientation is not None]
        if not any(given):
            return
        if not all(given):
            missing = "goal_orientation" if given[0] else "start_orientation"
            raise TdmpError(f"Task {missing}: a pose task needs both start_orientation and "
                            f"goal_orientation (unit quaternions (w, x, y, z), or functions "
                            f"of the query)")
        if self.task_space is not None:
            raise TdmpError("Task goal_orientation: with an arm the movement is in joint "
                            "space; give the tip's orientation to the goal instead, "
                            "goal=tdmp.InverseKinematicsGoal(arm, target, orientation=...)")
        for name in ("start_orientation", "goal_orientation"):
            value = getattr(self, name)
            if not callable(value):
                value = ConstantMap(as_quaternions(value, f"Task {name}", ndim=1))
            setattr(self, name, value)
        if isinstance(self.start, ConstantMap) and self.start.value.size != 3:
            raise TdmpError(f"Task start: a pose task's start is the 3-D position, got "
                            f"{self.start.value.size} values")

    @property
    def is_pose(self) -> bool:
        """Whether the movement is a pose (3-D position and orientation)."""
        return self.start_orientation is not None

    def start_orientation_for(self, q) -> np.ndarray:
        """Start orientation at query ``q``: a unit quaternion (w, x, y, z)."""
        return self._orientation("start_orientation", q)

    def goal_orientation_for(self, q) -> np.ndarray:
        """Goal orientation at query ``q``: a unit quaternion (w, x, y, z)."""
        return self._orientation("goal_orientation", q)

    def _orientation(self, name: str, q) -> np.ndarray:
        function = getattr(self, name)
        if function is None:
            raise TdmpError(f"Task {name}: this task has no orientation (not a pose task)")
        value = call_user_function(function, self._query(q), f"Task {name}")
        try:
            return as_quaternions(value, f"Task {name}", ndim=1)
        except TdmpError as exc:
            raise TdmpError(str(exc).replace(f"Task {name}",
                                             f"Task {name} at query {format_point(q)}", 1)
                            ) from None

    def position_task(self) -> Task:
        """The task without its orientation: what the position of a pose task must do (the
        task itself when it is no pose task)."""
        if not self.is_pose:
            return self
        return dataclasses.replace(self, start_orientation=None, goal_orientation=None)

    @property
    def query_dim(self) -> int:
        return self.query_bounds.shape[0]

    @property
    def space(self):
        """The task space: the arm, or :class:`tdmp.problem.constraints.PointSpace` (the
        movement's own positions) without one."""
        if self.task_space is not None:
            return self.task_space
        return PointSpace(self.workspace_dim)

    @property
    def workspace_dim(self) -> int:
        """2 (the plane) or 3: an arm's workspace, or without an arm the movement's own
        dimension (known from the demonstrations once the task is in a :class:`Problem`,
        else from a constant start or the obstacles; 2 if nothing tells)."""
        if self.task_space is not None:
            return self.task_space.workspace_dim
        dim = self._movement_dim()
        if dim is None and not callable(self.obstacles) and self.obstacles:
            dim = self.obstacles[0].dim
        return 2 if dim is None else dim

    def _movement_dim(self) -> int | None:
        """Without an arm, the movement's dimension where it is known already."""
        if self._dim is not None:
            return self._dim
        if isinstance(self.start, ConstantMap):
            return self.start.value.size
        return None

    def _check_obstacles(self, obstacles, where: str = "Task obstacles") -> list[Obstacle]:
        if self.task_space is not None:
            return check_obstacles(obstacles, self.task_space.workspace_dim, where)
        dim = self._movement_dim()
        if dim not in (None, 2, 3) and not isinstance(obstacles, Obstacle) and \
                hasattr(obstacles, "__len__") and len(obstacles):
            raise TdmpError(f"{where}: without a task_space the movement itself keeps clear "
                            f"of the obstacles, so it must be 2-D or 3-D, but it is {dim}-D; "
                            f"for joint-space movements give a tdmp.PlanarArm or "
                            f"tdmp.SerialArm as the task_space")
        source = "the demonstrations are" if self._dim is not None else "the start is"
        return check_obstacles(obstacles, dim, where,
                               dim_reason=f"{source} {dim}-D; without a task_space the "
                                          f"obstacles have the movement's dimension")

    def _query(self, q) -> np.ndarray:
        return as_float_array(q, "query", shape=(self.query_dim,))

    def _checked_queries(self, queries) -> bool:
        """Whether ``queries`` is already what :meth:`_query` makes of each row (a finite
        float64 array of rows of ``query_dim`` values), so its rows need no check."""
        return (type(queries) is np.ndarray and queries.dtype == np.float64
                and queries.ndim == 2 and queries.shape[1] == self.query_dim
                and bool(np.isfinite(queries).all()))

    def points_for(self, function, queries, name: str) -> np.ndarray:
        """``function`` (the task's start or goal) at every query: shape (n, d), each row as
        :meth:`start_for` / :meth:`goal_for` gives it.

        A constant or a :class:`AffineMap` on validated queries is evaluated without
        checking every query and value again (the same arithmetic row by row, so the same
        numbers): a single-query ``generate`` spent a fifth of its time there. A plain
        function's values are checked together when they are arrays of one shape. An
        :class:`tdmp.InverseKinematicsGoal` solves the queries it has not seen in one batch
        (:meth:`tdmp.InverseKinematicsGoal.solve_many`).
        """
        queries = np.atleast_2d(queries)
        kind = type(function)
        checked = self._checked_queries(queries)
        plain = checked and kind in (ConstantMap, AffineMap)
        if plain and kind is ConstantMap:
            # validated when the task was made
            value = function.value
            if value.ndim == 1 and (self._dim is None or value.size == self._dim):
                return np.repeat(value[None], len(queries), axis=0)
        elif plain:
            values = np.array([function.matrix @ q + function.offset for q in queries])
            if (values.ndim == 2 and (self._dim is None or values.shape[1] == self._dim)
                    and np.isfinite(values).all()):
                return values
        elif checked and kind is InverseKinematicsGoal:
            # one batch of inverse kinematics for every query not solved before (each
            # query's goal is the one it gets alone)
            values = function.solve_many(queries)
            if self._dim is None or values.shape[1:] == (self._dim,):
                return values
        elif checked and callable(function):
            # a plain function: called on every query, its values checked at once when they
            # are arrays of numbers of one shape (as :meth:`_validated` would pass them)
            raw = [call_user_function(function, q, f"Task {name}") for q in queries]
            if all(type(v) is np.ndarray and v.dtype.kind in "fiu" and v.shape == raw[0].shape
                   for v in raw):
                values = np.array(raw, dtype=float)
                if (values.ndim == 2 and (self._dim is None or values.shape[1] == self._dim)
                        and np.isfinite(values).all()):
                    return values
            return np.array([self._validated(v, name, q) for v, q in zip(raw, queries)])
        # anything else (or a value to refuse): query by query, with their messages
        each = self.start_for if name == "start" else self.goal_for
        return np.array([each(q) for q in queries])

    def start_for(self, q) -> np.ndarray:
        """DMP start for query ``q``, validated: shape (d,)."""
        return self._validated(call_user_function(self.start, self._query(q), "Task start"),
                               "start", q)

    def goal_for(self, q) -> np.ndarray | None:
        """DMP goal for query ``q`` (``None`` when the goal is regressed)."""
        if self.goal is None:
            return None
        return self._validated(call_user_function(self.goal, self._query(q), "Task goal"),
                               "goal", q)

    def _validated(self, value, name: str, q) -> np.ndarray:
        # The query goes into the message only on failure: formatting it for every call
        # cost more than the call itself on dense query grids.
        try:
            value = as_float_array(value, f"Task {name}", ndim=1)
        except TdmpError as exc:
            raise TdmpError(str(exc).replace(f"Task {name}",
                                             f"Task {name} at query {format_point(q)}", 1)
                            ) from None
        if self._dim is not None and value.shape != (self._dim,):
            raise TdmpError(f"Task {name} at query {format_point(q)}: has shape "
                            f"{value.shape}, the demonstrations are {self._dim}-D")
        return value

    def obstacles_for(self, q) -> list[Obstacle]:
        """The obstacles at query ``q`` (a function's evaluated once per query: it is taken
        to be a function of the query alone)."""
        if not callable(self.obstacles):
            return self.obstacles
        return self._remembered_obstacles([self._query(q)])[0]

    def obstacles_for_each(self, queries) -> list[list[Obstacle]]:
        """:meth:`obstacles_for` at every query (rows of ``queries``), the queries checked
        once as an array instead of one by one (a grid check asks for thousands)."""
        if not callable(self.obstacles):
            return [self.obstacles for _ in range(len(queries))]
        checked = self._checked_queries(queries)
        return self._remembered_obstacles(queries if checked
                                          else [self._query(q) for q in queries])

    def _remembered_obstacles(self, queries) -> list[list[Obstacle]]:
        """The obstacle function's result at checked queries, each query's kept (up to
        ``OBSTACLE_MEMORY`` queries; asked again when the function is replaced); every
        caller gets its own list."""
        function, seen = self._obstacles_seen
        if function is not self.obstacles:
            seen = {}
            self._obstacles_seen = (self.obstacles, seen)
        found = []
        for q in queries:
            key = q.tobytes()
            if key not in seen:
                if len(seen) >= OBSTACLE_MEMORY:
                    seen.clear()
                seen[key] = self._evaluated_obstacles(np.array(q))
            found.append(list(seen[key]))
        return found

    def _evaluated_obstacles(self, q: np.ndarray) -> list[Obstacle]:
        """The obstacle function's checked result at query ``q``."""
        found = call_user_function(self.obstacles, q, "Task obstacles")
        try:
            return self._check_obstacles(found, "Task obstacles")
        except TdmpError as exc:
            detail = str(exc).replace("Task obstacles", "obstacles", 1)
            what = ("the obstacles there are" if isinstance(self.obstacles,
                                                            AffineObstacleList)
                    else "the function's result is")
            raise TdmpError(f"Task obstacles at query {format_point(q)}: {what} not "
                            f"valid ({detail})") from None

    def to_task_space(self, trajectories) -> np.ndarray:
        """The task-space path: (..., T, 2), or (..., T, 3) with a serial arm (its tip);
        the movement itself without an arm (a pose task's poses (..., T, 7): their
        positions)."""
        trajectories = np.asarray(trajectories, dtype=float)
        if self.task_space is None:
            if self.is_pose and trajectories.shape[-1:] == (7,):
                return trajectories[..., :3]   # a pose's position
            return trajectories
        return self.task_space.forward(trajectories)

    def constraint_rows(self, q) -> ConstraintRows:
        """The rows the solvers constrain at query ``q`` (:mod:`tdmp.problem.constraints`)."""
        return ConstraintRows(self.space, self.obstacles_for(q), self.clearance)

    def clearance_profile(self, queries, trajectories, *, between_samples: bool = True,
                          care: float | None = None) -> np.ndarray:
        """Signed distance to the nearest obstacle near every sample: shape (n, T).

        A movement is the polyline through its samples (in the DMP's space: straight
        segments of the point's path, or of the joint angles for an arm). With
        ``between_samples`` (default) sample k's value is the smallest distance on the
        movement from sample k to sample k + 1, both included (the last sample: its own;
        :mod:`tdmp.geometry.polyline`: exact for a point's path; for an arm a lower bound
        on the swept collision points, :mod:`tdmp.robots.swept`), so the profile's minimum
        is the movement's; without it, the distance at the sample alone.

        With a serial arm this is the whole arm's: the nearest collision sphere's distance
        (:meth:`tdmp.SerialArm.clearance`).

        Parameters
        ----------
        queries : array_like, shape (n, k)
        trajectories : array_like, shape (n, T, d)
            In DMP space. Without obstacles the profile is +inf.
        between_samples : bool
        care : float, optional
            For an arm: values below this are bounded tightly on every segment (by default
            only near each movement's smallest one; elsewhere they are valid, looser lower
            bounds). A point's path is exact everywhere.
        """
        return self._clearance_along(queries, trajectories, between_samples, care)[0]

    def clearance_points(self, queries, trajectories) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`clearance_profile` (between samples) and where each value is attained, as
        fractional sample positions (n, T) in [k, k + 1] (for an arm, where its joint-space
        segment's bound is attained: :func:`tdmp.robots.swept.swept_clearance_profile`)."""
        return self._clearance_along(queries, trajectories, True, None)

    def constraint_points(self, queries, trajectories) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`constraint_profile` (between samples) and where each value is attained
        (:meth:`clearance_points`; a joint limit's, at its sample)."""
        profile, where = self.clearance_points(queries, trajectories)
        if not self.has_limits:
            return profile, where
        limits = self.clearance + self.limit_margin(trajectories)
        nearer = limits < profile
        samples = np.broadcast_to(np.arange(profile.shape[1], dtype=float), profile.shape)
        return np.where(nearer, limits, profile), np.where(nearer, samples, where)

    def _clearance_along(self, queries, trajectories, between_samples, care):
        from ..geometry.polyline import min_distance_along
        from ..robots.swept import swept_clearance_profile

        queries = as_float_array(queries, "queries", ndim=2)
        trajectories = as_float_array(trajectories, "trajectories", ndim=3)
        if len(queries) != len(trajectories):
            raise TdmpError(f"clearance: {len(queries)} queries but {len(trajectories)} "
                            f"trajectories")
        samples = np.broadcast_to(np.arange(trajectories.shape[1], dtype=float),
                                  trajectories.shape[:2])
        arm = self.task_space
        if arm is not None:
            arm.joint_array(trajectories)
            if not between_samples:
                if isinstance(arm, SerialArm):
                    if not callable(self.obstacles):
                        return arm.clearance(trajectories, self.obstacles), samples
                    return np.stack([arm.clearance(path, obstacles) for obstacles, path
                                     in zip(self.obstacles_for_each(queries), trajectories)]
                                    ), samples
            else:
                shared = not callable(self.obstacles)
                obstacles = (self.obstacles if shared
                             else self.obstacles_for_each(queries))
                return swept_clearance_profile(arm, trajectories, obstacles, shared=shared,
                                               care=care, positions=True)
        paths = self.to_task_space(trajectories)
        if paths.shape[-1] != self.workspace_dim and self.has_obstacles:
            raise TdmpError(f"clearance: the obstacles are {self.workspace_dim}-D, but the "
                            f"task-space paths have {paths.shape[-1]} dimensions")
        if not between_samples:
            if not callable(self.obstacles):   # the same obstacles everywhere: one batched call
                return min_signed_distance(self.obstacles, paths), samples
            return min_signed_distance_each(self.obstacles_for_each(queries),
                                            paths), samples
        if not callable(self.obstacles):
            found = min_distance_along(self.obstacles, paths)
        else:
            found = min_distance_along(self.obstacles_for_each(queries), paths, each=True)
        return found.values, found.positions

    def task_goal_error(self, queries, trajectories) -> np.ndarray | None:
        """How far each movement's task-space end (an arm's tip) is from the task cost's
        ``task_goal(q)``: shape (n,), None without a task_goal."""
        if self.cost.task_goal is None:
            return None
        queries = as_float_array(queries, "queries", ndim=2)
        ends = self.to_task_space(np.asarray(trajectories, dtype=float)[:, -1:])[:, 0]
        return np.linalg.norm(ends - self.task_goals(queries), axis=1)

    def task_goals(self, queries) -> np.ndarray:
        """The task cost's ``task_goal(q)`` of each query: shape (n, workspace_dim)."""
        if not len(queries):
            return np.zeros((0, self.workspace_dim))
        return np.stack([self.cost.task_goal_for(q) for q in queries])

    @property
    def reaches_task_goal(self) -> bool:
        """Whether the end configuration can be moved onto ``task_goal(q)``
        (:mod:`tdmp.problem.goal_reach`): an arm, ``goal=None`` and a
        ``TaskCost(task_goal=...)``."""
        return (self.goal is None and self.task_space is not None
                and self.cost.task_goal is not None)

    def reached_goals(self, queries, goals) -> np.ndarray:
        """Regressed end configurations ``goals`` (n, d) at ``queries`` moved onto
        ``task_goal(q)`` (:func:`tdmp.problem.goal_reach.reached_goals`)."""
        from .goal_reach import reached_goals

        if not self.reaches_task_goal:
            raise TdmpError("Task.reached_goals: needs an arm, goal=None and a "
                            "TaskCost(task_goal=...)")
        return reached_goals(self.task_space, goals, self.task_goals(queries))

    @property
    def has_limits(self) -> bool:
        """Whether the task space has joint limits (a serial arm)."""
        return has_joint_limits(self.space)

    def limit_margin(self, trajectories) -> np.ndarray:
        """How far every sample is inside the joint limits (radians; negative outside):
        shape (..., T) of trajectories (..., T, d), +inf without limits."""
        trajectories = as_float_array(trajectories, "trajectories")
        if not self.has_limits:
            return np.full(trajectories.shape[:-1], np.inf)
        space = self.space
        if trajectories.ndim < 1 or trajectories.shape[-1] != len(space.lower):
            raise TdmpError(f"trajectories: expected {len(space.lower)} joints in the last "
                            f"axis, got shape {trajectories.shape}")
        return np.minimum(trajectories - space.lower, space.upper - trajectories).min(axis=-1)

    def constraint_profile(self, queries, trajectories, *, between_samples: bool = True,
                           care: float | None = None) -> np.ndarray:
        """What verification checks, per sample (n, T): the clearance profile
        (:meth:`clearance_profile`, between samples by default), and where a joint is nearer
        to its limit than that, ``clearance + margin`` (so the profile is below the
        clearance exactly where an obstacle is too near or a limit is crossed; the joints
        move linearly between samples, so the samples' limit margins are the movement's)."""
        profile = self.clearance_profile(queries, trajectories,
                                         between_samples=between_samples, care=care)
        if self.has_limits:
            profile = np.minimum(profile, self.clearance + self.limit_margin(trajectories))
        return profile

    @property
    def has_obstacles(self) -> bool:
        """Whether any query can have obstacles (a callable counts as yes)."""
        return callable(self.obstacles) or bool(self.obstacles)

    def min_clearance(self, queries, trajectories) -> np.ndarray:
        """Smallest signed distance to any obstacle along each movement, between its samples
        too (shape (n,); :meth:`clearance_profile`); +inf with none."""
        return self.clearance_profile(queries, trajectories).min(axis=1)


@dataclass
class Problem:
    """A DMP, a task and the demonstrations to generalise from.

    Parameters
    ----------
    dmp : DMP
        Shared DMP settings; sample times come from the demonstrations.
    task : Task
    demos : Demonstrations
    warn : bool
        Warn (:class:`tdmp.DemonstrationWarning`, one line per kind) about demonstrations
        that contradict the task: a start or end away from the task's start or goal at their
        query (by more than 2 % of their path length), or a movement that comes within the
        clearance, between samples too (:func:`tdmp.problem.feasibility.demonstration_warnings`).
        Nothing is refused for it: refinement repairs crossing demonstrations.
    """

    dmp: DMP
    task: Task
    demos: Demonstrations
    warn: bool = field(default=True, repr=False, compare=False)
    #: A pose task's position part (the problem itself otherwise), and the orientation's
    #: imitated weights once computed.
    _position: Problem | None = field(default=None, init=False, repr=False, compare=False)
    _orientation_weights: np.ndarray | None = field(default=None, init=False, repr=False,
                                                    compare=False)

    def __post_init__(self):
        for name, kind in (("dmp", DMP), ("task", Task), ("demos", Demonstrations)):
            if not isinstance(getattr(self, name), kind):
                raise TdmpError(f"Problem {name}: expected tdmp.{kind.__name__}, got "
                                f"{type(getattr(self, name)).__name__}")
        self.warn = check_flag(self.warn, "Problem warn")
        if self.task.is_pose:
            self._check_pose()
            return
        self._position = self
        demos, task = self.demos, self.task
        if demos.query_dim != task.query_dim:
            raise TdmpError(f"Problem: demonstrations have {demos.query_dim}-D queries but "
                            f"task query_bounds has {task.query_dim} dimension(s)")
        spatial_terms = (task.has_obstacles or bool(task.cost.via_points)
                         or task.cost.task_goal is not None or task.cost.task_path is not None)
        if task.task_space is None and demos.dim not in (2, 3) and spatial_terms:
            raise TdmpError(f"Problem: demonstrations are {demos.dim}-D and the task has no "
                            f"task_space, but obstacles, via-points and task goals live in "
                            f"the plane or in 3-D; give 2-D or 3-D movements, or an arm as "
                            f"the task_space")
        if (task.task_space is None and not callable(task.obstacles) and task.obstacles
                and task.obstacles[0].dim != demos.dim):
            raise TdmpError(f"Problem: the task's obstacles are {task.obstacles[0].dim}-D but "
                            f"the demonstrations are {demos.dim}-D movements (without a "
                            f"task_space the movement itself keeps clear of them)")
        if task.task_space is not None and demos.dim != task.task_space.n_joints:
            raise TdmpError(f"Problem: demonstrations are {demos.dim}-D but the task's arm has "
                            f"{task.task_space.n_joints} joints")
        ends = []
        for i, q in enumerate(demos.queries):
            start, goal = task.start_for(q), task.goal_for(q)
            for name, value in (("start", start), ("goal", goal)):
                if value is not None and value.shape != (demos.dim,):
                    raise TdmpError(f"Problem: task {name} at demonstration {i} (query "
                                    f"{format_point(q)}) has shape {value.shape}, demonstrations "
                                    f"are {demos.dim}-D")
            ends.append({"start": start,
                         "goal": demos.trajectories[i, -1] if goal is None else goal})
        task._dim = demos.dim
        self._check_ends_clear(ends)
        if self.warn:
            from .feasibility import demonstration_warnings

            for line in demonstration_warnings(self):
                warnings.warn(line, DemonstrationWarning, stacklevel=3)

    def _check_pose(self) -> None:
        """A pose task: the position part is checked as a problem of its own, and every
        demonstrated quaternion must be one."""
        demos = self.demos
        if demos.dim != 7:
            raise TdmpError(f"Problem: the task is a pose task (it has orientations), so its "
                            f"demonstrations are poses (M, T, 7): position (x, y, z), then "
                            f"quaternion (w, x, y, z); {demos.source} has {demos.dim} "
                            f"values per sample")
        as_quaternions(demos.trajectories[..., 3:],
                       f"{demos.source}: trajectories (the quaternion part, entries 3-6)")
        positions = Demonstrations(demos.queries, demos.trajectories[..., :3], demos.times,
                                   source=demos.source)
        self._position = Problem(self.dmp, self.task.position_task(), positions,
                                 warn=self.warn)
        for q in demos.queries:   # the orientation functions answer at every demonstration
            self.task.start_orientation_for(q)
            self.task.goal_orientation_for(q)
        self.task._dim = 3

    @property
    def is_pose(self) -> bool:
        """Whether the movements are poses (3-D position, then quaternion (w, x, y, z))."""
        return self.task.is_pose

    @property
    def position_problem(self) -> Problem:
        """The problem of the positions: for a pose task, its 3-D position movements and the
        task without orientation (what every regression and refinement fits); otherwise the
        problem itself."""
        return self._position

    @property
    def orientation_dmp(self):
        """The orientation's :class:`tdmp.QuaternionDMP` (the DMP's settings, one phase and
        basis with the position); ``None`` for a problem without orientation."""
        if not self.is_pose:
            return None
        from ..pose.quaternion_dmp import QuaternionDMP

        return QuaternionDMP(**self.dmp.get_params())

    def orientation_weights(self) -> np.ndarray:
        """Orientation weights imitating each demonstration (M, 3, n_basis), computed once."""
        if not self.is_pose:
            raise TdmpError("orientation_weights: this problem has no orientation")
        if self._orientation_weights is None:
            self._orientation_weights = self.orientation_dmp.imitate(
                self.demos.times, self.demos.trajectories[..., 3:])
        return self._orientation_weights.copy()

    def start_orientations(self, queries) -> np.ndarray:
        """Start orientations (n, 4) of a pose task for each query."""
        return np.array([self.task.start_orientation_for(q) for q in np.atleast_2d(queries)])

    def goal_orientations(self, queries) -> np.ndarray:
        """Goal orientations (n, 4) of a pose task for each query."""
        return np.array([self.task.goal_orientation_for(q) for q in np.atleast_2d(queries)])

    def _check_ends_clear(self, ends: list[dict]) -> None:
        """Refuse a demonstration whose start or goal (``ends``, per demonstration) lies
        within the clearance of an obstacle or beyond a joint limit: no movement can begin
        or end there, and a fit would quietly stop short. Task-space goals and via-points
        must have the task space's dimension."""
        task, demos = self.task, self.demos
        dim = task.workspace_dim
        for i, q in enumerate(demos.queries):
            points = []
            if task.cost.task_goal is not None:
                points.append(("task_goal", task.cost.task_goal_for(q)))
            points += [("via point", p) for _, p in task.cost.via_points_for(q)]
            if task.cost.task_path is not None:
                path = task.cost.task_path_for(q, demos.times.size)
                points.append(("task_path", path[0]))
            for name, point in points:
                if point.shape != (dim,):
                    raise TdmpError(f"Problem: the TaskCost {name} at demonstration {i} "
                                    f"(query {format_point(q)}) has {point.size} coordinates; "
                                    f"the task space is {dim}-D")
        for i, (q, points) in enumerate(zip(demos.queries, ends)):
            for name, point in points.items():
                config = np.asarray(point, dtype=float)[None, None]
                verb = "begin" if name == "start" else "end"
                margin = float(task.limit_margin(config)[0, 0])
                if margin < 0:
                    raise TdmpError(f"Problem: the {name} of demonstration {i} (query "
                                    f"{format_point(q)}) is beyond a joint limit (by "
                                    f"{-margin:.3g} rad): no movement can {verb} there")
                if not task.has_obstacles:
                    continue
                distance = float(task.clearance_profile(q[None], config,
                                                        between_samples=False)[0, 0])
                if distance < task.clearance:
                    raise TdmpError(f"Problem: the {name} of demonstration {i} (query "
                                    f"{format_point(q)}) is {distance:.3g} from an obstacle, "
                                    f"inside the clearance {task.clearance:g}: no movement "
                                    f"can {verb} there")

    @property
    def times(self) -> np.ndarray:
        return self.demos.times

    def demo_weights(self) -> np.ndarray:
        """DMP weights imitating each demonstration: shape (M, d, n_basis); for a pose task
        (M, 6, n_basis), the position rows then the orientation rows (as
        :meth:`tdmp.CartesianDMP.imitate`)."""
        if self.is_pose:
            return np.concatenate([self._position.demo_weights(),
                                   self.orientation_weights()], axis=1)
        return self.dmp.imitate(self.demos.times, self.demos.trajectories)

    def starts(self, queries) -> np.ndarray:
        """Task starts for each query: shape (n, d)."""
        return self.task.points_for(self.task.start, queries, "start")

    def goals(self, queries) -> np.ndarray | None:
        """Task goals for each query (shape (n, d)), or ``None`` when goals are regressed."""
        if self.task.goal is None:
            return None
        return self.task.points_for(self.task.goal, queries, "goal")
