"""``cewrite record``: the drawing's checks, the CSV, the server, the command, and the page in a
real headless Chromium driven by scripted pointer input.

Oracles: the multi-stroke CSV contract read back with the csv module (:func:`read_contract`:
header, integer ids, consecutive strokes in writing order, the same strokes in every demo), the
points the test injected (through the browser's own input pipeline) converted by hand to the
file's frame, and a snapshot of the folder's bytes before and after. The browser tests are skipped,
with the reason, where no Chromium binary is on PATH.
"""

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from cdp import Browser, find_chromium
from cewrite_drake.cli import main
from cewrite_drake.errors import UserError
from cewrite_drake.record import (
    MAX_POINTS, Recorder, check_settings, csv_text, page_html, parse_drawing, save_drawing,
)
from conftest import one_error_line, snapshot

ROOT = Path(__file__).resolve().parent.parent


# ----------------------------------------------------------------------------- the contract, read back


def read_contract(path) -> dict:
    """``{(demo, stroke): [(x, y), ...]}`` of a multi-stroke CSV, asserting the contract."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["demo", "stroke", "x", "y"]
    strokes, order = {}, []
    for row in rows[1:]:
        assert len(row) == 4, row
        d, s = int(row[0]), int(row[1])
        x, y = float(row[2]), float(row[3])
        assert math.isfinite(x) and math.isfinite(y)
        if not order or order[-1] != (d, s):
            assert (d, s) not in strokes, f"stroke {(d, s)} interleaved"
            order.append((d, s))
            strokes[(d, s)] = []
        strokes[(d, s)].append((x, y))
    demos = sorted({d for d, _ in order})
    assert demos == list(range(len(demos)))
    n_strokes = {d: [s for dd, s in order if dd == d] for d in demos}
    first = n_strokes[0]
    assert first == list(range(len(first))), "strokes in writing order 0, 1, ..."
    assert all(v == first for v in n_strokes.values()), "every demo has the same strokes"
    assert [d for d, _ in order] == sorted(d for d, _ in order), "demos in order"
    assert all(len(p) >= 2 for p in strokes.values())
    return strokes


def settings(tmp_path, glyph="t", strokes=2, demos=2, name="t.csv", force=False):
    return check_settings(glyph, strokes, demos, tmp_path / name, force=force)


def drawing(n_demos=2, n_strokes=2, n_points=12, glyph="t", height=300.0, shift=0.0):
    """A valid page drawing: stroke (d, s) is a line from (10 d + s + shift, 20) going right and down."""
    demos = [[[[10.0 * d + s + shift + 3.5 * i, 20.0 + 2.25 * i + 40 * s] for i in range(n_points)]
              for s in range(n_strokes)] for d in range(n_demos)]
    return {"glyph": glyph, "width": 400.0, "height": height, "demos": demos}


# ----------------------------------------------------------------------------- the drawing and the CSV


def test_a_drawing_becomes_the_contract_csv_with_y_flipped(tmp_path):
    st = settings(tmp_path)
    body = drawing()
    demos = parse_drawing(json.dumps(body).encode(), st)
    path = save_drawing(demos, st)
    got = read_contract(path)
    assert sorted(got) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    for (d, s), points in got.items():
        expected = [(x, body["height"] - y) for x, y in body["demos"][d][s]]
        assert [c for p in points for c in p] == pytest.approx([c for p in expected for c in p], abs=1e-3)
    assert path.read_text() == csv_text(demos) and [p.name for p in tmp_path.iterdir()] == ["t.csv"]


def test_coordinates_keep_a_thousandth_of_a_pixel():
    text = csv_text([[[(0.1234, -0.0001), (1e5, 250.5)]]])
    assert text == "demo,stroke,x,y\n0,0,0.123,0\n0,0,100000,250.5\n"


def _bad(change):
    body = drawing()
    change(body)
    return json.dumps(body)


@pytest.mark.parametrize("body, message", [
    (_bad(lambda b: b["demos"].pop()), "has 1 demonstrations, --demos asks for 2"),
    (_bad(lambda b: b["demos"][1].pop()), "demonstration 1 has 1 strokes, --strokes asks for 2"),
    (_bad(lambda b: b["demos"][0][1].__setitem__(slice(1, None), [])), "demonstration 0, stroke 1 has 1 points"),
    (_bad(lambda b: b["demos"][1][0].__setitem__(slice(None), [[5, 5]] * 12)), "stroke 0 does not move"),
    (_bad(lambda b: b["demos"][0][0].__setitem__(2, [1, "2"])), "point 2, y is not a number"),
    (_bad(lambda b: b["demos"][0][0].__setitem__(2, [True, 2])), "point 2, x is not a number"),
    (_bad(lambda b: b["demos"][0][0].__setitem__(2, [1, 2, 3])), "point 2 is not a pair"),
    (_bad(lambda b: b["demos"][0][0].__setitem__(2, [1e300, 2])), "not a finite number within"),
    (_bad(lambda b: b.__setitem__("glyph", "x")), "of glyph 'x'"),
    (_bad(lambda b: b.__setitem__("height", 0)), "height must be positive"),
    (_bad(lambda b: b.__setitem__("demos", {})), 'a list "demos"'),
    (json.dumps(drawing()).replace("20.0", "NaN", 1), "holds NaN"),
    (json.dumps(drawing()).replace("20.0", "Infinity", 1), "holds Infinity"),
    ("[1, 2", "not JSON"),
    ("[]", 'a list "demos"'),
    (b"\xff\xfe", "not UTF-8"),
    ("[" * 100000 + "]" * 100000, "not JSON"),
])
def test_a_bad_drawing_is_one_line_naming_the_problem(tmp_path, body, message):
    with pytest.raises(UserError) as e:
        parse_drawing(body if isinstance(body, bytes) else body.encode(), settings(tmp_path))
    assert message in str(e.value) and "\n" not in str(e.value)


def test_a_drawing_of_too_many_points_is_refused(tmp_path, monkeypatch):
    import cewrite_drake.record as record

    assert MAX_POINTS >= 100_000  # an hour of drawing at 30 points a second (what is shipped)
    monkeypatch.setattr(record, "MAX_POINTS", 1000)  # the same check, on a small drawing
    st = settings(tmp_path, demos=2, strokes=1)
    body = {"glyph": "t", "height": 100, "demos": [[[[i % 7, 1] for i in range(989)]], [[[i, 0] for i in range(12)]]]}
    with pytest.raises(UserError, match="more than 1000 points"):
        parse_drawing(json.dumps(body), st)
    body["demos"][0][0].pop()
    assert len(parse_drawing(json.dumps(body), st)[0][0]) == 988


def test_an_atomic_write_that_may_not_replace_refuses_a_file_that_appears_meanwhile(tmp_path):
    """files.atomic_open(replace=False): the complete file gets its name only if the name is free."""
    from cewrite_drake.files import atomic_open

    target = tmp_path / "t.csv"
    with atomic_open(target, "w", replace=False) as f:
        f.write("first\n")
    assert target.read_text() == "first\n"
    with pytest.raises(UserError, match="a file of that name exists"):
        with atomic_open(target, "w", replace=False) as f:
            f.write("second\n")
    other = tmp_path / "u.csv"
    with pytest.raises(UserError, match="appeared while this command ran"):
        with atomic_open(other, "w", replace=False) as f:
            f.write("mine\n" * 1000)
            other.write_text("theirs\n")  # another program takes the name while ours is written
    assert target.read_text() == "first\n" and other.read_text() == "theirs\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "u.csv"]  # no temporary file left


@pytest.mark.parametrize("args, message", [
    (["--glyph", "tt"], "one printable character"),
    (["--glyph", ""], "one printable character"),
    (["--glyph", " "], "one printable character"),
    (["--glyph", "\n"], "one printable character"),
    (["--demos", "1"], "--demos must be 2 to 100"),
    (["--demos", "101"], "--demos must be 2 to 100"),
    (["--strokes", "0"], "--strokes must be 1 to 20"),
    (["--strokes", "x"], "invalid int value"),
    (["--out", "t.txt"], "must end in .csv"),
    (["--out", ""], "--out is empty"),
    (["--out", "folder.csv"], "is a folder"),
    (["--out", "mine.csv"], "exists; give another name, or --force"),
    (["--out", "notes.txt/t.csv"], "is not a folder"),
    (["--port", "70000"], "--port must be 0"),
    (["--port", "-1"], "--port must be 0"),
])
def test_bad_arguments_are_one_error_line_and_nothing_is_served_or_written(tmp_path, monkeypatch, capsys,
                                                                          args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "folder.csv").mkdir()
    (tmp_path / "mine.csv").write_text("demo,stroke,x,y\n")
    (tmp_path / "notes.txt").write_text("my notes")
    before = snapshot(tmp_path)
    given = {"--glyph": "t", "--out": "new.csv"}
    argv = ["record"]
    for k, v in given.items():
        if k not in args:
            argv += [k, v]
    try:
        code = main(argv + args)
    except SystemExit as e:  # argparse's own refusals (a value that is not an int)
        code = e.code
    assert code == 2
    assert message in one_error_line(capsys)
    assert snapshot(tmp_path) == before


def test_a_port_in_use_is_one_error_line(tmp_path, capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["record", "--glyph", "t", "--out", str(tmp_path / "t.csv"), "--port", str(port)]) == 2
    assert f"cannot serve on 127.0.0.1:{port}" in one_error_line(capsys)
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- the server


def _request(url, body=None, *, headers=None, method=None):
    """``(status, parsed JSON or text)`` of one request."""
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    h = {"Content-Type": "application/json"} if data is not None else {}
    h.update(headers or {})
    req = urllib.request.Request(url, data=data, headers=h, method=method)
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            status, raw, kind = r.status, r.read(), r.headers.get("Content-Type", "")
    except urllib.error.HTTPError as e:
        status, raw, kind = e.code, e.read(), e.headers.get("Content-Type", "")
    return status, (json.loads(raw) if kind.startswith("application/json") else raw.decode())


def test_the_page_is_served_with_its_settings_and_fetches_nothing(tmp_path):
    st = settings(tmp_path, glyph="<", strokes=3, demos=4)
    with Recorder(st) as rec:
        status, page = _request(rec.url)
        assert status == 200
        config = json.loads(page.split('<script id="config" type="application/json">')[1].split("</script>")[0])
        assert config["glyph"] == "<" and (config["strokes"], config["demos"]) == (3, 4)
        assert config["out"] == str(st.out)
        assert "src=" not in page and "<link" not in page and "@import" not in page and "url(" not in page
        assert "touch-action: none" in page and "setPointerCapture" in page and "pressure" in page
        base = rec.url.rsplit("/", 2)[0]
        assert _request(base + "/")[0] == 404  # without the token
        assert _request(base + "/xxxxxxxxxxxxxxxxxxxxxxxx/")[0] == 404
        assert _request(rec.url, headers={"Host": "evil.example:80"})[0] == 404  # DNS rebinding
    assert list(tmp_path.iterdir()) == []


def test_a_save_writes_the_file_once_and_a_second_save_is_refused(tmp_path):
    st = settings(tmp_path)
    with Recorder(st) as rec:
        save = rec.url + "save"
        before = snapshot(tmp_path)
        bad = drawing()
        bad["demos"][1].pop()
        assert _request(save, bad) == (400, {"error": "demonstration 1 has 1 strokes, --strokes asks for 2"})
        assert _request(save, drawing(), headers={"Origin": "http://evil.example"})[0] == 403
        assert _request(save, drawing(), headers={"Content-Type": "text/plain"})[0] == 415
        assert _request(rec.url.rsplit("/", 2)[0] + "/save", drawing())[0] == 404
        assert snapshot(tmp_path) == before == {}  # nothing written by a refused save
        assert not rec.wait(timeout_s=0.05)
        status, reply = _request(save, drawing())
        assert status == 200 and reply == {"saved": str(st.out), "points": 2 * 2 * 12}
        first = st.out.read_bytes()
        assert rec.wait(timeout_s=1)
        status, reply = _request(save, drawing(shift=100))
        assert status == 409 and "already saved" in reply["error"]
        assert st.out.read_bytes() == first
    assert read_contract(st.out)[(1, 1)][0] == (11.0, 300.0 - 60.0)
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]


def test_two_saves_at_once_leave_one_whole_file(tmp_path):
    st = settings(tmp_path, demos=5, strokes=3)
    bodies = [drawing(5, 3, 2000, shift=k * 1000) for k in range(4)]
    answers = [None] * len(bodies)
    with Recorder(st) as rec:
        def post(k):
            answers[k] = _request(rec.url + "save", bodies[k])

        threads = [threading.Thread(target=post, args=(k,)) for k in range(len(bodies))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    winners = [k for k, (status, _) in enumerate(answers) if status == 200]
    assert len(winners) == 1 and all(status == 409 for status, _ in answers if status != 200)
    assert st.out.read_text() == csv_text(parse_drawing(json.dumps(bodies[winners[0]]), st))
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]


def test_a_body_too_large_is_refused_before_it_is_read(tmp_path):
    import http.client

    from cewrite_drake.record import MAX_BODY_BYTES

    with Recorder(settings(tmp_path)) as rec:
        host, port = rec.url.split("/")[2].split(":")
        conn = http.client.HTTPConnection(host, int(port), timeout=5)
        conn.putrequest("POST", "/" + rec.url.split("/")[3] + "/save")
        conn.putheader("Content-Type", "application/json")
        conn.putheader("Content-Length", str(MAX_BODY_BYTES + 1))
        conn.endheaders()  # and no body: the answer comes without waiting for it
        answer = conn.getresponse()
        assert answer.status == 413 and "at most" in json.loads(answer.read())["error"]
        conn.close()
    assert list(tmp_path.iterdir()) == []


def test_closing_finishes_a_save_under_way_and_does_not_wait_for_idle_connections(tmp_path, monkeypatch):
    import cewrite_drake.record as record

    started, real = threading.Event(), record.save_drawing

    def slow_save(demos, st):
        started.set()
        time.sleep(0.5)
        return real(demos, st)

    monkeypatch.setattr(record, "save_drawing", slow_save)
    st = settings(tmp_path)
    rec = Recorder(st).start()
    host, port = rec.url.split("/")[2].split(":")
    idle = socket.create_connection((host, int(port)))  # a connection that never sends a request
    answers = []
    poster = threading.Thread(target=lambda: answers.append(_request(rec.url + "save", drawing())))
    poster.start()
    assert started.wait(5)
    t0 = time.monotonic()
    done = rec.close()  # while the save sleeps: it is finished, not cut off
    assert time.monotonic() - t0 < 5.0  # not the idle connection's 10 s
    poster.join()
    idle.close()
    assert answers[0][0] == 200 and done.points == 2 * 2 * 12
    assert st.out.read_text() == csv_text(parse_drawing(json.dumps(drawing()), st))


@pytest.mark.parametrize("ending", ["stalls", "resets"])
def test_a_body_that_never_comes_fails_quietly_and_the_server_goes_on(tmp_path, capsys, monkeypatch, ending):
    import struct

    import cewrite_drake.record as record

    monkeypatch.setattr(record._Handler, "timeout", 0.2)
    with Recorder(settings(tmp_path)) as rec:
        host, port = rec.url.split("/")[2].split(":")
        conn = socket.create_connection((host, int(port)))
        conn.sendall((f"POST /{rec.url.split('/')[3]}/save HTTP/1.0\r\nHost: {host}:{port}\r\n"
                      "Content-Type: application/json\r\nContent-Length: 1000\r\n\r\n{").encode())
        if ending == "resets":  # the browser tab is closed mid-request: a TCP reset
            conn.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            time.sleep(0.05)
            conn.close()
        time.sleep(0.5)  # the server gives up on the body
        conn.close()
        assert _request(rec.url + "save", drawing())[0] == 200
    assert capsys.readouterr().err == ""  # no traceback on the person's terminal


def test_an_out_that_appears_after_the_start_is_not_overwritten_without_force(tmp_path):
    st = settings(tmp_path)
    with Recorder(st) as rec:
        st.out.write_text("someone else's\n")
        status, reply = _request(rec.url + "save", drawing())
        assert status == 400 and "exists" in reply["error"] and "--force" in reply["error"]
        assert st.out.read_text() == "someone else's\n"
        assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]  # no temporary file left
        st.out.unlink()  # the person moves it away and saves again: the drawing was kept
        assert _request(rec.url + "save", drawing())[0] == 200
    read_contract(st.out)


def test_with_force_a_save_replaces_the_old_file_whole(tmp_path):
    (tmp_path / "t.csv").write_text("old\n" * 1000)
    st = settings(tmp_path, force=True)
    with Recorder(st) as rec:
        assert (tmp_path / "t.csv").read_text() == "old\n" * 1000  # nothing before the save
        assert _request(rec.url + "save", drawing())[0] == 200
    assert (tmp_path / "t.csv").read_text() == csv_text(parse_drawing(json.dumps(drawing()), st))


# ----------------------------------------------------------------------------- the command


#: The ``cewrite record`` processes a test started (killed at its end, whatever it asserted).
_STARTED: list = []


@pytest.fixture(autouse=True)
def _no_recorder_left_running():
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _start(tmp_path, *args, name="t.csv"):
    """``cewrite record`` in a process of its own; ``(process, url, out)`` once it serves."""
    out = tmp_path / name
    proc = subprocess.Popen([sys.executable, "-m", "cewrite_drake.cli", "record", "--out", str(out), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    _STARTED.append(proc)
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if line.startswith("http://"):
            return proc, line.strip(), out
    proc.wait()
    raise AssertionError(f"no URL printed: {''.join(lines)} {proc.stderr.read()}")


def _finish(proc, timeout=5):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f"cewrite record still running: {err}") from None
    return proc.returncode, out, err


def test_the_command_prints_the_url_and_exits_0_after_a_save(tmp_path):
    proc, url, out = _start(tmp_path, "--glyph", "t", "--strokes", "2", "--demos", "2", "--port", "0")
    assert url.startswith("http://127.0.0.1:")
    assert _request(url + "save", drawing())[0] == 200
    code, stdout, stderr = _finish(proc)
    assert code == 0 and stderr == "" and f"wrote {out} (2 demonstrations x 2 strokes, 48 points)" in stdout
    read_contract(out)


@pytest.mark.parametrize("sig, code, line", [(signal.SIGINT, 130, "error: interrupted\n"),
                                             (signal.SIGTERM, 143, "error: terminated\n")])
def test_ctrl_c_before_a_save_exits_cleanly_and_writes_nothing(tmp_path, sig, code, line):
    proc, url, out = _start(tmp_path, "--glyph", "t")
    assert _request(url)[0] == 200
    before = snapshot(tmp_path)
    proc.send_signal(sig)
    assert _finish(proc)[::2] == (code, line)
    assert snapshot(tmp_path) == before == {}


def test_the_page_is_in_the_package_with_nothing_to_fill_left():
    """Read through the package (package data: pyproject's package-data and test_repo's installed
    copy check that a wheel carries it)."""
    from importlib.resources import files

    assert files("cewrite_drake").joinpath("static/record.html").is_file()
    page = page_html(check_settings("t", 1, 2, "x.csv")).decode()
    assert "{{" not in page and '"glyph": "t"' in page


# ----------------------------------------------------------------------------- in a real browser


@pytest.fixture(scope="module")
def browser():
    binary = find_chromium()
    if binary is None:
        pytest.skip("no Chromium on PATH (Debian: apt-get install chromium); the browser tests need one")
    b = Browser(binary)
    yield b
    b.close()


class Session:
    """A ``cewrite record`` process and its page in the browser, with the canvas's frame."""

    def __init__(self, browser, tmp_path, *args, name="t.csv", scale=1.0):
        self.proc, self.url, self.out = _start(tmp_path, *args, name=name)
        self.page = browser.new_page(self.url, scale=scale)
        self.box = self.page.evaluate("(() => { const c = document.getElementById('pad'), r = c.getBoundingClientRect();"
                                      " return [r.left + c.clientLeft, r.top + c.clientTop, r.width, r.height]; })()")
        state = self.state()
        assert (state["width"], state["height"]) == (self.box[2], self.box[3])

    def state(self):
        return self.page.evaluate("window.cewriteRecord.state()")

    def draw(self, points, **kw):
        """A stroke through ``points`` in canvas CSS px (y down); the points it should save (y up)."""
        left, top, _, height = self.box
        kw.setdefault("burst", True)
        self.page.stroke([(left + x, top + y) for x, y in points], **kw)
        return [(x, height - y) for x, y in points]

    def close(self):
        self.page.browser.send("Target.closeTarget", {"targetId": self.page.target})
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate()


