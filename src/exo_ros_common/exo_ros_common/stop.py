"""Stop requests: SIGINT / SIGTERM as a flag, from the first line of a node's life.

A signal must end a node cleanly (exit code 0, no traceback) whenever it arrives: during the
imports, the node's construction, discovery, spinning or shutdown. Python's defaults make a
SIGINT a ``KeyboardInterrupt`` raised wherever the main thread happens to be (an import, say)
and a SIGTERM an immediate death. So every executable calls :func:`install` before importing
anything heavy; the handlers only record the signal, and the node's loop (or the code between
start-up stages) checks :func:`requested` and winds down from the main thread.

Only the standard library is imported here, so installing costs microseconds.

The interpreter's own start-up (before any of our code runs, about 40 ms here) cannot be covered
from inside the process. A parent that starts nodes closes that window by blocking SIGINT and
SIGTERM across ``exec`` (:func:`block_for_child`, as ``preexec_fn``): a signal sent during the
start-up stays pending, and :func:`install` unblocks it once the handlers are in place, so it is
delivered to them. ``exo-bringup`` and the test harness do this.
"""

from __future__ import annotations

import signal

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_received: list[int] = []
_installed = False


def _on_signal(signum, frame) -> None:  # noqa: ARG001 - the signal module's signature
    _received.append(signum)


def install() -> None:
    """Record SIGINT / SIGTERM instead of acting on them; deliver any signal held back so far.

    Idempotent. Leaves the handlers in place until the process exits (a second signal during
    shutdown is then harmless too).
    """
    global _installed
    if not _installed:
        for s in STOP_SIGNALS:
            signal.signal(s, _on_signal)
        _installed = True
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def requested() -> bool:
    """True once a stop signal has arrived."""
    return bool(_received)


def received() -> list[int]:
    """The stop signals received so far, in order."""
    return list(_received)


def ignore() -> None:
    """From now on SIGINT / SIGTERM do nothing: call once the process is on its way out.

    Python's finalization puts the default disposition back for every signal with a Python
    handler, so a second signal during the interpreter's last milliseconds would kill the
    process (exit code -15); an ignored signal stays ignored through finalization.
    """
    for s in STOP_SIGNALS:
        try:
            signal.signal(s, signal.SIG_IGN)
        except ValueError:  # not the main thread
            pass


def block_for_child() -> None:
    """``preexec_fn`` for a child process: SIGINT / SIGTERM stay pending until it installs its
    handlers (:func:`install`), so no signal is lost or fatal during the interpreter's start-up."""
    signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
