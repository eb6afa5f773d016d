"""What made a report: the command as run, the date, the machine and its load (one line).

Every report a benchmark writes carries it under its title (:func:`stamped`), so that a number
read later can be weighed: a timing taken at a load of 4 on 2 cores is not an idle machine's.
"""

from __future__ import annotations

import os
import platform
import shlex
import sys
from datetime import datetime, timezone

#: The 1-minute load average when this process started (the report's run began then).
LOAD_AT_START = os.getloadavg()[0]
STARTED = datetime.now(timezone.utc)


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def provenance() -> str:
    """``Made by `python benchmarks/x.py ...` on 2026-12-22 00:10 UTC; 2 cores (CPU); 1-min load
    1.3 at the start, 2.0 at the end.``"""
    command = shlex.join(["python", os.path.relpath(sys.argv[0])] + sys.argv[1:])
    return (f"Made by `{command}` on {STARTED:%Y-%m-%d %H:%M} UTC; {os.cpu_count()} cores ({_cpu_model()}); "
            f"1-min load {LOAD_AT_START:.1f} at the start, {os.getloadavg()[0]:.1f} at the end.")


def stamped(markdown: str) -> str:
    """``markdown`` with :func:`provenance` as the paragraph after its first line (the title)."""
    title, _, rest = markdown.partition("\n")
    return f"{title}\n\n{provenance()}\n{rest}"


def emit_json(result: dict, out_folder, name: str) -> None:
    """Print ``result`` as JSON with :func:`provenance` first (``made_by``) and, when
    ``out_folder`` is given, write it there as ``name`` (atomically)."""
    import json
    from pathlib import Path

    from cewrite_drake.files import atomic_write_text

    text = json.dumps({"made_by": provenance(), **result}, indent=1)
    print(text)
    if out_folder:
        atomic_write_text(Path(out_folder) / name, text + "\n")
