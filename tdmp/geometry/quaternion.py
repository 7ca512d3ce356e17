"""Unit quaternions, scalar first: q = (w, x, y, z) = w + x i + y j + z k.

Every function here takes and returns quaternions as arrays whose last axis holds
(w, x, y, z), scalar first, and is vectorised over all leading axes (they broadcast where two
arrays are given). A unit quaternion q and -q are the same rotation; q rotates a vector v as
q * (0, v) * conj(q) (Hamilton's product, active rotations), the convention of
:class:`scipy.spatial.transform.Rotation`, which however stores (x, y, z, w), scalar last.

The log and exp maps follow Ude et al. (2014), "Orientation in Cartesian space dynamic
movement primitives" (ICRA): for a unit quaternion q = (w, v),

    log(q) = arccos(w) v / |v|         (and 0 for v = 0, w = 1),
    exp(u) = (cos |u|, sin |u| u / |u|),

so log gives *half* the rotation vector: the rotation vector (axis times angle) of q is
2 log(q). :func:`quaternion_log` and :func:`quaternion_exp` are these maps exactly (log(-q)
is then the other way round the same axis, an angle in [pi, 2 pi]); :func:`rotation_vector`
is 2 log(q) of the representative with w >= 0, the shortest rotation (angle in [0, pi]),
and :func:`from_rotation_vector` its inverse exp(r / 2).

The ``raw_*`` functions are the same maps on arrays already checked (finite, of the right
shape, unit norm where it matters): no validation, for inner loops (the online executors,
the pose DMP's integration, the arm's kinematics). ``check_last_axis`` and
``check_nonzero`` are the checks the public functions make.
"""

from __future__ import annotations

import numpy as np

from ..util.validation import TdmpError, as_float_array

__all__ = ["as_quaternions", "from_rotation_matrix", "from_rotation_vector", "normalise",
           "orientation_angle", "quaternion_conjugate", "quaternion_exp", "quaternion_log",
           "quaternion_product", "rotation_matrix", "rotation_vector", "sign_continuous"]

#: Norms below this are refused: such a quaternion has no direction, so no rotation.
ZERO_NORM = 1e-12
#: Below this |v|, the log uses its series (atan2(s, w) / s = (1 - s^2 / (3 w^2)) / w).
_SERIES_BELOW = 1e-8


# ---------------------------------------------------------------- validation
def check_last_axis(array: np.ndarray, name: str, length: int, what: str) -> np.ndarray:
    """``array`` itself if its last axis has ``length`` entries (``what`` they are, for the
    message); otherwise a one-line error naming ``name``."""
    if array.ndim < 1 or array.shape[-1] != length:
        raise TdmpError(f"{name}: expected shape (..., {length}) with {what} on the last "
                        f"axis, got {array.shape}")
    return array


def check_nonzero(quaternions: np.ndarray, name: str) -> np.ndarray:
    """The norms of (..., 4) quaternions, refusing any below :data:`ZERO_NORM`."""
    norms = np.linalg.norm(quaternions, axis=-1)
    if np.any(norms < ZERO_NORM):
        index = np.argwhere(norms < ZERO_NORM)[0]
        where = f" at index {tuple(int(i) for i in index)}" if index.size else ""
        raise TdmpError(f"{name}: the quaternion{where} has norm "
                        f"{float(norms[tuple(index)]):.3g}, so it is no rotation; give "
                        f"(w, x, y, z) with a nonzero norm")
    return norms


def as_quaternions(value, name: str = "quaternion", *, ndim=None) -> np.ndarray:
    """Validate quaternions (w, x, y, z), scalar first, and normalise them to unit length.

    Parameters
    ----------
    value : array_like, shape (..., 4)
        Quaternions (w, x, y, z), scalar first; any nonzero norm.
    name : str
        How error messages refer to the input.
    ndim : int or tuple of int, optional
        Allowed numbers of dimensions.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions (w, x, y, z) (a new array).

    Raises
    ------
    TdmpError
        For a last axis that is not 4 long, NaN or infinity, or a zero quaternion, naming
        where.
    """
    array = check_last_axis(as_float_array(value, name, ndim=ndim), name, 4,
                             "quaternions (w, x, y, z)")
    return array / check_nonzero(array, name)[..., None]


