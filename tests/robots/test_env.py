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


class Watcher:
    """An observer that records what it is shown and commands nonsense (which must be dropped)."""

    def __init__(self):
        self.times, self.actions, self.resets = [], [], 0

    def reset(self, robot, observation):
        self.resets += 1

    def act(self, observation):
        self.times.append(observation.time)
        return np.full(3, np.nan)

    def set_action(self, increments):
        self.actions.append(tuple(increments))


@pytest.mark.parametrize("links", [False, True])
def test_an_observer_sees_every_control_step_and_commands_nothing(links):
    """An observer sees each control step's observation and the increments, while the agent's
    serpenoid commands the joints: the episode is the same one as without it. With a driver it
    is not called."""
    from robots.sim.links_env import SnakeLinksEnv

    def episode(observer, driver=None):
        env = SnakeLinksEnv("jaw-i", "train-2", 10) if links else SnakeNavEnv(robot="jaw-i", scene="train-2", action_mode="shape")
        env.set_observer(observer)
        env.set_driver(driver)
        env.reset(seed=5)
        for i in range(4):
            a = np.array([2, i % 3])
            env.step({ag: a for ag in env.agents} if links else a)
        out = np.concatenate([np.array(env.sim.trajectory.commands), np.array(env.sim.trajectory.joint_angles)])
        env.close()
        return out

    watcher = Watcher()
    np.testing.assert_array_equal(episode(watcher), episode(None))
    steps = SnakeNavEnv(robot="jaw-i", scene="train-2").decision_steps
    assert watcher.resets == 1 and len(watcher.times) == 4 * steps
    assert np.all(np.diff(watcher.times) > 0)  # a new observation every control step
    assert len(watcher.actions) == 4
    ignored = Watcher()

    class Driver(Watcher):
        def act(self, observation):
            return np.zeros(6)  # the JAW-I's joints

    episode(ignored, Driver())
    assert ignored.resets == 0 and ignored.times == []
    with pytest.raises(TypeError, match="an observer needs reset"):
        SnakeNavEnv(robot="jaw-i").set_observer(object())
