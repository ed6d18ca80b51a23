"""Telling a real Ctrl-C from a ``KeyboardInterrupt`` (or ``SystemExit``) raised by resolver code.

The command line installs :func:`install`; from then on a ``KeyboardInterrupt`` counts as the
user's only if SIGINT actually arrived. Without it (a notebook, a script) every
``KeyboardInterrupt`` is taken as the user's, as Python does.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

__all__ = ["install", "installed", "ignore", "is_real"]


class _State:
    def __init__(self) -> None:
        self.installed = False
        self.received = False


_STATE = _State()


def _handler(signum: int, frame: Any) -> None:
    _STATE.received = True
    raise KeyboardInterrupt


def install() -> None:
    """Route SIGINT through a handler that records its arrival (main thread only)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _handler)
        _STATE.installed = True


@contextlib.contextmanager
def installed() -> Iterator[None]:
    """:func:`install` for the duration of the block (a ``KeyboardInterrupt`` then counts as the
    user's only if SIGINT arrived, as under the command line), then the previous SIGINT handler
    and state again."""
    previous = signal.getsignal(signal.SIGINT)
    state = (_STATE.installed, _STATE.received)
    install()
    try:
        yield
    finally:
        if previous is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, previous)
        _STATE.installed, _STATE.received = state


def ignore() -> None:
    """For worker processes: SIGINT is the parent's business, so no KeyboardInterrupt is real."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _STATE.installed = True


def is_real(exc: BaseException) -> bool:
    """Whether ``exc`` must end the program rather than the run: a Ctrl-C the user pressed."""
    if not isinstance(exc, KeyboardInterrupt):
        return False
    return _STATE.received or not _STATE.installed
