"""Honest outcomes: the named physical checks of every run (robots/base.Monitor, runner.monitor_check),
the KUKA's and the Allegro's, inputs checked against the model before a run, and no metric copied
from an input file.

Oracles: the logged trace of the same run with the check under test loosened (what the check saw),
the model's own joint limits, and this hand's kinematics for the numbers a trajectory file claims.
"""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from cewrite_drake.cli import main
from cewrite_drake.errors import DivergenceError, UserError
from cewrite_drake.learning.decode import DecodeSettings
from cewrite_drake.robots.allegro.checks import TRACKING_WINDOW_S
from cewrite_drake.robots.allegro.config import AllegroRobot
from cewrite_drake.robots.allegro.decoding import decode_allegro
from cewrite_drake.robots.allegro.kinematics import writing_hand
from cewrite_drake.robots.base import Monitor
from cewrite_drake.simulation.diagram import build_writing_diagram
from cewrite_drake.simulation.robots import driver_named
from cewrite_drake.simulation.runner import advance_checked, monitor_check, plan_scenario, run
from cewrite_drake.simulation.scenario import Checks, Push, Recording, Timing, WritingScenario

LOOSE = dict(velocity_limit_scale=1e6, max_depth_m=10.0, pen_force_band_N=1e9, max_lift_s=100.0)


# ----------------------------------------------------------------------------- the mechanism


def _constant_simulator():
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([1.0]))
    return Simulator(builder.Build()), source.get_output_port()


@pytest.mark.parametrize("window, fires_at", [(0.0, 0.11), (0.15, 0.26), (0.25, None)])
def test_a_monitor_fires_once_violated_for_longer_than_its_window(window, fires_at):
    # Violated on (0.1, 0.3] only: a 0.25 s window never fires, shorter ones at the first check past it.
    simulator, port = _constant_simulator()
    seen = []

    def violation(t, value):
        seen.append(float(value[0]))
        return "too high" if 0.1 + 1e-9 < t <= 0.3 + 1e-9 else None

    check = monitor_check([Monitor("demo_check", port, violation, window_s=window)])
    if fires_at is None:
        advance_checked(simulator, 0.5, period=0.01, check=check)
        assert len(seen) == 50 and set(seen) == {1.0}  # evaluated every period, on the port's value
        return
    with pytest.raises(DivergenceError) as e:
        advance_checked(simulator, 0.5, period=0.01, check=check)
    assert e.value.check == "demo_check" and e.value.t == pytest.approx(fires_at)
    assert str(e.value) == f"simulation diverged at t = {fires_at:.3f} s: too high (check 'demo_check')"


def test_the_kuka_driver_adds_its_pen_force_check(kuka_scenario):
    scenario, plan = kuka_scenario(settle_s=0.1, writing_s=0.1, hold_s=0.0)
    built = build_writing_diagram(scenario, plan)
    own = driver_named("kuka").monitors(built.ports, plan, scenario.robot, scenario.checks)
    assert [m.name for m in own] == ["pen_force"] and own[0].window_s == scenario.checks.pen_force_window_s


# ----------------------------------------------------------------------------- KUKA


#: A press that is far out of the pen-force band and still well above the pen_depth limit: the
#: force regulator reads the wrist F/T sensor, which a push on the pen itself bypasses, so 100 N
#: now pushes the tip about 5 mm into the paper (issue 9).
HARD_PRESS_N = 40.0


def _down_push(magnitude, window=(0.1, 0.4)):
    return [Push(window=list(window), direction="fixed", vector=[0, 0, -1], magnitude_N=magnitude)]


