"""Input validation shared by every public entry point.

Every check raises :class:`TdmpError` with a one-line message that names the argument (or file)
and says what was wrong, so the command line can print it as it is.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MAX_MAGNITUDE", "ClearanceWarning", "DemonstrationWarning", "ExtrapolationWarning",
           "TdmpError", "as_float_array", "as_path", "as_times", "call_user_function",
           "check_choice", "check_flag", "check_magnitude", "check_memory", "check_positive",
           "check_seed", "check_steps", "exception_line", "format_point", "outside_bounds"]


class ClearanceWarning(UserWarning):
    """A fitted model whose movements keep the clearance at every sample of its grid check,
    but perhaps not between sample times: the clearance certificate found a query where only
    less is certain there (``certificate_.where``). Sample the movement more densely."""


class DemonstrationWarning(UserWarning):
    """Demonstrations that contradict their task, found when the :class:`tdmp.Problem` is
    built: a demonstration that starts or ends away from the task's start or goal at its
    query, or comes within the clearance of an obstacle (between its samples too). Not an
    error: crossing demonstrations are what refinement (``tdmp refine``, model switching's
    first step) repairs, and every generated movement starts and ends at the task's own
    start and goal."""


class ExtrapolationWarning(UserWarning):
    """Queries outside the task's ``query_bounds``: the model extrapolates there, and the
    task-oriented fits' clearance checks covered only the bounds. ``generate(...,
    strict=True)`` (``tdmp generate --strict``) refuses them instead."""


def outside_bounds(queries: np.ndarray, bounds) -> tuple[np.ndarray, str]:
    """Which ``queries`` (n, k) lie outside ``bounds`` (k, 2), and a one-line account of
    them ("" if none): the same words for the command line and the Python API."""
    bounds = np.asarray(bounds, dtype=float)
    # array methods, not np.any: this runs on every single-query generate
    outside = ((queries < bounds[:, 0]) | (queries > bounds[:, 1])).any(axis=1)
    if not outside.any():
        return outside, ""
    first = int(np.argmax(outside))
    exact = ", ".join(repr(float(v)) for v in queries[first])
    return outside, (f"{int(outside.sum())} of {len(queries)} queries lie outside "
                     f"query_bounds (first: query {first + 1}, ({exact}))")


class TdmpError(ValueError):
    """A user-facing error: bad input, a failed solve, a broken file.

    The message is one line that says what and where; the command line prints it without a
    traceback and exits non-zero.
    """


def as_float_array(value, name: str, *, ndim: int | tuple[int, ...] | None = None,
                   shape: tuple[int | None, ...] | None = None,
                   finite: bool = True) -> np.ndarray:
    """Convert ``value`` to a float array and check its dimensions and values.

    Parameters
    ----------
    value : array_like
        The input.
    name : str
        How the message refers to the input (an argument name, or ``file: key``).
    ndim : int or tuple of int, optional
        Allowed numbers of dimensions.
    shape : tuple, optional
        Required shape; ``None`` entries match any length. Implies ``ndim``.
    finite : bool
        Reject NaN and infinity.

    Returns
    -------
    numpy.ndarray
        A float64 array (a copy only where conversion needs one).
    """
    if type(value) is np.ndarray and value.dtype == np.float64:
        array = value   # the common case, on every query of a dense grid: no conversion
    else:
        try:
            raw = np.asarray(value)
            if raw.dtype.kind in "SU" and raw.size:
                raise TdmpError(f"{name}: expected numbers, got text ({raw.dtype})")
            if raw.dtype.kind == "V":
                raise TdmpError(f"{name}: structured or raw-byte arrays ({raw.dtype}) are not "
                                f"accepted; give plain numbers")
            if raw.dtype.kind in "mM":
                raise TdmpError(f"{name}: dates or time spans ({raw.dtype}) are not accepted; "
                                f"give seconds as floats")
            if raw.dtype.kind == "c":
                raise TdmpError(f"{name}: complex numbers are not accepted (real values "
                                f"expected)")
            array = np.asarray(raw, dtype=float)
        except (TypeError, ValueError, OverflowError) as exc:
            if isinstance(exc, TdmpError):
                raise
            detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise TdmpError(f"{name}: expected numbers, got {type(value).__name__} "
                            f"({detail[:120]})") from None
    if shape is not None:
        if array.ndim != len(shape) or any(
            want is not None and want != got for want, got in zip(shape, array.shape)
        ):
            wanted = "(" + ", ".join("any" if s is None else str(s) for s in shape) + (
                "," if len(shape) == 1 else "") + ")"
            raise TdmpError(f"{name}: expected shape {wanted}, got {array.shape}")
    elif ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if array.ndim not in allowed:
            wanted = " or ".join(str(n) for n in allowed)
            raise TdmpError(
                f"{name}: expected {wanted} dimension(s), got {array.ndim} (shape {array.shape})"
            )
    if finite and not np.isfinite(array).all():
        bad = np.argwhere(~np.isfinite(array))[0]
        where = f" at index {tuple(int(i) for i in bad)}" if array.ndim else ""
        raise TdmpError(f"{name}: contains NaN or infinity{where}")
    return array


#: Largest magnitude tdmp accepts in coordinates, times and sizes: its squares (distances,
#: costs) must stay finite in float64.
MAX_MAGNITUDE = 1e15


def check_magnitude(array: np.ndarray, name: str) -> np.ndarray:
    """Refuse values whose squares would overflow (|x| > :data:`MAX_MAGNITUDE`)."""
    if array.size and float(np.max(np.abs(array))) > MAX_MAGNITUDE:
        raise TdmpError(f"{name}: values up to {float(np.max(np.abs(array))):.3g} are too large "
                        f"(their squares overflow; keep them within {MAX_MAGNITUDE:g}, "
                        f"rescale the units)")
    return array


def check_flag(value, name: str) -> bool:
    """A True/False setting (numpy booleans too; not 0/1 or strings such as 'no')."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise TdmpError(f"{name}: expected True or False, got {value!r}")


