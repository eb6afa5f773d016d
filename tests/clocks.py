"""The test process's own clocks around a call: what a run's reported times are checked against."""

import time


def timed(fn, *args, **kwargs):
    """``(fn's result, wall seconds, CPU seconds of this process)`` of one call."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn(*args, **kwargs)
    return result, time.perf_counter() - wall, time.process_time() - cpu


def check_run_clocks(metrics: dict, wall: float, cpu: float) -> None:
    """A run's ``wall_seconds`` and ``cpu_seconds`` are parts of the call that made it (measured
    outside, ``wall`` and ``cpu``), so its real-time factors are at least sim_seconds over them."""
    assert 0 < metrics["wall_seconds"] <= wall and 0 < metrics["cpu_seconds"] <= cpu
    assert metrics["realtime_factor"] >= metrics["sim_seconds"] / wall * (1 - 1e-9)
    assert metrics["realtime_factor_cpu"] >= metrics["sim_seconds"] / cpu * (1 - 1e-9)
