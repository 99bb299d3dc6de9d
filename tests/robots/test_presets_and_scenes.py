import json
import math

import pytest

from robots.errors import PresetError, SceneError
from robots.sim import PRESETS, load_scene, make_robot, scene_names
from robots.sim.scenes import parse_scene


def test_presets_follow_the_thesis_tables():
    acm, jaw = PRESETS["acm-r5"], PRESETS["jaw-i"]
    assert (acm.n_joints, acm.link_mass, acm.link_inertia, acm.max_torque) == (8, 0.300, 1.612e-3, 10.0)
    assert math.isclose(math.degrees(acm.joint_limit), 90)
    assert (jaw.n_joints, jaw.link_mass, jaw.wheel_radius, jaw.wheel_width, jaw.wheel_mass) == (6, 0.072, 0.011, 0.009, 0.025)
    assert (jaw.link_length, jaw.link_width, jaw.link_height) == (0.075, 0.035, 0.065)
    assert math.isclose(math.degrees(jaw.joint_limit), 180)
    assert acm.control_period == 0.010 and acm.substeps == 2


@pytest.mark.parametrize("n", [3, 8, 16])
def test_any_number_of_joints_from_3_to_16(n):
    assert make_robot("acm-r5", n_joints=n).n_links == n + 1


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"n_joints": 2}, "between 3 and 16"),
        ({"n_joints": 17}, "between 3 and 16"),
        ({"joint_limit": math.radians(120)}, "outside the preset's range"),
        ({"link_mass": -1.0}, "link_mass must be a positive number"),
        ({"timestep": 0.003}, "whole number of timesteps"),
        ({"colour": 1}, "unknown parameter colour"),
    ],
)
def test_impossible_robots_are_named(kwargs, message):
    with pytest.raises(PresetError, match=message):
        make_robot("acm-r5", **kwargs)


def test_unknown_preset():
    with pytest.raises(PresetError, match="unknown robot preset 'acm-r6'; known: acm-r5, jaw-i"):
        make_robot("acm-r6")


def test_shipped_scenes():
    assert set(scene_names()) == {"open", "random", "peg-array", "corridor", "wall-like", "train-1", "train-2", "train-pegs",
                                  "train-array", "train-coach", "desk"}
    random = load_scene("random", seed=3)
    assert random.arena == (5.0, 5.0) and len(random.obstacles) == 20  # Section 2.1
    assert len(load_scene("train-1").obstacles) == 1
    sizes = {o.radius for o in load_scene("train-2").obstacles}
    assert len(sizes) == 2
    assert any(o.movable for o in load_scene("corridor").obstacles)
    assert len(load_scene("desk").obstacles) == 4 and load_scene("desk").target.radius == 0.08  # JAW-I sized (Fig. 5.6)


def test_seeds_randomise_and_repeat():
    a, b, c = load_scene("random", seed=1), load_scene("random", seed=1), load_scene("random", seed=2)
    assert a == b and a != c
    assert load_scene("peg-array", seed=1).obstacles != load_scene("peg-array", seed=2).obstacles
    assert load_scene("peg-array").obstacles == load_scene("peg-array").obstacles  # no seed: nominal layout


def test_target_shifts():
    s = parse_scene({"arena": [4, 4], "start": {"position": [0, 0]},
                     "target": {"position": [1, 1], "shifts": [{"time": 5, "position": [-1, 1]}]}})
    assert s.target.position_at(4.9) == (1.0, 1.0) and s.target.position_at(5.0) == (-1.0, 1.0)


@pytest.mark.parametrize(
    "data, message",
    [
        ({"arena": [4, 4], "start": {"position": [0, 0]}}, "target is missing"),
        ({"arena": [4, 4], "start": {"position": [0, 0]}, "target": {"position": [1]}}, r"target.position|position must be a pair"),
        ({"arena": [4, 4], "start": {"position": [0, 0]}, "target": {"position": [1, 1]},
          "obstacles": [{"position": [0, 1], "radius": -2}]}, r"obstacles\[0\]\.radius must be positive"),
        ({"arena": [4, 4], "start": {"position": [0, 0]}, "target": {"position": [1, 1]},
          "obstacles": [{"position": [0, 1], "radius": 0.1, "shape": "cone"}]}, "shape must be 'cylinder' or 'box'"),
        ({"arena": [4, 4], "start": {"position": [0, 0]}, "target": {"position": [9, 1]}}, "outside the 4.0 x 4.0 m arena"),
        ({"arena": [4, 4], "start": {"position": [0, 0]}, "target": {"position": [1, 1]}, "colour": "red"}, "unknown key colour"),
        ({"arena": [4, 4], "start": {"position": [0, 0]}, "target": {"position": [1, 1]},
          "random_obstacles": {"count": 500, "radius": [0.3, 0.4]}}, "do not fit"),
    ],
)
def test_malformed_scenes_are_named(data, message):
    with pytest.raises(SceneError, match=message):
        parse_scene(data, source="bad.json")


def test_malformed_scene_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"arena": [4, 4], "start": ')
    with pytest.raises(SceneError, match="not valid JSON"):
        load_scene(bad)
    with pytest.raises(SceneError, match="unknown scene 'moon'"):
        load_scene("moon")
    with pytest.raises(SceneError, match="does not exist"):
        load_scene(tmp_path / "missing.json")
    good = tmp_path / "mine.json"
    good.write_text(json.dumps({"arena": [6, 6], "start": {"position": [0, 0]}, "target": {"position": [2, 2]}}))
    assert load_scene(good).name == "mine"
