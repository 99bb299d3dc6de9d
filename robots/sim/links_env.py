"""The per-link multi-agent environment of DCRL (chapter 7), with PettingZoo's parallel API.

One agent per joint, ``link_0`` (the head's) to ``link_{n-1}``. Each drives its own joint's
serpenoid ``q_i = A_i sin(omega t + i beta) + gamma_i`` with increments ``a^i = <d_alpha^i,
d_gamma^i>``, each in ``{-increment, 0, +increment}`` (``MultiDiscrete([3, 3])``, as in
Section 7.1).

*Observation* of agent ``i`` (7.1): ``(phi1^i, d1^i, phi2^i, d2^i)``, the bearing and distance of
the target and of the nearest obstacle surface from link ``i``'s pose. Then ``phi^{A(i)}``, the
angles of the adjacent links relative to link ``i`` (0 where there is none). Then the agent's own
``(A_i / max_amplitude, gamma_i / max_offset)``: the increments act on them.

*Reward*, the same for every link. ``reward="route"`` (the default) is (7.14): ``r1 = -k1``;
``r2 = -k2 / (d2^i + 1)`` while ``d2^i < th2``; ``r3 = k3`` when the head reaches the target: the
route-planning reward the thesis gives every method for its comparisons (Section 6.4).
``reward="progress"`` is DLDC's own (Sartoretti et al., 2019), forward progression:
``k_progress`` times the distance the links' centroid moved during the decision along the axis
from its start to the target (fixed at reset; Sartoretti et al. reward progress along a fixed
world axis, here the scene's direction of travel), with no time, obstacle or target term.
Either way every agent terminates when the head reaches the target, and all are truncated after
``max_steps`` decisions.

A driver (:meth:`SnakeLinksEnv.set_driver`) can command the joints instead of the agents'
serpenoid, and an observer (:meth:`SnakeLinksEnv.set_observer`) watch the episodes without one,
as in :class:`robots.sim.env.SnakeNavEnv`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from robots.gaits import serpenoid
from robots.protocol import Observation
from robots.sim.env import (
    DECISION_STEPS,
    MAX_AMPLITUDE,
    MAX_OFFSET,
    MAX_RANGE,
    MIN_AMPLITUDE,
    START_AMPLITUDE,
    _wrap,
    check_controller,
    drive,
    link_centroid,
    relative_state,
)
from robots.sim.simulation import SensorConfig, SnakeSim

__all__ = ["REWARDS", "SnakeLinksEnv", "link_state"]

#: the per-link rewards (the module docstring)
REWARDS = ("route", "progress")


def link_state(obs: Observation, link: int, max_range: float) -> tuple[float, float, float, float, float, float]:
    """Link ``link``'s (7.1): ``(phi1, d1, phi2, d2)`` from its pose, then the angles of the links
    before and after it relative to its heading (0 where there is none)."""
    poses = np.asarray(obs.link_poses, dtype=float)
    yaw = poses[link, 2]
    d1, phi1, d2, phi2 = relative_state(obs, poses[link], max_range)
    before = _wrap(poses[link - 1, 2] - yaw) if link > 0 else 0.0
    after = _wrap(poses[link + 1, 2] - yaw) if link + 1 < len(poses) else 0.0
    return phi1, d1, phi2, d2, before, after


class SnakeLinksEnv(ParallelEnv):
    metadata = {"name": "pgm_snake_links_v0", "render_modes": []}

    def __init__(self, robot: str = "acm-r5", scene: str = "train-coach", max_steps: int = 150,
                 decision_steps: int = DECISION_STEPS, omega: float = math.pi, increment: float = 0.05,
                 max_amplitude: float = MAX_AMPLITUDE, max_offset: float = MAX_OFFSET, max_range: float = MAX_RANGE,
                 k1: float = 0.01, k2: float = 0.1, k3: float = 20.0, th2: float = 0.5, reward: str = "route",
                 k_progress: float = 10.0) -> None:
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")
        if not (isinstance(k_progress, (int, float)) and math.isfinite(k_progress) and k_progress > 0):
            raise ValueError(f"k_progress must be a positive number (reward per metre), got {k_progress!r}")
        for name, v in (("max_steps", max_steps), ("decision_steps", decision_steps)):
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if not (math.isfinite(increment) and increment > 0):
            raise ValueError(f"increment must be a positive number of radians, got {increment!r}")
        self.sim = SnakeSim(robot, scene, seed=0, sensors=SensorConfig(sensing_radius=max_range))
        lim = self.sim.robot.joint_limit
        self.max_amplitude, self.max_offset = min(max_amplitude, lim), min(max_offset, lim)
        self.min_amplitude = min(MIN_AMPLITUDE, self.max_amplitude)
        self.max_steps, self.decision_steps, self.omega, self.increment = max_steps, decision_steps, omega, float(increment)
        self.max_range, self.k1, self.k2, self.k3, self.th2 = max_range, k1, k2, k3, th2
        self.reward, self.k_progress = reward, float(k_progress)
        self.render_mode = None
        self.possible_agents = [f"link_{i}" for i in range(self.sim.n_joints)]
        self.agents: list[str] = []
        self.driver = None
        self._next_driver = None
        self.observer = None
        self._next_observer = None
        self._rng = np.random.default_rng()
        big = 50.0
        self._obs_space = spaces.Box(np.array([-math.pi, 0, -math.pi, 0, -math.pi, -math.pi, 0, -1], dtype=np.float32),
                                     np.array([math.pi, big, math.pi, max_range, math.pi, math.pi, 1, 1], dtype=np.float32),
                                     dtype=np.float32)
        self._act_spaces = {a: spaces.MultiDiscrete([3, 3]) for a in self.possible_agents}
        self._obs_spaces = {a: self._obs_space for a in self.possible_agents}

    def observation_space(self, agent: str) -> spaces.Space:  # the same object each call, as PettingZoo requires
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_spaces[agent]

    def set_driver(self, driver: Any) -> None:
        """Drive the joints with ``driver`` (``reset(robot, observation)``, ``act(observation)``)
        from the next reset on; it receives each step's increments per joint (``[n, 2]``, rad)
        through ``set_action`` if it has one. None: the agents' serpenoid."""
        check_controller(driver, "a driver")
        self._next_driver = driver

    def set_observer(self, observer: Any) -> None:
        """Let ``observer`` watch the episodes that have no driver from the next reset on: it sees
        every control step's observation and the increments as a driver would, and its commands
        are dropped (:func:`robots.sim.env.drive`). None: no observer."""
        check_controller(observer, "an observer")
        self._next_observer = observer

    def _observations(self) -> dict[str, np.ndarray]:
        out = {}
        for i, a in enumerate(self.agents):
            phi1, d1, phi2, d2, before, after = link_state(self._obs, i, self.max_range)
            amp, off = self.shape[i]
            out[a] = np.array([phi1, min(d1, 50.0), phi2, d2, before, after, np.clip(amp / self.max_amplitude, 0, 1),
                               np.clip(off / self.max_offset, -1, 1)], dtype=np.float32)
        return out

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        sim_seed = int(options["sim_seed"]) if options and "sim_seed" in options else int(self._rng.integers(2**31 - 1))
        self._obs = self.sim.reset(seed=sim_seed)
        self.agents = list(self.possible_agents)
        n = self.sim.n_joints
        self.shape = np.tile([float(np.clip(START_AMPLITUDE, self.min_amplitude, self.max_amplitude)), 0.0], (n, 1))
        self._last_command = np.zeros(n)
        self.steps = 0
        self._centroid = self._links_centroid()
        to_target = self._obs.targets[0].position[:2] - self._centroid
        self._axis = to_target / max(float(np.linalg.norm(to_target)), 1e-9)  # the direction of travel (progress)
        self.driver = self._next_driver
        self.observer = self._next_observer if self.driver is None else None
        for c in (self.driver, self.observer):
            if c is not None:
                c.reset(self.sim, self._obs)
        return self._observations(), {a: {} for a in self.agents}

    def _links_centroid(self) -> np.ndarray:
        return link_centroid(self._obs)

    def _terms(self, d2: float, reached: bool, progress: float) -> dict[str, float]:
        """One link's reward terms (the module docstring); they sum to its reward."""
        if self.reward == "progress":
            return {"progress": self.k_progress * progress}
        return {"time": -self.k1, "obstacle": -self.k2 / (d2 + 1.0) if d2 < self.th2 else 0.0,
                "target": self.k3 if reached else 0.0}

    def _increments(self, actions: dict[str, Any]) -> np.ndarray:
        inc = np.zeros((self.sim.n_joints, 2))
        for a, act in actions.items():
            if a not in self.agents:
                raise ValueError(f"{a!r} is not a live agent of this episode ({', '.join(self.agents) or 'none left'})")
            v = np.asarray(act)
            if v.shape != (2,) or not np.all(np.isin(v, (0, 1, 2))):
                raise ValueError(f"{a}: an action is two indices in {{0, 1, 2}} (decrease, keep, increase), got {act!r}")
            inc[int(a.split("_")[1])] = (v.astype(float) - 1.0) * self.increment
        return inc

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("the episode is over: call reset()")
        inc = self._increments(actions)
        self.shape[:, 0] = np.clip(self.shape[:, 0] + inc[:, 0], self.min_amplitude, self.max_amplitude)
        self.shape[:, 1] = np.clip(self.shape[:, 1] + inc[:, 1], -self.max_offset, self.max_offset)
        watcher = self.driver if self.driver is not None else self.observer
        if watcher is not None and callable(getattr(watcher, "set_action", None)):
            watcher.set_action(inc)
        n = self.sim.n_joints
        shape = self.shape.copy()
        self._obs, self._last_command = drive(self.sim, self.driver, self._obs, self._last_command, self.decision_steps,
                                              lambda t: serpenoid(t, shape[:, 0], shape[:, 1], n, omega=self.omega), self.observer)
        if self.driver is not None and getattr(self.driver, "shape", None) is not None:
            self.shape = np.asarray(self.driver.shape, dtype=float).reshape(n, 2).copy()
        self.steps += 1
        head = self._obs.head_pose
        reached = float(math.hypot(*(self._obs.targets[0].position - head[:2]))) < self.sim.scene.target.radius
        obs = self._observations()
        collisions = len(self.sim.trajectory.contacts[-1])
        centroid = self._links_centroid()
        progress = float(np.dot(centroid - self._centroid, self._axis))
        self._centroid = centroid
        rewards, infos = {}, {}
        for a in self.agents:
            terms = self._terms(float(obs[a][3]), reached, progress)
            rewards[a] = float(sum(terms.values()))
            infos[a] = {"reward_terms": terms, "reached": reached, "collisions": collisions}
        terminations = {a: reached for a in self.agents}
        truncations = {a: (not reached) and self.steps >= self.max_steps for a in self.agents}
        if reached or self.steps >= self.max_steps:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def render(self) -> None:
        return None

    def close(self) -> None:
        self.sim.close()
