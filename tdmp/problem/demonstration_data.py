"""The demonstrations of a problem: the training queries, the recorded or planned movements at
them, on one time grid, checked as they come (shapes, finite values, increasing times), with
their own loaders (npz files, recordings).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..util.io import read_npz, write_npz
from ..util.validation import TdmpError, as_float_array, as_times, check_magnitude

__all__ = ["Demonstrations"]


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
