"""The station and the controller over LCM: the driver's messages, the bus's bad input, parity with
one process, and the faults a driver must survive (silence, stale and malformed messages, a peer
stopped by a signal). Real processes on a loopback bus (ttl=0), each test on a port of its own."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from drake import lcmt_iiwa_command, lcmt_iiwa_status
from pydrake.lcm import DrakeLcm, DrakeLcmParams

from cewrite_drake.errors import UserError
from cewrite_drake.robots.allegro import bus as allegro_bus
from cewrite_drake.robots.interface import check_bus, is_loopback
from cewrite_drake.robots.kuka import bus as kuka_bus
from cewrite_drake.robots.kuka.config import KukaRobot
from cewrite_drake.simulation.bus import COMMAND_EXPIRY_S, Inbox, bus_timing
from cewrite_drake.simulation.scenario import load_scenario

CEWRITE = [sys.executable, "-m", "cewrite_drake.cli"]
_PORTS = iter(range(21000 + 97 * (os.getpid() % 50), 30000))


@pytest.fixture
def bus_url():
    """A loopback multicast URL on a port no other test uses."""
    return f"udpm://239.241.129.92:{next(_PORTS)}?ttl=0"


#: How long a test's processes wait for their peer (start-up on a loaded machine can take long).
WAIT = ["--wait-s", "120"]


def _kuka_args(cost_file, url, *extra):
    """``--set`` overrides: the test G (no encoding), the bus, no recording, no pushes."""
    return ["--set", f"letter={{artifact: {cost_file}}}", "--set", "recording.enabled=false",
            "--set", "perturbations=[]", "--set", f"lcm_buses.default.lcm_url={url}", "--quiet", *WAIT, *extra]


def _wait_until_running(url, t_s: float, timeout_s: float = 180.0) -> None:
    """Listen on the bus until the station reports a status at or after ``t_s`` [s] of its run."""
    lcm = DrakeLcm(url)
    latest = []
    lcm.Subscribe(kuka_bus.STATUS, lambda data: latest.append(kuka_bus.decode_status(data)[0]))
    end = time.perf_counter() + timeout_s
    while time.perf_counter() < end:
        lcm.HandleSubscriptions(10)
        if latest and latest[-1] >= 1e6 * t_s:
            return
    raise AssertionError(f"the station never reached t = {t_s} s")


def _start(args):
    return subprocess.Popen(CEWRITE + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(proc, timeout=120):
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


# ----------------------------------------------------------------------------- messages


def test_iiwa_status_and_command_round_trip_and_malformed_ones_are_value_errors(rng):
    values = {port: rng.normal(size=7) for port in kuka_bus.STATUS_FIELDS.values()}
    stamp, decoded = kuka_bus.decode_status(kuka_bus.encode_status(1234567, values))
    assert stamp == 1234567 and set(decoded) == set(values)
    for port in values:
        np.testing.assert_array_equal(decoded[port], values[port])
    # Drake's own message type reads what we wrote (a real driver reads the same bytes).
    m = lcmt_iiwa_status.decode(kuka_bus.encode_status(5, values))
    np.testing.assert_array_equal(m.joint_position_measured, values["iiwa.position_measured"])
    tau = rng.normal(size=7)
    stamp, command = kuka_bus.decode_command(kuka_bus.encode_command(42, {"iiwa.torque": tau}))
    assert stamp == 42 and np.array_equal(command["iiwa.torque"], tau)
    assert lcmt_iiwa_command.decode(kuka_bus.encode_command(42, {"iiwa.torque": tau})).num_joints == 0  # torque only
    bad = lcmt_iiwa_command()
    bad.utime, bad.num_joints, bad.num_torques, bad.joint_torque = 1, 0, 6, [0.0] * 6
    wrong_size = bad.encode()
    bad.num_torques, bad.joint_torque = 7, [0.0] * 6 + [float("nan")]
    for data in (b"", b"\x00" * 10, os.urandom(64), wrong_size, bad.encode()):
        with pytest.raises(ValueError):
            kuka_bus.decode_command(data)
    tracker = rng.normal(size=7)  # capture time, tip, axis
    _, read = allegro_bus.decode_tracker(allegro_bus.encode_tracker(9, {"pen_tracker.pose": tracker}))
    np.testing.assert_array_equal(read["pen_tracker.pose"], tracker)


def test_the_inbox_counts_malformed_messages_and_finds_the_answer_to_a_status():
    spec = kuka_bus.bus_spec(KukaRobot())
    inbox = Inbox()
    inbox.recent[spec.command.name] = {}
    for stamp in (1000, 2000, 3000):
        inbox.receive(spec.command, spec.command.encode(stamp, {"iiwa.torque": np.full(7, stamp)}))
    inbox.receive(spec.command, b"garbage")
    assert inbox.count == 3 and inbox.malformed == 1
    assert inbox.at_or_before(spec.command.name, 2500)[0] == 2000
    assert inbox.at_or_before(spec.command.name, 999) is None


def test_bus_timing_counts_missed_statuses_and_late_answers():
    stamps = [0.0, 0.001, 0.002, 0.005, 0.006]  # 0.003 and 0.004 never came
    arrivals = [10.0, 10.001, 10.002, 10.005, 10.006]
    responses = [0.0002, 0.0002, 0.0015, 0.0002, 0.0002]
    t = bus_timing(arrivals, responses, stamps, 0.001)
    assert t["statuses"] == 5 and t["missed_statuses"] == 2 and t["late_ticks"] == 1
    assert t["max_interval_ms"] == pytest.approx(3.0)


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("url, allowed", [
    ("udpm://239.241.129.92:20185?ttl=0", True), ("udpm://239.241.129.92:20185", True), ("memq://", True),
    ("udpm://239.241.129.92:20185?ttl=1", False), ("udpm://239.241.129.92:20185?ttl=255", False),
])
def test_only_loopback_buses_without_allow_network(url, allowed):
    assert is_loopback(url) == allowed
    params = DrakeLcmParams(lcm_url=url)
    if allowed:
        check_bus("default", params)
    else:
        with pytest.raises(UserError, match="--allow-network"):
            check_bus("default", params)
        check_bus("default", params, allow_network=True)


@pytest.mark.parametrize("overrides, words", [
    (["robot.interface=ros"], "robot.interface must be one of in_process, lcm"),
    (["robot.lcm_bus=nowhere"], "robot.lcm_bus 'nowhere' is none of the lcm_buses"),
    (["lcm_buses.default.lcm_url=tcpq://localhost:7700"], "udpm:// or memq://"),
    (["lcm_buses.default.channel_suffix=WITH SPACE"], "no channel name"),
])
def test_bad_interfaces_and_buses_are_user_errors(overrides, words):
    with pytest.raises(UserError, match=words):
        load_scenario("kuka_write_G", overrides)


@pytest.mark.parametrize("extra, words", [
    (["--set", "robot.interface=lcm", "--set", "lcm_buses.default.lcm_url=udpm://239.241.129.92:20185?ttl=3"],
     "may leave this machine"),
    (["--set", "robot.interface=lcm", "--set", "robot.controller_period=0.0001",
      "--set", "plant_config.time_step=0.0001", "--set", "robot.estimator_bandwidth_hz=25"], "shorter than a controller"),
    (["--set", "robot.interface=lcm", "--set", "robot.controller_period=0.0015"], "multiple of the plant's time step"),
    (["--set", "robot.interface=lcm", "--wait-s", "0"], "--wait-s must be a positive"),
])
def test_bad_bus_settings_are_one_error_line_before_anything_starts(extra, words, tmp_path, g_cost_file):
    t0 = time.perf_counter()
    r = subprocess.run(CEWRITE + ["simulate", "kuka_write_G", "--out", str(tmp_path / "o"),
                                  "--set", f"letter={{artifact: {g_cost_file}}}", "--quiet", *extra],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and words in lines[0], r.stderr
    assert not (tmp_path / "o").exists()
    assert time.perf_counter() - t0 < 60  # refused before any wait for a peer (--wait-s is 30 s)


def test_a_controller_with_no_station_stops_after_its_wait(tmp_path, g_cost_file, bus_url):
    r = subprocess.run(CEWRITE + ["simulate", "kuka_write_G", "--out", str(tmp_path / "o"),
                                  *_kuka_args(g_cost_file, bus_url, "--set", "robot.interface=lcm", "--wait-s", "0.5")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.startswith("error: no status on IIWA_STATUS, IIWA_WRIST_FT within 0.5 s"), r.stderr
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- two processes


def _both_ways(tmp_path, scenario: str, args):
    """``scenario`` with ``args`` as a station and a controller over the bus, then in one process;
    returns the metrics ``(station, one process, controller)``."""
    station = _start(["station", scenario, "--out", str(tmp_path / "station"), *args])
    controller = _start(["simulate", scenario, "--out", str(tmp_path / "controller"),
                         "--set", "robot.interface=lcm", *args])
    (rc_c, _, err_c), (rc_s, _, err_s) = _finish(controller), _finish(station)
    assert rc_c == 0 and rc_s == 0, err_c + err_s
    r = subprocess.run(CEWRITE + ["simulate", scenario, "--out", str(tmp_path / "one"), *args],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return tuple(json.loads((tmp_path / name / "metrics.json").read_text()) for name in ("station", "one", "controller"))


@pytest.mark.slow
def test_over_lcm_the_writing_matches_one_process(tmp_path, g_cost_file, bus_url):
    # 2 s of writing G (from 0.5 s: settle, then the first 2 s of the letter), the station and
    # the controller in two processes at real-time pace, against the same run in one process.
    over, one, ctl = _both_ways(tmp_path, "kuka_write_G", _kuka_args(g_cost_file, bus_url, "--end-s", "2.5"))
    # Within 10 %; the two-sided contour of this G is a few hundredths of a mm, so 10 % of it is
    # 3 um: 10 um more is allowed for it (one plant step of loop delay over the bus, docs/ports.md).
    for key, atol in (("tracking_rmse_mm", 0.0), ("contour_rmse_mm", 0.01), ("pen_force_mean_N", 0.0)):
        assert over[key] == pytest.approx(one[key], rel=0.10, abs=atol), (key, over[key], one[key], over["bus"],
                                                                          ctl["bus"])
    assert over["sim_seconds"] == pytest.approx(2.5) and ctl["bus"]["statuses"] > 1000
    assert over["bus"]["malformed_messages"] == 0 and ctl["bus"]["malformed_messages"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("stopped", ["station", "controller"])
def test_a_peer_stopped_by_a_signal_leaves_the_other_to_its_own_timeout(tmp_path, g_cost_file, bus_url, stopped):
    args = _kuka_args(g_cost_file, bus_url, "--end-s", "20")
    station = _start(["station", "kuka_write_G", "--out", str(tmp_path / "station"), *args])
    controller = _start(["simulate", "kuka_write_G", "--out", str(tmp_path / "controller"),
                         "--set", "robot.interface=lcm", *args])
    peers = {"station": station, "controller": controller}
    _wait_until_running(bus_url, 1.0)  # both started (imports, plan) and writing
    peers[stopped].send_signal(signal.SIGTERM)
    other = "controller" if stopped == "station" else "station"
    rc_stopped, _, err_stopped = _finish(peers[stopped])
    rc_other, _, err_other = _finish(peers[other])
    assert rc_stopped == 143 and "Traceback" not in err_stopped, err_stopped
    assert rc_other == 2 and "Traceback" not in err_other, err_other
    line = err_other.strip().splitlines()[-1]
    if other == "controller":  # it held its command, then zero torque, then stopped naming the silence
        assert "no status on IIWA_STATUS for" in line and "check 'bus_silence'" in line, line
    else:  # the commands expired (gravity only), then its own timeout or a check in the silence
        assert "command on IIWA_COMMAND for" in line and "check 'bus_silence'" in line, line
    assert line.startswith("error: simulation diverged at t = ")
    for name in peers:
        assert not (tmp_path / name).exists()  # nothing half-written


def _fake_controller(url, station, *, age_s: float, garbage_every: int, timeout_s: float = 120.0):
    """While ``station`` runs: answer every IIWA_STATUS with a zero-torque command stamped ``age_s``
    older than the status, or with garbage instead on every ``garbage_every``-th (a DrakeLcm
    subscription holds one unhandled message: a second one right behind it would be dropped
    unseen). Returns (answers, garbage messages) sent."""
    lcm = DrakeLcm(url)
    seen = []
    lcm.Subscribe(kuka_bus.STATUS, lambda data: seen.append(kuka_bus.decode_status(data)[0]))
    answered = garbage = 0
    end = time.perf_counter() + timeout_s
    while station.poll() is None and time.perf_counter() < end:
        lcm.HandleSubscriptions(2)
        while seen:
            stamp = max(0, seen.pop(0) - int(1e6 * age_s))
            answered += 1
            if answered % garbage_every == 0 and answered > 1:
                lcm.Publish(kuka_bus.COMMAND, b"\x00not an lcm message" + os.urandom(24))
                garbage += 1
            else:
                lcm.Publish(kuka_bus.COMMAND, kuka_bus.encode_command(stamp, {"iiwa.torque": np.zeros(7)}))
    return answered, garbage


@pytest.mark.slow
def test_the_station_drops_stale_commands_and_ignores_malformed_ones(tmp_path, g_cost_file, bus_url):
    # A controller whose every command is 60 ms old (beyond the 50 ms expiry) and that sends
    # garbage every 10th message: the station runs on with gravity compensation alone, counts
    # both, and stays on its table (no check fires over 0.6 s).
    assert COMMAND_EXPIRY_S == 0.05
    station = _start(["station", "kuka_write_G", "--out", str(tmp_path / "station"),
                      *_kuka_args(g_cost_file, bus_url, "--end-s", "0.6")])
    answered, garbage = _fake_controller(bus_url, station, age_s=0.06, garbage_every=10)
    rc, _, err = _finish(station)
    assert rc == 0, err
    bus = json.loads((tmp_path / "station" / "metrics.json").read_text())["bus"]
    assert garbage >= 10 and bus["commands_received"] >= 100, (answered, garbage, bus)
    # The garbage the station received was counted and ignored (some is dropped unseen by the
    # bus itself behind a command not yet handled, the more so on a loaded machine).
    assert 1 <= bus["malformed_messages"] <= garbage, (garbage, bus)
    # Every tick but the first few (a command can only age after the clock has run 60 ms) expired.
    ticks = 600
    assert bus["ticks_with_expired_command"] >= ticks - 70, bus


@pytest.mark.slow
def test_the_allegro_writes_over_lcm_as_in_one_process(tmp_path, bus_url):
    # The virtual-pen replay (PD on the decoded joints, a quick decode), 0.5 s over the
    # Allegro's bus (lcmt_allegro_status / lcmt_allegro_command) against one process.
    args = ["--set", "robot.pen=virtual", "--set", "robot.iterations=20", "--set", "perturbations=[]",
            "--set", "plant_config.contact_model=point", "--set", "recording.enabled=false",
            "--set", f"lcm_buses.default.lcm_url={bus_url}", "--end-s", "0.7", "--quiet", *WAIT]
    over, one, ctl = _both_ways(tmp_path, "allegro_write_e", args)
    # 0.7 s at the 2 ms status period: 350 statuses (a loaded machine misses some: bus.missed_statuses).
    assert ctl["bus"]["statuses"] + ctl["bus"]["missed_statuses"] >= 340 and over["robot"] == "allegro"
    # Within 10 % or 0.05 mm: over the bus the loop has one more plant step (2 ms here) of delay
    # (docs/ports.md), about 0.02-0.04 mm of lag at the letter's 10 mm/s on a 0.3 mm tracking error.
    for key in ("tracking_rmse_mm", "grasp_distance_error_mm"):
        assert over[key] == pytest.approx(one[key], rel=0.10, abs=0.05), (key, over[key], one[key], ctl["bus"])
