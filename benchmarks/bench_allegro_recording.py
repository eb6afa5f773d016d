"""The Allegro's recording played to its end in headless Chromium (issue 20, item 6); prints one JSON object.

    python benchmarks/bench_allegro_recording.py --allegro runs/allegro_e/recording.html \
        --kuka runs/kuka_G/recording.html [--limit-s 120] [--browser chromium]

Each recording (``cewrite simulate ... --out DIR`` writes ``DIR/recording.html``) is copied with a
probe script appended: on every animation frame it writes into the page's title the animation's
time, the frames drawn and whether the animation has played to its end (Meshcat's animator stops
after its one repetition). Chromium runs it headless with software WebGL (SwiftShader) and a
virtual-time budget ``--budget-s`` longer than the animation: virtual time runs only as fast as the
frames are drawn, so the wall time is what drawing every frame of the whole animation costs (a
person's browser with a GPU draws faster; after the end nothing is drawn). The page's DOM is dumped at the end of the budget
and the probe's title read from it. The KUKA's recording is the peer in the same run. A run over
``--limit-s`` wall seconds is stopped (its process group ended) and reported as not at the end.

Per recording: its size, the animation's length [s], the wall and CPU seconds of the browser (the
CPU of the processes it reaped), the frames drawn (all, and while the animation played), the
animation time reached, the virtual seconds the play took and its longest frame (virtual time
skips ahead when a frame is slow: few frames and a long longest frame mean a jerky play), and
``reached_end``; and the Allegro/KUKA wall ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _provenance import provenance

PROBE = """
<script>
(function () {
  var frames = 0, playing_frames = 0, started = false, ended = false, reached = 0, t_start = null,
      t_end = null, last = null, longest = 0;
  function probe() {
    frames += 1;
    var now = performance.now() / 1000;
    var a = (typeof viewer !== "undefined") ? viewer.animator : null;
    if (a && !ended) {
      if (a.playing) {
        if (!started) { started = true; t_start = now; }
        playing_frames += 1;
        reached = Math.max(reached, a.time);
        if (last !== null) { longest = Math.max(longest, now - last); }
        last = now;
      }
      if (started && !a.playing) { ended = true; t_end = now; }
    }
    document.title = "PROBE " + JSON.stringify({frames: frames, playing_frames: playing_frames, started: started,
      ended: ended, animation_time_s: reached, duration_s: a ? a.duration : null, page_s: now,
      play_s: (t_end !== null && t_start !== null) ? t_end - t_start : null, longest_frame_s: longest});
    requestAnimationFrame(probe);
  }
  requestAnimationFrame(probe);
})();
</script>
"""


def play(browser: str, html_path: Path, *, budget_s: float, limit_s: float) -> dict:
    html = html_path.read_text()
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "probe.html"
        page.write_text(html.replace("</body>", PROBE + "</body>", 1))
        cmd = [browser, "--headless", "--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
               "--window-size=960,720", f"--user-data-dir={tmp}/profile",
               f"--virtual-time-budget={int(budget_s * 1000)}", "--dump-dom", page.as_uri()]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            out, _ = proc.communicate(timeout=limit_s)
            stopped = False
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the browser we started, and its helpers
            out, _ = proc.communicate()
            stopped = True
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    m = re.search(r"<title>PROBE (\{.*?\})</title>", out.decode(errors="replace"))
    probe = json.loads(m.group(1).replace("&quot;", '"')) if m else {}
    return {"file": str(html_path), "bytes": len(html.encode()), "animation_length_s": probe.get("duration_s"),
            "wall_s": wall, "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            "stopped_at_limit": stopped, "frames": probe.get("frames"), "frames_while_playing": probe.get("playing_frames"),
            "animation_time_reached_s": probe.get("animation_time_s"), "page_virtual_s": probe.get("page_s"),
            "play_virtual_s": probe.get("play_s"), "longest_frame_virtual_s": probe.get("longest_frame_s"),
            "reached_end": bool(probe.get("ended")) and not stopped}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--allegro", required=True, help="the Allegro's recording.html")
    parser.add_argument("--kuka", required=True, help="the KUKA's recording.html (the peer)")
    parser.add_argument("--browser", default="chromium")
    parser.add_argument("--budget-s", type=float, default=20.0,
                        help="virtual seconds each page runs (longer than both animations)")
    parser.add_argument("--limit-s", type=float, default=120.0, help="wall seconds before a run is stopped")
    args = parser.parse_args(argv)
    for name in (args.allegro, args.kuka):
        if not os.path.isfile(name):
            print(f"error: no such file: {name}", file=sys.stderr)
            return 2
    if shutil.which(args.browser) is None:
        print(f"error: no browser {args.browser!r} on PATH", file=sys.stderr)
        return 2
    if not (args.budget_s > 0 and args.limit_s > 0):
        print("error: --budget-s and --limit-s must be positive", file=sys.stderr)
        return 2
    start = provenance()
    allegro = play(args.browser, Path(args.allegro), budget_s=args.budget_s, limit_s=args.limit_s)
    kuka = play(args.browser, Path(args.kuka), budget_s=args.budget_s, limit_s=args.limit_s)
    print(json.dumps({"provenance": start, "allegro": allegro, "kuka": kuka,
                      "wall_ratio_allegro_over_kuka": allegro["wall_s"] / kuka["wall_s"],
                      "allegro_within_60s": allegro["reached_end"] and allegro["wall_s"] <= 60.0}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