@pytest.fixture
def session(browser, tmp_path):
    made = []

    def make(*args, **kw):
        made.append(Session(browser, tmp_path, *args, **kw))
        return made[-1]

    yield make
    for s in made:
        s.close()


def path(x0, y0, n, dx, dy, wiggle=0.0):
    """``n`` points from (x0, y0) in steps (dx, dy), with a sideways sine of ``wiggle`` px, fractional."""
    return [(x0 + dx * i + 0.25, y0 + dy * i + wiggle * math.sin(i / 2) + 0.75) for i in range(n)]


def assert_within_1px(saved, injected):
    assert len(saved) == len(injected), (len(saved), len(injected))
    worst = max(max(abs(a - c), abs(b - d)) for (a, b), (c, d) in zip(saved, injected))
    assert worst <= 1.0, worst


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_the_saved_points_are_the_drawn_ones_and_strokes_split_at_pointer_up(session, scale):
    """Mouse, pen (with pressure) and finger; each pointer-down..up is one stroke of the file."""
    s = session("--glyph", "t", "--strokes", "2", "--demos", "2", scale=scale)
    s.page.send("Emulation.setTouchEmulationEnabled", {"enabled": True, "maxTouchPoints": 1})
    expected = {  # event by event (one pointermove each) and in bursts (coalesced into one pointermove)
        (0, 0): s.draw(path(50, 40, 30, 0.5, 6.0, wiggle=3)),                          # the stem of t
        (0, 1): s.draw(path(20, 80, 25, 3.0, 0.0, wiggle=1), burst=True),              # its bar
        (1, 0): s.draw(path(150, 42, 28, 0.25, 6.5), pointer="pen", pressure=0.6, burst=scale == 1),
        (1, 1): s.draw(path(122, 82, 20, 3.5, 0.5), pointer="touch", burst=scale != 1),
    }
    state = s.page.wait_for("window.cewriteRecord.state().demos === 2 && window.cewriteRecord.state()")
    assert state["points"] == sum(len(p) for p in expected.values())
    assert not s.out.exists()
    s.page.click("#save")
    code, stdout, _ = _finish(s.proc)
    assert code == 0 and "wrote" in stdout
    saved = read_contract(s.out)
    assert sorted(saved) == sorted(expected)
    for key, points in expected.items():
        assert_within_1px(saved[key], points)
    assert "Saved 103 points" in s.page.wait_for("document.getElementById('message').textContent")


