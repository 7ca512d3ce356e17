"""Demonstrations from recordings as they come: own lengths, rates and durations, noise.

A recording is a sequence of positions with their own sample times: a kinesthetic
demonstration at 100 Hz, a tablet's strokes, a motion-capture take. :func:`resample_recordings`
turns several of them into the one shared time grid that :class:`tdmp.Demonstrations` (and
every DMP rollout map) has, in four steps, each with a default and a way to turn it off:

1. **Checked and cleaned.** Every recording needs two or more finite samples and times that
   never go backwards; samples with the same time stamp (a logger that repeats one) are
   averaged into one. A gap (dropped samples) needs nothing: step 2's spline interpolates
   across it.
2. **Smoothed** (``smoothing="auto"``, default; ``None`` keeps the samples as recorded).
   White sensor noise is taken out of each coordinate by the Whittaker-Eilers smoother
   (least squares with a penalty on the second differences, a pentadiagonal solve), its
   strength set by the discrepancy principle: the residuals' RMS is the noise level the
   samples show, estimated from the median absolute deviation of their third differences
   (which a smooth motion's samples hardly have, white noise's have with variance 20
   sigma^2). The smoother works on the samples in their order (uneven steps count as
   even there; a logger's jitter and a few dropped samples change little), and a clean
   recording (noise below 1e-5 of its range) is kept as it is. The
   recording is then a natural cubic spline through its (smoothed) samples, evaluated on the
   common grid, so irregular steps and gaps are handled by it. (Generalised cross-validation
   of a smoothing spline, :func:`scipy.interpolate.make_smoothing_spline`, is slow on long
   recordings, over-smooths clean strokes and under-smooths fast-sampled noisy ones:
   docs/recordings.md.)
3. **Rest trimmed** (``trim``, default 0.02; 0 keeps everything). A recording usually starts
   before the motion and ends after it. The motion is found on the smoothed recording
   (whether or not the output is smoothed: sensor noise at rest is no motion). It has begun
   by the first sample that is farther from the first sample than ``trim / 4`` of the
   recording's extent, or faster than ``trim`` times the peak speed (the spline's
   derivative) and farther from the first sample than four times the noise level; it
   started where, before that, the speed last rose above ``trim`` times the peak. The end
   likewise, from the last sample; one slow sample is kept on either side. A motion that
   leaves its rest has moved a tiny fraction of its path by the time it is that fast, one
   that creeps into its goal (LASA's) keeps its approach, and the smoothed speed at rest,
   which wanders above a small threshold now and then, comes with no displacement beyond
   the noise.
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
from ..util.validation import TdmpError, as_path, check_choice, check_positive

__all__ = ["BAG_TYPES", "Resampled", "check_resampling", "read_bag_recording", "read_csv_recording",
           "read_recording", "read_recordings", "resample_recordings", "smooth"]

#: Default bounds of the shared number of samples.
SAMPLES_RANGE = (20, 200)
#: Fewest samples in which noise is looked for (fewer: used as they are).
SMOOTHING_SAMPLES = 8
#: A recording whose noise level is below this fraction of its range is clean: used as is.
CLEAN = 1e-5
#: Samples at rest stay within this many times the noise level of where they rest.
NOISE_MARGIN = 4.0
#: Bisection steps on the logarithm of the smoother's strength (over 20 decades).
DISCREPANCY_STEPS = 36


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
        value = stamps[j] if not np.isfinite(stamps[j]) else positions[j]
        raise TdmpError(f"{where}: sample {j} (counting from 0) is not a finite number "
                        f"({what} is {value}); drop or fill such samples before importing")
    steps = np.diff(stamps)
    if np.any(steps < 0):
        j = int(np.argmax(steps < 0)) + 1
        raise TdmpError(f"{where}: time goes backwards at sample {j} (counting from 0; "
                        f"{stamps[j]:g} s after {stamps[j - 1]:g} s)")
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
    absolute deviation of their third differences (a smooth signal's are near zero, down by
    the cube of the step; white noise's have variance 20 sigma^2)."""
    third = np.diff(values, 3)
    return float(np.median(np.abs(third - np.median(third))) / 0.6745 / np.sqrt(20.0))


