"""Ctrl-C and SIGTERM as one interruption, and the places it must not land.

``install`` makes both signals raise ``KeyboardInterrupt`` (SIGTERM then exits 143, not 130)
and remembers that one came. Two places cannot take an exception raised at an arbitrary
bytecode:
- a weakref callback or a ``__del__``: Python drops it ("Exception ignored"), so
  ``raise_if_interrupted`` at the next progress update raises it again;
- a C library calling back into Python, such as h5py writing through a Python file object:
  HDF5 is left half-way through a write and crashes at close. Code that drives one runs it
  ``with deferred():``, and the interruption is raised when the block ends.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator

_interrupted = False
_stop_signal = signal.SIGINT  # the signal that interrupted us: exit code 128 + its number
_received = 0  # signals received so far
_deferring = 0  # depth of nested ``deferred`` blocks


def on_signal(signum, frame) -> None:
    """The handler of both signals: remember the signal, and raise unless deferred."""
    global _interrupted, _stop_signal, _received
    _interrupted = True
    _stop_signal = signal.Signals(signum)
    _received += 1
    if not _deferring:
        raise KeyboardInterrupt


def install() -> None:
    """Handle Ctrl-C and SIGTERM in this process (main thread only); forget earlier ones."""
    global _interrupted, _stop_signal
    _interrupted, _stop_signal = False, signal.SIGINT
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)


def interrupted() -> bool:
    return _interrupted


def exit_code() -> int:
    """130 after Ctrl-C, 143 after SIGTERM (the shell's 128 + signal number)."""
    return 128 + int(_stop_signal)


def raise_if_interrupted() -> None:
    if _interrupted:
        raise KeyboardInterrupt


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """An interruption that arrives inside the block is raised when the block ends (unless
    the block raised already). Cleanup after an interruption may run in one too: only a new
    signal raises. Only where ``install`` set the handler; elsewhere Python's own Ctrl-C
    handling is untouched."""
    global _deferring
    before = _received
    _deferring += 1
    try:
        yield
    finally:
        _deferring -= 1
    if _received != before and not _deferring:
        raise KeyboardInterrupt