def test_nothing_is_written_before_save(session, tmp_path):
    s = session("--glyph", "x", "--strokes", "2", "--demos", "2")
    before = snapshot(tmp_path)
    for d in range(2):
        s.draw(path(30 + 100 * d, 30, 15, 4, 4))
        s.draw(path(90 + 100 * d, 30, 15, -4, 4))
    assert s.page.wait_for("window.cewriteRecord.state().demos === 2")
    assert s.page.evaluate("document.getElementById('save').disabled") is False
    time.sleep(0.3)
    assert snapshot(tmp_path) == before
    s.proc.send_signal(signal.SIGINT)  # the person stops the recorder without saving
    code, _, stderr = _finish(s.proc)
    assert code == 130 and stderr == "error: interrupted\n"
    assert snapshot(tmp_path) == before


def test_undo_removes_the_last_stroke_or_the_whole_demo(session):
    s = session("--glyph", "t", "--strokes", "2", "--demos", "2")
    keep_00 = s.draw(path(40, 30, 12, 0, 8))
    s.draw(path(10, 70, 12, 6, 0))                       # demo 0's bar, undone below
    assert s.state()["demos"] == 1
    s.draw(path(140, 30, 12, 0, 8))                      # demo 1's stem, undone by "Undo demo"
    s.page.click("#undo-demo")
    assert (s.state()["demos"], s.state()["strokes"]) == (1, 0)
    s.page.click("#undo-stroke")                         # reopens demo 0 without its bar
    assert (s.state()["demos"], s.state()["strokes"]) == (0, 1)
    keep_01 = s.draw(path(15, 75, 10, 7, 0.5))
    s.draw(path(150, 30, 12, 0, 8))
    s.page.send("Input.dispatchKeyEvent", {"type": "keyDown", "key": "z", "code": "KeyZ", "modifiers": 2,
                                           "windowsVirtualKeyCode": 90})  # Ctrl+Z: undo that stroke
    s.page.send("Input.dispatchKeyEvent", {"type": "keyUp", "key": "z", "code": "KeyZ", "modifiers": 2,
                                           "windowsVirtualKeyCode": 90})
    assert (s.state()["demos"], s.state()["strokes"]) == (1, 0)
    s.draw([(5, 5)])                                     # a tap is not a stroke
    assert (s.state()["demos"], s.state()["strokes"]) == (1, 0)
    keep_10 = s.draw(path(145, 35, 12, 0.5, 8))
    keep_11 = s.draw(path(120, 72, 12, 6, 0))
    s.page.click("#save")
    assert _finish(s.proc)[0] == 0
    saved = read_contract(s.out)
    for key, points in {(0, 0): keep_00, (0, 1): keep_01, (1, 0): keep_10, (1, 1): keep_11}.items():
        assert_within_1px(saved[key], points)
    assert len(saved) == 4