def _as_vectors(value, name: str) -> np.ndarray:
    return check_last_axis(as_float_array(value, name), name, 3, "vectors (x, y, z)")


# ---------------------------------------------------------------- algebra
def raw_product(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p * q of (w, x, y, z) arrays, unchecked (broadcasts)."""
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    w = pw * qw - px * qx - py * qy - pz * qz
    out = np.empty(w.shape + (4,))
    out[..., 0] = w
    out[..., 1] = pw * qx + px * qw + py * qz - pz * qy
    out[..., 2] = pw * qy - px * qz + py * qw + pz * qx
    out[..., 3] = pw * qz + px * qy - py * qx + pz * qw
    return out


def raw_conjugate(q: np.ndarray) -> np.ndarray:
    """conj(q) = (w, -x, -y, -z) of (w, x, y, z) arrays, unchecked."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quaternion_product(p, q) -> np.ndarray:
    """Hamilton product p * q of quaternions (w, x, y, z), scalar first.

    The rotation p * q applies q first, then p. Inputs are used as given (not normalised).

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Quaternions (w, x, y, z); leading axes broadcast.

    Returns
    -------
    ndarray, shape (..., 4)
        The products, of the broadcast shape.
    """
    p = check_last_axis(as_float_array(p, "p"), "p", 4, "quaternions (w, x, y, z)")
    q = check_last_axis(as_float_array(q, "q"), "q", 4, "quaternions (w, x, y, z)")
    try:
        np.broadcast_shapes(p.shape, q.shape)
    except ValueError:
        raise TdmpError(f"quaternion_product: p {p.shape} and q {q.shape} do not "
                        f"broadcast") from None
    return raw_product(p, q)


def quaternion_conjugate(q) -> np.ndarray:
    """Conjugate (w, -x, -y, -z) of quaternions (w, x, y, z), scalar first: the inverse
    rotation of a unit quaternion.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions (w, x, y, z), used as given (not normalised).

    Returns
    -------
    ndarray, shape (..., 4)
        (w, -x, -y, -z), a new array.
    """
    return raw_conjugate(check_last_axis(as_float_array(q, "q"), "q", 4,
                                       "quaternions (w, x, y, z)"))


def normalise(q, name: str = "quaternion") -> np.ndarray:
    """Quaternions (w, x, y, z), scalar first, scaled to unit norm.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions (w, x, y, z) of any nonzero norm.
    name : str
        How error messages refer to the input.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions (a new array).

    Raises
    ------
    TdmpError
        For a quaternion of zero norm (below 1e-12), NaN or infinity, with its index.
    """
    return as_quaternions(q, name)


# ---------------------------------------------------------------- log and exp maps
def _log(q: np.ndarray) -> np.ndarray:
    """Ude's log of unit quaternions (w, x, y, z): arccos(w) v / |v|, unchecked."""
    w, v = q[..., 0], q[..., 1:]
    # The direction v / |v| from v scaled by its largest entry: squares of entries below
    # 1e-154 underflow into subnormals, and the norm (so the angle near w = -1) would lose
    # its digits, or 1 / |v| overflow.
    largest = np.max(np.abs(v), axis=-1)
    scaled = v / np.where(largest > 0, largest, 1.0)[..., None]
    length = np.linalg.norm(scaled, axis=-1)
    s = largest * length
    series = (w > 0) & (s < _SERIES_BELOW)
    # (-1, 0, 0, 0): a half-turn about any axis; x is chosen
    antipode = (s == 0) & (w < 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):   # unused branches
        direction = scaled / length[..., None]
        out = np.where(series[..., None],
                       ((1.0 - s * s / (3.0 * w * w)) / w)[..., None] * v,
                       np.arctan2(s, w)[..., None] * direction)
    out[s == 0] = 0.0
    if np.any(antipode):
        out[antipode] = (np.pi, 0.0, 0.0)
    return out


def raw_exp(u: np.ndarray) -> np.ndarray:
    """Ude's exp of (..., 3) vectors: (cos |u|, sin |u| u / |u|), unchecked."""
    angle = np.linalg.norm(u, axis=-1)
    return np.concatenate([np.cos(angle)[..., None],
                           np.sinc(angle / np.pi)[..., None] * u], axis=-1)


def raw_rotation_vector(q: np.ndarray) -> np.ndarray:
    """2 log(q) of the representative with w >= 0, unchecked unit quaternions."""
    return 2.0 * _log(np.where(q[..., :1] < 0, -q, q))


def raw_from_rotation_vector(r: np.ndarray) -> np.ndarray:
    """exp(r / 2): the unit quaternion of rotation vectors (..., 3), unchecked."""
    return raw_exp(0.5 * r)


def quaternion_log(q) -> np.ndarray:
    """Logarithm of Ude et al. (2014): log(q) = arccos(w) v / |v| for q = (w, v) unit.

    Quaternions are (w, x, y, z), scalar first; they are normalised first. The result is half
    the rotation vector of q *as given*: |log(q)| = arccos(w) is in [0, pi], so log(-q) is the
    same rotation the long way round (2 log(-q) has angle 2 pi minus that of 2 log(q)). For
    the shortest rotation use :func:`rotation_vector`. At q = (-1, 0, 0, 0), where every axis
    is right, the x axis is returned: (pi, 0, 0).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions (w, x, y, z), nonzero.

    Returns
    -------
    ndarray, shape (..., 3)
        Half rotation vectors; :func:`quaternion_exp` maps them back to q.
    """
    return _log(as_quaternions(q, "q"))


def quaternion_exp(u) -> np.ndarray:
    """Exponential of Ude et al. (2014): exp(u) = (cos |u|, sin |u| u / |u|).

    Returns unit quaternions (w, x, y, z), scalar first: the rotation by the angle 2 |u|
    about u. It inverts :func:`quaternion_log` for |u| <= pi.

    Parameters
    ----------
    u : array_like, shape (..., 3)
        Half rotation vectors, as :func:`quaternion_log` gives them.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions (w, x, y, z).
    """
    return raw_exp(_as_vectors(u, "u"))


def rotation_vector(q) -> np.ndarray:
    """Rotation vector (axis times angle, radians) of quaternions (w, x, y, z), scalar first.

    It is 2 log(q) (Ude et al. 2014) of the representative of q with w >= 0, so the
    shortest rotation, angle in [0, pi], and the same for q and -q (the quaternions are
    normalised first). Equal to scipy's ``Rotation.as_rotvec``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Orientations (w, x, y, z), nonzero; q and -q give the same vector.

    Returns
    -------
    ndarray, shape (..., 3)
        Axis times angle in radians, the angle in [0, pi].
    """
    return raw_rotation_vector(as_quaternions(q, "q"))


def from_rotation_vector(r) -> np.ndarray:
    """Unit quaternions (w, x, y, z), scalar first, of rotation vectors: exp(r / 2).

    Parameters
    ----------
    r : array_like, shape (..., 3)
        Axis times angle in radians.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions (w, x, y, z); w >= 0 for angles up to pi.
    """
    return raw_from_rotation_vector(_as_vectors(r, "r"))


# ---------------------------------------------------------------- rotation matrices
def raw_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4), unchecked."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    rows = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def rotation_matrix(q) -> np.ndarray:
    """Rotation matrices of quaternions (w, x, y, z), scalar first (normalised first).

    R v is the vector v rotated by q, i.e. q * (0, v) * conj(q).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Orientations (w, x, y, z), nonzero; q and -q give the same matrix.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Proper rotation matrices.
    """
    return raw_matrix(as_quaternions(q, "q"))


