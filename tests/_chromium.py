"""A headless Chromium driven over the DevTools protocol (websockets, no Node), for the viewer's browser tests."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np

# the flags Debian's chromium needs to run headless in a container as root
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
         "--enable-unsafe-swiftshader"]


def chromium_path() -> str | None:
    """The Chromium executable, or None."""
    for candidate in ("/usr/bin/chromium", shutil.which("chromium") or "", shutil.which("chromium-browser") or ""):
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    return None


class Chromium:
    """One headless Chromium showing one page; use as a context manager.

    Args:
        url: the page (opened from the command line: navigating later swaps the page's target).
        width, height: the viewport, CSS pixels.
    """

    def __init__(self, url: str, *, width: int = 1000, height: int = 700) -> None:
        from websockets.sync.client import connect

        exe = chromium_path()
        if exe is None:
            raise RuntimeError("chromium is not installed")
        self._profile = tempfile.mkdtemp(prefix="pushtrack-chromium-")
        self.process = subprocess.Popen(
            [exe, *FLAGS, f"--user-data-dir={self._profile}", f"--window-size={width},{height}",
             "--remote-debugging-port=0", url],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self._ws = None
        try:
            port = self._devtools_port()
            deadline = time.monotonic() + 20
            while True:
                pages = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5).read())
                pages = [p for p in pages if p.get("type") == "page"]
                if pages:
                    break
                if time.monotonic() > deadline:
                    raise RuntimeError("chromium opened no page")
                time.sleep(0.2)
            self._ws = connect(pages[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=20)
            self._id = 0
            self.call("Page.enable")
            self.call("Runtime.enable")
            # the viewport exactly (--window-size includes the window's frame in headless mode)
            self.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1,
                      mobile=False)
        except BaseException:
            self.close()
            raise

    def _devtools_port(self) -> int:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            line = self.process.stderr.readline()
            if not line and self.process.poll() is not None:
                break
            match = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
            if match:
                # keep draining stderr so Chromium never blocks on a full pipe
                import threading
                threading.Thread(target=lambda: [None for _ in self.process.stderr], daemon=True).start()
                return int(match.group(1))
        raise RuntimeError("chromium did not start its DevTools server")

    def call(self, method: str, **params) -> dict:
        """One DevTools command; returns its result (events in between are dropped)."""
        self._id += 1
        self._ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            message = json.loads(self._ws.recv(timeout=60))
            if message.get("id") == self._id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result.get("result", {}).get("value")

    def hide_notifications(self) -> None:
        """Hide viser's notices (e.g. "software WebGL rendering"), which would stand over the scene."""
        self.evaluate("document.getElementById('pushtrack-hide') || document.head.insertAdjacentHTML('beforeend',"
                      " '<style id=pushtrack-hide>[class*=mantine-Notification] { display: none !important; }</style>')")

    def screenshot(self, path: str | os.PathLike | None = None) -> np.ndarray:
        """The page as RGB, array, shape (H, W, 3), uint8 (device pixels); saved as PNG when ``path`` is given."""
        import cv2

        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            Path(path).write_bytes(png)
        bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def close(self) -> None:
        try:
            if self._ws is not None:
                self._ws.close()
        finally:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
            shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> "Chromium":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