def test_the_earlier_demos_are_drawn_faded_beneath(session):
    s = session("--glyph", "t", "--strokes", "2", "--demos", "2")
    s.draw(path(20, 100, 40, 5, 0))                      # demo 0: a horizontal line at y = 100.75
    s.draw(path(100, 20, 10, 0, 3))                      # and a short stroke at the top
    s.draw(path(300, 20, 40, 0, 5))                      # demo 1, under way: a vertical line at x = 300.25
    assert (s.state()["demos"], s.state()["strokes"]) == (1, 1)
    pixel = ("(([x, y]) => { const c = document.getElementById('pad'), k = c.width / c.getBoundingClientRect().width;"
             " return c.getContext('2d').getImageData(Math.floor(x * k), Math.floor(y * k), 1, 1).data[3]; })")
    faded = s.page.evaluate(f"{pixel}([60.5, 100.75])")    # on demo 0
    solid = s.page.evaluate(f"{pixel}([300.25, 110.5])")  # on the stroke being drawn
    blank = s.page.evaluate(f"{pixel}([60.5, 160.5])")
    assert blank == 0 and 0 < faded < 100 and solid > 200, (faded, solid, blank)
    # "Undo demo" removes the demonstration under way: its ink goes, the faded one stays.
    s.page.click("#undo-demo")
    assert (s.state()["demos"], s.state()["strokes"]) == (1, 0)
    assert s.page.evaluate(f"{pixel}([300.25, 110.5])") == 0
    assert s.page.evaluate(f"{pixel}([60.5, 100.75])") == faded
    assert s.state()["points"] == 50