def _whittaker(values: np.ndarray, smoothing: float) -> np.ndarray:
    """The Whittaker-Eilers smoother: z minimising ||values - z||^2 + smoothing ||D2 z||^2
    (D2 the second differences), a pentadiagonal system solved in O(n)."""
    from scipy.linalg import solveh_banded

    n = len(values)
    bands = np.zeros((3, n))           # upper banded form of I + smoothing D2' D2
    main = np.full(n, 6.0)
    main[[0, -1]], main[[1, -2]] = 1.0, 5.0
    first = np.full(n - 1, -4.0)
    first[[0, -1]] = -2.0
    bands[2] = 1.0 + smoothing * main
    bands[1, 1:] = smoothing * first
    bands[0, 2:] = smoothing
    return solveh_banded(bands, values)


def smooth(values: np.ndarray) -> np.ndarray:
    """White sensor noise taken out of densely sampled values (module docstring): the
    Whittaker-Eilers smoother, its strength by the discrepancy principle (the residuals'
    RMS is the noise level :func:`_noise_level` finds, by bisection on the logarithm of the
    strength); values with no noise to find (below :data:`CLEAN` of their range) as they
    are."""
    values = np.asarray(values, dtype=float)
    noise = _noise_level(values) if len(values) >= SMOOTHING_SAMPLES else 0.0
    if noise <= CLEAN * float(np.ptp(values)):
        return values.copy()
    low, high = -6.0, 14.0
    for _ in range(DISCREPANCY_STEPS):
        middle = 0.5 * (low + high)
        residual = values - _whittaker(values, 10.0**middle)
        if np.sqrt(np.mean(residual**2)) > noise:
            high = middle
        else:
            low = middle
    return _whittaker(values, 10.0**low)


class _Curve:
    """A recording as a function of time: the natural cubic spline through its samples,
    smoothed (:func:`smooth`) or as recorded."""

    def __init__(self, stamps: np.ndarray, positions: np.ndarray, smoothed: bool):
        from scipy.interpolate import CubicSpline

        self.stamps = stamps
        #: the white noise the samples show (all coordinates together; 0 when too few)
        self.noise = (float(np.sqrt(sum(_noise_level(column)**2 for column in positions.T)))
                      if len(stamps) >= SMOOTHING_SAMPLES else 0.0)
        self.positions = (np.stack([smooth(column) for column in positions.T], axis=1)
                          if smoothed else positions)
        self.spline = CubicSpline(stamps, self.positions, bc_type="natural")

    def __call__(self, at: np.ndarray) -> np.ndarray:
        """Positions (len(at), d) at times ``at``."""
        return self.spline(at)

    def speeds(self) -> np.ndarray:
        """The speed at every sample: the spline's derivative."""
        return np.linalg.norm(self.spline.derivative()(self.stamps), axis=1)


def _motion_window(curve: _Curve, trim: float) -> tuple[float, float]:
    """The time span of the motion (module docstring): it has begun by the first sample that
    is farther than ``trim`` / 4 of the recording's extent from the first sample, or that
    is faster than ``trim`` times the peak speed and farther from the first sample than
    :data:`NOISE_MARGIN` times the noise the samples show; it started where, before that,
    the speed last rose above ``trim`` times the peak. The end likewise, from the last
    sample. One slow sample is kept on either side.

    The noise margin keeps sensor noise out: at rest the smoothed speed still wanders above
    a small threshold now and then, but the smoothed position stays within the noise."""
    stamps = curve.stamps
    if trim <= 0:
        return stamps[0], stamps[-1]
    positions = curve.positions     # smoothed: noise at rest does not count as motion
    speeds = curve.speeds()
    fast = speeds > trim * speeds.max()
    from_start = np.linalg.norm(positions - positions[0], axis=1)
    from_end = np.linalg.norm(positions - positions[-1], axis=1)
    near = 0.25 * trim * max(float(from_start.max()), float(from_end.max()))
    margin = NOISE_MARGIN * curve.noise
    begun = np.flatnonzero((from_start > near) | (fast & (from_start > margin)))
    going = np.flatnonzero((from_end > near) | (fast & (from_end > margin)))
    if not begun.size or not going.size:
        return stamps[0], stamps[-1]
    before = np.flatnonzero(~fast[:begun[0]])
    after = np.flatnonzero(~fast[going[-1] + 1:])
    first = int(before[-1]) if before.size else 0
    last = int(going[-1]) + 1 + int(after[0]) if after.size else len(stamps) - 1
    return (stamps[first], stamps[last]) if last > first else (stamps[0], stamps[-1])