def from_rotation_matrix(matrix) -> np.ndarray:
    """Unit quaternions (w, x, y, z), scalar first, with w >= 0, of rotation matrices.

    Shepperd's method: the largest of 1 + trace and 1 + 2 R_ii - trace is the pivot, so the
    square root is never of a small number.

    Parameters
    ----------
    matrix : array_like, shape (..., 3, 3)
        Proper rotations (orthonormal to 1e-6, determinant +1).

    Returns
    -------
    ndarray, shape (..., 4)

    Raises
    ------
    TdmpError
        For another shape, non-finite entries, or a matrix that is no rotation.
    """
    m = as_float_array(matrix, "matrix")
    if m.ndim < 2 or m.shape[-2:] != (3, 3):
        raise TdmpError(f"matrix: expected shape (..., 3, 3), got {m.shape}")
    gap = np.abs(np.swapaxes(m, -1, -2) @ m - np.eye(3)).max(axis=(-2, -1))
    bad = (gap > 1e-6) | (np.linalg.det(m) < 0)
    if np.any(bad):
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = f" at index {index}" if index else ""
        raise TdmpError(f"matrix: the matrix{where} is no rotation (R^T R - I up to "
                        f"{float(gap[index]):.3g}, determinant "
                        f"{float(np.linalg.det(m)[index]):.3g})")
    diagonal = np.diagonal(m, axis1=-2, axis2=-1)
    trace = diagonal.sum(axis=-1)
    pivots = np.concatenate([trace[..., None], 2 * diagonal - trace[..., None]], axis=-1)
    pivot = np.argmax(pivots, axis=-1)
    r = {(i, j): m[..., i, j] for i in range(3) for j in range(3)}
    candidates = np.stack([
        np.stack([1 + trace, r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]], -1),
        np.stack([r[2, 1] - r[1, 2], 1 + 2 * r[0, 0] - trace, r[0, 1] + r[1, 0],
                  r[0, 2] + r[2, 0]], -1),
        np.stack([r[0, 2] - r[2, 0], r[0, 1] + r[1, 0], 1 + 2 * r[1, 1] - trace,
                  r[1, 2] + r[2, 1]], -1),
        np.stack([r[1, 0] - r[0, 1], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1],
                  1 + 2 * r[2, 2] - trace], -1)], axis=-2)
    q = np.take_along_axis(candidates, pivot[..., None, None], axis=-2)[..., 0, :]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