def test_a_second_session_with_force_replaces_the_first_file_whole(session, tmp_path):
    first = session("--glyph", "t", "--strokes", "1", "--demos", "2")
    first.draw(path(30, 30, 20, 3, 3))
    first.draw(path(40, 30, 20, 3, 3))
    first.page.click("#save")
    assert _finish(first.proc)[0] == 0
    first_bytes = first.out.read_bytes()
    # Without --force the command refuses the file before serving; with it the save replaces it.
    assert main(["record", "--glyph", "t", "--demos", "2", "--out", str(first.out)]) == 2
    second = session("--glyph", "t", "--strokes", "1", "--demos", "2", "--force")
    a = second.draw(path(200, 50, 60, 2.5, 2.5))
    b = second.draw(path(210, 50, 60, 2.5, 2.5))
    assert first.out.read_bytes() == first_bytes          # nothing before the save
    second.page.click("#save")
    assert _finish(second.proc)[0] == 0
    saved = read_contract(second.out)
    assert_within_1px(saved[(0, 0)], a)
    assert_within_1px(saved[(1, 0)], b)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]
    # The page of the first session, long stopped, says so and writes nothing.
    first.page.evaluate("document.getElementById('save').disabled = false")
    first.page.click("#save")
    text = first.page.wait_for("document.getElementById('message').textContent.startsWith('Not saved') && "
                               "document.getElementById('message').textContent")
    assert "does not answer" in text
    assert read_contract(second.out) == saved and os.listdir(tmp_path) == ["t.csv"]


