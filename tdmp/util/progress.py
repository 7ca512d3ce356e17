"""Progress of the steps that take seconds, on stderr (tqdm, the library ``tdmp sweep`` uses).

A :class:`Progress` reports two kinds of news:

* :meth:`Progress.line`: one line per event (a phase's solve and the worst clearance it
  left, an EM round and its models), written with ``tqdm.write`` so that a bar shown at the
  same time stays intact;
* :meth:`Progress.counter`: a loop of n of M (planning demonstrations, refining them, the
  goals of a verification grid). On a terminal it is a tqdm bar, cleared when the loop
  ends; elsewhere (a CI log, a file, a notebook) a bar's carriage returns would pile up on
  one line, so it is a plain line at most every ``interval`` seconds, and one for the last
  item if the loop took that long (a loop done in a moment says nothing).

A step inside another (a task model fitted in an EM round) reports through
:meth:`Progress.nested`: its lines carry both names and, unless asked otherwise, appear only
when the whole family has been silent for ``interval`` seconds, so that a long inner solve
still shows signs of life without drowning the outer step's lines.

Off (``enabled=False``, what every Python function and estimator defaults to, as
scikit-learn's ``verbose``), every call returns at once, and tqdm is not even imported: a
fit without progress imports nothing more than it did. The stream is looked up when a line
is written, so redirecting ``sys.stderr`` (pytest's capture, say) redirects progress too.
Estimators check their ``progress`` setting with :func:`tdmp.util.validation.check_flag`.
"""

from __future__ import annotations

import sys
import time

__all__ = ["Counter", "Progress"]

#: Seconds between two lines of a counter (or of a nested step) when stderr is not a terminal.
LINE_INTERVAL = 2.0


class Progress:
    """Progress lines of one named step (``name: text``), or nothing when not enabled.

    Parameters
    ----------
    enabled : bool
    name : str
        What reports: the start of every line (``task fit``, ``switching``, ``planning``).
    terminal : bool, optional
        Draw counters as bars; default: whether stderr is a terminal when a counter starts.
    interval : float
        Seconds between two lines of a counter drawn as lines (0: a line per item).
    quiet : bool
        Write a line only when this step and the ones it is nested in have written nothing
        for ``interval`` seconds (see :meth:`nested`).
    """

    def __init__(self, enabled: bool, name: str, *, terminal: bool | None = None,
                 interval: float = LINE_INTERVAL, quiet: bool = False, _clock=None):
        self.enabled = bool(enabled)
        self.name = name
        self.terminal = terminal
        self.interval = interval
        self.quiet = quiet
        # When this family of steps last wrote (shared with nested steps).
        self._clock = _clock if _clock is not None else [time.perf_counter()]

    def line(self, text: str) -> bool:
        """Write ``name: text`` as one line on stderr; returns whether it was written."""
        if not self.enabled:
            return False
        now = time.perf_counter()
        if self.quiet and now - self._clock[0] < self.interval:
            return False
        self._clock[0] = now
        from tqdm import tqdm

        tqdm.write(f"{self.name}: {text}", file=sys.stderr)
        sys.stderr.flush()
        return True

    def nested(self, name: str, *, quiet: bool = True) -> Progress:
        """The progress of a step inside this one: lines ``outer: inner: text``, by default
        only after ``interval`` seconds of silence of the whole family."""
        return Progress(self.enabled, f"{self.name}: {name}", terminal=self.terminal,
                        interval=self.interval, quiet=quiet, _clock=self._clock)

    def counter(self, total: int, what: str, unit: str = "it", *, initial: int = 0) -> Counter:
        """A loop of ``total`` items described by ``what`` (``planned``: "planned 3 of 9"),
        ``initial`` of them done already (a resumed sweep); use as a context manager and call
        :meth:`Counter.update` after each item."""
        return Counter(self, total, what, unit, initial)

    def _is_terminal(self) -> bool:
        if self.terminal is not None:
            return self.terminal
        isatty = getattr(sys.stderr, "isatty", None)
        try:
            return bool(isatty and isatty())
        except ValueError:   # a closed stream
            return False


class Counter:
    """n of M items of a :class:`Progress`: a bar on a terminal, lines elsewhere."""

    def __init__(self, progress: Progress, total: int, what: str, unit: str, initial: int = 0):
        self.progress = progress
        self.total = int(total)
        self.what = what
        self.unit = unit
        self.done = int(initial)
        self.started = time.perf_counter()
        self._last_line = self.started
        self._wrote = False
        self._bar = None
        if progress.enabled and progress._is_terminal():
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, initial=self.done, desc=f"{progress.name}: {what}",
                             unit=unit, leave=False, file=sys.stderr, dynamic_ncols=True)

    def update(self, n: int = 1, note: str = "") -> None:
        """``n`` more items done; ``note`` says something about the last (its query)."""
        self.done += n
        if not self.progress.enabled:
            return
        if self._bar is not None:
            if note:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(n)
            return
        now = time.perf_counter()
        due = now - self._last_line >= self.progress.interval
        if due or (self.done >= self.total and self._wrote):
            written = self.progress.line(
                f"{self.what} {self.done} of {self.total}{f', {note}' if note else ''}; "
                f"{now - self.started:.1f} s")
            if written:
                self._last_line, self._wrote = now, True

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Counter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
