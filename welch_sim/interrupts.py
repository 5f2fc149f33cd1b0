"""Ctrl-C (SIGINT) in ``welch-sim run`` and ``sweep``: what stops and what is still written.

SIGTERM (a batch scheduler's stop at its time limit, ``kill PID``) is handled as a
Ctrl-C wherever the guard handles SIGINT: the rows and runs so far are written and the
command exits with 130.

A :class:`Guard` replaces Python's SIGINT handler for the length of a run or a sweep and
decides, by the phase the program is in, what a Ctrl-C does:

- ``RAISE`` (start-up, optional outputs such as the plots): the first Ctrl-C raises
  :class:`KeyboardInterrupt` where the program is, as Python's own handler does; the
  guard then turns to ``DEFER``.
- ``POLL`` (the control loop): a Ctrl-C is only recorded; the loop asks
  :meth:`Guard.check` once per control tick and stops at the end of that tick, so the
  recorded rows and the plant's state stay consistent.
- ``DEFER`` (writing the outputs that must be complete: the CSV files, the summary,
  moving them into place, the sweep's table): Ctrl-C is recorded and said on stderr,
  and the program finishes what it writes. Any number of Ctrl-C can come; none breaks
  the writing.

Whatever the phase, :attr:`Guard.requested` tells afterwards whether the user asked to
stop, and the command then exits with 130. ``welch-sim``'s ``main`` holds one guard for
the whole command: ``DEFER`` while it imports its modules (numpy and MuJoCo turn an
interrupted import of their C extensions into an ``ImportError``), then ``RAISE``; a
run and a sweep nest their own.

The guard is installed only in the main thread and only where SIGINT has Python's
default handler: a process started with SIGINT ignored (a sweep's workers, a job started
in the background by a shell) keeps ignoring it, and a program embedding welch-sim with
its own handler keeps that one.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading

RAISE, POLL, DEFER = "raise", "poll", "defer"
NOTE = "finishing the outputs so far"  # what a deferred Ctrl-C says while files are written


class Guard:
    """The SIGINT handler of one command, run or sweep (a context manager; see the module
    doc). Guards nest: an inner one handles SIGINT until it exits."""

    def __init__(self, mode: str = RAISE, note: str | None = None):
        self.mode = mode
        self.note = note  # said on stderr (once) when a Ctrl-C is deferred
        self.count = 0  # SIGINTs received while installed
        self._told = False
        self._previous = None
        self._previous_term = None
        self.installed = False

    @property
    def requested(self) -> bool:
        """True once a Ctrl-C came (whatever was done with it)."""
        return self.count > 0

    def __enter__(self) -> Guard:
        current = signal.getsignal(signal.SIGINT)
        ours = isinstance(getattr(current, "__self__", None), Guard)
        if threading.current_thread() is threading.main_thread() and (
            current is signal.default_int_handler or ours
        ):
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)
            self.installed = True
            # SIGTERM (a scheduler's stop, ``kill``) as Ctrl-C, where it has its default
            # action or is ours: never in a sweep's workers, which ignore SIGINT and must
            # die of the SIGTERM their pool stops them with
            term = signal.getsignal(signal.SIGTERM)
            if term is signal.SIG_DFL or isinstance(getattr(term, "__self__", None), Guard):
                self._previous_term = signal.signal(signal.SIGTERM, self._on_sigint)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.installed:
            signal.signal(signal.SIGINT, self._previous)
            if self._previous_term is not None:
                signal.signal(signal.SIGTERM, self._previous_term)
                self._previous_term = None
            self.installed = False
        if self.count and exc_type is not None and issubclass(exc_type, Exception):
            # An error after a Ctrl-C is its consequence: a C extension interrupted while
            # it is imported, say, reports an ImportError. Report the interruption.
            raise KeyboardInterrupt from exc

    def set(self, mode: str, note: str | None = None) -> None:
        """Enter a phase: ``mode`` and the ``note`` said for a deferred Ctrl-C."""
        self.mode, self.note = mode, note

    def _on_sigint(self, signum, frame) -> None:
        self.count += 1
        if self.mode == RAISE:
            self.set(DEFER)  # a second Ctrl-C must not break the clean-up of the first
            raise KeyboardInterrupt
        if self.mode == DEFER and self.note and not self._told:
            self._told = True
            # os.write, not print: the handler may run while the main thread is inside a
            # write to sys.stderr, and a buffered stream refuses a reentrant call.
            os.write(2, f"welch-sim: interrupted; {self.note}\n".encode())

    def check(self) -> None:
        """Raise :class:`KeyboardInterrupt` if a Ctrl-C was recorded (a poll point)."""
        if self.count:
            self.set(DEFER)
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def phase(self, mode: str):
        """Run a block in ``mode``, then defer (never back to raising by itself)."""
        note = self.note
        self.set(mode)
        try:
            yield self
        finally:
            self.set(DEFER, note)


@contextlib.contextmanager
def sigint_blocked():
    """Block SIGINT in this thread for a block (a Ctrl-C then waits, it is not lost).

    Processes started inside the block inherit the blocked signal across ``exec``;
    :func:`ignore_sigint_in_child` turns that into "ignored" once the child runs. This
    is how CPython's own ``multiprocessing.resource_tracker`` starts its process. On a
    platform without ``pthread_sigmask`` (Windows) it does nothing.
    """
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def ignore_sigint_in_child() -> None:
    """In a worker started under :func:`sigint_blocked`: ignore SIGINT, then unblock it
    (a Ctrl-C that came in between is discarded, as meant for the parent)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