# ---------------------------------------------------------------- angles and sequences
def _angle(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    relative = raw_product(p, raw_conjugate(q))
    return 2.0 * np.arctan2(np.linalg.norm(relative[..., 1:], axis=-1),
                            np.abs(relative[..., 0]))


def orientation_angle(p, q, *, degrees: bool = False) -> np.ndarray:
    """Angle of the rotation between two orientations (w, x, y, z), scalar first.

    The angle of p * conj(q), in [0, pi] (the same for -p or -q); computed with atan2, so
    accurate for tiny angles too.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Quaternions (w, x, y, z), nonzero (normalised first); leading axes broadcast.
    degrees : bool
        Degrees instead of radians.

    Returns
    -------
    ndarray, shape (...)
        Angle of the rotation from p to q, in [0, pi] (or [0, 180] degrees).
    """
    p, q = as_quaternions(p, "p"), as_quaternions(q, "q")
    try:
        np.broadcast_shapes(p.shape, q.shape)
    except ValueError:
        raise TdmpError(f"orientation_angle: p {p.shape} and q {q.shape} do not "
                        f"broadcast") from None
    angle = _angle(p, q)
    return np.degrees(angle) if degrees else angle


def raw_sign_continuous(q: np.ndarray) -> np.ndarray:
    """Quaternion sequences (..., T, 4) with each sign flipped where it keeps the dot
    product of neighbours non-negative (the same rotations, no jumps), unchecked."""
    dots = np.sum(q[..., 1:, :] * q[..., :-1, :], axis=-1)
    flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=-1)
    signs = np.concatenate([np.ones(flips.shape[:-1] + (1,)), flips], axis=-1)
    return q * signs[..., None]


def sign_continuous(quaternions) -> np.ndarray:
    """Quaternion sequences (w, x, y, z), scalar first, with no sign jumps along time.

    Each q_t (axis -2 is time) is replaced by -q_t where dot(q_t, q_{t-1}) < 0, q_{t-1}
    being the already corrected previous sample: the same rotations, on one continuous path
    on the unit sphere (the first sample keeps its sign).

    Parameters
    ----------
    quaternions : array_like, shape (..., T, 4)
        Sequences of T quaternions (w, x, y, z) along the second to last axis.

    Returns
    -------
    ndarray, shape (..., T, 4)
        Unit quaternions.
    """
    q = as_quaternions(quaternions, "quaternions")
    if q.ndim < 2:
        raise TdmpError(f"quaternions: expected shape (..., T, 4), a sequence along axis -2, "
                        f"got {q.shape}")
    return raw_sign_continuous(q)
