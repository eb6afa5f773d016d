"""The one scenario schema: shipped scenarios by name, the typed robot union, overrides, bad input."""

import dataclasses
import math

import pytest
from pydrake.common.yaml import yaml_dump_typed

from cewrite_drake.errors import UserError
from cewrite_drake.robots.allegro.config import AllegroRobot
from cewrite_drake.robots.kuka.config import KukaRobot
from cewrite_drake.simulation.scenario import (
    WritingScenario, apply_overrides, load_scenario, parse_override, shipped_scenarios,
)

def same(a, b) -> bool:
    """Scenarios compare by their YAML (Drake's config structs have no ``==``)."""
    return yaml_dump_typed(a) == yaml_dump_typed(b)


SHIPPED = {
    "kuka_write_G": KukaRobot, "kuka_write_G_constant_stiffness": KukaRobot, "kuka_write_N_with_G_cost": KukaRobot,
    "kuka_write_W_with_G_cost": KukaRobot, "kuka_write_G_lqg": KukaRobot, "kuka_write_G_real": KukaRobot,
    "allegro_write_e": AllegroRobot, "allegro_write_e_real": AllegroRobot,
}


def test_every_shipped_scenario_loads_by_name_as_its_robot_with_its_picture():
    shipped = shipped_scenarios()
    assert sorted(shipped) == sorted(SHIPPED)
    for name, path in shipped.items():
        s = load_scenario(name)
        assert type(s.robot) is SHIPPED[name], name
        assert same(s, load_scenario(path)), "by name and by path are the same scenario"
        assert path.with_suffix(".svg").is_file(), f"{name}: the diagram picture is missing"


def test_the_shipped_scenarios_mean_what_the_paper_figures_need():
    g, const = load_scenario("kuka_write_G"), load_scenario("kuka_write_G_constant_stiffness")
    assert (g.robot.gains, const.robot.gains) == ("learned", "constant")
    assert same(dataclasses.replace(const, robot=dataclasses.replace(const.robot, gains="learned")), g)
    n = load_scenario("kuka_write_N_with_G_cost")
    assert n.letter.shape == "NShape" and n.robot.weights_from.shape == "GShape" and not n.perturbations
    e = load_scenario("allegro_write_e")
    assert e.letter.shape == "heee" and e.robot.trajectory == "" and e.timing.settle_s == 0.2


@pytest.mark.parametrize("name, tag", [("kuka_write_G", ""), ("allegro_write_e", "!AllegroRobot")])
def test_a_scenario_round_trips_through_yaml(tmp_path, name, tag):
    """(Drake writes no tag for the union's first type, the KUKA: an untagged section is a KukaRobot.)"""
    s = load_scenario(name, ["random_seed=7"])
    path = tmp_path / "s.yaml"
    path.write_text(yaml_dump_typed(s))
    assert same(load_scenario(path), s) and load_scenario(path).random_seed == 7
    assert (tag in path.read_text()) and ("!" in path.read_text()) == bool(tag)


def test_overrides_are_yaml_values_checked_like_the_file():
    s = load_scenario("kuka_write_G", ["robot.pen_force_N=3", "timing.writing_s=2.5", "perturbations=[]",
                                       "plant_config.time_step=0.002", "letter.encode_iterations=5"])
    assert s.robot.pen_force_N == 3.0 and s.timing.writing_s == 2.5 and s.perturbations == []
    assert s.plant_config.time_step == 0.002 and s.letter.encode_iterations == 5
    pushes = load_scenario("kuka_write_G", ["perturbations=[{window: [1.0, 1.5], direction: tangent, magnitude_N: 1}]"])
    assert [(p.window, p.direction, p.magnitude_N) for p in pushes.perturbations] == [([1.0, 1.5], "tangent", 1.0)]


def test_a_robot_section_is_chosen_by_its_tag(tmp_path):
    path = tmp_path / "hand.yaml"
    path.write_text("letter: {shape: heee}\nrobot: !AllegroRobot {kp: 100.0}\n")
    s = load_scenario(path)
    assert isinstance(s.robot, AllegroRobot) and s.robot.kp == 100.0 and s.robot_name == "allegro"
    path.write_text("letter: {shape: GShape}\nrobot: !KukaRobot {}\n")
    assert load_scenario(path).robot == KukaRobot()


def test_relative_paths_resolve_from_the_scenario_file(tmp_path):
    folder = tmp_path / "a" / "b"
    folder.mkdir(parents=True)
    path = folder / "s.yaml"
    path.write_text("letter: {artifact: ../g.npz}\nrobot: !AllegroRobot {trajectory: t.npz}\n")
    s = load_scenario(path)
    assert s.letter.artifact == str(tmp_path / "a" / "g.npz") and s.robot.trajectory == str(folder / "t.npz")


