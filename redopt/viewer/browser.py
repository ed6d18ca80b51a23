"""Screenshots of a page in headless Chromium, driven through the Chrome DevTools protocol (its
websocket, with the ``websockets`` package viser brings): how ``redopt show --screenshot`` and
the viewer's test see the viewer in a real browser, WebGL in software (SwiftShader)."""

from __future__ import annotations

import base64
import itertools
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

from ..errors import ConfigError

__all__ = ["Browser", "find_chromium", "CHROMIUM_FLAGS"]

CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--hide-scrollbars",
    "--mute-audio",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-extensions",
    "--disable-background-networking",
)
"""How Chromium is started: headless, WebGL through SwiftShader (no GPU needed)."""
_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
_HIDE_NOTICES = (  # viser's "software WebGL" notice would cover the scene in every still
    "document.head.insertAdjacentHTML('beforeend', "
    "'<style>[class*=\"mantine-Notification\"] {display: none !important}</style>')"
)


def find_chromium() -> str | None:
    """The path of a Chromium or Chrome executable on PATH, or None."""
    return next((p for p in map(shutil.which, _NAMES) if p), None)


class Browser:
    """One headless Chromium with one page, of ``size`` (width, height) pixels; use as a context
    manager (or call :meth:`close`): the process ends and its profile folder is removed."""

    def __init__(self, size: tuple[int, int] = (1024, 768), executable: str | None = None, timeout: float = 30.0):
        from websockets.sync.client import connect

        exe = executable or find_chromium()
        if exe is None:
            raise ConfigError(f"no Chromium found (looked for {', '.join(_NAMES)} on PATH)")
        self.size, self.timeout = size, timeout
        self._profile = Path(tempfile.mkdtemp(prefix="redopt-chromium-"))
        width, height = size
        self._process = subprocess.Popen(
            [exe, *CHROMIUM_FLAGS, f"--window-size={width},{height}", "--remote-debugging-port=0"]
            + [f"--user-data-dir={self._profile}", "about:blank"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        self._ids = itertools.count(1)
        try:
            port = self._devtools_port()
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=timeout) as r:
                pages = [p for p in json.load(r) if p.get("type") == "page"]
            self._ws = connect(pages[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=timeout)
            self.call(
                "Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False
            )
        except BaseException:
            self.close()
            raise

    def _devtools_port(self) -> int:
        """The port Chromium chose; it writes it to DevToolsActivePort in the profile once listening."""
        file, end = self._profile / "DevToolsActivePort", time.monotonic() + self.timeout
        while time.monotonic() < end:
            if self._process.poll() is not None:
                raise ConfigError(f"Chromium exited at start (status {self._process.returncode})")
            text = file.read_text() if file.is_file() else ""
            if text.strip():
                return int(text.split()[0])
            time.sleep(0.05)
        raise ConfigError(f"Chromium did not open its DevTools port within {self.timeout:g} s")

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        """Send one DevTools command and return its result (events in between are dropped)."""
        ident = next(self._ids)
        self._ws.send(json.dumps({"id": ident, "method": method, "params": params}))
        end = time.monotonic() + self.timeout
        while True:
            message = json.loads(self._ws.recv(timeout=max(0.1, end - time.monotonic())))
            if message.get("id") == ident:
                if "error" in message:
                    raise ConfigError(f"Chromium: {method}: {message['error'].get('message', message['error'])}")
                return dict(message.get("result", {}))

    def open(self, url: str) -> None:
        """Load ``url`` (returns once navigation started; the page's scripts go on)."""
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page."""
        return self.call("Runtime.evaluate", expression=expression, returnByValue=True).get("result", {}).get("value")

    def screenshot(self, path: str | Path | None = None) -> bytes:
        """A PNG of the page as shown (written to ``path`` if given)."""
        self.evaluate(_HIDE_NOTICES)
        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            Path(path).write_bytes(png)
        return png

    def settled_screenshot(self, path: str | Path | None = None, every: float = 0.5, most: float = 15.0) -> bytes:
        """A screenshot once two in a row, ``every`` seconds apart, are the same (or after ``most`` seconds)."""
        end, last = time.monotonic() + most, b""
        while True:
            time.sleep(every)
            png = self.screenshot()
            if png == last or time.monotonic() > end:
                break
            last = png
        if path is not None:
            Path(path).write_bytes(png)
        return png

    def close(self) -> None:
        """End Chromium and remove its profile."""
        ws = getattr(self, "_ws", None)
        if ws is not None:
            try:
                ws.send(json.dumps({"id": next(self._ids), "method": "Browser.close"}))
            except Exception:  # already gone
                pass
            ws.close()
        try:
            self._process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
