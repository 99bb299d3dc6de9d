"""The per-link environment (:class:`robots.sim.links_env.SnakeLinksEnv`) with DCRL's per-link
coaches, and its link agents as Stable-Baselines3 sub-environments.

:class:`CoachedLinksEnv` is the PettingZoo parallel environment with the coach put on it episode
by episode: with a ``coach`` (DCRL's per-link coaches, :class:`~pgm_snake.controllers.CoachController`
with ``per_link=True``) the episodes are coached by ``schedule`` as
:class:`~pgm_snake.rl.coach.CoachWrapper` does it (:func:`~pgm_snake.rl.coach.coached_episode`),
each link's info says ``coached`` (and, in a coached step, ``realised_action``: what its coach
executed, on the agent's action grid), and with ``observe_coach`` every link's state gains a last
component, 1 in a coached episode and 0 otherwise. With ``shadow`` the coaches watch the
uncoached episodes too, and each link's info there has ``suggested_action``: what its coach
would have done (as :class:`~pgm_snake.rl.coach.CoachWrapper`'s ``shadow``). Ray RLlib trains on it
(:mod:`pgm_snake.rl.rllib`).

:class:`LinksVecEnv` makes its link agents the sub-environments of one vectorised environment,
so that one policy, shared by the links, trains on all of them at once with Stable-Baselines3
(the shared policy of DCRL and DLDC, chapter 7). All links end their episodes together, when the
head reaches the target or at the time limit, and start the next one together.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from pgm_snake.rl.coach import SCHEDULES, CoachWatcher, check_deadband, coached_episode, realised_action, suggested_action, with_coach_bound, with_coach_state
from robots.sim.links_env import SnakeLinksEnv

__all__ = ["CoachedLinksEnv", "LinksVecEnv", "with_coach_flag"]


def with_coach_flag(states: np.ndarray, coached: bool) -> np.ndarray:
    """The links' states ``[links, d]`` with the coach's presence (1 or 0) as a last column.

    >>> with_coach_flag(np.zeros((2, 1), dtype=np.float32), True).tolist()
    [[0.0, 1.0], [0.0, 1.0]]
    """
    return np.concatenate([states, np.full((len(states), 1), float(coached), dtype=states.dtype)], axis=1)


class CoachedLinksEnv(ParallelEnv):
    """``env`` (a :class:`SnakeLinksEnv`) with ``coach`` driving its joints in the episodes that
    ``schedule`` coaches; ``episodes`` counts the episodes begun (a resumed run sets it)."""

    metadata = {"name": "pgm_snake_coached_links_v0", "render_modes": []}

    def __init__(self, env: SnakeLinksEnv, coach: Any = None, schedule: str = "never", observe_coach: bool = False,
                 shadow: bool = False, label_deadband: float | None = None):
        self.label_deadband = check_deadband(label_deadband)
        if schedule not in SCHEDULES:
            raise ValueError(f"schedule must be one of {', '.join(SCHEDULES)}, got {schedule!r}")
        if shadow and coach is None:
            raise ValueError("shadow=True lets the coaches watch the uncoached episodes; there is no coach")
        self.env, self.coach, self.schedule, self.observe_coach = env, coach, schedule, bool(observe_coach)
        self.watcher = CoachWatcher(coach) if shadow else None
        self.possible_agents = list(env.possible_agents)
        self.agents: list[str] = []
        self.render_mode = None
        space = env.observation_space(self.possible_agents[0])
        if self.observe_coach:
            space = with_coach_bound(space)
        self._obs_spaces = {a: space for a in self.possible_agents}
        self.episodes = 0
        self.coached = False

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.env.action_space(agent)

    def _states(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if not self.observe_coach:
            return obs
        return {a: with_coach_state(o, self.coached) for a, o in obs.items()}

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.coached = coached_episode(self.schedule, self.episodes, self.coach is not None)
        self.env.set_driver(self.coach if self.coached else None)
        self.env.set_observer(self.watcher if not self.coached else None)
        self.episodes += 1
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.env.agents)
        return self._states(obs), {a: {**infos.get(a, {}), "coached": self.coached} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        before = self.env.shape.copy()
        watching = self.watcher is not None and not self.coached
        if watching:
            self.watcher.anchor(before)
        obs, rewards, term, trunc, infos = self.env.step(actions)
        self.agents = list(self.env.agents)
        out = {a: {**infos.get(a, {}), "coached": self.coached} for a in infos}
        if self.coached:  # what each link's coach executed, on the agent's action grid
            for a in out:
                i = self.possible_agents.index(a)
                out[a]["realised_action"] = realised_action(before[i], self.env.shape[i], self.env.increment, self.label_deadband)
        elif watching:  # what each link's watching coach would have done
            coach_shape = np.asarray(self.watcher.shape, dtype=float).reshape(-1, 2)
            for a in out:
                i = self.possible_agents.index(a)
                out[a]["suggested_action"] = suggested_action(before[i], coach_shape[i], self.env.increment, self.label_deadband)
        return self._states(obs), rewards, term, trunc, out

    def close(self) -> None:
        if self.coach is not None:
            self.coach.close()
        self.env.close()


class LinksVecEnv(VecEnv):
    """``env``'s link agents as the sub-environments of one vectorised environment (with the
    coach of :class:`CoachedLinksEnv`)."""

    def __init__(self, env: SnakeLinksEnv, coach: Any = None, schedule: str = "never", observe_coach: bool = False,
                 shadow: bool = False, label_deadband: float | None = None):
        self.links = CoachedLinksEnv(env, coach, schedule, observe_coach, shadow, label_deadband)
        self.env = env
        agents = env.possible_agents
        super().__init__(len(agents), self.links.observation_space(agents[0]), env.action_space(agents[0]))
        self._actions: np.ndarray | None = None

    coach = property(lambda self: self.links.coach)
    schedule = property(lambda self: self.links.schedule)
    observe_coach = property(lambda self: self.links.observe_coach)
    coached = property(lambda self: self.links.coached)

    @property
    def episodes(self) -> int:
        return self.links.episodes

    @episodes.setter
    def episodes(self, value: int) -> None:  # a resumed run goes on with the schedule where it stopped
        self.links.episodes = value

    def _stack(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.stack([obs[a] for a in self.env.possible_agents])

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]
        obs, infos = self.links.reset(seed=seed)
        self._reset_seeds()
        self.reset_infos = [infos.get(a, {}) for a in self.env.possible_agents]
        return self._stack(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        assert self._actions is not None
        agents = self.env.possible_agents
        obs, rewards, term, trunc, infos = self.links.step({a: self._actions[i] for i, a in enumerate(agents)})
        o = self._stack(obs)
        r = np.array([rewards[a] for a in agents], dtype=np.float32)
        done = bool(term[agents[0]] or trunc[agents[0]])
        out = [dict(infos[a]) for a in agents]
        if done:
            for i, a in enumerate(agents):
                out[i]["terminal_observation"] = o[i]
                out[i]["TimeLimit.truncated"] = bool(trunc[a] and not term[a])
            o = self.reset()
        return o, r, np.full(len(agents), done), out

    def close(self) -> None:
        self.links.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        result = getattr(self.env, method_name)(*args, **kwargs)
        return [result] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)