def test_relative_paths_given_as_overrides_resolve_from_the_current_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = load_scenario("allegro_write_e", ["letter.artifact=runs/e.npz", 'letter.shape=""', "robot.trajectory=t.npz"])
    assert s.letter.artifact == str(tmp_path / "runs" / "e.npz") and s.robot.trajectory == str(tmp_path / "t.npz")


BAD = {
    "unknown key": ("letter: {shape: GShape}\nrobot: !KukaRobot {pen_force: 2}\n", "pen_force"),
    "unknown tag": ("letter: {shape: GShape}\nrobot: !UR5 {}\n", "UR5"),
    "wrong type": ("letter: {shape: GShape}\ntiming: {writing_s: fast}\n", "'fast'"),
    "no letter": ("robot: !KukaRobot {}\n", "letter needs"),
    "both letters": ("letter: {shape: GShape, artifact: g.npz}\n", "not both"),
    "negative time": ("letter: {shape: GShape}\ntiming: {settle_s: -1}\n", "settle_s"),
    "nan": ("letter: {shape: GShape}\nrobot: !KukaRobot {pen_force_N: .nan}\n", "finite"),
    "zero step": ("letter: {shape: GShape}\nplant_config: {time_step: 0}\n", "time_step"),
    "push outside": ("letter: {shape: GShape}\nperturbations: [{window: [10.5, 12]}]\n", "outside the horizon"),
    "push direction": ("letter: {shape: GShape}\nperturbations: [{window: [1, 2], direction: up}]\n", "direction"),
    "zero vector": ("letter: {shape: GShape}\nperturbations: [{window: [1, 2], direction: fixed, vector: [0, 0, 0]}]\n",
                    "non-zero"),
    "publish below step": ("letter: {shape: GShape}\nrecording: {publish_period_s: 0.0001}\n", "publish_period_s"),
    "bad gains": ("letter: {shape: GShape}\nrobot: !KukaRobot {gains: adaptive}\n", "gains"),
    "bad decode": ("letter: {shape: heee}\nrobot: !AllegroRobot {samples: 1}\n", "samples"),
    "negative seed": ("letter: {shape: GShape}\nrandom_seed: -3\n", "random_seed"),
    "not a mapping": ("- 1\n- 2\n", "mapping"),
    "old robot key": ("letter: {shape: heee}\nrobot: allegro\n", "tagged section"),
    "scalar section": ("letter: heee\n", "'letter' must be a mapping"),
    "scalar timing": ("letter: {shape: GShape}\ntiming: 5\n", "'timing' must be a mapping"),
    "scalar nested": ("letter: {shape: GShape}\nrobot: !KukaRobot {weights_from: GShape}\n", "'robot.weights_from'"),
    "pushes not a list": ("letter: {shape: GShape}\nperturbations: {window: [1, 2]}\n", "list of mappings"),
    "bad yaml": ("letter: {shape: [GShape\n", "not valid YAML"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenarios_are_one_line_user_errors(case, tmp_path):
    text, message = BAD[case]
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(UserError) as e:
        load_scenario(path)
    assert message in str(e.value) and "\n" not in str(e.value), str(e.value)


@pytest.mark.parametrize("text, message", [
    ("robot.pen_force_N", "key.sub=value"), ("=3", "key.sub=value"), ("a..b=1", "key.sub=value"),
    ("robot.pen_force_N=[1", "not a YAML value"),
])
def test_malformed_overrides_are_refused(text, message):
    with pytest.raises(UserError, match=message):
        parse_override(text)


def test_overrides_into_a_scalar_or_an_unknown_field_are_refused():
    with pytest.raises(UserError, match="not a mapping"):
        apply_overrides({"random_seed": 0}, ["random_seed.x=1"])
    with pytest.raises(UserError, match="no_such_field"):
        load_scenario("kuka_write_G", ["robot.no_such_field=1"])
    with pytest.raises(UserError, match="finite"):
        load_scenario("kuka_write_G", ["robot.tool_mass_kg=.inf"])
    with pytest.raises(UserError, match=r"^--set robot.pen_force_N=abc: could not convert string to float"):
        load_scenario("kuka_write_G", ["timing.writing_s=9", "robot.pen_force_N=abc"])


def test_unknown_scenario_name_lists_the_shipped_ones():
    with pytest.raises(UserError) as e:
        load_scenario("kuka_write_Q")
    assert all(name in str(e.value) for name in SHIPPED)


def test_the_defaults_are_a_valid_kuka_scenario_that_writes_in_one_meaning_of_time():
    s = WritingScenario(letter=load_scenario("kuka_write_G").letter)
    s.validate()
    assert math.isclose(s.end_time, s.timing.settle_s + s.timing.writing_s + s.timing.hold_s)
