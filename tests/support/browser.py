"""Open a page in headless Chromium and report what a reader would see: whether every image loaded,
what the page logged, a screenshot and a printout.

Chromium is driven over its DevTools protocol on a pipe (``--remote-debugging-pipe``: JSON messages
separated by NUL bytes on file descriptors 3 and 4), so no websocket client or driver package is
needed. `chromium_path` is None where the Debian ``chromium`` package is missing (``.ci/run`` installs it).
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["PageCheck", "chromium_path", "open_page"]

_IMAGES = (
    "JSON.stringify(Array.from(document.images).map(i => "
    "({alt: i.alt, complete: i.complete, width: i.naturalWidth, height: i.naturalHeight})))"
)


_FIRST_SCREEN = (
    "Array.from(document.body.querySelectorAll('h1,h2,h3,p,li,th,td,figcaption'))"
    ".filter(e => { const r = e.getBoundingClientRect(); return r.bottom > 0 && r.top < innerHeight; })"
    ".map(e => e.innerText).join('\\n')"
)


def chromium_path() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


@dataclass
class PageCheck:
    images: list[dict[str, Any]] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)  # exceptions, console errors, failed loads
    title: str = ""
    first_screen: str = ""  # the visible text of the first viewport, as a reader sees it on opening
    screenshot: bytes = b""
    pdf: bytes = b""

    @property
    def images_loaded(self) -> bool:
        return all(i["complete"] and i["width"] > 0 and i["height"] > 0 for i in self.images)


class _Pipe:
    """One DevTools session over the pipe: commands by id, events kept for later."""

    def __init__(self, to_browser: int, from_browser: int, timeout: float) -> None:
        self.write_fd, self.read_fd = to_browser, from_browser
        self.deadline = time.monotonic() + timeout
        self.buffer = b""
        self.events: list[dict[str, Any]] = []
        self.next_id = 0

    def _message(self) -> dict[str, Any]:
        while b"\0" not in self.buffer:
            left = self.deadline - time.monotonic()
            if left <= 0:
                msg = "chromium did not answer in time"
                raise TimeoutError(msg)
            ready, _, _ = select.select([self.read_fd], [], [], left)
            if ready:
                chunk = os.read(self.read_fd, 1 << 20)
                if not chunk:
                    msg = "chromium closed its DevTools pipe"
                    raise ConnectionError(msg)
                self.buffer += chunk
        raw, self.buffer = self.buffer.split(b"\0", 1)
        message: dict[str, Any] = json.loads(raw)
        return message

    def call(self, method: str, session: str | None = None, **params: Any) -> dict[str, Any]:
        self.next_id += 1
        request: dict[str, Any] = {"id": self.next_id, "method": method, "params": params}
        if session:
            request["sessionId"] = session
        os.write(self.write_fd, json.dumps(request).encode() + b"\0")
        while True:
            message = self._message()
            if message.get("id") == self.next_id:
                if "error" in message:
                    msg = f"{method}: {message['error']}"
                    raise RuntimeError(msg)
                result: dict[str, Any] = message.get("result", {})
                return result
            self.events.append(message)

    def wait_for(self, method: str) -> None:
        while not any(e.get("method") == method for e in self.events):
            self.events.append(self._message())


def _high_fd(fd: int) -> int:
    """A copy of ``fd`` numbered 10 or above, so that placing it on 3 or 4 cannot clobber the other."""
    copy = fcntl.fcntl(fd, fcntl.F_DUPFD, 10)
    os.close(fd)
    return copy


def _errors(events: list[dict[str, Any]]) -> list[str]:
    found = []
    for event in events:
        method, params = event.get("method"), event.get("params", {})
        if method == "Runtime.exceptionThrown":
            found.append(f"exception: {params.get('exceptionDetails', {}).get('text', '')}")
        elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            args = " ".join(str(a.get("value", a.get("description", ""))) for a in params.get("args", []))
            found.append(f"console.{params['type']}: {args}")
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            entry = params["entry"]
            found.append(f"log ({entry.get('source')}): {entry.get('text')} {entry.get('url', '')}".strip())
    return found


def open_page(page: Path, *, width: int = 1200, height: int = 900, timeout: float = 90.0) -> PageCheck:
    """Load ``page`` in headless Chromium and check it; `FileNotFoundError` without Chromium."""
    binary = chromium_path()
    if binary is None:
        msg = "no chromium on PATH (Debian: apt-get install chromium)"
        raise FileNotFoundError(msg)
    to_read, to_browser = os.pipe()
    from_browser, to_write = os.pipe()
    child_in, child_out = _high_fd(to_read), _high_fd(to_write)

    def place_fds() -> None:  # runs in the child before exec: the pipe ends on fds 3 and 4
        os.dup2(child_in, 3)
        os.dup2(child_out, 4)

    with tempfile.TemporaryDirectory(prefix="pickeval-chromium-") as profile:
        args = [
            binary,
            "--headless",
            "--no-sandbox",  # tests may run as root in a container, where the sandbox cannot start
            "--disable-gpu",
            "--no-first-run",
            "--disable-extensions",
            f"--user-data-dir={profile}",
            "--remote-debugging-pipe",
            "about:blank",
        ]
        process = subprocess.Popen(
            args,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            pass_fds=(3, 4),
            preexec_fn=place_fds,
        )
        os.close(child_in)
        os.close(child_out)
        pipe = _Pipe(to_browser, from_browser, timeout)
        try:
            target = pipe.call("Target.createTarget", url="about:blank")["targetId"]
            session = pipe.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
            for domain in ("Page", "Runtime", "Log"):
                pipe.call(f"{domain}.enable", session)
            pipe.call(
                "Emulation.setDeviceMetricsOverride",
                session,
                width=width,
                height=height,
                deviceScaleFactor=1,
                mobile=False,
            )
            pipe.call("Page.navigate", session, url=page.resolve().as_uri())
            pipe.wait_for("Page.loadEventFired")
            check = PageCheck()
            value = pipe.call("Runtime.evaluate", session, expression=_IMAGES, returnByValue=True)
            check.images = json.loads(value["result"]["value"])
            title = pipe.call("Runtime.evaluate", session, expression="document.title", returnByValue=True)
            check.title = str(title["result"]["value"])
            screen = pipe.call("Runtime.evaluate", session, expression=_FIRST_SCREEN, returnByValue=True)
            check.first_screen = str(screen["result"]["value"])
            shot = pipe.call("Page.captureScreenshot", session, format="png", captureBeyondViewport=True)
            check.screenshot = base64.b64decode(shot["data"])
            check.pdf = base64.b64decode(pipe.call("Page.printToPDF", session)["data"])
            check.errors = _errors(pipe.events)
            # closing may cut the pipe before the answer arrives
            with contextlib.suppress(ConnectionError, RuntimeError):
                pipe.call("Browser.close")
            return check
        finally:
            os.close(to_browser)
            os.close(from_browser)
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
