"""A small Chrome DevTools Protocol client over ``--remote-debugging-pipe`` for the report tests.

Headless Chromium (Debian's ``chromium``) is driven through the pipe transport (JSON
messages separated by NUL on fds 3 and 4), so no websocket library is needed. It loads a
page, records console errors, uncaught exceptions, log errors, failed or non-local
requests and JavaScript dialogs, evaluates expressions in the page and takes a screenshot.
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

BINARIES = ("chromium", "chromium-browser", "/usr/lib/chromium/chromium", "google-chrome")


def find_chromium() -> str | None:
    """The path of a Chromium binary, or None."""
    for name in BINARIES:
        path = shutil.which(name) or (name if os.path.isabs(name) and os.access(name, os.X_OK) else None)
        if path:
            return path
    return None


@dataclass
class PageLog:
    """What happened while a page loaded: each list holds one description per event."""

    console_errors: list[str] = field(default_factory=list)
    exceptions: list[str] = field(default_factory=list)
    failed_requests: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)
    dialogs: list[str] = field(default_factory=list)

    def problems(self) -> list[str]:
        """Every error, exception, failed or non-local request and dialog, as one list."""
        remote = [u for u in self.requests if not u.startswith(("file:", "data:", "blob:", "about:"))]
        return (self.console_errors + self.exceptions + self.failed_requests + self.dialogs
                + [f"request off the file: {u}" for u in remote])


def _high_pipe() -> tuple[int, int]:
    """A pipe whose ends are numbered 10 or above, so that moving them onto 3 and 4 clobbers nothing."""
    import fcntl

    r, w = os.pipe()
    out = fcntl.fcntl(r, fcntl.F_DUPFD, 10), fcntl.fcntl(w, fcntl.F_DUPFD, 10)
    os.close(r)
    os.close(w)
    return out


class Browser:
    """One headless Chromium driven over the DevTools pipe; use as a context manager."""

    def __init__(self, binary: str, timeout_s: float = 60.0) -> None:
        self.binary, self.timeout_s = binary, timeout_s
        self._id = 0
        self._buf = b""
        self._events: list[dict[str, Any]] = []

    def __enter__(self) -> Browser:
        self._profile = tempfile.mkdtemp(prefix="cobra-chromium-")
        to_browser_r, self._to_browser = _high_pipe()
        self._from_browser, from_browser_w = _high_pipe()
        args = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-extensions",
                "--disable-background-networking", "--disable-sync", "--remote-debugging-pipe",
                f"--user-data-dir={self._profile}", "about:blank"]
        # the pipe transport reads fd 3 and writes fd 4: bash moves our pipe ends there (dash
        # redirects single-digit descriptors only)
        script = f'exec "$@" 3<&{to_browser_r} 4>&{from_browser_w} {to_browser_r}<&- {from_browser_w}>&-'
        self._proc = subprocess.Popen([shutil.which("bash") or "/bin/bash", "-c", script, "bash", self.binary, *args],
                                      pass_fds=(to_browser_r, from_browser_w), stdin=subprocess.DEVNULL,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_browser_r)
        os.close(from_browser_w)
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self._send("Browser.close")
            self._proc.wait(timeout=10)
        except (OSError, TimeoutError, subprocess.TimeoutExpired):
            self._proc.kill()
            self._proc.wait()
        finally:
            os.close(self._to_browser)
            os.close(self._from_browser)
            shutil.rmtree(self._profile, ignore_errors=True)

    def _send(self, method: str, params: dict[str, Any] | None = None, session: str | None = None) -> int:
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._to_browser, json.dumps(msg).encode() + b"\0")
        return self._id

    def _read_one(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._from_browser], [], [], left)[0]:
                raise TimeoutError("chromium did not answer over the DevTools pipe in time")
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise ConnectionError("chromium closed the DevTools pipe")
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        msg: dict[str, Any] = json.loads(raw)
        return msg

    def call(self, method: str, params: dict[str, Any] | None = None, session: str | None = None) -> dict[str, Any]:
        """Send a command and wait for its answer (events meanwhile are kept for :meth:`wait_event`)."""
        mid = self._send(method, params, session)
        deadline = time.monotonic() + self.timeout_s
        while True:
            msg = self._read_one(deadline)
            if msg.get("id") == mid:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                result: dict[str, Any] = msg.get("result", {})
                return result
            self._keep(msg)

    def _keep(self, msg: dict[str, Any]) -> None:
        """Keep an event; a JavaScript dialog is accepted at once (it would block the page)."""
        if "method" not in msg:
            return
        self._events.append(msg)
        if msg["method"] == "Page.javascriptDialogOpening":
            self._send("Page.handleJavaScriptDialog", {"accept": True}, msg.get("sessionId"))

    def wait_event(self, method: str, timeout_s: float) -> dict[str, Any]:
        """The next event ``method`` (kept or arriving), waiting up to ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            for k, ev in enumerate(self._events):
                if ev["method"] == method:
                    return self._events.pop(k)
            self._keep(self._read_one(deadline))

    def drain(self, settle_s: float) -> None:
        """Collect events for ``settle_s`` more seconds."""
        deadline = time.monotonic() + settle_s
        try:
            while True:
                self._keep(self._read_one(deadline))
        except TimeoutError:
            pass

    def open_page(self, url: str, width: int = 1200, height: int = 900) -> Page:
        """A new tab with every event domain on, navigated to ``url`` and loaded."""
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable", session=session)
        self.call("Emulation.setDeviceMetricsOverride",
                  {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False}, session=session)
        self._events.clear()
        self.call("Page.navigate", {"url": url}, session=session)
        self.wait_event("Page.loadEventFired", self.timeout_s)
        self.drain(1.0)
        return Page(self, session)

    def take_events(self) -> list[dict[str, Any]]:
        out, self._events = self._events, []
        return out


class Page:
    """A loaded tab: its event log, expressions evaluated in it, screenshots."""

    def __init__(self, browser: Browser, session: str) -> None:
        self.browser, self.session = browser, session

    def log(self) -> PageLog:
        """The events since the navigation, sorted into a :class:`PageLog`."""
        out = PageLog()
        for ev in self.browser.take_events():
            p, m = ev.get("params", {}), ev["method"]
            if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.console_errors.append(" ".join(str(a.get("value", a.get("description", ""))) for a in p["args"]))
            elif m == "Runtime.exceptionThrown":
                out.exceptions.append(str(p.get("exceptionDetails", {}).get("text", p)))
            elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                out.console_errors.append(str(p["entry"].get("text")))
            elif m == "Network.loadingFailed":
                out.failed_requests.append(f"{p.get('errorText')} ({p.get('requestId')})")
            elif m == "Network.requestWillBeSent":
                out.requests.append(str(p.get("request", {}).get("url", "")))
            elif m == "Page.javascriptDialogOpening":
                out.dialogs.append(f"dialog {p.get('type')}: {p.get('message')}")
        return out

    def evaluate(self, expression: str) -> Any:
        """The JSON value of ``expression`` in the page."""
        res = self.browser.call("Runtime.evaluate", {"expression": expression, "returnByValue": True},
                                session=self.session)
        if "exceptionDetails" in res:
            raise RuntimeError(f"{expression[:60]}...: {res['exceptionDetails'].get('text')}")
        return res["result"].get("value")

    def screenshot(self, path: Path) -> Path:
        """A PNG of the whole page (beyond the viewport)."""
        data = self.browser.call("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True},
                                 session=self.session)["data"]
        path.write_bytes(base64.b64decode(data))
        return path
