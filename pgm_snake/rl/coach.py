"""The coach as a wrapper around the agent's world (Section 6.3.2).

:class:`CoachWrapper` owns a :class:`~pgm_snake.controllers.CoachController` (the compiled filter)
and, episode by episode, hands it the joints of ``PgmSnake/SnakeNav-v0`` in shape-action mode or
leaves them to the agent's own increments. The schedule ``"always"`` coaches every episode,
``"never"`` none (MFRL), ``"alternate"`` every other one, starting with a coached one: the
thesis's "commutative mechanism". ``info["coached"]`` says which. A coached step hands the
agent's increments to the coach, whose modulated dynamics (6.7) shifts its particles by ``k``
times them; the shape executed is then the coach's estimate.

With ``shadow=True`` the coach also watches the uncoached episodes (:class:`CoachWatcher`, an
observer of the environment whose shapes are not executed): before each step its belief is moved
to the shape the agent executes, and each uncoached step's info has ``suggested_action``, the
coach's estimate after the step against the shape executed before it, on the agent's action grid
(:func:`suggested_action`). Those are
the labels of DAgger (Ross et al., 2011): what the coach would do in the states the agent's own
policy visits, which the imitation term (``TrainConfig.imitate = "all"``) learns from.

With ``observe_coach=True`` the agent's state gains a last component, 1 in a coached episode and
0 otherwise. The coach is part of the world the agent acts in: a coached episode returns more
(on train-coach, CCRL's coached episodes reached the target about three times as often as its
uncoached ones), and a critic that cannot tell them apart values both alike, so the advantages
of coached steps come out high and those of uncoached steps low whatever the actions were
(``docs/results/coach-rl-convergence-observed.md``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from pgm_snake.controllers import BayesianSettings, CoachController
from pgm_snake.controllers.base import ControllerError
from robots.sim import SnakeNavEnv

__all__ = ["SCHEDULES", "CoachWatcher", "CoachWrapper", "make_nav_env", "realised_action", "suggested_action", "coached_episode",
           "with_coach_bound", "with_coach_state"]

SCHEDULES = ("always", "never", "alternate")


def with_coach_bound(box: gym.spaces.Box) -> gym.spaces.Box:
    """An agent's state space with the coach's presence (0 or 1) as a last component."""
    return gym.spaces.Box(np.append(box.low, 0.0).astype(np.float32), np.append(box.high, 1.0).astype(np.float32), dtype=np.float32)


def with_coach_state(state: np.ndarray, coached: bool) -> np.ndarray:
    """An agent's state with the coach's presence (1 or 0) as a last component.

    >>> with_coach_state(np.zeros(2, dtype=np.float32), True).tolist()
    [0.0, 0.0, 1.0]
    """
    return np.append(state, np.float32(coached)).astype(np.float32)


def coached_episode(schedule: str, episode: int, has_coach: bool = True) -> bool:
    """Whether episode ``episode`` (0, 1, ...) is coached under ``schedule``: every one
    (``"always"``), none (``"never"``, or no coach), or every other one starting with a coached one
    (``"alternate"``, Section 6.3.2). The one rule of :class:`CoachWrapper` and the per-link
    environments (:mod:`pgm_snake.rl.links`).

    >>> [coached_episode("alternate", e) for e in range(4)], coached_episode("always", 3, has_coach=False)
    ([True, False, True, False], False)
    """
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule must be one of {', '.join(SCHEDULES)}, got {schedule!r}")
    if schedule == "never" or not has_coach:
        return False
    return schedule == "always" or episode % 2 == 0


def check_deadband(deadband: float | None) -> float | None:
    """``deadband`` if it is None or a finite number >= 0, else ``ValueError`` naming it."""
    if deadband is not None and (isinstance(deadband, bool) or not isinstance(deadband, (int, float))
                                 or not math.isfinite(deadband) or deadband < 0):
        raise ValueError(f"label_deadband must be None or a finite number of radians >= 0, got {deadband!r}")
    return deadband


def realised_action(before: np.ndarray, after: np.ndarray, increment: float, deadband: float | None = None) -> np.ndarray:
    """The action index (0, 1, 2 per component: decrease, keep, increase) for the executed
    whole-body change ``after - before`` of ``(A, gamma)``, each step being ``increment`` rad:
    the nearest one (``deadband`` None), or the change's direction, keep only where the change
    is at most ``deadband`` rad (``TrainConfig.label_deadband``: a drift smaller than half an
    increment then still says which way the coach moves).

    >>> realised_action(np.array([0.5, 0.0]), np.array([0.53, -0.2]), 0.05).tolist()
    [2, 0]
    >>> small = np.array([0.51, 0.001])  # an amplitude drift of 0.01 rad, an offset drift of 0.001
    >>> realised_action(np.array([0.5, 0.0]), small, 0.05).tolist(), realised_action(np.array([0.5, 0.0]), small, 0.05, 0.0025).tolist()
    ([1, 1], [2, 1])
    """
    change = np.asarray(after, dtype=float) - np.asarray(before, dtype=float)
    if deadband is None:
        steps = np.clip(np.rint(change / increment), -1, 1)
    else:
        steps = np.where(np.abs(change) > deadband, np.sign(change), 0.0)
    return (steps + 1).astype(np.int64)


def suggested_action(executed: np.ndarray, coach_shape: Any, increment: float, deadband: float | None = None) -> np.ndarray:
    """The action (as :func:`realised_action`) that moves the executed whole-body ``(A, gamma)``
    toward the coach's estimate ``coach_shape`` (per joint ``[n, 2]`` or whole-body ``[2]``,
    averaged over the joints): what a coach watching the agent's episode would have done.

    >>> suggested_action(np.array([0.6, 0.0]), np.array([[0.5, 0.1], [0.5, 0.1]]), 0.05).tolist()
    [0, 2]
    """
    s = np.asarray(coach_shape, dtype=float).reshape(-1, 2).mean(axis=0)
    return realised_action(np.asarray(executed, dtype=float), s, increment, deadband)


def make_nav_env(robot: str = "acm-r5", scene: str = "train-1", max_steps: int = 150, **kwargs: Any) -> gym.Env:
    """``PgmSnake/SnakeNav-v0`` with shape actions (CCRL's action space) and a time limit of ``max_steps`` decisions."""
    if not (isinstance(max_steps, int) and max_steps >= 1):
        raise ValueError(f"max_steps must be a positive number of decisions, got {max_steps!r}")
    return gym.wrappers.TimeLimit(SnakeNavEnv(robot=robot, scene=scene, action_mode="shape", **kwargs), max_episode_steps=max_steps)


class CoachWatcher:
    """``coach`` watching an agent's episode, as an observer of the environment
    (:func:`robots.sim.env.drive`): before each decision :meth:`anchor` moves its belief to the
    shape the agent executes (:meth:`~pgm_snake.controllers.CoachController.recentre`), and it then
    filters the decision's observations without the agent's action in its dynamics (it has no
    ``set_action``), so that its estimate after the decision is what the coach alone (k = 0) would
    have done from where the agent had put the robot."""

    def __init__(self, coach: CoachController):
        self.coach = coach

    def reset(self, robot: Any, observation: Any) -> None:
        self.coach.reset(robot, observation)

    def act(self, observation: Any) -> np.ndarray:
        return self.coach.act(observation)

    def anchor(self, shape: Any) -> None:
        self.coach.recentre(shape)

    @property
    def shape(self) -> np.ndarray:
        return self.coach.shape


class CoachWrapper(gym.Wrapper):
    """Coach the episodes of ``env`` (a shape-action SnakeNav) by ``schedule`` with ``coach``
    (and with ``shadow``, let it watch the others); ``label_deadband`` is the labels' rule
    (:func:`realised_action`)."""

    def __init__(self, env: gym.Env, coach: CoachController | None = None, schedule: str = "alternate",
                 modulation: float = 1.0, settings: BayesianSettings | None = None, observe_coach: bool = False,
                 shadow: bool = False, label_deadband: float | None = None):
        super().__init__(env)
        self.label_deadband = check_deadband(label_deadband)
        self.observe_coach = bool(observe_coach)
        if self.observe_coach:  # the agent's state says whether the coach is there (the module docstring)
            box = env.observation_space
            self.observation_space = with_coach_bound(box)
        if schedule not in SCHEDULES:
            raise ValueError(f"schedule must be one of {', '.join(SCHEDULES)}, got {schedule!r}")
        base = env.unwrapped
        if not isinstance(base, SnakeNavEnv) or base.action_mode != "shape":
            raise ValueError("the coach wraps a SnakeNavEnv with action_mode='shape' (see make_nav_env)")
        try:
            self.coach = coach if coach is not None else (None if schedule == "never" else CoachController(modulation, settings))
        except ControllerError as err:
            raise ValueError(str(err)) from None
        self.schedule = schedule
        if shadow and self.coach is None:
            raise ValueError("shadow=True lets the coach watch the uncoached episodes; there is no coach (schedule 'never')")
        self.watcher = CoachWatcher(self.coach) if shadow else None
        self.episodes = 0
        self.coached = False

    def _coach_next(self) -> bool:
        return coached_episode(self.schedule, self.episodes, self.coach is not None)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self.coached = self._coach_next()
        self.env.unwrapped.set_driver(self.coach if self.coached else None)
        self.env.unwrapped.set_observer(self.watcher if not self.coached else None)
        self.episodes += 1
        obs, info = self.env.reset(seed=seed, options=options)
        info["coached"] = self.coached
        return self._state(obs), info

    def _state(self, obs: np.ndarray) -> np.ndarray:
        return with_coach_state(obs, self.coached) if self.observe_coach else obs

    def step(self, action: Any):
        base = self.env.unwrapped
        before = np.asarray(base.shape, dtype=float)
        watching = self.watcher is not None and not self.coached
        if watching:
            self.watcher.anchor(before)
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["coached"] = self.coached
        if self.coached:  # what the coach executed, on the agent's action grid
            info["realised_action"] = realised_action(before, np.asarray(base.shape, dtype=float), base.increment,
                                                      self.label_deadband)
        elif watching:  # what the watching coach would have done
            info["suggested_action"] = suggested_action(before, self.watcher.shape, base.increment, self.label_deadband)
        return self._state(obs), reward, terminated, truncated, info

    def close(self) -> None:
        if self.coach is not None:
            self.coach.close()
        super().close()
