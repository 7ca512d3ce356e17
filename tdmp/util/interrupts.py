"""Ctrl-C inside a CasADi solver must stop the program, not become a failed solve.

CasADi checks for interrupts while IPOPT runs; a KeyboardInterrupt raised there (by Ctrl-C, or
by the command line's SIGTERM handler) is caught
inside CasADi and reported as an ordinary solver status ("NonIpopt_Exception_Thrown" or
"User_Requested_Stop"), which callers would take for a failed solve and work around (the
task fit would go on to its next phase and write a different model). :func:`recording_interrupts`
notes that the signal arrived, so that the caller can raise it again once the solver has
returned.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["recording_interrupts"]


class InterruptRecord:
    """Whether SIGINT (or a SIGTERM the application handles) arrived inside a
    :func:`recording_interrupts` block."""

    def __init__(self):
        self.interrupted = False
        self._again = None

    def raise_if_interrupted(self) -> None:
        if self.interrupted:
            if self._again is not None:   # the application's own SIGTERM handler, again
                self._again()
            raise KeyboardInterrupt


@contextmanager
def recording_interrupts():
    """Within the block, SIGINT raises KeyboardInterrupt as usual and is also recorded.

    Yields an :class:`InterruptRecord`; call its ``raise_if_interrupted`` after the solver
    returns. A SIGTERM handler of the application's own (the command line raises
    ``Terminated`` from it) is wrapped the same way and called again by
    ``raise_if_interrupted``. Outside the main thread, or where SIGINT is not handled by
    Python's default handler (ignored, or a handler of the application's own), SIGINT is
    left alone.
    """
    record = InterruptRecord()
    if threading.current_thread() is not threading.main_thread():
        yield record
        return
    restore = {}

    def on_interrupt(signum, frame):
        record.interrupted = True
        raise KeyboardInterrupt

    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        restore[signal.SIGINT] = signal.default_int_handler
        signal.signal(signal.SIGINT, on_interrupt)
    terminate = signal.getsignal(signal.SIGTERM)
    if callable(terminate):
        def on_terminate(signum, frame):
            record.interrupted = True
            record._again = lambda: terminate(signum, None)
            terminate(signum, frame)

        restore[signal.SIGTERM] = terminate
        signal.signal(signal.SIGTERM, on_terminate)
    try:
        yield record
    finally:
        for signum, handler in restore.items():
            signal.signal(signum, handler)
