"""The Allegro's recording played to its end in headless Chromium (issue 20, item 6); prints one JSON object.

    python benchmarks/bench_allegro_recording.py --allegro runs/allegro_e/recording.html \
        --kuka runs/kuka_G/recording.html [--repeats 2] [--limit-s 300] [--browser chromium]

Two measurements of each recording (``cewrite simulate ... --out DIR`` writes ``DIR/recording.html``),
the Allegro's and the KUKA's (the peer) alternated ``--repeats`` times, each with the machine's
1-minute load at its start; Chromium runs headless with software WebGL (SwiftShader):

* ``play``: the page as a person opens it, with a probe script appended: on every animation
  frame it writes into the page's title the animation's time, the frames drawn and whether the
  animation has played to its end (Meshcat's animator stops after its one repetition). A
  virtual-time budget ``--budget-s`` longer than the animation: virtual time runs only as fast
  as frames are drawn, and skips ahead when one is slow, so how many frames get drawn depends on
  the machine's load (few frames and a long longest frame: a jerky play). The DOM is dumped at
  the end of the budget and the probe's title read from it. A run over ``--limit-s`` wall seconds
  is stopped (its process group ended) and reported as not at the end. ``reached_end`` says the
  animator stopped at its end, which a jump of virtual time does too: the animation time of its
  last drawn frame is ``animation_time_reached_s``.
* ``frames``: every frame of the recording drawn in turn, over the DevTools protocol
  (``tests/cdp.py``): the animation paused, then for each recorded time (``--frame-dt`` apart,
  the recording's publish period) seek, render and read one pixel back (which waits for the
  software renderer to finish the frame). The wall time of all of them, the median and the 90th
  percentile of a frame, and the CPU seconds of all the browser's processes (``/proc``) while
  they were drawn; the number of frames is fixed by the recording, not by the load. Then the
  same page draws every ``--ab-every``-th frame with its solids as recorded (front faces only,
  ``cull_back_faces``) and double-sided (as Drake draws them), alternated in blocks: the culling's
  effect at one load, without a second recording.

The Allegro/KUKA ratios are of the medians over the repeats.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _provenance import provenance

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from cdp import Browser  # noqa: E402  (the tests' DevTools client, standard library only)

#: Software WebGL in headless Chromium (no GPU on this machine, nor in CI).
SWIFTSHADER = ("--use-gl=swiftshader", "--enable-unsafe-swiftshader")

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
        cmd = [browser, "--headless", "--no-sandbox", *SWIFTSHADER, "--window-size=960,720", f"--user-data-dir={tmp}/profile",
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


#: Draws frames ``k0, k0 + step, ... < n`` of the paused animation (time ``k dt``, the last at its
#: end), each seek + render + one pixel read back; their wall milliseconds.
DRAW = """
(async (k0, step, dt, side) => {
  const a = viewer.animator, gl = viewer.renderer.getContext(), px = new Uint8Array(4), ms = [];
  if (side !== null) {
    for (const [mesh, recorded] of window.__solids) { mesh.material.side = side < 0 ? recorded : side; }
  }
  a.pause();
  const n = Math.floor(a.duration / dt + 1e-6) + 1;
  for (let k = k0; k < n; k += step) {
    const t0 = performance.now();
    a.seek(Math.min(k * dt, a.duration));
    viewer.render();
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    ms.push(performance.now() - t0);
    if (ms.length %% 10 == 0) { await new Promise(r => setTimeout(r, 0)); }
  }
  return ms;
})(%d, %d, %r, %s)
"""

#: The page's meshes of closed solids (three.js Box/Sphere/Cylinder/Capsule geometry), each with
#: its recorded ``material.side``; returns [how many, how many front-sided].
SOLIDS = """
(() => {
  const solids = [];
  viewer.scene.traverse(o => {
    if (o.isMesh && /^(Box|Sphere|Cylinder|Capsule)Geometry$/.test(o.geometry.type)) solids.push([o, o.material.side]);
  });
  window.__solids = solids;
  return [solids.length, solids.filter(s => s[1] === 0).length];
})()
"""


def group_cpu_s(pgid: int) -> float:
    """CPU seconds (user + system) so far of the live processes of process group ``pgid`` (``/proc``)."""
    total = 0.0
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # after the command's name: state, ppid, pgrp, ...
        if int(fields[2]) == pgid:
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def frames(browser: str, html_path: Path, *, dt: float, ab_every: int, limit_s: float) -> dict:
    """Every recorded frame of ``html_path`` drawn in turn, then the culling's A/B (module doc)."""
    chromium = Browser(browser, timeout_s=limit_s, flags=SWIFTSHADER)
    try:
        t0 = time.perf_counter()
        page = chromium.new_page(html_path.resolve().as_uri(), width=960, height=720)
        page.wait_for("typeof viewer !== 'undefined' && viewer.animator.duration > 0", timeout_s=limit_s)
        loaded = time.perf_counter() - t0
        solids, front = page.evaluate(SOLIDS)
        c0, t1 = group_cpu_s(chromium.process.pid), time.perf_counter()
        ms = page.evaluate(DRAW % (0, 1, dt, "null"))
        wall, cpu = time.perf_counter() - t1, group_cpu_s(chromium.process.pid) - c0
        ab = {"recorded": [], "double_sided": []}
        for block in range(4):  # recorded, double, double, recorded: each at the same mean time
            for name in (("recorded", "double_sided") if block % 2 == 0 else ("double_sided", "recorded")):
                side = -1 if name == "recorded" else 2
                page.evaluate(DRAW % (0, 1 << 30, dt, side))  # frame 0 alone: a changed side recompiles
                ab[name] += page.evaluate(DRAW % (block * ab_every // 4 + 1, ab_every, dt, side))
    finally:
        chromium.close()
    ms.sort()
    return {"load_1min": os.getloadavg()[0], "page_load_s": loaded, "frames": len(ms), "frame_dt_s": dt,
            "wall_s": wall, "browser_cpu_s": cpu, "median_frame_ms": statistics.median(ms),
            "p90_frame_ms": ms[int(0.9 * (len(ms) - 1))], "solids": solids, "solids_front_only": front,
            "ab_frames_each": len(ab["recorded"]),
            "ab_median_frame_ms": {k: statistics.median(v) for k, v in ab.items()}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--allegro", required=True, help="the Allegro's recording.html")
    parser.add_argument("--kuka", required=True, help="the KUKA's recording.html (the peer)")
    parser.add_argument("--browser", default="chromium")
    parser.add_argument("--budget-s", type=float, default=20.0,
                        help="virtual seconds each page runs (longer than both animations)")
    parser.add_argument("--limit-s", type=float, default=300.0, help="wall seconds before a run is stopped")
    parser.add_argument("--repeats", type=int, default=2, help="times each recording is measured, alternated")
    parser.add_argument("--frame-dt", type=float, default=0.02, help="the recordings' frame period [s]")
    parser.add_argument("--ab-every", type=int, default=10, help="every how many frames the A/B draws")
    args = parser.parse_args(argv)
    for name in (args.allegro, args.kuka):
        if not os.path.isfile(name):
            print(f"error: no such file: {name}", file=sys.stderr)
            return 2
    if shutil.which(args.browser) is None:
        print(f"error: no browser {args.browser!r} on PATH", file=sys.stderr)
        return 2
    if not (args.budget_s > 0 and args.limit_s > 0 and args.frame_dt > 0):
        print("error: --budget-s, --limit-s and --frame-dt must be positive", file=sys.stderr)
        return 2
    if args.repeats < 1 or args.ab_every < 4:
        print("error: --repeats must be >= 1 and --ab-every >= 4", file=sys.stderr)
        return 2
    start = provenance()
    runs = {"allegro": [], "kuka": []}
    for _ in range(args.repeats):
        for robot in ("allegro", "kuka"):
            path = Path(getattr(args, robot))
            load = os.getloadavg()[0]
            played = play(args.browser, path, budget_s=args.budget_s, limit_s=args.limit_s)
            played["load_1min"] = load
            drawn = frames(args.browser, path, dt=args.frame_dt, ab_every=args.ab_every, limit_s=args.limit_s)
            runs[robot].append({"play": played, "frames": drawn})

    def median(robot, part, key):
        return statistics.median(r[part][key] for r in runs[robot])

    summary = {
        robot: {"play_wall_s": median(robot, "play", "wall_s"), "play_reached_end": all(r["play"]["reached_end"] for r in runs[robot]),
                "frames": runs[robot][0]["frames"]["frames"], "frames_wall_s": median(robot, "frames", "wall_s"),
                "median_frame_ms": median(robot, "frames", "median_frame_ms"),
                "ab_median_frame_ms": {k: statistics.median(r["frames"]["ab_median_frame_ms"][k] for r in runs[robot])
                                       for k in ("recorded", "double_sided")}}
        for robot in runs}
    print(json.dumps({
        "provenance": start, "end": provenance(), "runs": runs, "summary": summary,
        "frame_ratio_allegro_over_kuka": summary["allegro"]["median_frame_ms"] / summary["kuka"]["median_frame_ms"],
        "play_wall_ratio_allegro_over_kuka": summary["allegro"]["play_wall_s"] / summary["kuka"]["play_wall_s"],
        "allegro_play_within_60s": summary["allegro"]["play_reached_end"] and summary["allegro"]["play_wall_s"] <= 60.0,
        "allegro_every_frame_within_60s": summary["allegro"]["frames_wall_s"] <= 60.0}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