def as_path(value, name: str):
    """A path argument (str or os.PathLike) as a ``pathlib.Path``."""
    import os
    from pathlib import Path

    if isinstance(value, (str, os.PathLike)) and not isinstance(value, bytes):
        return Path(value)
    raise TdmpError(f"{name}: expected a path (str or pathlib.Path), got "
                    f"{type(value).__name__}")


def as_times(times, name: str = "times") -> np.ndarray:
    """Validate sample times: 1-D, finite, at least two, strictly increasing."""
    times = check_magnitude(as_float_array(times, name, ndim=1), name)
    if times.size < 2:
        raise TdmpError(f"{name}: need at least 2 sample times, got {times.size}")
    steps = np.diff(times)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise TdmpError(
            f"{name}: must be strictly increasing, but entry {i + 1} ({times[i + 1]:g}) <= "
            f"entry {i} ({times[i]:g})"
        )
    if times[-1] - times[0] < 1e-9 * max(1.0, float(np.abs(times).max())):
        raise TdmpError(f"{name}: the movement lasts {times[-1] - times[0]:.3g} s, too short "
                        f"to resolve (give times in seconds)")
    return times


def as_number(value, name: str) -> float:
    """A finite real scalar (not a bool or a string) as a float."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise TdmpError(f"{name}: expected a number, got {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TdmpError(f"{name}: expected a number, got {value!r}") from None
    if not np.isfinite(value):
        raise TdmpError(f"{name}: expected a finite number, got {value!r}")
    return value


def check_positive(value, name: str, *, integer: bool = False, allow_zero: bool = False):
    """Check that a scalar setting is a finite positive number (or integer)."""
    if integer:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise TdmpError(f"{name}: expected an integer, got {value!r}")
        value = int(value)
    else:
        value = as_number(value, name)
        if abs(value) > MAX_MAGNITUDE:
            raise TdmpError(f"{name}: {value:g} is too large (keep settings within "
                            f"{MAX_MAGNITUDE:g})")
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise TdmpError(f"{name}: must be {bound}, got {value!r}")
    return value


def check_fraction(value, name: str, *, below_one: bool = False, why: str = "") -> float:
    """Check that a setting is a number in [0, 1] (or [0, 1) with ``below_one``)."""
    value = check_positive(value, name, allow_zero=True)
    if value > 1 or (below_one and value == 1):
        interval = "[0, 1)" if below_one else "[0, 1]"
        raise TdmpError(f"{name}: must be in {interval}{why}, got {value!r}")
    return value


def format_point(values) -> str:
    """A query or point for messages: ``(1.5, -2)``."""
    return "(" + ", ".join(f"{float(v):g}" for v in np.ravel(values)) + ")"


def exception_line(exc: BaseException) -> str:
    """``Type: first non-blank line of the message``, safe for any exception (one whose
    ``__str__`` raises, or whose message starts with a newline)."""
    try:
        text = str(exc)
    except Exception:  # an exception class of the user's whose __str__ fails
        text = ""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    name = type(exc).__name__
    return f"{name}: {lines[0][:200]}" if lines else name


def call_user_function(function, q, name: str):
    """``function(q)`` for a function from a problem file, its failures as one TdmpError.

    Parameters
    ----------
    name : str
        What the function is (``"Task goal"``); the message adds the query.
    """
    try:
        return function(q)
    except TdmpError as exc:
        raise TdmpError(f"{name} at query {format_point(q)}: {exc}") from None
    except (KeyboardInterrupt, MemoryError):
        raise
    except BaseException as exc:  # SystemExit or GeneratorExit from a user's function too
        raise TdmpError(f"{name} at query {format_point(q)} raised "
                        f"{exception_line(exc)}") from None


#: Largest working set one step of tdmp may allocate before it refuses (bytes); the
#: environment variable TDMP_MAX_MEMORY_GB overrides it.
DEFAULT_MAX_MEMORY_GB = 8.0


def check_memory(estimated_bytes: float, what: str) -> None:
    """Refuse, with a message naming ``what``, a computation estimated to need more memory
    than the budget, before any of it is allocated."""
    import os

    try:
        budget = float(os.environ.get("TDMP_MAX_MEMORY_GB", DEFAULT_MAX_MEMORY_GB))
    except ValueError:
        budget = float("nan")
    if not budget > 0:   # NaN and negative budgets; inf means no limit
        raise TdmpError(f"TDMP_MAX_MEMORY_GB: expected a positive number of gigabytes, got "
                        f"{os.environ.get('TDMP_MAX_MEMORY_GB')!r}")
    if estimated_bytes > budget * 2**30:
        raise TdmpError(f"{what} would need about {estimated_bytes / 2**30:.3g} GiB, more than "
                        f"the {budget:g} GiB budget (TDMP_MAX_MEMORY_GB); use smaller sizes")


def check_choice(value, choices: tuple, where: str):
    """``value`` if it is one of ``choices`` (compared by equality, of the same type), else
    a :class:`TdmpError` naming ``where`` and every choice."""
    if not any(type(value) is type(choice) and value == choice for choice in choices):
        listed = ", ".join(repr(choice) for choice in choices)
        raise TdmpError(f"{where}: expected one of {listed}, got {value!r}")
    return value


def check_steps(steps, known: tuple, where: str) -> tuple:
    """A list of step names, each one of ``known``, as a tuple in ``known``'s order."""
    if isinstance(steps, str) or not hasattr(steps, "__iter__"):
        raise TdmpError(f"{where}: expected a list of step names ({', '.join(known)}), got "
                        f"{steps!r}")
    steps = list(steps)
    unknown = [step for step in steps if not isinstance(step, str) or step not in known]
    if unknown:
        raise TdmpError(f"{where}: unknown step {unknown[0]!r}; known: {', '.join(known)}")
    return tuple(step for step in known if step in steps)


def check_seed(seed, where: str, *, optional: bool = True):
    """A non-negative integer (numpy's generators refuse negative seeds), or None where
    ``optional``."""
    if seed is None and not optional:
        raise TdmpError(f"{where}: expected an integer >= 0, got None")
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        expected = "None or an integer >= 0" if optional else "an integer >= 0"
        raise TdmpError(f"{where}: expected {expected}, got {seed!r}")
    return int(seed)
