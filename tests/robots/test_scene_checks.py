"""Scenes checked at the door: every number finite with its key path named, lists that are lists,
documented limits on counts, and a fuzzed loader that never fails but with SceneError."""

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robots.errors import SceneError
from robots.sim.scenes import MAX_OBSTACLES, MAX_WALLS, load_scene, parse_scene

BASE = {"arena": [4, 4], "start": {"position": [0, 0]}, "target": {"position": [1, 1]}}


def scene(**changes):
    return {**json.loads(json.dumps(BASE)), **changes}


@pytest.mark.parametrize("data, message", [
    (scene(target={"position": [float("nan"), 1]}), r"target\.position must be a pair of finite numbers"),
    (scene(start={"position": [0, float("inf")]}), r"start\.position must be a pair of finite numbers"),
    (scene(start={"position": [0, 0], "heading": float("nan")}), r"start\.heading must be a finite number"),
    (scene(arena=[float("nan"), 4]), r"arena must be a pair of finite numbers"),
    (scene(obstacles=[{"position": [float("nan"), 0.5], "radius": 0.1}]), r"obstacles\[0\]\.position must be a pair of finite"),
    (scene(target={"position": [1, 1], "shifts": [{"time": float("nan"), "position": [0, 1]}]}),
     r"target\.shifts\[0\]\.time must be a finite number"),
    (scene(walls=[{"start": [0, 0], "end": [1, float("-inf")]}]), r"walls\[0\]\.end must be a pair of finite"),
    (scene(target={"radius": 0.2}), r"target\.position is missing"),
])
def test_non_finite_numbers_are_refused_with_their_key_path(data, message):
    with pytest.raises(SceneError, match=message):
        parse_scene(data, source="nan.json")


def test_a_nan_in_a_scene_file_is_refused(tmp_path):
    path = tmp_path / "nan.json"
    path.write_text('{"arena": [4, 4], "start": {"position": [0, 0]}, "target": {"position": [1, 1]},'
                    ' "obstacles": [{"position": [NaN, 0.5], "radius": 0.1}]}')  # Python's json reads NaN
    with pytest.raises(SceneError, match=r"obstacles\[0\]\.position"):
        load_scene(path)


@pytest.mark.parametrize("data, message", [
    (scene(walls=5), "walls must be a list, got int"),
    (scene(obstacles={"position": [0, 0]}), "obstacles must be a list, got dict"),
    (scene(target={"position": [1, 1], "shifts": "soon"}), r"target\.shifts must be a list"),
    (scene(pegs={"rows": 1_000_000, "cols": 2, "spacing": 0.5, "radius": 0.05}), rf"pegs\.rows must be at most {MAX_OBSTACLES}"),
    (scene(pegs={"rows": 200, "cols": 200, "spacing": 0.5, "radius": 0.05}), f"at most {MAX_OBSTACLES} obstacles"),
    (scene(pegs={"rows": 2.5, "cols": 2, "spacing": 0.5, "radius": 0.05}), r"pegs\.rows must be a positive whole number"),
    (scene(random_obstacles={"count": 10**12, "radius": [0.1, 0.2]}), rf"random_obstacles\.count must be at most {MAX_OBSTACLES}"),
    (scene(walls=[{"start": [0, 0], "end": [1, 1]}] * (MAX_WALLS + 1)), f"walls has {MAX_WALLS + 1} entries; at most {MAX_WALLS}"),
    (scene(arena=[1e9, 4]), "arena must be a pair of finite numbers within"),
    (scene(boundary_walls="yes"), "boundary_walls must be true or false"),
    (scene(duration=1e12), "duration must be at most"),
])
def test_wrong_types_and_counts_beyond_the_limits_are_refused(data, message):
    with pytest.raises(SceneError, match=message):
        parse_scene(data, source="big.json")


def test_the_largest_allowed_scene_loads_quickly():
    data = scene(arena=[200, 200], start={"position": [-95, 0]}, target={"position": [95, 0]},
                 pegs={"rows": 100, "cols": 100, "spacing": 1.5, "radius": 0.1})
    s = parse_scene(data)
    assert len(s.obstacles) == MAX_OBSTACLES


def test_random_obstacles_keep_their_layout_for_a_seed():
    a, b = load_scene("random", seed=3), load_scene("random", seed=3)
    assert a.obstacles == b.obstacles and len(a.obstacles) == 20


_json = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**13) | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
_keys = st.sampled_from(["arena", "start", "target", "obstacles", "walls", "pegs", "random_obstacles", "obstacle_jitter",
                         "start_jitter", "duration", "boundary_walls", "name"])


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(_keys, _json, max_size=6), st.one_of(st.none(), st.integers(0, 2**32 - 1)))
def test_fuzzed_scenes_fail_only_with_a_scene_error(data, seed):
    merged = {**BASE, **data}
    try:
        s = parse_scene(merged, seed=seed, source="fuzz.json")
    except SceneError:
        return
    numbers = [*s.arena, *s.start, *s.target.position, s.target.radius, s.duration]
    for o in s.obstacles:
        numbers += [*o.position, *o.size, o.height]
    assert all(math.isfinite(v) for v in numbers)
    assert len(s.obstacles) <= MAX_OBSTACLES and len(s.walls) <= MAX_WALLS + 4
