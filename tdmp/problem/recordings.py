"""Demonstrations from recordings as they come: own lengths, rates and durations, noise.

A recording is a sequence of positions with their own sample times: a kinesthetic
demonstration at 100 Hz, a tablet's strokes, a motion-capture take. :func:`resample_recordings`
turns several of them into the one shared time grid that :class:`tdmp.Demonstrations` (and
every DMP rollout map) has, in four steps, each with a default and a way to turn it off:

1. **Checked and cleaned.** Every recording needs two or more finite samples and times that
   never go backwards; samples with the same time stamp (a logger that repeats one) are
   averaged into one. A gap (dropped samples) needs nothing: step 3 interpolates across it.
2. **Smoothed** (``smoothing="auto"``, default; ``None`` interpolates linearly). Each
   coordinate is fitted by a cubic smoothing spline whose smoothing is chosen by generalised
   cross-validation (:func:`scipy.interpolate.make_smoothing_spline`): sensor noise is taken
   out, and clean recordings (GCV then chooses almost no smoothing) are left as they are.
   A recording whose noise (estimated from its second differences) is below 1e-4 of its
   range is interpolated (a natural cubic spline); so is one where GCV leaves residuals far
   above that noise (it over-smooths a clean, densely sampled stroke now and then). The
   spline is evaluated on the common grid, so irregular steps and gaps are handled by it.
3. **Rest trimmed** (``trim``, default 0.02; 0 keeps everything). A recording usually starts
   before the motion and ends after it. The motion starts at the first sample whose speed
   (the spline's derivative; finite differences without smoothing) is above ``trim`` times
   the peak speed, or that is farther from the first sample than ``trim / 4`` of the
   recording's extent, whichever comes first, and ends at the last sample faster than that
   or farther than that from the last sample, whichever comes last; one sample of rest is
   kept on either side. A motion that leaves its rest has moved a tiny fraction of its path
   by then, and one that creeps into its goal (LASA's) keeps its approach to within
   ``trim / 4`` of the extent.
4. **One time grid** (``samples``, default the recordings' median count, within 20 to 200).
   The trimmed recordings are put on a common normalised time: sample k of every
   demonstration is at the same fraction k / (T - 1) of its own motion, and the shared times
   span the median of the trimmed durations. A DMP's temporal scaling tau changes the speed of a
   movement, not its path, so one duration loses nothing that the spatial generalisation
   uses; each recording's own duration is kept (``durations``), so that a duration can be
   generalised as a function of the query like anything else (and executed with
   ``DMP(tau=...)``).

:func:`read_csv_recording` and :func:`read_bag_recording` read one recording from a CSV file
(a header line naming a time column ``t`` and the position columns) or a ROS 1 or ROS 2 bag
(with ``rosbags``, the ``ros`` extra: a topic of ``geometry_msgs/PoseStamped``, ``PointStamped``,
``TransformStamped``, ``nav_msgs/Odometry`` or ``sensor_msgs/JointState``).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..util.io import check_input_file
from ..util.validation import TdmpError, as_path, check_positive

__all__ = ["BAG_TYPES", "Resampled", "read_bag_recording", "read_csv_recording",
           "read_recording", "read_recordings", "resample_recordings"]

#: Default bounds of the shared number of samples.
SAMPLES_RANGE = (20, 200)
#: Fewest samples the smoothing spline is fitted to (below: linear interpolation).
SPLINE_SAMPLES = 5
#: Residuals of the cross-validated spline above this many times the samples' noise level
#: count as over-smoothing (then the samples are interpolated instead).
SMOOTHING_TRUST = 3.0
#: A recording whose noise level is below this fraction of its range is clean: interpolated.
CLEAN = 1e-4


@dataclass(frozen=True)
class Resampled:
    """What :func:`resample_recordings` made of the recordings.

    Attributes
    ----------
    trajectories : ndarray, shape (M, T, d)
    times : ndarray, shape (T,)
        Shared: from 0 to the median trimmed duration.
    durations : ndarray, shape (M,)
        Each recording's own duration after trimming (seconds).
    windows : list of (float, float)
        The recorded time span each demonstration was taken from (after trimming).
    """

    trajectories: np.ndarray
    times: np.ndarray
    durations: np.ndarray
    windows: list


def _checked_recording(trajectory, times, where: str) -> tuple[np.ndarray, np.ndarray]:
    """One recording as (times (n,), positions (n, d)): finite, time never going back,
    repeated time stamps averaged."""
    positions = np.asarray(trajectory, dtype=float) if not isinstance(trajectory, str) else None
    if positions is None or positions.ndim != 2 or positions.shape[1] == 0:
        shape = None if positions is None else positions.shape
        raise TdmpError(f"{where}: expected positions of shape (samples, d), got {shape}")
    stamps = np.asarray(times, dtype=float) if not isinstance(times, str) else None
    if stamps is None or stamps.shape != (len(positions),):
        shape = None if stamps is None else stamps.shape
        raise TdmpError(f"{where}: expected one time per sample, {len(positions)} times, got "
                        f"shape {shape}")
    if len(positions) < 2:
        raise TdmpError(f"{where}: a recording of {len(positions)} sample; it needs two or "
                        f"more")
    bad = ~np.isfinite(positions).all(axis=1) | ~np.isfinite(stamps)
    if bad.any():
        j = int(np.argmax(bad))
        what = "its time" if not np.isfinite(stamps[j]) else "a position"
        raise TdmpError(f"{where}: sample {j} is not a finite number ({what} is "
                        f"{stamps[j] if not np.isfinite(stamps[j]) else positions[j]}); "
                        f"drop or fill such samples before importing")
    steps = np.diff(stamps)
    if np.any(steps < 0):
        j = int(np.argmax(steps < 0)) + 1
        raise TdmpError(f"{where}: time goes backwards at sample {j} ({stamps[j]:g} s after "
                        f"{stamps[j - 1]:g} s)")
    unique, index = np.unique(stamps, return_inverse=True)
    if len(unique) < len(stamps):   # a repeated time stamp: one sample, the mean
        counts = np.bincount(index)
        merged = np.zeros((len(unique), positions.shape[1]))
        np.add.at(merged, index, positions)
        positions, stamps = merged / counts[:, None], unique
    if len(stamps) < 2:
        raise TdmpError(f"{where}: every sample has the same time {stamps[0]:g} s; a recording "
                        f"needs a duration")
    return stamps, positions


def _noise_level(values: np.ndarray) -> float:
    """The white noise's standard deviation in densely sampled values: from the median
    absolute deviation of their second differences (a smooth signal's are near zero; white
    noise's have variance 6 sigma^2)."""
    second = np.diff(values, 2)
    return float(np.median(np.abs(second - np.median(second))) / 0.6745 / np.sqrt(6.0))


def _smoothing_spline(x: np.ndarray, values: np.ndarray):
    """A cubic smoothing spline of ``values`` at ``x``: its smoothing chosen by generalised
    cross-validation (:func:`scipy.interpolate.make_smoothing_spline`), unless that leaves
    residuals far above the noise the samples show: GCV over-smooths clean, densely sampled
    recordings now and then, and those are then interpolated (a natural cubic spline
    through every sample)."""
    from scipy.interpolate import CubicSpline, make_smoothing_spline

    noise = _noise_level(values)
    if noise <= CLEAN * float(np.ptp(values)):   # no noise to take out (and GCV is slow)
        return CubicSpline(x, values, bc_type="natural")
    spline = make_smoothing_spline(x, values)
    residual = float(np.sqrt(np.mean((spline(x) - values) ** 2)))
    if residual <= SMOOTHING_TRUST * noise:
        return spline
    return CubicSpline(x, values, bc_type="natural")


class _Curve:
    """A recording as a function of time: the smoothing spline of each coordinate (its
    smoothing chosen by generalised cross-validation) or linear interpolation."""

    def __init__(self, stamps: np.ndarray, positions: np.ndarray, smoothing):
        self.stamps, self.positions = stamps, positions
        self.origin, self.span = stamps[0], stamps[-1] - stamps[0]
        self.splines = None
        if smoothing == "auto" and len(stamps) >= SPLINE_SAMPLES:
            # on time relative to the span: the smoothing is then of the same order for
            # every recording, whatever its duration
            x = (stamps - self.origin) / self.span
            self.splines = [None if np.ptp(column) == 0.0 else _smoothing_spline(x, column)
                            for column in positions.T]

    def __call__(self, at: np.ndarray) -> np.ndarray:
        """Positions (len(at), d) at times ``at``."""
        if self.splines is None:
            return np.stack([np.interp(at, self.stamps, column) for column in
                             self.positions.T], axis=1)
        x = (at - self.origin) / self.span
        return np.stack([np.full(len(at), column[0]) if spline is None else spline(x)
                         for spline, column in zip(self.splines, self.positions.T)], axis=1)

    def speeds(self) -> np.ndarray:
        """The speed at every sample: the spline's derivative, or finite differences."""
        if self.splines is None:
            velocity = np.gradient(self.positions, self.stamps, axis=0)
        else:
            x = (self.stamps - self.origin) / self.span
            velocity = np.stack([np.zeros(len(x)) if spline is None
                                 else spline.derivative()(x) / self.span
                                 for spline in self.splines], axis=1)
        return np.linalg.norm(velocity, axis=1)


def _motion_window(curve: _Curve, trim: float) -> tuple[float, float]:
    """The time span of the motion (module docstring): from the first sample that moves
    faster than ``trim`` times the peak speed or is farther than ``trim`` / 4 of the
    recording's extent from the first sample, to the last that is faster than that or farther
    than that from the last sample; one sample of rest kept on either side."""
    stamps = curve.stamps
    if trim <= 0:
        return stamps[0], stamps[-1]
    positions = curve(stamps)       # smoothed: noise at rest does not count as motion
    speeds = curve.speeds()
    fast = np.flatnonzero(speeds > trim * speeds.max())
    from_start = np.linalg.norm(positions - positions[0], axis=1)
    from_end = np.linalg.norm(positions - positions[-1], axis=1)
    near = 0.25 * trim * max(float(from_start.max()), float(from_end.max()))
    left = np.flatnonzero(from_start > near)
    away = np.flatnonzero(from_end > near)
    if not fast.size or not left.size or not away.size:
        return stamps[0], stamps[-1]
    first = max(min(int(fast[0]), int(left[0])) - 1, 0)
    last = min(max(int(fast[-1]), int(away[-1])) + 1, len(stamps) - 1)
    return (stamps[first], stamps[last]) if last > first else (stamps[0], stamps[-1])


def resample_recordings(trajectories: Sequence, times: Sequence, *, samples: int | None = None,
                        trim: float = 0.02, smoothing: str | None = "auto",
                        where: str = "recordings", names: Sequence[str] | None = None
                        ) -> Resampled:
    """Recordings of their own lengths, rates and durations on one time grid (module
    docstring).

    Parameters
    ----------
    trajectories : sequence of array_like, each (T_i, d)
    times : sequence of array_like, each (T_i,)
        Each recording's sample times in seconds (any origin, any steps, never decreasing).
    samples : int, optional
        Samples of the shared grid (default: the median of the recordings' counts, within
        20 to 200).
    trim : float
        The rest at either end is trimmed: before the first and after the last sample whose
        speed is above this fraction of the recording's peak speed (default 0.02); 0 keeps
        the whole recording.
    smoothing : {"auto", None}
        ``"auto"``: a smoothing spline per coordinate, its smoothing chosen by generalised
        cross-validation; ``None``: linear interpolation.
    where : str
        How messages name the recordings.
    names : sequence of str, optional
        How messages name each recording (its file, say; default ``where[i]``).

    Returns
    -------
    Resampled
    """
    if isinstance(trajectories, np.ndarray) and trajectories.ndim == 2:
        raise TdmpError(f"{where}: expected a sequence of recordings (one (T_i, d) array "
                        f"each), got one array of shape {trajectories.shape}")
    trajectories, times = list(trajectories), list(times)
    if not trajectories:
        raise TdmpError(f"{where}: no recordings")
    if len(times) != len(trajectories):
        raise TdmpError(f"{where}: {len(trajectories)} recordings but {len(times)} time "
                        f"vectors; need one per recording")
    if smoothing not in ("auto", None):
        raise TdmpError(f"{where} smoothing: expected 'auto' or None, got {smoothing!r}")
    trim = check_positive(trim, f"{where} trim", allow_zero=True)
    if trim >= 0.5:
        raise TdmpError(f"{where} trim: expected a fraction below 0.5, got {trim:g}")
    labels = [f"{where}[{i}]" for i in range(len(trajectories))] if names is None else list(
        names)
    cleaned = [_checked_recording(p, t, label)
               for p, t, label in zip(trajectories, times, labels)]
    dims = {p.shape[1] for _, p in cleaned}
    if len(dims) > 1:
        raise TdmpError(f"{where}: recordings of different dimensions {sorted(dims)}; every "
                        f"demonstration needs the same coordinates")
    curves = [_Curve(stamps, positions, smoothing) for stamps, positions in cleaned]
    windows = [_motion_window(curve, trim) for curve in curves]
    if samples is None:
        counts = [np.sum((c.stamps >= a) & (c.stamps <= b)) for c, (a, b) in zip(curves,
                                                                                   windows)]
        samples = int(np.clip(np.median(counts), *SAMPLES_RANGE))
    samples = check_positive(samples, f"{where} samples", integer=True)
    if samples < 4:
        raise TdmpError(f"{where} samples: need at least 4 samples per demonstration, got "
                        f"{samples}")
    fractions = np.linspace(0.0, 1.0, samples)
    resampled = np.stack([curve(a + fractions * (b - a))
                          for curve, (a, b) in zip(curves, windows)])
    durations = np.array([b - a for a, b in windows])
    duration = float(np.median(durations))
    return Resampled(trajectories=resampled, times=duration * fractions, durations=durations,
                     windows=[(float(a), float(b)) for a, b in windows])


# ------------------------------------------------------------------ files
def read_csv_recording(path, columns: Sequence[str] | None = None
                       ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """One recording from a CSV file: (times (n,), positions (n, d), the columns' names).

    The first line that is neither blank nor a ``#`` comment is the header: it names a time
    column ``t`` (or ``time``) and the position columns, every other column unless
    ``columns`` names them. Values are comma-separated numbers.
    """
    path = as_path(path, "recording")
    check_input_file(path, "a recording (.csv)")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise TdmpError(f"{path}: cannot read as text ({exc})") from None
    rows = [(n, row) for n, row in enumerate(csv.reader(text.splitlines()), start=1)
            if row and "".join(row).strip() and not row[0].lstrip().startswith("#")]
    if not rows:
        raise TdmpError(f"{path}: empty; expected a header line naming t and the position "
                        f"columns, then one sample per line")
    header = [name.strip() for name in rows[0][1]]
    lower = [name.lower() for name in header]
    time_column = next((i for i, name in enumerate(lower) if name in ("t", "time")), None)
    if time_column is None:
        raise TdmpError(f"{path}:{rows[0][0]}: the header {','.join(header)!r} names no time "
                        f"column; the first line must name 't' and the position columns")
    if columns is None:
        chosen = [i for i in range(len(header)) if i != time_column]
    else:
        missing = [c for c in columns if c not in header]
        if missing:
            raise TdmpError(f"{path}: no column {missing[0]!r} (columns: {', '.join(header)})")
        chosen = [header.index(c) for c in columns]
    if not chosen:
        raise TdmpError(f"{path}: only a time column; expected position columns beside it")
    values = []
    for number, row in rows[1:]:
        if len(row) != len(header):
            raise TdmpError(f"{path}:{number}: {len(row)} values, the header names "
                            f"{len(header)}")
        try:
            values.append([float(field) for field in row])
        except ValueError:
            bad = next(f for f in row if not _is_number(f))
            raise TdmpError(f"{path}:{number}: {bad.strip()[:40]!r} is not a number") from None
    if not values:
        raise TdmpError(f"{path}: a header but no samples")
    table = np.array(values)
    return table[:, time_column], table[:, chosen], [header[i] for i in chosen]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


#: Message types a bag's topic may have, and how each gives the position.
BAG_TYPES = {
    "geometry_msgs/msg/PoseStamped": lambda m: _xyz(m.pose.position),
    "geometry_msgs/msg/PoseWithCovarianceStamped": lambda m: _xyz(m.pose.pose.position),
    "geometry_msgs/msg/PointStamped": lambda m: _xyz(m.point),
    "geometry_msgs/msg/TransformStamped": lambda m: _xyz(m.transform.translation),
    "nav_msgs/msg/Odometry": lambda m: _xyz(m.pose.pose.position),
    "sensor_msgs/msg/JointState": lambda m: np.asarray(m.position, dtype=float),
}


def _xyz(point) -> np.ndarray:
    return np.array([point.x, point.y, point.z], dtype=float)


def read_bag_recording(path, topic: str | None = None
                       ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """One recording from a ROS 1 or ROS 2 bag: (times (n,), positions (n, d), names).

    ``topic`` names the topic (optional when exactly one topic of :data:`BAG_TYPES` is in
    the bag). Times are the messages' header stamps (the bag's receive times where a
    message has none or a zero stamp), in seconds.
    """
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise TdmpError(f"{path}: reading a bag needs rosbags: pip install \"tdmp[ros]\""
                        ) from None
    path = as_path(path, "recording")
    if not path.exists():
        raise TdmpError(f"{path}: no such bag")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except Exception as exc:   # rosbags raises its own errors for what is not a bag
        raise TdmpError(f"{path}: not a readable ROS bag ({type(exc).__name__}: "
                        f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    try:
        return _bag_messages(reader, path, topic)
    finally:
        reader.close()


def _bag_messages(reader, path: Path, topic: str | None):
    connections = reader.connections
    described = ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in connections})) or "none"
    if topic is None:
        usable = sorted({c.topic for c in connections if c.msgtype in BAG_TYPES})
        if len(usable) != 1:
            raise TdmpError(f"{path}: {'no' if not usable else 'several'} topic(s) of a "
                            f"position type; choose one with --topic (topics: {described})")
        topic = usable[0]
    chosen = [c for c in connections if c.topic == topic]
    if not chosen:
        raise TdmpError(f"{path}: no topic {topic!r} (topics: {described})")
    msgtype = chosen[0].msgtype
    if msgtype not in BAG_TYPES:
        raise TdmpError(f"{path}: topic {topic!r} is of type {msgtype}; positions come from "
                        f"{', '.join(sorted(BAG_TYPES))}")
    position_of = BAG_TYPES[msgtype]
    stamps, positions, names = [], [], None
    for connection, received, raw in reader.messages(connections=chosen):
        message = reader.deserialize(raw, connection.msgtype)
        header = getattr(message, "header", None)
        stamp = (header.stamp.sec + 1e-9 * header.stamp.nanosec) if header is not None else 0.0
        stamps.append(stamp if stamp > 0 else 1e-9 * received)
        point = position_of(message)
        if positions and point.shape != positions[0].shape:
            raise TdmpError(f"{path}: topic {topic!r}: message {len(positions)} has "
                            f"{point.size} positions, the first had {positions[0].size}")
        positions.append(point)
        if names is None:
            names = (list(message.name) if msgtype == "sensor_msgs/msg/JointState"
                     and len(message.name) == point.size else ["x", "y", "z"][:point.size])
    if not positions:
        raise TdmpError(f"{path}: topic {topic!r} has no messages")
    return np.array(stamps), np.array(positions), names


def read_recording(path, *, topic: str | None = None, columns: Sequence[str] | None = None
                   ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """One recording from a CSV file (``.csv``) or a ROS bag (a ``.bag`` file, a ROS 2 bag's
    directory or its ``.db3`` / ``.mcap`` file): (times, positions, names)."""
    path = as_path(path, "recording")
    if path.is_dir() or path.suffix.lower() in (".bag", ".db3", ".mcap"):
        if columns is not None:
            raise TdmpError(f"{path}: columns are for CSV recordings; a bag's topic gives "
                            f"its positions (--topic)")
        return read_bag_recording(path, topic)
    if topic is not None:
        raise TdmpError(f"{path}: --topic is for bags; a CSV recording names its columns in "
                        f"its header")
    return read_csv_recording(path, columns)


def read_recordings(paths: Sequence, *, topic: str | None = None,
                    columns: Sequence[str] | None = None) -> tuple[list, list, list[str]]:
    """Several recordings (:func:`read_recording` each) of the same coordinates: (times,
    positions, names), one list entry per recording."""
    paths = list(paths)
    if not paths:
        raise TdmpError("recordings: none given")
    times, positions, names = [], [], None
    for path in paths:
        t, p, found = read_recording(path, topic=topic, columns=columns)
        if names is not None and found != names:
            raise TdmpError(f"{path}: its coordinates are {', '.join(found)}, those of "
                            f"{paths[0]} are {', '.join(names)}; every recording needs the "
                            f"same ones")
        names = found
        times.append(t)
        positions.append(p)
    return times, positions, names
