"""A headless Chromium driven over the Chrome DevTools Protocol, standard library only.

The browser is started with ``--remote-debugging-pipe``: it reads protocol messages (JSON, each
ended by a NUL byte) from its file descriptor 3 and writes its answers and events to 4. One
:class:`Browser` per test module; :meth:`Browser.new_page` opens a tab (a target attached in
flat mode: its commands carry a ``sessionId``). Input goes through the browser's own event
pipeline (``Input.dispatchMouseEvent`` / ``Input.dispatchTouchEvent``), as a person's does.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time

#: The names Debian and others give the browser binary, first found wins.
BINARIES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """The Chromium binary ``$CEWRITE_CHROMIUM`` names, or the first of :data:`BINARIES` on PATH, or None."""
    given = os.environ.get("CEWRITE_CHROMIUM")
    if given:
        return shutil.which(given)
    for name in BINARIES:
        path = shutil.which(name)
        if path:
            return path
    return None


class CDPError(RuntimeError):
    """The browser answered a command with an error, or did not answer in time."""


class Browser:
    """A headless Chromium process and its DevTools pipe."""

    def __init__(self, binary: str, *, timeout_s: float = 10.0, flags: tuple[str, ...] = ("--disable-gpu",)):
        """``flags``: the browser's rendering flags (no GPU by default; a WebGL page needs
        SwiftShader's: ``--use-gl=swiftshader --enable-unsafe-swiftshader``)."""
        self.timeout_s = timeout_s
        self._profile = tempfile.mkdtemp(prefix="cewrite-chromium-")
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()

        def child_fds():  # the browser's fd 3 reads our commands, its fd 4 writes its messages
            r, w = (fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (to_browser_r, from_browser_w))
            os.dup2(r, 3)
            os.dup2(w, 4)

        self.process = subprocess.Popen(
            [binary, "--headless", "--no-sandbox", *flags, "--no-first-run", "--no-default-browser-check",
             "--disable-extensions", "--disable-background-networking", "--disable-sync", "--mute-audio",
             "--remote-debugging-pipe", f"--user-data-dir={self._profile}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=child_fds, pass_fds=(3, 4, to_browser_r, from_browser_w), close_fds=True,
            start_new_session=True,  # its helper processes in a group of their own, to end together
        )
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._next_id = 0
        self._lock = threading.Lock()
        self._cond = threading.Condition()
        self._answers: dict[int, dict] = {}
        self._events: list[dict] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    # ------------------------------------------------------------------ the pipe

    def _read(self) -> None:
        buffer = b""
        while True:
            try:
                chunk = os.read(self._from_browser, 1 << 16)
            except OSError:
                chunk = b""
            if not chunk:
                with self._cond:
                    self._events.append({"method": "_closed"})
                    self._cond.notify_all()
                return
            buffer += chunk
            *messages, buffer = buffer.split(b"\0")
            with self._cond:
                for raw in messages:
                    message = json.loads(raw)
                    if "id" in message:
                        self._answers[message["id"]] = message
                    else:
                        self._events.append(message)
                self._cond.notify_all()

    def post(self, method: str, params: dict | None = None, *, session: str | None = None) -> int:
        """Send one command without waiting; its number, for :meth:`result`."""
        with self._lock:
            self._next_id += 1
            number = self._next_id
            message = {"id": number, "method": method, "params": params or {}}
            if session is not None:
                message["sessionId"] = session
            os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        return number

    def send(self, method: str, params: dict | None = None, *, session: str | None = None) -> dict:
        """Send one command and wait for its result (raises :class:`CDPError` on an error answer)."""
        return self.result(self.post(method, params, session=session), method)

    def result(self, number: int, method: str = "a command") -> dict:
        """The result of the command ``number`` (waiting for it)."""
        deadline = time.monotonic() + self.timeout_s
        with self._cond:
            while number not in self._answers:
                left = deadline - time.monotonic()
                if left <= 0 or self.process.poll() is not None:
                    raise CDPError(f"no answer to {method} within {self.timeout_s} s")
                self._cond.wait(left)
            answer = self._answers.pop(number)
        if "error" in answer:
            raise CDPError(f"{method}: {answer['error']}")
        return answer.get("result", {})

    def wait_event(self, method: str, *, session: str | None = None, timeout_s: float | None = None) -> dict:
        """The first event ``method`` (of ``session``) not yet consumed, waiting for it."""
        deadline = time.monotonic() + (timeout_s or self.timeout_s)
        with self._cond:
            while True:
                for i, event in enumerate(self._events):
                    if event.get("method") == method and (session is None or event.get("sessionId") == session):
                        return self._events.pop(i)
                left = deadline - time.monotonic()
                if left <= 0:
                    raise CDPError(f"no {method} event within {timeout_s or self.timeout_s} s")
                self._cond.wait(left)

    # ------------------------------------------------------------------ tabs

    def new_page(self, url: str, *, width: int = 800, height: int = 700, scale: float = 1.0) -> Page:
        """A new tab showing ``url`` (loaded) in a viewport of ``width`` x ``height`` CSS px."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        page = Page(self, target, session)
        page.send("Page.enable")
        page.send("Runtime.enable")
        page.send("Emulation.setDeviceMetricsOverride",
                  {"width": width, "height": height, "deviceScaleFactor": scale, "mobile": False})
        page.navigate(url)
        return page

    def close(self) -> None:
        try:
            self.send("Browser.close")
        except (CDPError, OSError):
            pass
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(self.process.pid, signal.SIGKILL)  # the group this browser leads
            except OSError:
                self.process.kill()
            self.process.wait()
        for fd in (self._to_browser, self._from_browser):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self._profile, ignore_errors=True)


class Page:
    """One tab: commands go to its session."""

    def __init__(self, browser: Browser, target: str, session: str):
        self.browser, self.target, self.session = browser, target, session

    def send(self, method: str, params: dict | None = None) -> dict:
        return self.browser.send(method, params, session=self.session)

    def navigate(self, url: str) -> None:
        self.send("Page.navigate", {"url": url})
        self.browser.wait_event("Page.loadEventFired", session=self.session)

    def evaluate(self, expression: str):
        """The JSON value of a JavaScript expression in the page (promises awaited)."""
        result = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True, "awaitPromise": True})
        if "exceptionDetails" in result:
            raise CDPError(f"{expression[:80]}: {result['exceptionDetails'].get('exception', {}).get('description')}")
        return result["result"].get("value")

    def wait_for(self, expression: str, *, timeout_s: float = 5.0):
        """Poll ``expression`` until it is truthy; its value."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                raise CDPError(f"{expression!r} still false after {timeout_s} s")
            time.sleep(0.02)

    # ------------------------------------------------------------------ input

    def stroke(self, points, *, pointer: str = "mouse", pressure: float | None = None, burst: bool = False) -> None:
        """Press at ``points[0]``, move through the rest, release at the last one (viewport CSS px).

        ``pointer``: "mouse", "pen" (``pressure`` as the pen's force) or "touch". Each event is
        sent once the previous one was handled, or with ``burst`` all moves at once (as a fast
        pen gives them: the browser coalesces those of one frame into one pointermove)."""
        self.send("Page.bringToFront")  # a tab in the background gets its input late (its frames throttled)
        (x0, y0), rest = points[0], points[1:]
        if pointer == "touch":
            down = ("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": [{"x": x0, "y": y0, "id": 1}]})
            moves = [("Input.dispatchTouchEvent", {"type": "touchMove", "touchPoints": [{"x": x, "y": y, "id": 1}]})
                     for x, y in rest]
            up = ("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
        else:
            extra = {"pointerType": pointer}
            if pressure is not None:
                extra["force"] = pressure
            self.send("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x0, "y": y0, "button": "none",
                                                   "buttons": 0, "pointerType": pointer})
            down = ("Input.dispatchMouseEvent", {"type": "mousePressed", "x": x0, "y": y0, "button": "left",
                                                 "buttons": 1, "clickCount": 1, **extra})
            moves = [("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x, "y": y, "button": "left",
                                                   "buttons": 1, **extra}) for x, y in rest]
            x1, y1 = points[-1]
            up = ("Input.dispatchMouseEvent", {"type": "mouseReleased", "x": x1, "y": y1, "button": "left",
                                               "buttons": 0, "clickCount": 1, **extra})
        self.send(*down)
        if burst:
            for number, (method, _) in [(self.browser.post(m, p, session=self.session), (m, p)) for m, p in moves]:
                self.browser.result(number, method)
        else:
            for method, params in moves:
                self.send(method, params)
        self.send(*up)

    def click(self, selector: str) -> None:
        """A real mouse click at the middle of the element ``selector`` (it must be visible)."""
        box = self.evaluate(f"(() => {{ const r = document.querySelector({json.dumps(selector)})"
                            ".getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2]; })()")
        self.stroke([box], pointer="mouse")
