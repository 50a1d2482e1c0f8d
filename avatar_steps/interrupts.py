"""Ctrl-C and SIGTERM, held to even where a library swallows them.

Some libraries import their optional parts inside ``try: ... except BaseException`` (trimesh
does), so a KeyboardInterrupt raised while such an import runs is lost, and the run would go on
to write its outputs and end with status 0. The handlers installed by :func:`handled` also
remember the signal; every atomic writer calls :func:`check` before it renames its output into
place, and so raises it again: an interrupted run never writes a result.
"""

from __future__ import annotations

import contextlib
import signal
import threading


class Terminated(KeyboardInterrupt):
    """SIGTERM (a scheduler cancelling the job): cleaned up as Ctrl-C is."""


_pending: list[type[KeyboardInterrupt]] = []


def _on_sigint(signum, frame):
    _pending.append(KeyboardInterrupt)
    raise KeyboardInterrupt


def _on_sigterm(signum, frame):
    _pending.append(Terminated)
    raise Terminated()


def pending() -> type[KeyboardInterrupt] | None:
    """The kind of the last stop signal received under :func:`handled`, or None."""
    return _pending[-1] if _pending else None


def check() -> None:
    """Raise the stop signal received earlier (one a library may have swallowed), if any."""
    if _pending:
        raise _pending[-1]()


@contextlib.contextmanager
def handled():
    """Within: SIGINT and SIGTERM raise KeyboardInterrupt and :class:`Terminated` and are
    remembered for :func:`check`. Only in the main thread (the only one signals reach); a SIGINT
    that the parent ignores (a background job of a shell without job control) stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    if previous[signal.SIGINT] is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, _on_sigint)
    signal.signal(signal.SIGTERM, _on_sigterm)
    _pending.clear()
    try:
        yield
    finally:
        _pending.clear()  # a writer after this (a caller's, a test's) is not stopped by it
        for s, handler in previous.items():
            signal.signal(s, handler)