def test_the_page_says_what_is_next_and_a_stroke_is_one_pointer_wherever_it_goes(session):
    """The glyph and the next demo/stroke are shown; a stroke that leaves the canvas stays one
    (pointer capture), and a second finger put down meanwhile adds nothing to it."""
    s = session("--glyph", "W", "--strokes", "2", "--demos", "2")
    text = "document.getElementById('status').textContent"
    assert s.page.evaluate("document.getElementById('glyph').textContent") == "W"
    assert s.page.evaluate(text) == "Demo 1 of 2 \u00b7 stroke 1 of 2 next"
    width = s.box[2]
    out_and_back = [(width - 40 + 10 * i, 60 + i) for i in range(6)] + [(width + 10 - 10 * i, 70 + i) for i in range(6)]
    stroke_00 = s.draw(out_and_back, burst=False)
    assert s.page.evaluate(text) == "Demo 1 of 2 \u00b7 stroke 2 of 2 next"
    # One finger draws; a second one lands and moves meanwhile; the first one lifts, then the second.
    left, top, _, height = s.box
    s.page.send("Emulation.setTouchEmulationEnabled", {"enabled": True, "maxTouchPoints": 2})
    one = [(100 + 4 * i, 150 + 3 * i) for i in range(10)]
    touch = lambda kind, pts: s.page.send("Input.dispatchTouchEvent", {  # noqa: E731
        "type": kind, "touchPoints": [{"x": left + x, "y": top + y, "id": k} for k, (x, y) in pts]})
    touch("touchStart", [(1, one[0])])
    for p in one[1:5]:
        touch("touchMove", [(1, p)])
    touch("touchStart", [(1, one[4]), (2, (300, 300))])
    for i, p in enumerate(one[5:], 5):
        touch("touchMove", [(1, p), (2, (300 + 5 * i, 300))])
    touch("touchEnd", [(2, (350, 300))])  # finger 1 lifted: only finger 2 is still down
    touch("touchMove", [(2, (360, 310))])
    touch("touchEnd", [])
    stroke_01 = [(x, height - y) for x, y in one]
    assert (s.state()["demos"], s.state()["strokes"]) == (1, 0)
    assert s.page.evaluate(text) == "Demo 2 of 2 \u00b7 stroke 1 of 2 next"
    s.draw(path(400, 40, 10, 0, 8))
    s.draw(path(380, 80, 10, 5, 0))
    assert s.page.evaluate(text) == "All 2 demonstrations drawn: press Save (or undo)."
    s.page.click("#save")
    assert _finish(s.proc)[0] == 0
    saved = read_contract(s.out)
    assert_within_1px(saved[(0, 0)], stroke_00)
    assert max(x for x, _ in saved[(0, 0)]) > width  # the pointer left the canvas and came back
    assert_within_1px(saved[(0, 1)], stroke_01)
    assert "Saved: 2 demonstrations of 2 strokes." == s.page.evaluate(text)


