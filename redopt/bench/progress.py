"""Progress bars of a suite run that keep time while nothing finishes.

A kernel's compile can take minutes with no case finishing: the warm-up bar would freeze, clock
included. :class:`Ticker` redraws a bar every few seconds from a thread of its own and shows what
is compiling and for how long (from the one-line notes ``redopt.compiled`` sends, which it passes
on unchanged). The warm-up bar shows no estimate of the time left: compiles dominate it and no
rate predicts them.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from typing import Any

__all__ = ["bar", "Ticker", "TICK_SECONDS"]

TICK_SECONDS = 2.0
"""[s] How often a ticking bar is redrawn."""


def bar(total: int, initial: int, name: str, estimate: bool = True) -> Any:
    """A tqdm bar of cases on stderr; ``estimate``: show the time left."""
    from tqdm import tqdm

    fmt = None if estimate else "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]"
    return tqdm(
        total=total, initial=initial, desc=name, unit="case", file=sys.stderr, dynamic_ncols=True, bar_format=fmt
    )


class Ticker:
    """Redraws ``bar`` every :data:`TICK_SECONDS` until :meth:`stop`, with "compiling <what>
    (<s> s)" while a compile announced by a note has not been followed by :meth:`done`.
    :meth:`sink` is a notes sink (``redopt.compiled.notes_to``) that passes each note to ``then``."""

    def __init__(self, bar: Any, then: Callable[[str], None] | None) -> None:
        self.bar, self.then = bar, then
        self._compiling: tuple[str, float] | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="redopt-progress", daemon=True)
        self._thread.start()

    def sink(self, text: str) -> None:
        if self.then is not None:
            self.then(text)
        if text.startswith("compiling "):
            with self._lock:
                self._compiling = (text[len("compiling ") :].split(", code", 1)[0][:60], time.monotonic())
            self._draw()

    def done(self) -> None:
        """A case finished its warm-up: whatever it compiled is built."""
        with self._lock:
            self._compiling = None
        self._draw()

    def _draw(self) -> None:
        with self._lock:
            busy = self._compiling
        text = f"compiling {busy[0]} ({time.monotonic() - busy[1]:.0f} s)" if busy else ""
        try:
            self.bar.set_postfix_str(text, refresh=True)
        except Exception:  # a bar closed under the thread's feet
            pass

    def _run(self) -> None:
        while not self._stop.wait(TICK_SECONDS):
            self._draw()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=TICK_SECONDS * 2)
