"""The agent's state (6.1) measured from the head or from the whole body (``state_frame``)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robots.protocol import DetectedObject, Observation
from robots.sim import SnakeNavEnv
from robots.sim.env import agent_state, body_pose, relative_state, shape_observation


def _obs(poses, obstacles, target=(3.0, 0.0)):
    objects = (DetectedObject("target", np.array(target, dtype=float), 0.1),) + tuple(
        DetectedObject("obstacle", np.array(p, dtype=float), r) for p, r in obstacles)
    n = len(poses)
    return Observation(0.0, np.zeros(n - 1), np.zeros(n - 1), np.array(poses, dtype=float), objects)


def test_an_obstacle_beside_the_tail_is_near_the_body_and_far_from_the_head():
    # three links along x, the head at x = 0 facing +x, the tail at x = -0.4; a post of radius 0.05 beside the tail
    obs = _obs([[0.0, 0.0, 0.0], [-0.2, 0.0, 0.0], [-0.4, 0.0, 0.0]], [((-0.4, 0.15), 0.05)])
    d1, phi1, d2, phi2 = agent_state(obs, 3.0, "head")
    assert d2 == pytest.approx(math.hypot(0.4, 0.15) - 0.05) and phi2 == pytest.approx(math.atan2(0.15, -0.4))
    b1, bphi1, b2, bphi2 = agent_state(obs, 3.0, "body")
    assert b2 == pytest.approx(0.10)  # the tail's centre is 0.15 from the post's centre
    assert bphi2 == pytest.approx(math.atan2(0.15, -0.2))  # seen from the centroid (-0.2, 0)
    assert b1 == pytest.approx(3.2) and bphi1 == pytest.approx(0.0)
    assert (d1, phi1) == (pytest.approx(3.0), pytest.approx(0.0))
    h1, hphi1, h2, hphi2 = agent_state(obs, 3.0, "body-obstacle")  # the head's pose, the body's nearest obstacle
    assert (h1, hphi1) == (d1, phi1) and h2 == pytest.approx(0.10) and hphi2 == pytest.approx(phi2)


def test_the_body_frame_is_the_centroid_and_the_circular_mean_heading():
    # headings either side of the wrap at pi: their circular mean is pi, not 0
    obs = _obs([[0.0, 0.0, math.pi - 0.1], [1.0, 2.0, -math.pi + 0.1]], [])
    x, y, yaw = body_pose(obs)
    assert (x, y) == (pytest.approx(0.5), pytest.approx(1.0)) and abs(abs(yaw) - math.pi) < 1e-9


def test_an_unknown_frame_is_refused_by_name():
    obs = _obs([[0.0, 0.0, 0.0], [-0.2, 0.0, 0.0]], [])
    with pytest.raises(ValueError, match="'tail'"):
        agent_state(obs, 3.0, "tail")
    with pytest.raises(ValueError, match="state_frame"):
        SnakeNavEnv(action_mode="shape", state_frame="tail")


coords = st.floats(-2.0, 2.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(poses=st.lists(st.tuples(coords, coords, st.floats(-math.pi, math.pi)), min_size=2, max_size=7),
       obstacles=st.lists(st.tuples(st.tuples(coords, coords), st.floats(0.0, 0.4)), max_size=6),
       max_range=st.floats(0.5, 4.0))
def test_the_body_gap_is_the_nearest_link_centre_to_any_obstacle_surface(poses, obstacles, max_range):
    """Against brute force over every link and obstacle; never farther than the head's gap (the head is a link)."""
    obs = _obs([list(p) for p in poses], obstacles)
    _, _, d2, phi2 = agent_state(obs, max_range, "body")
    head_d1, head_phi1, head_d2, _ = agent_state(obs, max_range, "head")
    mixed = agent_state(obs, max_range, "body-obstacle")
    assert mixed[:3] == (head_d1, head_phi1, d2)  # the head's target, the body's gap
    gaps = [max(math.hypot(ox - px, oy - py) - r, 0.0) for (ox, oy), r in obstacles for px, py, _ in poses]
    assert d2 == pytest.approx(min([max_range, *gaps]), abs=1e-9)
    assert d2 <= head_d2 + 1e-12
    for (x, y, yaw), bearing in ((body_pose(obs), phi2), (obs.head_pose, mixed[3])):
        if d2 < max_range:  # the bearing, from the frame's pose, of an obstacle at that gap
            at_gap = [math.atan2(oy - y, ox - x) - yaw for (ox, oy), r in obstacles
                      if abs(max(min(math.hypot(ox - px, oy - py) for px, py, _ in poses) - r, 0.0) - d2) < 1e-9]
            assert any(abs(math.remainder(bearing - b, 2 * math.pi)) < 1e-9 for b in at_gap)
        else:
            assert bearing == 0.0
    assert agent_state(obs, max_range, "head") == relative_state(obs, obs.head_pose, max_range)


def test_the_environment_measures_its_state_and_obstacle_reward_from_the_chosen_frame():
    env = SnakeNavEnv(scene="train-coach", action_mode="shape", state_frame="body")
    vec, info = env.reset(seed=4)
    assert env.observation_space.contains(vec)
    np.testing.assert_array_equal(vec, shape_observation(env._obs, env.shape, env.max_range, env.max_amplitude, env.max_offset, "body"))
    for _ in range(8):
        vec, reward, terminated, truncated, info = env.step(np.array([1, 1]))
        d2 = agent_state(env._obs, env.max_range, "body")[2]
        assert info["distance_to_obstacle"] == pytest.approx(d2)
        assert info["reward_terms"]["obstacle"] == (-env.k2 / (d2 + 1.0) if d2 < env.th2 else 0.0)
        head = float(np.hypot(*(env._obs.targets[0].position - env._obs.head_pose[:2])))
        assert info["distance_to_target"] == head  # the head reaches the target, whatever the frame
    env.close()