def check_resampling(samples, trim, smoothing, label: str = "{}") -> tuple[int | None, float]:
    """The settings of :func:`resample_recordings` checked in one place: ``samples`` None or
    an integer of at least 4, ``trim`` a fraction in [0, 0.5), ``smoothing`` "auto" or
    None. ``label`` names a setting in messages (``label.format("trim")``)."""
    if samples is not None:
        samples = check_positive(samples, label.format("samples"), integer=True)
        if samples < 4:
            raise TdmpError(f"{label.format('samples')}: need at least 4 samples per "
                            f"demonstration, got {samples}")
    trim = check_positive(trim, label.format("trim"), allow_zero=True)
    if trim >= 0.5:
        raise TdmpError(f"{label.format('trim')}: expected a fraction below 0.5, got "
                        f"{trim:g}")
    check_choice(smoothing, ("auto", None), label.format("smoothing"))
    return samples, trim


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
        ``"auto"``: white noise taken out of each coordinate (:func:`smooth`); ``None``:
        the samples as recorded (the spline through them). The rest is found on the
        smoothed recording either way.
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
    samples, trim = check_resampling(samples, trim, smoothing, f"{where}: {{}}")
    labels = [f"{where}[{i}]" for i in range(len(trajectories))] if names is None else list(
        names)
    cleaned = [_checked_recording(p, t, label)
               for p, t, label in zip(trajectories, times, labels)]
    dims = {p.shape[1] for _, p in cleaned}
    if len(dims) > 1:
        raise TdmpError(f"{where}: recordings of different dimensions {sorted(dims)}; every "
                        f"demonstration needs the same coordinates")
    curves = [_Curve(stamps, positions, smoothing == "auto") for stamps, positions in cleaned]
    # the motion is found on the smoothed recording, whether or not the output is smoothed:
    # sensor noise at rest is no motion
    detectors = (curves if smoothing == "auto" else
                 [_Curve(stamps, positions, True) for stamps, positions in cleaned])
    windows = [_motion_window(curve, trim) for curve in detectors]
    if samples is None:
        counts = [np.sum((c.stamps >= a) & (c.stamps <= b)) for c, (a, b) in zip(curves,
                                                                                   windows)]
        samples = int(np.clip(np.median(counts), *SAMPLES_RANGE))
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
                        f"column; the first line must name 't' (or 'time') and the position "
                        f"columns")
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
    lines = [number for number, _ in rows[1:]]
    used = table[:, [time_column, *chosen]]
    if not np.isfinite(used).all():      # named by line here, by sample index beyond
        j = int(np.argmax(~np.isfinite(used).all(axis=1)))
        raise TdmpError(f"{path}:{lines[j]}: not a finite number; drop or fill such samples "
                        f"before importing")
    back = np.flatnonzero(np.diff(table[:, time_column]) < 0)
    if back.size:
        j = int(back[0]) + 1
        raise TdmpError(f"{path}:{lines[j]}: time goes backwards ({table[j, time_column]:g} "
                        f"s after {table[j - 1, time_column]:g} s on line {lines[j - 1]})")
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
