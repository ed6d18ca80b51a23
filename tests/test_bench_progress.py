"""Progress bars that keep time while a kernel compiles (redopt.bench.progress)."""

from __future__ import annotations

import time

from redopt.bench import progress


class FakeBar:
    def __init__(self) -> None:
        self.postfixes: list[str] = []

    def set_postfix_str(self, text: str, refresh: bool = True) -> None:
        self.postfixes.append(text)


def test_a_compile_note_shows_what_compiles_and_the_bar_keeps_redrawing(monkeypatch):
    monkeypatch.setattr(progress, "TICK_SECONDS", 0.02)
    bar, passed = FakeBar(), []
    ticker = progress.Ticker(bar, passed.append)
    try:
        note = "compiling the MPC's NLP for panda_pick, code 1a2b3c4d (once; cached in ~/.cache/redopt)"
        ticker.sink(note)
        assert passed == [note]  # passed on unchanged
        assert bar.postfixes[-1] == "compiling the MPC's NLP for panda_pick (0 s)"
        end = time.monotonic() + 30
        while len(bar.postfixes) < 4 and time.monotonic() < end:  # redrawn by its thread, no case finishing
            time.sleep(0.01)
        assert len(bar.postfixes) >= 4 and all(p.startswith("compiling the MPC's NLP") for p in bar.postfixes)
        ticker.done()
        assert bar.postfixes[-1] == ""
        ticker.sink("a note that is not a compile")
        assert bar.postfixes[-1] == "" and passed[-1] == "a note that is not a compile"
    finally:
        ticker.stop()
    drawn = len(bar.postfixes)
    time.sleep(0.1)
    assert len(bar.postfixes) == drawn  # stopped: nothing redraws the bar any more


def test_the_warm_up_bar_shows_no_estimate():
    bar = progress.bar(10, 0, "warm-up", estimate=False)
    try:
        bar.update(3)
        text = str(bar)
        assert "3/10" in text and "<" not in text  # tqdm writes the time left after "<"
    finally:
        bar.close()