def test_pen_pressed_too_hard_fires_pen_force_after_its_window(kuka_scenario):
    checks = Checks()
    scenario, plan = kuka_scenario(settle_s=0.5, writing_s=0.1, hold_s=0.0, perturbations=_down_push(HARD_PRESS_N))
    with pytest.raises(DivergenceError) as e:
        run(scenario, plan=plan, end_time=0.45)  # the pen stands at the start point: no writing yet
    assert e.value.check == "pen_force", str(e.value)
    t = e.value.t
    assert 0.1 + checks.pen_force_window_s < t <= 0.1 + checks.pen_force_window_s + 2 * checks.period_s
    # What the check saw: the same run without it, its logged normal force over the window.
    loose, _ = kuka_scenario(settle_s=0.5, writing_s=0.1, hold_s=0.0, perturbations=_down_push(HARD_PRESS_N),
                             checks=Checks(pen_force_band_N=1e9))
    tr = run(loose, plan=plan, end_time=t).trace
    f = tr["contact_force"][:, 2]
    during = (tr["time"] > 0.1 + checks.period_s) & (tr["time"] <= t)
    assert np.all(np.abs(f[during] - 2.0) > checks.pen_force_band_N)
    assert np.all(np.abs(f[(tr["time"] > 0.02) & (tr["time"] < 0.1)] - 2.0) < 1.0)  # before the push: near the set point


@pytest.mark.parametrize("magnitude, window", [(3.0, (0.1, 0.4)), (HARD_PRESS_N, (0.1, 0.15))])
def test_a_moderate_or_brief_press_is_no_divergence(kuka_scenario, magnitude, window):
    # 3 N more on the pen stays inside the 5 N band; 40 N for 0.05 s is shorter than the 0.1 s window.
    scenario, plan = kuka_scenario(settle_s=0.5, writing_s=0.1, hold_s=0.0, perturbations=_down_push(magnitude, window))
    r = run(scenario, plan=plan, end_time=0.45)
    assert r.metrics["sim_seconds"] == pytest.approx(0.45)
    f = r.trace["contact_force"][:, 2]
    assert np.max(f) > 2.0 + (2.0 if magnitude == 3.0 else 5.0)  # the press was felt


def test_pen_through_the_table_fires_pen_depth(kuka_scenario):
    checks = Checks(**{**LOOSE, "max_depth_m": 0.005})
    scenario, plan = kuka_scenario(settle_s=0.5, writing_s=0.1, hold_s=0.0, perturbations=_down_push(2000.0),
                                   checks=checks)
    with pytest.raises(DivergenceError, match=r"the pen tip is (\d+\.\d) mm below the paper \(limit 5 mm\)") as e:
        run(scenario, plan=plan, end_time=0.45)
    assert e.value.check == "pen_depth" and 0.1 < e.value.t <= 0.4
    # The check fires at the first check time after the logged tip went 5 mm deep.
    loose, _ = kuka_scenario(settle_s=0.5, writing_s=0.1, hold_s=0.0, perturbations=_down_push(2000.0),
                             checks=Checks(**LOOSE))
    tr = run(loose, plan=plan, end_time=0.45).trace
    height = tr["pen_tip"][:, 2] - plan.letter.plane.origin[2]
    t_deep = tr["time"][np.argmax(height < -0.005)]
    assert height.min() < -0.005 and e.value.t - checks.period_s < t_deep <= e.value.t + 1e-9


def test_huge_pen_force_set_point_stops_at_once(g_cost_file, tmp_path, capsys):
    # The case: pen_force_N 1e6 drove the pen 0.6 m through the table and exited 0.
    scenario = tmp_path / "s.yaml"
    scenario.write_text(f"letter: {{artifact: {g_cost_file}}}\ntiming: {{settle_s: 0.3, writing_s: 0.2, hold_s: 0}}\n"
                        "recording: {enabled: false}\nrobot: !KukaRobot {pen_force_N: 1.0e6}\n")
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: simulation diverged at t = 0.0") and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- Allegro


@pytest.fixture(scope="module")
def hand():
    return writing_hand()


