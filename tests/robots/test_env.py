import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from robots.sim import ENV_ID, SnakeNavEnv


def test_registered_and_passes_the_checker():
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == 300 and env.spec.id.endswith("-v0")
    check_env(env.unwrapped)
    env.close()


def test_reward_terms_sum_exactly_to_the_reward():
    env = SnakeNavEnv(robot="jaw-i", scene="train-2")
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(15):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        terms = info["reward_terms"]
        assert reward == terms["time"] + terms["obstacle"] + terms["target"]
        assert env.observation_space.contains(obs)


def test_same_seed_same_episode():
    def episode(seed):
        env = SnakeNavEnv(robot="jaw-i")
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(5):
            out.append(env.step(np.zeros(env.action_space.shape, dtype=np.float32))[0])
        return np.array(out)

    np.testing.assert_array_equal(episode(1), episode(1))
    assert not np.array_equal(episode(1), episode(2))


def test_bad_actions_are_refused():
    env = SnakeNavEnv(robot="jaw-i")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(env.action_space.shape, np.nan, dtype=np.float32))
    with pytest.raises(ValueError, match="render_mode"):
        SnakeNavEnv(render_mode="human")
