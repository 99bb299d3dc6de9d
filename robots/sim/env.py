"""A gymnasium environment over the simulation: ``PgmSnake/SnakeNav-v0``.

*Action* (``Box(-1, 1, (2 n_joints,))``): per joint, the serpenoid's amplitude and offset for
the next decision period, scaled: ``A = (a + 1) / 2 * max_amplitude`` and
``gamma = g * max_offset`` (rad). The gait (1.11) runs at ``omega`` during the period
(``decision_steps`` control steps of 10 ms).

*Observation* (``Box``, float32): the 4-tuple (6.1) ``(d1, phi1, d2, phi2)`` — distance (m)
and bearing (rad, from the head's heading) to the target and to the nearest obstacle surface
(``d2 = max_range`` when none is within it) — then the joint angles over their limit.

*Reward* (6.11)-(6.14): ``r1 = -k1`` per step, ``r2 = -k2 / (d2 + 1)`` when ``d2 < th2``,
``r3 = k3`` when the head is within the target (``d1 < target radius``). ``info["reward_terms"]``
holds the three terms, which sum exactly to the reward. The episode terminates at the target;
the registered id adds a time limit (``TimeLimit``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from robots.gaits import serpenoid
from robots.sim.simulation import SensorConfig, SnakeSim

__all__ = ["SnakeNavEnv", "ENV_ID"]

ENV_ID = "PgmSnake/SnakeNav-v0"


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


class SnakeNavEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, robot: str = "acm-r5", scene: str = "train-1", decision_steps: int = 10, omega: float = math.pi,
                 max_amplitude: float = 0.8, max_offset: float = 0.4, max_range: float = 3.0,
                 k1: float = 0.01, k2: float = 0.1, k3: float = 20.0, th2: float = 0.5,
                 render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if decision_steps < 1:
            raise ValueError(f"decision_steps must be at least 1, got {decision_steps}")
        self.render_mode = render_mode
        self.sim = SnakeSim(robot, scene, seed=0, sensors=SensorConfig(sensing_radius=max_range))
        self.decision_steps, self.omega = decision_steps, omega
        lim = self.sim.robot.joint_limit
        self.max_amplitude, self.max_offset = min(max_amplitude, lim), min(max_offset, lim)
        self.max_range = max_range
        self.k1, self.k2, self.k3, self.th2 = k1, k2, k3, th2
        n = self.sim.n_joints
        self.action_space = spaces.Box(-1.0, 1.0, (2 * n,), dtype=np.float32)
        big = 50.0
        low = np.array([0, -math.pi, 0, -math.pi] + [-1.0] * n, dtype=np.float32)
        high = np.array([big, math.pi, max_range, math.pi] + [1.0] * n, dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def _features(self) -> tuple[np.ndarray, float, float]:
        obs = self.sim.observe()
        x, y, yaw = obs.head_pose
        (target,) = obs.targets
        dx, dy = target.position - (x, y)
        d1 = float(math.hypot(dx, dy))
        phi1 = _wrap(math.atan2(dy, dx) - yaw)
        d2, phi2 = self.max_range, 0.0
        for o in obs.obstacles:
            ox, oy = o.position - (x, y)
            gap = max(math.hypot(ox, oy) - o.radius, 0.0)
            if gap < d2:
                d2, phi2 = gap, _wrap(math.atan2(oy, ox) - yaw)
        q = np.clip(obs.joint_angles / self.sim.robot.joint_limit, -1, 1)
        vec = np.concatenate([[min(d1, 50.0), phi1, d2, phi2], q]).astype(np.float32)
        return vec, d1, d2

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.sim.reset(seed=int(self.np_random.integers(2**31 - 1)))
        vec, d1, d2 = self._features()
        return vec, {"distance_to_target": d1, "distance_to_obstacle": d2}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be {self.action_space.shape} finite values, got {a!r}")
        a = np.clip(a, -1, 1)
        n = self.sim.n_joints
        amplitude = (a[:n] + 1) / 2 * self.max_amplitude
        offset = a[n:] * self.max_offset
        for _ in range(self.decision_steps):
            self.sim.command(serpenoid(self.sim.time, amplitude, offset, n, omega=self.omega))
            self.sim.advance()
        vec, d1, d2 = self._features()
        reached = d1 < self.sim.scene.target.radius
        terms = {
            "time": -self.k1,
            "obstacle": -self.k2 / (d2 + 1.0) if d2 < self.th2 else 0.0,
            "target": self.k3 if reached else 0.0,
        }
        reward = terms["time"] + terms["obstacle"] + terms["target"]
        info = {"reward_terms": terms, "distance_to_target": d1, "distance_to_obstacle": d2,
                "collisions": len(self.sim.trajectory.contacts[-1])}
        return vec, float(reward), bool(reached), False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            from robots.sim.rendering import camera_image

            return camera_image(self.sim)
        return None

    def close(self) -> None:
        self.sim.close()


def register() -> None:
    """Register ``PgmSnake/SnakeNav-v0`` (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="robots.sim.env:SnakeNavEnv", max_episode_steps=300)
