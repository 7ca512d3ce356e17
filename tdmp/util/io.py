"""File helpers: atomic writes, npz reading with clear errors, the queries CSV format."""

from __future__ import annotations

import errno
import math
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .validation import TdmpError, as_float_array, as_path

__all__ = ["atomic_write", "check_input_file", "ensure_directory", "read_npz", "read_queries",
           "write_npz"]


#: How a non-finite float is written in standard JSON (which has no NaN or infinity): an
#: object whose only key is this one (reserved: no other object may be just that).
NON_FINITE_KEY = "$float"
_NON_FINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


def to_json(value):
    """``value`` with every non-finite float as ``{"$float": "nan" | "inf" | "-inf"}``, numpy
    scalars and arrays as plain numbers and lists: standard JSON that :func:`from_json` reads
    back exactly (tuples come back as lists, as JSON has no tuples).

    Raises
    ------
    TdmpError
        For an object whose only key is ``"$float"`` (it would read back as a number).
    """
    if isinstance(value, dict):
        if list(value) == [NON_FINITE_KEY]:
            raise TdmpError(f"to_json: {value!r}: an object with the only key "
                            f"{NON_FINITE_KEY!r} is reserved for non-finite numbers")
        return {key: to_json(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_json(item) for item in value]
    if isinstance(value, np.ndarray):
        return to_json(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return {NON_FINITE_KEY: ("nan" if math.isnan(value) else "inf" if value > 0
                                 else "-inf")}
    return value


def from_json(value):
    """The inverse of :func:`to_json`."""
    if isinstance(value, dict):
        if list(value) == [NON_FINITE_KEY] and value[NON_FINITE_KEY] in _NON_FINITE:
            return _NON_FINITE[value[NON_FINITE_KEY]]
        return {key: from_json(item) for key, item in value.items()}
    if isinstance(value, list):
        return [from_json(item) for item in value]
    return value


def atomic_write(path, write: Callable, *, binary: bool = True) -> Path:
    """Write a file through ``write(fileobj)`` to a temporary name, then rename it.

    A reader never sees a half-written file, and an exception (or an interrupt) inside
    ``write`` leaves any existing file at ``path`` untouched.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    try:
        if path.is_symlink() and not path.exists():
            try:
                path.stat()
            except OSError as exc:
                if exc.errno == errno.ELOOP:
                    raise TdmpError(f"{path}: is a loop of symbolic links") from None
        if path.is_dir():
            raise TdmpError(f"{path}: is a directory, expected a file name")
        if path.exists() and not path.is_file():
            raise TdmpError(f"{path}: is not a regular file (a device or a pipe); tdmp "
                            f"replaces only regular files")
        if directory.exists() and not directory.is_dir():
            raise TdmpError(f"{path}: {directory} is a file, not a directory")
        if not directory.is_dir():
            raise TdmpError(f"{path}: directory {directory} does not exist")
    except OSError as exc:   # a name too long, a loop of symlinks
        raise TdmpError(f"{path}: cannot write here ({exc.strerror or exc})") from None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise TdmpError(f"{path}: cannot write here ({exc.strerror or exc})") from None
    try:
        # mkstemp creates the file 0600; a written file gets the mode any new file would.
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb" if binary else "w") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):  # a full disk, a file size limit, a read-only mount
            raise TdmpError(f"{path}: cannot write ({exc.strerror or exc}); nothing written"
                            ) from None
        raise
    return path


def _umask() -> int:
    """The process's umask (reading it means setting it; set straight back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def check_input_file(path: Path, what: str, missing: str = "no such file") -> None:
    """Raise unless ``path`` names an existing regular file (what it should be: ``what``;
    ``missing`` says it does not exist)."""
    try:
        is_dir, exists, is_file = path.is_dir(), path.exists(), path.is_file()
    except OSError as exc:   # a name too long, say
        raise TdmpError(f"{str(path)[:80]}: cannot be read ({exc.strerror or exc})") from None
    if is_dir:
        raise TdmpError(f"{path}: is a directory, expected {what}")
    if exists and not is_file:
        raise TdmpError(f"{path}: is not a regular file (a device or a pipe), expected {what}")
    if not is_file:
        raise TdmpError(f"{path}: {missing}")


def ensure_directory(path) -> Path:
    """Create the output directory ``path`` (and parents) or say why it cannot be."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise TdmpError(f"{path}: cannot create output directory, a file is in the way"
                        ) from None
    except OSError as exc:
        raise TdmpError(f"{path}: cannot create output directory ({exc.strerror})") from None
    return path


def write_npz(path, **arrays) -> Path:
    """Save arrays to ``path`` as an uncompressed npz, atomically (no '.npz' is appended)."""
    return atomic_write(path, lambda handle: np.savez(handle, **arrays))


def read_npz(path, required: dict[str, int | tuple[int, ...]],
             optional: dict[str, int | tuple[int, ...]] | None = None) -> dict[str, np.ndarray]:
    """Read float arrays from an npz file, checking keys, dimensions and finiteness.

    Parameters
    ----------
    path : path-like
    required : dict
        Key -> allowed number(s) of dimensions. Other keys in the file are ignored.
    optional : dict, optional
        Keys read (and checked) where the file has them.

    Raises
    ------
    TdmpError
        Naming the file, and the key where one is at fault.
    """
    path = as_path(path, "npz file")
    check_input_file(path, "an .npz file")
    if not zipfile.is_zipfile(path):
        # np.load would try to unpickle it and complain about pickled data instead.
        raise TdmpError(f"{path}: not an .npz archive (numpy's savez writes a zip file; this "
                        f"is not one)")
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [key for key in required if key not in data.files]
            if missing:
                raise TdmpError(f"{path}: missing key(s) {', '.join(map(repr, missing))} "
                                f"(has {', '.join(map(repr, data.files)) or 'none'})")
            raw = {key: data[key] for key in required}
            wanted = {key: ndim for key, ndim in (optional or {}).items() if key in data.files}
            raw |= {key: data[key] for key in wanted}
    except TdmpError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise TdmpError(f"{path}: not a readable .npz file ({type(exc).__name__}: "
                        f"{str(exc).splitlines()[0] if str(exc) else 'no detail'})") from None
    except MemoryError:
        raise TdmpError(f"{path}: an array in it claims more memory than there is (a corrupt "
                        f"or hostile header)") from None
    return {key: as_float_array(raw[key], f"{path}: key '{key}'", ndim=ndim)
            for key, ndim in (required | wanted).items()}


def read_queries(path, query_dim: int | None = None) -> np.ndarray:
    """Read a queries CSV: one query per line, comma-separated floats.

    Lines starting with ``#`` and blank lines are ignored.

    Parameters
    ----------
    path : path-like
    query_dim : int, optional
        Required number of values per line.

    Returns
    -------
    ndarray, shape (n, k)
    """
    path = as_path(path, "queries file")
    check_input_file(path, "a queries file (.csv)")
    try:
        text = path.read_text(encoding="utf-8-sig")   # a byte-order mark is not a number
    except (OSError, UnicodeDecodeError) as exc:
        raise TdmpError(f"{path}: cannot read as text ({exc})") from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        try:
            values = [float(field) for field in stripped.split(",")]
        except ValueError:
            words = any(character.isalpha() for character in stripped.replace("e", ""))
            hint = ("; a header line? start it with # (lines starting with # are comments)"
                    if rows == [] and words else "")
            raise TdmpError(f"{path}:{number}: expected comma-separated numbers, got "
                            f"{stripped[:60]!r}{hint}") from None
        if not all(np.isfinite(values)):
            raise TdmpError(f"{path}:{number}: NaN or infinity in {stripped[:60]!r}")
        width = query_dim if query_dim is not None else (len(rows[0]) if rows else len(values))
        if len(values) != width:
            raise TdmpError(f"{path}:{number}: expected {width} value(s) per line, "
                            f"got {len(values)}")
        rows.append(values)
    if not rows:
        raise TdmpError(f"{path}: contains no queries")
    return np.array(rows, dtype=float)