def test_a_refused_save_keeps_the_drawing_on_the_page_to_save_again(session):
    """A file put at --out after the start is not overwritten (no --force): the page names the
    reason and keeps every stroke; once the file is moved away, Save writes the drawing."""
    s = session("--glyph", "t", "--strokes", "1", "--demos", "2")
    a = s.draw(path(30, 30, 20, 3, 3))
    b = s.draw(path(40, 30, 20, 3, 3))
    s.out.write_text("someone else's\n")
    s.page.click("#save")
    message = "document.getElementById('message').textContent"
    text = s.page.wait_for(f"{message}.startsWith('Not saved') && {message}")
    assert "a file of that name exists" in text and s.out.read_text() == "someone else's\n"
    assert s.state()["demos"] == 2 and s.proc.poll() is None
    s.out.unlink()
    s.page.click("#save")
    assert _finish(s.proc)[0] == 0
    saved = read_contract(s.out)
    assert_within_1px(saved[(0, 0)], a)
    assert_within_1px(saved[(1, 0)], b)


def test_a_saved_stroke_has_as_many_points_as_the_reader_needs():
    """Every file the recorder accepts is one the demo reader loads: the same least samples."""
    from cewrite_drake.learning.data import MIN_SAMPLES
    from cewrite_drake.record import MIN_POINTS

    assert MIN_POINTS == MIN_SAMPLES


def test_a_saved_file_loads_as_the_glyph_s_strokes(tmp_path):
    """The recorder's CSV and the glyph reader agree: the strokes and points come back as saved."""
    import numpy as np

    from cewrite_drake.learning.data import load_strokes

    st = settings(tmp_path, demos=3, strokes=2)
    demos = parse_drawing(json.dumps(drawing(n_demos=3, n_strokes=2)), st)
    glyph = load_strokes(save_drawing(demos, st))
    assert len(glyph.strokes) == 2
    for k, stroke in enumerate(glyph.strokes):
        np.testing.assert_allclose(stroke.positions, np.array([demo[k] for demo in demos]), atol=1e-3)
