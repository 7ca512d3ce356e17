"""How a task's start, goal and obstacles depend on the query, read from the functions as
written: the structure the clearance certificate needs, without declarations.

A plain function of the query (``goal=lambda q: np.array([q[0], q[1]])``, ``obstacles=lambda
q: [tdmp.Circle(center=(q[2], 4.5), radius=q[3])]``) is run once on a symbolic query: an
object array of CasADi SX scalars, which indexing, slicing, arithmetic with numbers and numpy
arrays, ``@`` and numpy's elementwise functions (``np.sin``, ``np.sqrt``, ...) pass through.
The obstacles are made while :func:`tdmp.geometry.shapes.recording_fields` is on, so that
they keep their fields as the expressions given. Then:

- **affine** (the expression's Jacobian does not depend on the query, decided exactly by
  CasADi's expression graph): the function is an :class:`tdmp.AffineMap`, an obstacle an
  :class:`tdmp.AffineObstacle`, exactly what a declaration would give;
- **otherwise** the function is a :class:`tdmp.Lipschitz` one, its constant the largest norm
  of its Jacobian over the query box, bounded by interval arithmetic on the Jacobian's
  expression (:mod:`tdmp.util.intervals`) over a split of the box (for an obstacle: how fast
  its center, a capsule's ends and its radius move, which bounds how fast its signed
  distance to any point does). ``np.minimum``, ``np.maximum``, ``np.clip`` of a value and
  ``abs`` are continuous, and bounded through (a + b -+ |a - b|) / 2 and sign in [-1, 1].

Only continuous functions are traced: a step (floor, ``%``, ``//``, ``np.round``,
``np.sign``, a comparison, ``np.where``) has a derivative of 0 almost everywhere, which says
nothing of its jump. Every traced function, and every affine map read from one, is checked
against the function itself at the query box's center, its corners (up to 8 query
dimensions) and 16 further queries: a function that computes something else on symbols than
on numbers is not traced. A function that cannot be traced gets its reason, naming it: it
branches on the query's value (an ``if``, Python's ``min`` or ``max``), is not continuous,
turns the query into numbers (``float(q[0])``, ``np.asarray(q, float)`` or ``math.sin``, which
give nan on a symbol), calls what does not take CasADi symbols (scipy), gives nan or
infinity on numbers, has a derivative without a finite bound over the box, or moves an
obstacle's field other than its center and radius (a box's size or angle).
:class:`tdmp.AffineMap`, :class:`tdmp.Lipschitz` and :class:`tdmp.AffineObstacle` remain the
way to declare those.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from ..geometry.ellipse import Ellipse
from ..geometry.shapes import Box, Capsule, Circle, Obstacle, Sphere, recording_fields
from ..util.intervals import UnsupportedOperation, interval_bounds, split_box
from ..util.validation import TdmpError, exception_line, format_point
from .query_maps import AffineMap, AffineObstacle, AffineObstacleList, ConstantMap, Lipschitz

__all__ = ["DeclaredTask", "declared_task", "traced_map", "traced_obstacles"]

#: Boxes the query box is split into for the interval bound of a Jacobian, at most.
SPLIT_BOXES = 256
#: Further queries (besides the center and the corners) where a traced function is compared
#: with the function itself.
CHECK_QUERIES = 16
#: Relative agreement required there.
AGREEMENT = 1e-9

#: The fields of each kind of obstacle that may move with the query (and, of those, which an
#: AffineObstacle can move).
MOVABLE = {Circle: ("center", "radius"), Sphere: ("center", "radius"), Box: ("center",),
           Ellipse: ("center",), Capsule: ("start", "end", "radius")}
AFFINE_MOVABLE = {Circle: ("center", "radius"), Sphere: ("center", "radius"),
                  Box: ("center",), Ellipse: ("center",)}


class Untraceable(ValueError):
    """A function of the query whose structure could not be read (the message says why)."""


@dataclasses.dataclass(frozen=True)
class DeclaredTask:
    """A task's start, goal and obstacles in the forms the certificate reads.

    Attributes
    ----------
    start, goal : ConstantMap, AffineMap, Lipschitz or None
        ``goal`` is None where the goal is regressed.
    obstacles : list, AffineObstacleList or Lipschitz
    traced : tuple of str
        What was read from plain functions (``"goal: affine"``, ``"obstacles: Lipschitz
        1.41"``); empty where everything was declared.
    reason : str
        Why the task has no such form ("" when it has): the function and what stopped its
        tracing.
    """

    start: object = None
    goal: object = None
    obstacles: object = None
    traced: tuple = ()
    reason: str = ""


def _symbolic_query(k: int):
    import casadi as ca

    symbol = ca.SX.sym("q", k)
    return symbol, np.array([symbol[i] for i in range(k)], dtype=object)


def _expression(value, what: str):
    """A value made from the symbolic query, as one SX column."""
    import casadi as ca

    if isinstance(value, ca.MX):
        raise Untraceable(f"{what} is a CasADi MX expression (SX or numpy arithmetic traces)")
    if isinstance(value, (ca.SX, ca.DM)):
        return ca.vec(ca.SX(value))
    if value is None or isinstance(value, (str, bytes, dict)):
        raise Untraceable(f"{what} is a {type(value).__name__} on a symbolic query, not "
                          f"numbers")
    try:
        entries = np.asarray(value, dtype=object).ravel()
        parts = [ca.SX(entry) for entry in entries]
    except (TypeError, ValueError, NotImplementedError, RuntimeError) as exc:
        raise Untraceable(f"{what} is not made of numbers and the query "
                          f"({exception_line(exc)})") from None
    return ca.vertcat(*parts) if parts else ca.SX(0, 1)


#: CasADi operations at which an expression may jump: its derivative says nothing of how
#: it moves across them (floor, %, //, np.round and np.sign are steps; a comparison or
#: np.where switches).
STEPS = ("OP_FLOOR", "OP_CEIL", "OP_SIGN", "OP_COPYSIGN", "OP_FMOD", "OP_REMAINDER", "OP_LT",
         "OP_LE", "OP_EQ", "OP_NE", "OP_NOT", "OP_AND", "OP_OR", "OP_IF_ELSE_ZERO")


def _check_continuous(expression, symbol, what: str) -> None:
    """Refuse an expression that uses a step (:data:`STEPS`): neither its Jacobian nor an
    interval bound on it bounds how far it moves."""
    import casadi as ca

    steps = {getattr(ca, name): name[3:].lower() for name in STEPS if hasattr(ca, name)}
    function = ca.Function("steps", [symbol], [expression])
    for k in range(function.n_instructions()):
        found = steps.get(function.instruction_id(k))
        if found is not None:
            raise Untraceable(f"{what} is not continuous in the query (it uses the operation "
                              f"{found}: floor, %, //, np.round, np.sign, a comparison or "
                              f"np.where), so no bound follows from its derivative")


def _called(function, symbolic, name: str):
    """``function(symbolic)``, its failure as the reason it cannot be traced."""
    try:
        with recording_fields(), np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return function(symbolic)
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:  # anything the user's code raises on a symbol
        text = str(exc)
        if "truth value" in text:
            raise Untraceable(f"the task's {name} branches on the query's value (an if, "
                              f"Python's min or max, np.clip of the whole query)") from None
        if "to_int" in text or "integer" in text.lower():
            raise Untraceable(f"the task's {name} turns the query into an integer") from None
        raise Untraceable(f"the task's {name} does not take a symbolic query "
                          f"({exception_line(exc)})") from None


def _check_queries(bounds: np.ndarray) -> np.ndarray:
    """The box's center, its corners (up to 8 dimensions) and further fixed queries."""
    k = len(bounds)
    low, high = bounds[:, 0], bounds[:, 1]
    points = [0.5 * (low + high)]
    if k <= 8:
        corners = np.array(np.meshgrid(*bounds, indexing="ij")).reshape(k, -1).T
        points.extend(corners)
    unit = np.random.default_rng(0).random((CHECK_QUERIES, k))
    points.extend(low + unit * (high - low))
    return np.array(points)


#: Why a traced value is nan: what the function does to the query (float(), np.asarray(q,
#: float) and math.* give nan on a symbol).
NUMBERS_FROM_SYMBOLS = ("the query into numbers (float(q[i]), np.asarray(q, dtype=float) or "
                        "math functions give nan on a symbolic query)")


def _disagreement(traced, actual) -> str:
    traced = np.asarray(traced, dtype=float).ravel()
    try:
        actual = np.asarray(actual, dtype=float).ravel()
    except (TypeError, ValueError):
        return "it does not give numbers on a number query"
    if not np.all(np.isfinite(actual)):
        return "it gives nan or infinity there (on numbers)"
    if traced.shape != actual.shape:
        return f"{traced.size} values on a symbolic query, {actual.size} on numbers"
    if not np.all(np.isfinite(traced)):
        return f"it turns {NUMBERS_FROM_SYMBOLS}"
    if np.any(np.abs(traced - actual) > AGREEMENT * (1.0 + np.abs(actual))):
        return (f"on a symbolic query it computes something else than on numbers "
                f"({format_point(traced)} against {format_point(actual)})")
    return ""


def _kinks_as_absolute_values(expression, symbol):
    """The same expression with min(a, b) and max(a, b) written (a + b -+ |a - b|) / 2: the
    same function, whose derivative is bounded through sign(a - b) in [-1, 1] (CasADi's
    derivative of fmin divides one truth value by a sum of two, which no interval bound
    keeps finite at the kink)."""
    import casadi as ca

    function = ca.Function("kinks", [symbol], [ca.densify(expression)])
    work = [None] * function.sz_w()
    outputs = [None] * expression.numel()
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        inputs, targets = function.instruction_input(k), function.instruction_output(k)
        if op == ca.OP_INPUT:
            work[targets[0]] = symbol[inputs[1]]
        elif op == ca.OP_CONST:
            work[targets[0]] = ca.SX(function.instruction_constant(k))
        elif op == ca.OP_OUTPUT:
            outputs[targets[1]] = work[inputs[0]]
        elif op in (ca.OP_FMIN, ca.OP_FMAX):
            a, b = work[inputs[0]], work[inputs[1]]
            sign = -1.0 if op == ca.OP_FMIN else 1.0
            work[targets[0]] = 0.5 * (a + b + sign * ca.fabs(a - b))
        else:
            try:
                work[targets[0]] = (ca.SX.unary(op, work[inputs[0]]) if len(inputs) == 1
                                    else ca.SX.binary(op, work[inputs[0]], work[inputs[1]]))
            except Exception as exc:  # an operation SX cannot rebuild (a call, ...)
                raise Untraceable(f"an expression of the query uses an operation the tracer "
                                  f"cannot bound ({exception_line(exc)})") from None
    return ca.reshape(ca.vertcat(*outputs), expression.shape)


def _lipschitz_bound(expression, symbol, bounds: np.ndarray, what: str) -> float:
    """The largest spectral norm of the Jacobian of ``expression`` (min and max rewritten,
    :func:`_kinks_as_absolute_values`) over the box, bounded from above: over each part of a
    split of the box, the norm of the matrix of its entries' largest magnitudes (interval
    bounds)."""
    import casadi as ca

    jacobian = ca.jacobian(_kinks_as_absolute_values(expression, symbol), symbol)
    function = ca.Function("jacobian", [symbol], [ca.densify(jacobian)])
    pieces = max(1, int(np.floor(SPLIT_BOXES ** (1.0 / len(bounds)) + 1e-9)))
    low, high = split_box(bounds, pieces)
    try:
        lower, upper = interval_bounds(function, low, high)
    except UnsupportedOperation as exc:
        raise Untraceable(f"{what} is not affine in the query and uses {exc}, which has no "
                          f"interval bound here") from None
    # |J x| <= M |x| entrywise for M the entries' largest magnitudes, so ||J|| <= ||M||
    rows, columns = jacobian.shape
    largest = np.maximum(np.abs(lower), np.abs(upper)).reshape(len(low), columns, rows)
    with np.errstate(invalid="ignore"):
        norms = [np.linalg.norm(m, 2) if np.all(np.isfinite(m)) else np.inf
                 for m in largest]
    constant = float(max(norms)) * (1.0 + 1e-12)
    if not np.isfinite(constant):
        raise Untraceable(f"{what} is not affine in the query and its derivative has no "
                          f"finite bound over the query box")
    return constant


def _affine(expression, symbol, bounds: np.ndarray) -> AffineMap | None:
    """``expression`` (continuous: :func:`_check_continuous`) as an AffineMap of the query,
    or None where its Jacobian depends on the query (decided on CasADi's expression graph,
    exactly). The offset is taken at the box's center (the expression need not be defined
    at q = 0)."""
    import casadi as ca

    jacobian = ca.jacobian(expression, symbol)
    if ca.depends_on(jacobian, symbol):
        return None
    center = bounds.mean(axis=1)
    evaluate = ca.Function("affine", [symbol], [ca.densify(jacobian), expression])
    matrix, value = (np.array(v, dtype=float) for v in evaluate(center))
    offset = value.ravel() - matrix @ center
    if not (np.all(np.isfinite(matrix)) and np.all(np.isfinite(offset))):
        raise Untraceable("an affine expression of the query is not finite at the query "
                          "box's center")
    return AffineMap(matrix, offset)


def _numbers(function, q, name: str):
    """The user's function on a number query (its failure as the reason)."""
    try:
        with np.errstate(all="ignore"):
            return function(q.copy())
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:
        raise Untraceable(f"the task's {name} at query {format_point(q)} raised "
                          f"{exception_line(exc)}") from None


def traced_map(function, bounds, dim: int | None, name: str):
    """A start or goal written as a plain function, as an AffineMap or a Lipschitz function.

    Parameters
    ----------
    function : callable
        q (k,) -> (d,).
    bounds : array_like, shape (k, 2)
        The query box.
    dim : int or None
        The movement's dimension, where it is known.
    name : str
        ``"start"`` or ``"goal"`` (for the reasons).

    Returns
    -------
    AffineMap or Lipschitz

    Raises
    ------
    Untraceable
        Why not, naming the function.
    """
    import casadi as ca

    bounds = np.asarray(bounds, dtype=float)
    symbol, symbolic = _symbolic_query(len(bounds))
    expression = _expression(_called(function, symbolic, name), f"the task's {name}")
    if dim is not None and expression.numel() != dim:
        raise Untraceable(f"the task's {name} gives {expression.numel()} values on a symbolic "
                          f"query, the movement is {dim}-D")
    _check_continuous(expression, symbol, f"the task's {name}")
    evaluate = ca.Function("traced", [symbol], [expression])
    checks = _check_queries(bounds)
    values = [_numbers(function, q, name) for q in checks]
    for q, actual in zip(checks, values):
        wrong = _disagreement(np.array(evaluate(q)), actual)
        if wrong:
            raise Untraceable(f"the task's {name} at query {format_point(q)}: {wrong}")
    found = _affine(expression, symbol, bounds)
    if found is not None:
        for q, actual in zip(checks, values):   # the map itself, not only the expression
            wrong = _disagreement(found.matrix @ q + found.offset, actual)
            if wrong:
                raise Untraceable(f"the task's {name} at query {format_point(q)}: its affine "
                                  f"form {wrong}")
        return found
    return Lipschitz(function, _lipschitz_bound(expression, symbol, bounds,
                                                f"the task's {name}"))


def _obstacle_fields(item, index: int):
    """The recorded obstacle's fields as SX columns (None where not given)."""
    if not isinstance(item, Obstacle) or not dataclasses.is_dataclass(item):
        raise Untraceable(f"the task's obstacles[{index}] on a symbolic query is "
                          f"{type(item).__name__}, not a tdmp obstacle")
    return {field.name: _expression(getattr(item, field.name),
                                    f"the task's obstacles[{index}] {field.name}")
            for field in dataclasses.fields(item) if getattr(item, field.name) is not None}


def _moving_fields(item, fields, symbol, index: int) -> list[str]:
    import casadi as ca

    moving = [name for name, value in fields.items() if ca.depends_on(value, symbol)]
    allowed = MOVABLE.get(type(item), ())
    for name in moving:
        if name not in allowed:
            raise Untraceable(f"the task's obstacles[{index}] ({type(item).__name__}): its "
                              f"{name} depends on the query; only centers and radii (a "
                              f"capsule's ends) are traced")
    return moving


def _check_obstacles_traced(checks, actuals, bounds, recorded, symbol) -> None:
    """The traced obstacles against the function's lists ``actuals`` at the queries
    ``checks``: the same kinds in the same order, the same movable fields (the rest are
    checked for numbers: a field made with float(q[i]) is nan on a symbol)."""
    import casadi as ca

    compared = [[n for n in MOVABLE.get(type(item), ()) if n in fields]
                for item, fields in recorded]
    outputs = [fields[n] for (_, fields), names in zip(recorded, compared) for n in names]
    everything = [value for _, fields in recorded for value in fields.values()]
    if not everything:
        return
    center = bounds.mean(axis=1)
    if not all(np.all(np.isfinite(np.array(value)))
               for value in ca.Function("fields", [symbol], everything).call([center])):
        raise Untraceable(f"the task's obstacles turn {NUMBERS_FROM_SYMBOLS}")
    evaluate = ca.Function("traced", [symbol], outputs)
    for q, actual in zip(checks, actuals):
        actual = list(actual) if isinstance(actual, (list, tuple)) else [actual]
        if len(actual) != len(recorded) or any(
                type(a) is not type(item) for a, (item, _) in zip(actual, recorded)):
            raise Untraceable(f"the task's obstacles at query {format_point(q)}: another "
                              f"list of obstacles than on a symbolic query")
        values = iter(evaluate.call([q]))
        for index, (item, names) in enumerate(zip(actual, compared)):
            for name in names:
                wrong = _disagreement(np.array(next(values)),
                                      np.asarray(getattr(item, name), dtype=float))
                if wrong:
                    raise Untraceable(f"the task's obstacles[{index}] {name} at query "
                                      f"{format_point(q)}: {wrong}")


def _check_affine_obstacles(checks, actuals, maps) -> None:
    """The affine maps read for the obstacles' fields against the function's lists
    ``actuals`` at the queries ``checks``."""
    for q, actual in zip(checks, actuals):
        for index, (item, found) in enumerate(zip(actual, maps)):
            for name, affine in found.items():
                wrong = _disagreement(affine.matrix @ q + affine.offset,
                                      np.asarray(getattr(item, name), dtype=float))
                if wrong:
                    raise Untraceable(f"the task's obstacles[{index}] {name} at query "
                                      f"{format_point(q)}: its affine form {wrong}")


def traced_obstacles(function, bounds):
    """An obstacle function written plainly, as an AffineObstacleList or a Lipschitz one.

    Returns
    -------
    AffineObstacleList or Lipschitz

    Raises
    ------
    Untraceable
        Why not, naming the obstacle and its field where one is the cause.
    """

    bounds = np.asarray(bounds, dtype=float)
    symbol, symbolic = _symbolic_query(len(bounds))
    result = _called(function, symbolic, "obstacles")
    if not isinstance(result, (list, tuple)):
        raise Untraceable(f"the task's obstacles on a symbolic query are "
                          f"{type(result).__name__}, not a list of obstacles")
    recorded = [(item, _obstacle_fields(item, i)) for i, item in enumerate(result)]
    moving = [_moving_fields(item, fields, symbol, i) for i, (item, fields)
              in enumerate(recorded)]
    for index, ((_, fields), names) in enumerate(zip(recorded, moving)):
        for n in names:
            _check_continuous(fields[n], symbol, f"the task's obstacles[{index}] {n}")
    checks = _check_queries(bounds)
    actuals = [_numbers(function, q, "obstacles") for q in checks]
    _check_obstacles_traced(checks, actuals, bounds, recorded, symbol)
    maps = [{n: _affine(fields[n], symbol, bounds) for n in names}
            for (_, fields), names in zip(recorded, moving)]
    if all(set(names) <= set(AFFINE_MOVABLE.get(type(item), ()))
           and all(m is not None for m in found.values())
           for (item, _), names, found in zip(recorded, moving, maps)):
        _check_affine_obstacles(checks, actuals, maps)
        shapes = actuals[0]   # the box's center is the first check query
        return AffineObstacleList([
            AffineObstacle(shape, center=found.get("center"), radius=found.get("radius"))
            if found else shape for shape, found in zip(shapes, maps)])
    constant = 0.0
    for index, ((_, fields), names) in enumerate(zip(recorded, moving)):
        rates = {n: _lipschitz_bound(fields[n], symbol, bounds,
                                     f"the task's obstacles[{index}] {n}") for n in names}
        ends = max(rates.get("start", 0.0), rates.get("end", 0.0))
        constant = max(constant, rates.get("center", 0.0) + ends + rates.get("radius", 0.0))
    return Lipschitz(function, constant)


def declared_task(task, dim: int | None = None) -> DeclaredTask:
    """The task's start, goal and obstacles in the forms the certificate reads: declared
    ones as they are, plain functions traced (see the module docstring); ``dim`` the
    movement's dimension, where known."""
    bounds = task.query_bounds
    traced, found = [], {}
    try:
        for name in ("start", "goal"):
            value = getattr(task, name)
            if value is None or isinstance(value, (ConstantMap, AffineMap, Lipschitz)):
                found[name] = value
                continue
            found[name] = traced_map(value, bounds, dim, name)
            traced.append(f"{name}: {_kind(found[name])}")
        obstacles = task.obstacles
        if callable(obstacles) and not isinstance(obstacles, (Lipschitz, AffineObstacleList)):
            obstacles = traced_obstacles(obstacles, bounds)
            traced.append(f"obstacles: {_kind(obstacles)}")
        found["obstacles"] = obstacles
    except (Untraceable, TdmpError) as exc:
        return DeclaredTask(reason=f"{exc} (declare it: tdmp.AffineMap, tdmp.Lipschitz or "
                                   f"tdmp.AffineObstacle)")
    return DeclaredTask(found["start"], found["goal"], found["obstacles"], tuple(traced))


def _kind(found) -> str:
    if isinstance(found, (AffineMap, AffineObstacleList)):
        return "affine"
    return f"Lipschitz {found.constant:.3g}"
