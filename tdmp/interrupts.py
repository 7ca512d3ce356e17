"""Ctrl-C inside a CasADi solver must stop the program, not become a failed solve.

CasADi checks for interrupts while IPOPT runs; a KeyboardInterrupt raised there is caught
inside CasADi and reported as an ordinary solver status ("NonIpopt_Exception_Thrown" or
"User_Requested_Stop"), which callers would take for a failed solve and work around (the
task fit would go on to its next phase and write a different model). :func:`recording_interrupts`
notes that SIGINT arrived, so that the caller can raise KeyboardInterrupt once the solver
has returned.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["recording_interrupts"]


class InterruptRecord:
    """Whether SIGINT arrived inside a :func:`recording_interrupts` block."""

    def __init__(self):
        self.interrupted = False

    def raise_if_interrupted(self) -> None:
        if self.interrupted:
            raise KeyboardInterrupt


@contextmanager
def recording_interrupts():
    """Within the block, SIGINT raises KeyboardInterrupt as usual and is also recorded.

    Yields an :class:`InterruptRecord`; call its ``raise_if_interrupted`` after the solver
    returns. Outside the main thread, or where SIGINT is not handled by Python's default
    handler (ignored, or a handler of the application's own), nothing is changed.
    """
    record = InterruptRecord()
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield record
        return

    def handler(signum, frame):
        record.interrupted = True
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield record
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