@pytest.fixture(scope="module")
def decoded(hand, loop_cost):
    return decode_allegro(loop_cost(T=40), DecodeSettings(iterations=10, letter_height=0.01), hand=hand)


def _allegro(path, duration, **robot):
    s = WritingScenario(timing=Timing(0.05, duration, 0.05), recording=Recording(enabled=False),
                        robot=AllegroRobot(trajectory=str(path), **robot))
    s.validate()
    return s


def test_a_trajectory_past_the_joint_limits_is_an_input_error(decoded, hand, tmp_path):
    q = decoded.q.copy()
    q[7, 11] = hand.upper[11] + 3.0
    path = dataclasses.replace(decoded, q=q).save(tmp_path / "bad.npz")
    with pytest.raises(UserError, match=rf"bad.npz: joint '{hand.joint_names[11]}' at sample 7 is "
                                        rf"{q[7, 11]:.3f} rad, outside its limits") as e:
        plan_scenario(_allegro(path, decoded.duration))  # before any diagram is built
    assert not isinstance(e.value, DivergenceError)


@pytest.mark.parametrize("kp", [1e9, 1e7])
def test_a_chattering_pd_fires_joint_tracking(decoded, tmp_path, kp):
    # kp = 1e9 at 1 ms steps: the joints stay within 0.01 rad of the trajectory and within their
    # limits, but move at ~40 rad/s (the spline: < 1.5 rad/s, the model's limit 7 rad/s).
    path = decoded.save(tmp_path / "e.npz")
    with pytest.raises(DivergenceError, match=r"rad/s off its trajectory \(more than its 7 rad/s velocity limit\)") as e:
        run(_allegro(path, decoded.duration, kp=kp, kd=1.0, effort_limit=1e6))
    assert e.value.check == "joint_tracking" and e.value.t <= 0.05 + TRACKING_WINDOW_S + 0.02  # from the first steps
    r = run(_allegro(path, decoded.duration, kp=1e4, kd=200.0))  # a stiff but stable PD: a run
    assert r.metrics["joint_tracking_rmse_rad"] < 0.01


def test_no_metric_is_copied_from_the_trajectory_file(decoded, tmp_path):
    # A file whose stored pen path, metrics and letter height lie: the run's numbers do not move.
    honest = run(_allegro(decoded.save(tmp_path / "e.npz"), decoded.duration)).metrics
    meta = {**decoded.meta, "letter_height_m": 5.0, "metrics": {"grasp_distance_error_mm": 123.0, "pen_rmse_mm": 9.0}}
    liar = dataclasses.replace(decoded, pen_tip=decoded.pen_tip + 1.0, meta=meta)
    lied = run(_allegro(liar.save(tmp_path / "liar.npz"), decoded.duration)).metrics
    for key in ("decoded_tracking_rmse_mm", "decoded_grasp_distance_error_mm", "letter_height_m",
                "tracking_rmse_ratio"):
        assert lied[key] == honest[key], key
    assert honest["letter_height_m"] == pytest.approx(0.01)
    # The honest file's own claims agree with this hand's kinematics (what the decoded_ keys recompute).
    assert honest["decoded_grasp_distance_error_mm"] == pytest.approx(decoded.meta["metrics"]["grasp_distance_error_mm"])
    assert honest["decoded_tracking_rmse_mm"] == pytest.approx(decoded.meta["metrics"]["pen_rmse_mm"])


# ----------------------------------------------------------------------------- inputs


@pytest.mark.parametrize("vector", [[1e200, 0, 0], [1e-200, 0, 0], [0, 0, 0]])
def test_a_push_direction_that_cannot_be_normalised_is_an_input_error(vector):
    s = WritingScenario(letter=dataclasses.replace(WritingScenario().letter, shape="GShape"),
                        perturbations=[Push(window=[0.1, 0.2], direction="fixed", vector=vector)])
    with pytest.raises(UserError, match=r"perturbations\[0\].*vector"):
        s.validate()
