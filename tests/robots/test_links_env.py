"""The per-link multi-agent environment (DCRL, chapter 7): PettingZoo's parallel API, the link
state (7.1) and the reward (7.14)."""

import math

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from robots.sim.links_env import SnakeLinksEnv, link_state


def test_passes_the_parallel_api_test():
    env = SnakeLinksEnv(robot="jaw-i", scene="train-2", max_steps=12)
    parallel_api_test(env, num_cycles=40)
    env.close()


def test_each_link_steers_its_own_joint_and_gets_reward_7_14():
    env = SnakeLinksEnv(robot="jaw-i", scene="train-2", max_steps=5)
    obs, infos = env.reset(seed=1)
    assert set(obs) == set(env.possible_agents) and all(env.observation_space(a).contains(o) for a, o in obs.items())
    actions = {a: np.array([1, 1]) for a in env.agents}
    actions["link_0"] = np.array([2, 0])  # only the head's joint changes
    obs, rewards, term, trunc, infos = env.step(actions)
    assert env.shape[0, 0] > env.shape[1, 0] and env.shape[0, 1] < 0 == env.shape[1, 1]
    for a in rewards:
        t = infos[a]["reward_terms"]
        assert rewards[a] == t["time"] + t["obstacle"] + t["target"]
    with pytest.raises(ValueError, match="two indices"):
        env.step({"link_0": np.array([5, 0])})
    with pytest.raises(ValueError, match="not a live agent"):
        env.step({"link_99": np.array([1, 1])})
    for _ in range(4):
        obs, rewards, term, trunc, infos = env.step({a: np.array([1, 1]) for a in env.agents})
    assert env.agents == [] and all(trunc.values())
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({})


def test_the_link_state_reads_the_links_own_pose():
    env = SnakeLinksEnv(robot="jaw-i", scene="train-2")
    env.reset(seed=0)
    o = env._obs
    phi1, d1, phi2, d2, before, after = link_state(o, 0, 3.0)
    x, y, yaw = o.link_poses[0]
    tx, ty = o.targets[0].position
    assert d1 == pytest.approx(math.hypot(tx - x, ty - y)) and before == 0.0
    *_, b1, _ = link_state(o, 1, 3.0)
    assert b1 == pytest.approx((o.link_poses[0, 2] - o.link_poses[1, 2] + math.pi) % (2 * math.pi) - math.pi)
