"""Interval arithmetic on CasADi SX expressions: enclosures of a function's values over boxes.

:func:`interval_bounds` walks an SX :class:`casadi.Function`'s instructions once, with every
work register a pair of arrays (the lower and upper ends, one entry per box), and applies to
each operation its interval extension (Moore's natural extension). Every result is widened
outward by a few units in the last place, so the enclosure holds in floating point too, up
to the accuracy of numpy's elementary functions (correctly rounded to within an ulp or two).
The natural extension overestimates where a variable appears more than once (x - x over
[0, 1] encloses [-1, 1]); splitting the box (``splits``) shrinks that overestimate with the
boxes' width.

Comparisons, logic and ``if_else`` (where a derivative switches: the Jacobians of ``fmin``,
``fmax`` and ``fabs``) range over {0, 1} and over the hull of their branches where the box
does not decide them. Operations without an extension here (``atan2``, ``floor``, calls of
other functions) raise :class:`UnsupportedOperation`, naming the operation: nothing is
bounded by guesswork.
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["UnsupportedOperation", "interval_bounds", "split_box"]

#: Relative outward widening of every operation's result (4 units in the last place), and
#: the absolute one near zero.
WIDEN = 4.0 * np.finfo(float).eps
TINY = np.finfo(float).tiny


class UnsupportedOperation(ValueError):
    """An expression uses an operation :func:`interval_bounds` has no extension for."""


def _widened(lo, hi):
    return (lo - (np.abs(lo) * WIDEN + TINY), hi + (np.abs(hi) * WIDEN + TINY))


def _product(a, b):
    candidates = np.stack([a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]])
    # 0 * inf is nan: the product of an unbounded interval with one holding 0 is unbounded
    return (np.where(np.isnan(candidates), -np.inf, candidates).min(axis=0),
            np.where(np.isnan(candidates), np.inf, candidates).max(axis=0))


def _inverse(a):
    lo, hi = a
    straddles = (lo <= 0.0) & (hi >= 0.0)
    with np.errstate(divide="ignore"):
        out_lo, out_hi = 1.0 / hi, 1.0 / lo
    return np.where(straddles, -np.inf, out_lo), np.where(straddles, np.inf, out_hi)


def _absolute(a):
    lo, hi = a
    return (np.where((lo <= 0.0) & (hi >= 0.0), 0.0, np.minimum(np.abs(lo), np.abs(hi))),
            np.maximum(np.abs(lo), np.abs(hi)))


def _square(a):
    lo, hi = a
    low = np.where((lo <= 0.0) & (hi >= 0.0), 0.0, np.minimum(lo * lo, hi * hi))
    return low, np.maximum(lo * lo, hi * hi)


def _monotone(function, a, domain_low=-np.inf):
    """An increasing function's range; below ``domain_low`` (where an enclosure of an
    argument that is never below it reaches past it) the function is not defined, and the
    range is that of the part of the interval where it is."""
    lo, hi = np.maximum(a[0], domain_low), np.maximum(a[1], domain_low)
    with np.errstate(divide="ignore"):
        return function(lo), function(hi)


def _periodic(function, a, phase):
    """cos or sin over intervals: the ends' values, and 1 or -1 where the interval holds a
    peak or a trough (of cos: multiples of pi; sin's are ``phase`` = pi / 2 later)."""
    values = np.stack([function(a[0]), function(a[1])])
    out_lo, out_hi = values.min(axis=0), values.max(axis=0)
    lo, hi = a[0] - phase, a[1] - phase
    wide = ~np.isfinite(lo) | ~np.isfinite(hi) | (hi - lo >= 2.0 * np.pi)
    # a peak 2 k pi inside [lo, hi]: 1; a trough (2 k + 1) pi: -1
    peak = np.floor(hi / (2.0 * np.pi)) * 2.0 * np.pi >= lo
    trough = np.floor((hi - np.pi) / (2.0 * np.pi)) * 2.0 * np.pi + np.pi >= lo
    return np.where(trough | wide, -1.0, out_lo), np.where(peak | wide, 1.0, out_hi)


def _power(a, exponent):
    """x ** c for a constant c (an integer: any x; otherwise x >= 0)."""
    c = float(exponent[0].flat[0])
    if np.any(exponent[0] != c) or np.any(exponent[1] != c):
        raise UnsupportedOperation("a power whose exponent is not one constant")
    lo, hi = a
    if c < 0:
        return _power(_inverse(a), (np.full_like(lo, -c), np.full_like(lo, -c)))
    if c == round(c) and int(c) % 2 == 1:
        return lo ** c, hi ** c
    if c == round(c):
        # an even power is the power of |x|
        low, high = _absolute(a)
        return low ** c, high ** c
    # a fractional power is defined for x >= 0 (and increasing there)
    return _monotone(lambda x: x ** c, a, 0.0)


def _unary(op: int, a):
    import casadi as ca

    table = {
        ca.OP_ASSIGN: lambda: a,
        ca.OP_NEG: lambda: (-a[1], -a[0]),
        ca.OP_TWICE: lambda: (2.0 * a[0], 2.0 * a[1]),
        ca.OP_SQ: lambda: _square(a),
        ca.OP_INV: lambda: _inverse(a),
        ca.OP_FABS: lambda: _absolute(a),
        ca.OP_SQRT: lambda: _monotone(np.sqrt, a, 0.0),
        ca.OP_EXP: lambda: _monotone(np.exp, a),
        ca.OP_LOG: lambda: _monotone(np.log, a, 0.0),
        ca.OP_TANH: lambda: _monotone(np.tanh, a),
        ca.OP_ATAN: lambda: _monotone(np.arctan, a),
        ca.OP_SINH: lambda: _monotone(np.sinh, a),
        ca.OP_SIGN: lambda: (np.sign(a[0]), np.sign(a[1])),   # non-decreasing
        ca.OP_NOT: lambda: _truth(a[0] == 0.0, (a[0] > 0.0) | (a[1] < 0.0)),
        ca.OP_COS: lambda: _periodic(np.cos, a, 0.0),
        ca.OP_SIN: lambda: _periodic(np.sin, a, 0.5 * np.pi),
    }
    if op not in table:
        raise UnsupportedOperation(f"the operation {_name(op)}")
    return table[op]()


def _truth(certain, impossible):
    """A truth value's range: 1 where ``certain``, 0 where ``impossible``, else [0, 1]."""
    return (np.where(certain, 1.0, 0.0), np.where(impossible, 0.0, 1.0))


def _logic(op: int, a, b):
    """Comparisons and logic (0 or 1) over intervals (where a derivative switches: the
    Jacobians of fmin, fmax and fabs)."""
    import casadi as ca

    if op == ca.OP_LT:
        return _truth(a[1] < b[0], a[0] >= b[1])
    if op == ca.OP_LE:
        return _truth(a[1] <= b[0], a[0] > b[1])
    if op == ca.OP_EQ:
        single = (a[0] == a[1]) & (b[0] == b[1]) & (a[0] == b[0])
        return _truth(single, (a[1] < b[0]) | (b[1] < a[0]))
    if op == ca.OP_NE:
        equal = _logic(ca.OP_EQ, a, b)
        return 1.0 - equal[1], 1.0 - equal[0]
    if op in (ca.OP_AND, ca.OP_OR):
        first, second = _nonzero(a), _nonzero(b)
        combine = np.minimum if op == ca.OP_AND else np.maximum
        return combine(first[0], second[0]), combine(first[1], second[1])
    if op == ca.OP_IF_ELSE_ZERO:
        condition = _nonzero(a)
        low, high = np.minimum(b[0], 0.0), np.maximum(b[1], 0.0)
        return (np.where(condition[0] == 1.0, b[0], np.where(condition[1] == 0.0, 0.0, low)),
                np.where(condition[0] == 1.0, b[1], np.where(condition[1] == 0.0, 0.0, high)))
    return None


def _nonzero(a):
    """Whether a value is nonzero (as a truth value), over an interval."""
    return _truth((a[0] > 0.0) | (a[1] < 0.0), (a[0] == 0.0) & (a[1] == 0.0))


def _binary(op: int, a, b):
    import casadi as ca

    logic = _logic(op, a, b)
    if logic is not None:
        return logic

    if op == ca.OP_ADD:
        return a[0] + b[0], a[1] + b[1]
    if op == ca.OP_SUB:
        return a[0] - b[1], a[1] - b[0]
    if op == ca.OP_MUL:
        return _product(a, b)
    if op == ca.OP_DIV:
        return _product(a, _inverse(b))
    if op == ca.OP_FMIN:
        return np.minimum(a[0], b[0]), np.minimum(a[1], b[1])
    if op == ca.OP_FMAX:
        return np.maximum(a[0], b[0]), np.maximum(a[1], b[1])
    if op == ca.OP_CONSTPOW:
        return _power(a, b)
    if op == ca.OP_HYPOT:
        return tuple(np.sqrt(v) for v in (_square(a)[0] + _square(b)[0],
                                          _square(a)[1] + _square(b)[1]))
    raise UnsupportedOperation(f"the operation {_name(op)}")


def _name(op: int) -> str:
    import casadi as ca

    for name in dir(ca):
        if name.startswith("OP_") and getattr(ca, name) == op:
            return name[3:].lower()
    return f"number {op}"


def interval_bounds(function, low, high) -> tuple[np.ndarray, np.ndarray]:
    """Enclosures of an SX function's outputs over boxes of its (one) input.

    Parameters
    ----------
    function : casadi.Function
        An SX function of one dense input vector (k,) with one output; the output's
        structural zeros are zero.
    low, high : array_like, shape (B, k) or (k,)
        The boxes.

    Returns
    -------
    lower, upper : ndarray, shape (B, m) (or (m,) for one box)
        ``lower <= function(q) <= upper`` for every q of each box, every output entry
        (m = the output's size, column-major as CasADi stores it).

    Raises
    ------
    UnsupportedOperation
        Where the function uses an operation without an interval extension here.
    """
    import casadi as ca

    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    single = low.ndim == 1
    low, high = np.atleast_2d(low), np.atleast_2d(high)
    boxes = len(low)
    work_lo = [np.zeros(boxes) for _ in range(function.sz_w())]
    work_hi = [np.zeros(boxes) for _ in range(function.sz_w())]
    sparsity = function.sparsity_out(0)
    rows = sparsity.row()
    columns = np.repeat(np.arange(sparsity.size2()), np.diff(sparsity.colind()))
    out_lo = np.zeros((boxes, sparsity.numel()))
    out_hi = np.zeros((boxes, sparsity.numel()))
    flat = [r + c * sparsity.size1() for r, c in zip(rows, columns)]
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        inputs, outputs = function.instruction_input(k), function.instruction_output(k)
        if op == ca.OP_INPUT:
            work_lo[outputs[0]], work_hi[outputs[0]] = low[:, inputs[1]], high[:, inputs[1]]
        elif op == ca.OP_CONST:
            value = function.instruction_constant(k)
            work_lo[outputs[0]] = work_hi[outputs[0]] = np.full(boxes, value)
        elif op == ca.OP_OUTPUT:
            out_lo[:, flat[outputs[1]]] = work_lo[inputs[0]]
            out_hi[:, flat[outputs[1]]] = work_hi[inputs[0]]
        else:
            args = [(work_lo[i], work_hi[i]) for i in inputs]
            with np.errstate(invalid="ignore", over="ignore"):
                result = _unary(op, *args) if len(args) == 1 else _binary(op, *args)
                exact = op in (ca.OP_ASSIGN, ca.OP_NEG, ca.OP_FABS, ca.OP_FMIN, ca.OP_FMAX,
                               ca.OP_SIGN, ca.OP_NOT, ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE,
                               ca.OP_AND, ca.OP_OR, ca.OP_IF_ELSE_ZERO)
                lo, hi = result if exact else _widened(*result)
            work_lo[outputs[0]], work_hi[outputs[0]] = lo, hi
    out_lo = np.where(np.isnan(out_lo), -np.inf, out_lo)
    out_hi = np.where(np.isnan(out_hi), np.inf, out_hi)
    return (out_lo[0], out_hi[0]) if single else (out_lo, out_hi)


def split_box(bounds, pieces: int) -> tuple[np.ndarray, np.ndarray]:
    """A box (k, 2) cut into ``pieces`` equal parts along every axis: (pieces^k, k) lows and
    highs (the parts' shared faces the same numbers, so the parts cover the box)."""
    bounds = np.asarray(bounds, dtype=float)
    edges = [np.linspace(lo, hi, pieces + 1) for lo, hi in bounds]
    edges = [np.concatenate([[lo], e[1:-1], [hi]]) for e, (lo, hi) in zip(edges, bounds)]
    cells = list(itertools.product(range(pieces), repeat=len(bounds)))
    low = np.array([[edges[a][i] for a, i in enumerate(cell)] for cell in cells])
    high = np.array([[edges[a][i + 1] for a, i in enumerate(cell)] for cell in cells])
    return low, high
