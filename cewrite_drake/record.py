"""``cewrite record``: demonstrations of a glyph drawn by a person in a browser.

One static page (``static/record.html``: inline script and style, nothing fetched from
anywhere) served on 127.0.0.1 by the standard library's :mod:`http.server`, in a thread. The
person draws each demonstration's strokes with a mouse, pen or finger (Pointer Events: a stroke
runs from pointer-down to pointer-up), sees the earlier demonstrations faded beneath, undoes a
stroke or a demonstration, and presses Save: the page POSTs every point, the server checks the
drawing (:func:`parse_drawing`) and writes the multi-stroke CSV (:func:`csv_text`) at once
(:func:`save_drawing`), then the command ends.

The file: header ``demo,stroke,x,y``, demos and strokes numbered from 0, rows in drawing order,
``x`` right and ``y`` up in the canvas's CSS pixels (origin at its bottom-left corner; the page's
``y`` points down and is flipped here). Nothing is written before Save; a second Save of the same
session is refused; an ``--out`` that exists is replaced only with ``--force`` (checked before
serving, and again at the instant of the rename, :func:`cewrite_drake.files.atomic_open`).

The server answers only requests that carry the session's random token in their path (printed
in the URL) and a ``Host`` of this machine's loopback name, so that another web page open in the
same browser can neither read the page nor post a drawing to it.

Standard library only (and :mod:`cewrite_drake.files`); no numpy, no Drake.
"""

from __future__ import annotations

import hmac
import http.server
import json
import math
import os
import secrets
import sys
import threading
import unicodedata
import webbrowser
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

from .errors import UserError
from .files import atomic_open, quote

#: The address the page is served on: this machine only.
HOST = "127.0.0.1"
#: The most strokes of one glyph and the most demonstrations of one file.
MAX_STROKES, MAX_DEMOS = 20, 100
#: The least demonstrations (every stroke needs two: the multi-stroke CSV's rule).
MIN_DEMOS = 2
#: The least points of one stroke: the demo reader's least samples of a demonstration
#: (``learning.data.MIN_SAMPLES``; a test keeps the two equal), so that every file saved here loads.
MIN_POINTS = 10
#: The most points of one drawing, and the largest request body [bytes] the server reads.
MAX_POINTS, MAX_BODY_BYTES = 500_000, 32 * 2**20
#: The largest coordinate (and canvas side) accepted [CSS px].
MAX_COORDINATE = 1e6
#: The CSV header (the multi-stroke format).
HEADER = ("demo", "stroke", "x", "y")
#: The page, package data.
PAGE = "static/record.html"
#: Where the page's settings go in it (a JSON object, escaped for a <script> element).
CONFIG_SLOT = "{{CONFIG}}"


@dataclass(frozen=True)
class RecordSettings:
    """What ``cewrite record`` asks for: ``demos`` demonstrations of ``strokes`` strokes of
    ``glyph`` (one character), saved to ``out`` (a .csv; replaced only with ``force``)."""

    glyph: str
    strokes: int
    demos: int
    out: Path
    force: bool = False


def check_settings(glyph: str, strokes: int, demos: int, out, *, force: bool = False) -> RecordSettings:
    """The settings, checked (a :class:`UserError` naming the problem), before anything is served."""
    glyph = unicodedata.normalize("NFC", str(glyph))
    if len(glyph) != 1 or not glyph.isprintable() or glyph.isspace():
        raise UserError(f"--glyph must be one printable character, such as t or W, got {quote(repr(glyph))}")
    if not MIN_DEMOS <= demos <= MAX_DEMOS:
        raise UserError(f"--demos must be {MIN_DEMOS} to {MAX_DEMOS} (each stroke needs 2 demonstrations), got {demos}")
    if not 1 <= strokes <= MAX_STROKES:
        raise UserError(f"--strokes must be 1 to {MAX_STROKES}, got {strokes}")
    if str(out).strip() == "":
        raise UserError("--out is empty: give a file name, e.g. my_t.csv")
    out = Path(out)
    if out.suffix.lower() != ".csv":
        raise UserError(f"--out must end in .csv, got {quote(out)}")
    if os.path.lexists(out):
        if out.is_dir():
            raise UserError(f"--out {quote(out)} is a folder; give a file name, e.g. {quote(out / 'my_t.csv')}")
        if not out.is_file():
            raise UserError(f"--out {quote(out)} exists and is not a regular file")
        if not force:
            raise UserError(f"--out {quote(out)} exists; give another name, or --force to replace it after the save")
    _check_writable_folder(out)
    return RecordSettings(glyph, strokes, demos, out, force)


