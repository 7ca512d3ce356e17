"""The algebra of a kinematic chain written once for numpy and CasADi: 3 x 3 rotations and
3-vectors as lists whose entries are Python floats (a URDF's constant transforms) or arrays
/ CasADi expressions, composed by products that skip the constant zeros and ones.
"""

from __future__ import annotations

import numpy as np

__all__ = ["add", "apply", "axis_rotation", "cleaned", "constant_transform", "dot", "is_constant",
           "matmul", "multiply"]


# ----------------------------------------------------------------------------- algebra
def is_constant(x) -> bool:
    return isinstance(x, float)


def multiply(a, b):
    if is_constant(a) and is_constant(b):
        return a * b
    if is_constant(a):
        a, b = b, a
    if is_constant(b):
        if b == 0.0:
            return 0.0
        if b == 1.0:
            return a
        if b == -1.0:
            return -a
    return a * b


def add(a, b):
    if is_constant(a) and a == 0.0:
        return b
    if is_constant(b) and b == 0.0:
        return a
    return a + b


def dot(row, column):
    total = 0.0
    for a, b in zip(row, column):
        total = add(total, multiply(a, b))
    return total


def matmul(r1, r2):
    return [[dot(r1[i], [r2[k][j] for k in range(3)]) for j in range(3)] for i in range(3)]


def apply(rotation, vector):
    return [dot(rotation[i], vector) for i in range(3)]


def cleaned(value: float) -> float:
    """Entries within rounding of 0 or +-1 become exact, so products skip them."""
    for exact in (0.0, 1.0, -1.0):
        if abs(value - exact) < 1e-14:
            return exact
    return float(value)


def constant_transform(rotation: np.ndarray, translation) -> tuple[list, list]:
    return ([[cleaned(v) for v in row] for row in rotation],
            [cleaned(v) for v in translation])


def axis_rotation(axis: np.ndarray, c, s):
    """Rodrigues' rotation about a unit ``axis`` (floats) by the angle with cos ``c``, sin
    ``s`` (arrays or expressions): I + s K + (1 - c) K^2."""
    x, y, z = (cleaned(v) for v in axis)
    k = [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]
    k2 = [[cleaned(v) for v in row] for row in (np.outer(axis, axis) - np.eye(3)).tolist()]
    one_minus_c = 1.0 - c
    return [[add(add(1.0 if i == j else 0.0, multiply(k[i][j], s)), multiply(k2[i][j], one_minus_c))
             for j in range(3)] for i in range(3)]