def _check_writable_folder(out: Path) -> None:
    """Raise :class:`UserError` unless the file ``out`` could be created (its nearest existing
    ancestor is a folder this process may write), without creating anything."""
    parent = out.absolute().parent
    while not parent.exists():
        if parent.is_symlink():
            raise UserError(f"--out {quote(out)}: {quote(parent)} is a symlink to a missing folder")
        parent = parent.parent
    if not parent.is_dir():
        raise UserError(f"--out {quote(out)}: {quote(parent)} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"--out {quote(out)}: the folder {quote(parent)} is not writable")


# ----------------------------------------------------------------------------- the drawing


def _number(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UserError(f"{what} is not a number ({quote(repr(value), 60)})")
    value = float(value)
    if not math.isfinite(value) or abs(value) > MAX_COORDINATE:
        raise UserError(f"{what} is not a finite number within +-{MAX_COORDINATE:g} ({value})")
    return value


def _refuse_constant(name: str):
    raise UserError(f"the drawing holds {name}, not a finite number")


def parse_drawing(body: bytes | str, settings: RecordSettings) -> list[list[list[tuple[float, float]]]]:
    """The demonstrations of a drawing the page posted, checked, in the file's frame.

    ``body``: JSON ``{"glyph": str, "height": H, "demos": [[[[x, y], ...], ...], ...]}``, the
    points in the canvas's CSS pixels with ``y`` down (the page's), ``H`` the canvas's height.
    Returns ``demos[d][s][i] = (x, H - y)`` [CSS px, y up]. Raises :class:`UserError` (one line)
    unless it holds exactly ``settings.demos`` demonstrations of ``settings.strokes`` strokes,
    each of at least :data:`MIN_POINTS` points that do not all coincide, finite and bounded,
    :data:`MAX_POINTS` in all.
    """
    if isinstance(body, bytes):
        if len(body) > MAX_BODY_BYTES:
            raise UserError(f"the drawing is larger than {MAX_BODY_BYTES} bytes")
        try:
            body = body.decode("utf-8")
        except UnicodeDecodeError:
            raise UserError("the drawing is not UTF-8 text") from None
    try:
        data = json.loads(body, parse_constant=_refuse_constant)
    except (ValueError, RecursionError) as e:
        raise UserError(f"the drawing is not JSON ({quote(e, 120)})") from None
    if not isinstance(data, dict) or not isinstance(data.get("demos"), list):
        raise UserError('the drawing must be a JSON object with a list "demos"')
    if data.get("glyph") != settings.glyph:
        raise UserError(f"the drawing is of glyph {quote(repr(data.get('glyph')), 40)}, this recorder's is "
                        f"{settings.glyph!r} (a page of another session?)")
    height = _number(data.get("height"), "the canvas height")
    if not height > 0:
        raise UserError(f"the canvas height must be positive, got {height}")
    demos = data["demos"]
    if len(demos) != settings.demos:
        raise UserError(f"the drawing has {len(demos)} demonstrations, --demos asks for {settings.demos}")
    out, total = [], 0
    for d, demo in enumerate(demos):
        if not isinstance(demo, list) or len(demo) != settings.strokes:
            n = len(demo) if isinstance(demo, list) else "no list of"
            raise UserError(f"demonstration {d} has {n} strokes, --strokes asks for {settings.strokes}")
        strokes = []
        for s, stroke in enumerate(demo):
            where = f"demonstration {d}, stroke {s}"
            if not isinstance(stroke, list) or len(stroke) < MIN_POINTS:
                n = len(stroke) if isinstance(stroke, list) else "no list of"
                raise UserError(f"{where} has {n} points; a stroke needs at least {MIN_POINTS}")
            total += len(stroke)
            if total > MAX_POINTS:
                raise UserError(f"the drawing has more than {MAX_POINTS} points")
            points = []
            for i, p in enumerate(stroke):
                if not isinstance(p, list) or len(p) != 2:
                    raise UserError(f"{where}, point {i} is not a pair [x, y]")
                x, y = _number(p[0], f"{where}, point {i}, x"), _number(p[1], f"{where}, point {i}, y")
                points.append((x, height - y))
            if all(q == points[0] for q in points):
                raise UserError(f"{where} does not move (all its {len(points)} points are one)")
            strokes.append(points)
        out.append(strokes)
    return out


def _format(v: float) -> str:
    """A coordinate with 3 decimals (CSS px: a thousandth of a pixel), without trailing zeros."""
    text = f"{v:.3f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def csv_text(demos) -> str:
    """The multi-stroke CSV of ``demos[d][s] = [(x, y), ...]`` (module doc)."""
    lines = [",".join(HEADER)]
    for d, demo in enumerate(demos):
        for s, stroke in enumerate(demo):
            lines.extend(f"{d},{s},{_format(x)},{_format(y)}" for x, y in stroke)
    return "\n".join(lines) + "\n"


def save_drawing(demos, settings: RecordSettings) -> Path:
    """Write ``demos`` to ``settings.out`` at once (a temporary file beside it, then one rename);
    an existing file only with ``settings.force``, even one that appeared since the checks."""
    with atomic_open(settings.out, "w", replace=settings.force) as f:
        f.write(csv_text(demos))
    return settings.out


# ----------------------------------------------------------------------------- the server


def page_html(settings: RecordSettings) -> bytes:
    """The page with ``settings`` filled in (the package's ``static/record.html``)."""
    folder, name = PAGE.split("/")
    template = files("cewrite_drake").joinpath(folder).joinpath(name).read_text(encoding="utf-8")
    config = json.dumps({"glyph": settings.glyph, "strokes": settings.strokes, "demos": settings.demos,
                         "out": str(settings.out), "maxPoints": MAX_POINTS})
    # In a <script> element: no "</script>" nor "<!--" may appear in it.
    config = config.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    if template.count(CONFIG_SLOT) != 1:  # pragma: no cover - the package's own file
        raise RuntimeError(f"{PAGE} must hold {CONFIG_SLOT} once")
    return template.replace(CONFIG_SLOT, config).encode("utf-8")


#: The headers of every answer: no caching, no sniffing, no referrer (the URL holds the token),
#: and a page that may talk to this server only.
_HEADERS = {
    "Cache-Control": "no-store",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Content-Security-Policy": "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; "
                               "connect-src 'self'; img-src 'self' data:; base-uri 'none'; form-action 'none'",
}


class _Server(http.server.ThreadingHTTPServer):
    """The recorder's HTTP server. Closing it waits for a save under way (``save_lock``), not
    for idle connections (a browser opens some ahead of need): their threads are daemons."""

    daemon_threads = True
    allow_reuse_address = False

    def __init__(self, port: int, settings: RecordSettings, quiet: bool):
        self.settings = settings
        self.quiet = quiet
        self.token = secrets.token_urlsafe(18)
        self.page = page_html(settings)
        self.save_lock = threading.Lock()
        self.saved = threading.Event()
        self.closing = False  # set under save_lock: no save starts after it
        self.saved_points = 0
        super().__init__((HOST, port), _Handler)

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.server_address[1]}/{self.token}/"

    def handle_error(self, request, client_address):
        """A connection that failed (the browser closed it, a body that never came): one line
        with ``--verbose``, else nothing; the server goes on."""
        if not self.quiet:
            error = sys.exc_info()[1]
            print(f"cewrite record: a request from {client_address[0]} failed: {type(error).__name__}: {error}",
                  file=sys.stderr)


class _Handler(http.server.BaseHTTPRequestHandler):
    server: _Server
    # HTTP/1.0: one request per connection (no keep-alive); a client that sends nothing is
    # dropped after this [s].
    timeout = 10.0
    server_version = "cewrite-record"
    sys_version = ""

    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        if not self.server.quiet:
            super().log_message(format, *args)

    def _answer(self, status: int, body: bytes, content_type: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        for k, v in _HEADERS.items():
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(body)
        self.wfile.flush()

    def _json(self, status: int, value: dict) -> None:
        self._answer(status, json.dumps(value).encode(), "application/json")

    def _trusted(self) -> bool:
        """The request names this server as its host (no DNS rebinding) and holds the token."""
        port = self.server.server_address[1]
        if self.headers.get("Host", "") not in (f"{HOST}:{port}", f"localhost:{port}"):
            return False
        path = self.path.split("?", 1)[0]
        head = f"/{self.server.token}/"
        return hmac.compare_digest(path[: len(head)].encode(), head.encode())

    def do_GET(self):  # noqa: N802 - the base class's name
        if not self._trusted() or self.path.split("?", 1)[0] != f"/{self.server.token}/":
            self._answer(404, b"not found\n", "text/plain; charset=utf-8")
            return
        self._answer(200, self.server.page, "text/html; charset=utf-8")

    def do_POST(self):  # noqa: N802 - the base class's name
        if not self._trusted() or self.path != f"/{self.server.token}/save":
            self._answer(404, b"not found\n", "text/plain; charset=utf-8")
            return
        origin = self.headers.get("Origin")
        port = self.server.server_address[1]
        if origin is not None and origin not in (f"http://{HOST}:{port}", f"http://localhost:{port}"):
            self._json(403, {"error": f"a page of another origin ({quote(origin, 80)}) may not save"})
            return
        if self.headers.get("Content-Type", "").split(";")[0].strip() != "application/json":
            self._json(415, {"error": "the drawing must be sent as application/json"})
            return
        try:
            length = int(self.headers.get("Content-Length", ""))
        except ValueError:
            length = -1
        if not 0 <= length <= MAX_BODY_BYTES:
            self._json(413, {"error": f"the drawing must come with a length of at most {MAX_BODY_BYTES} bytes"})
            return
        body = self.rfile.read(length)
        settings = self.server.settings
        with self.server.save_lock:  # one save at a time; after a save, none
            if self.server.closing:
                self._json(503, {"error": "the recorder is stopping; nothing was saved"})
                return
            if self.server.saved.is_set():
                self._json(409, {"error": f"this session already saved {settings.out}; start cewrite record again "
                                          "for another file"})
                return
            try:
                demos = parse_drawing(body, settings)
                save_drawing(demos, settings)
            except UserError as e:
                self._json(400, {"error": str(e)})
                return
            except OSError as e:  # a full disk, no permission: the drawing stays in the page, to save again
                self._json(500, {"error": f"cannot write {settings.out}: {e.strerror or e}"})
                return
            self.server.saved_points = sum(len(s) for demo in demos for s in demo)
            self._json(200, {"saved": str(settings.out), "points": self.server.saved_points})
            self.server.saved.set()


@dataclass(frozen=True)
class Recorded:
    """What a session saved: the file and its number of points (None: nothing was saved)."""

    out: Path
    points: int | None


class Recorder:
    """A recording session: the server bound to ``port`` (0: any free one) on :data:`HOST`,
    serving in a thread once :meth:`start` is called. A context manager (closing joins it)."""

    def __init__(self, settings: RecordSettings, port: int = 0, *, quiet: bool = True):
        if not 0 <= port <= 65535:
            raise UserError(f"--port must be 0 (any free port) to 65535, got {port}")
        try:
            self._server = _Server(port, settings, quiet)
        except OSError as e:
            raise UserError(f"cannot serve on {HOST}:{port}: {e.strerror or e}") from None
        self.settings = settings
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="cewrite-record", daemon=True)

    @property
    def url(self) -> str:
        """The page's address (with the session's token)."""
        return self._server.url

    def start(self) -> Recorder:
        self._thread.start()
        return self

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until the drawing is saved (True) or ``timeout_s`` passed (False). Waits in short
        steps, so that Ctrl-C reaches the main thread at once."""
        step = 0.2
        remaining = timeout_s
        while not self._server.saved.is_set():
            if remaining is not None:
                if remaining <= 0:
                    return False
                self._server.saved.wait(min(step, remaining))
                remaining -= step
            else:
                self._server.saved.wait(step)
        return True

    def result(self) -> Recorded:
        return Recorded(self.settings.out, self._server.saved_points if self._server.saved.is_set() else None)

    def close(self) -> Recorded:
        """Stop serving; a save under way is finished first, none starts after. What was saved."""
        if self._thread.is_alive():
            self._server.shutdown()
            self._thread.join()
        with self._server.save_lock:
            self._server.closing = True
        self._server.server_close()
        return self.result()

    def __enter__(self) -> Recorder:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


def record(settings: RecordSettings, port: int = 0, *, announce=print, open_browser: bool = False,
           quiet: bool = True) -> Recorded:
    """Serve the page until the person saves (or Ctrl-C: then nothing is written unless a save
    was already under way, which is finished); ``announce(url)`` once it serves."""
    with Recorder(settings, port, quiet=quiet) as recorder:
        announce(recorder.url)
        if open_browser:
            webbrowser.open(recorder.url)
        try:
            recorder.wait()
        except KeyboardInterrupt:
            if recorder.close().points is None:
                raise
    return recorder.result()
