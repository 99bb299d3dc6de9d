"""The thesis's baselines: shape-based compliant control (SCC, (3.1)), a Bayes filter on the head
link (BF, Section 4.3.1) and a particle-filter controller on the head with obstacle avoidance
(PFC, Section 4.3.1, [61]). The open-loop serpenoid gait is :class:`GaitController`.

BF and PFC control the head joint's shape only; the other joints follow it down the body
(follow-the-leader: joint ``l`` takes the head's shape of ``(l - 1) |beta| / omega`` seconds ago,
the time the gait's wave needs to travel there), "since the original BF was not designed for
snake robots". Both use the same random-walk dynamics, observation likelihood and target
attraction as the Bayesian controllers; PFC adds the obstacle repulsion (3.14) of the head.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch

from inference.base import Prior, positive_int
from inference.compile import compile_filter
from models.densities import NEAR_MODES, check_density_params
from models.kinematics import ANCHORS, travel_heading
from models.zoo import SNAKE_DYNAMICS, head_filter_model
from pgm_snake.controllers.base import ControllerError, GaitController, GaitSettings
from pgm_snake.controllers.bayesian import (
    CLEARANCES,
    CONTROLLER_PARAMS,
    DEFAULT_PARAMS,
    GAINS,
    INTERACTION_DEFAULTS,
    gait_dynamics,
    geometry_for,
    link_clearance,
    scaled_params,
    surroundings_from,
)
from pgm_snake.controllers.shape import ShapeFitter
from robots.protocol import Observation, Robot

__all__ = ["SCCSettings", "ShapeCompliantController", "HeadFilterController", "target_bearing"]


def target_bearing(obs: Observation) -> float | None:
    """Angle (rad) from the body's direction of travel to the first target, in (-pi, pi]; None without one."""
    if not obs.targets:
        return None
    head = obs.link_poses[0, :2]
    dx, dy = obs.targets[0].position - head
    heading = travel_heading(torch.as_tensor(obs.link_poses[:, 2]))
    return math.remainder(math.atan2(dy, dx) - heading, 2 * math.pi)


@dataclass(frozen=True)
class SCCSettings:
    """(3.1) ``M b'' + B b' + K (b - b0) = F``, per shape parameter (amplitude, offset); ``b0`` is the
    nominal shape with its offset steering to the target (``heading_gain`` rad of offset per rad of
    bearing), ``F`` the generalised external force from the joint torques."""

    mass: tuple[float, float] = (1.0, 1.0)
    damping: tuple[float, float] = (4.0, 4.0)
    stiffness: tuple[float, float] = (4.0, 4.0)
    torque_gain: float = 0.5  # scales N m of joint torque into the generalised force
    heading_gain: float = 0.3


class ShapeCompliantController(GaitController):
    """SCC (3.1): an admittance controller on the shape parameters driven by the external joint torques.

    The external torque on joint ``l`` is taken as minus the servo's reported torque (the servo
    pushes back what the environment exerts). Projected on the shape parameters through
    ``d theta^l / dA = sin(omega t + l beta)`` and ``d theta^l / d gamma = 1`` and averaged over the
    joints, it gives ``F``; the admittance is integrated once per control period.
    """

    name = "scc"

    def __init__(self, settings: SCCSettings | None = None, gait: GaitSettings | None = None):
        super().__init__(gait)
        self.settings = settings or SCCSettings()

    def reset(self, robot: Robot, observation: Observation) -> None:
        super().reset(robot, observation)
        self.velocity = np.zeros(2)
        self.deviation = np.zeros(2)

    def update(self, observation: Observation) -> None:
        s = self.settings
        tau = np.asarray(observation.joint_torques, dtype=float)
        if not np.all(np.isfinite(tau)):
            tau = np.zeros(self.n_joints)
        beta = self.gait.beta if self.gait.beta is not None else -2 * math.pi / self.n_joints
        phase = self.gait.omega * observation.time + np.arange(1, self.n_joints + 1) * beta
        external = -tau * s.torque_gain
        force = np.array([np.mean(external * np.sin(phase)), np.mean(external)])
        m, b, k = (np.asarray(v, dtype=float) for v in (s.mass, s.damping, s.stiffness))
        dt = self.control_period
        accel = (force - b * self.velocity - k * self.deviation) / m
        self.velocity = self.velocity + dt * accel
        self.deviation = self.deviation + dt * self.velocity
        bearing = target_bearing(observation)
        nominal_offset = 0.0 if bearing is None else -s.heading_gain * bearing  # a positive offset turns clockwise
        shape = np.empty((self.n_joints, 2))
        shape[:, 0] = self.gait.amplitude + self.deviation[0]
        shape[:, 1] = nominal_offset + self.deviation[1]
        self.shape = shape


class HeadFilterController(GaitController):
    """BF (``avoid_obstacles=False``) or PFC (``True``): a particle filter over the head joint's
    shape ``[N, 1, 2]``, the other joints following it. ``near``, ``reflect``, ``anchor``,
    ``sweep`` and ``clearance`` default to the Bayesian controllers' interaction settings (``INTERACTION_DEFAULTS``);
    ``gains`` picks the kinematic model's speed and turn gains (``bayesian.GAINS``). ``follow=True``
    predicts the body as the followers will move (``HeadInput.follow_lag``: joint ``l`` takes a new
    head shape ``l`` lags later, holding its command until then); the default, every joint taking
    it at once, is the thesis's prediction."""

    def __init__(self, name: str, particles: int = 1000, avoid_obstacles: bool = False, update_period: float = 0.1,
                 dynamics_sigma: tuple[float, ...] = SNAKE_DYNAMICS.sigma, params: dict[str, Any] | None = None,
                 gait: GaitSettings | None = None, seed: int = 0, horizon: float = 1.0,
                 near: str = INTERACTION_DEFAULTS["near"], reflect: bool = INTERACTION_DEFAULTS["reflect"],
                 anchor: str = INTERACTION_DEFAULTS["anchor"], gains: str = "nominal",
                 sweep: int = INTERACTION_DEFAULTS["sweep"], clearance: str = INTERACTION_DEFAULTS["clearance"],
                 follow: bool = False):
        super().__init__(gait)
        try:
            positive_int("particles", particles)
        except ValueError as err:
            raise ControllerError(str(err)) from None
        self.name = name
        self.particles, self.avoid, self.update_period = particles, avoid_obstacles, update_period
        self.dynamics_sigma, self.seed, self.horizon = dynamics_sigma, seed, horizon
        if near not in NEAR_MODES:
            raise ControllerError(f"{name}: near must be one of {', '.join(NEAR_MODES)}, got {near!r}")
        self.near, self.reflect = near, reflect
        if anchor not in ANCHORS:
            raise ControllerError(f"{name}: anchor must be one of {', '.join(ANCHORS)}, got {anchor!r}")
        self.anchor = anchor
        if gains not in GAINS:
            raise ControllerError(f"{name}: gains must be one of {', '.join(GAINS)}, got {gains!r}")
        self.gains = gains
        if isinstance(sweep, bool) or not isinstance(sweep, int) or sweep < 1:
            raise ControllerError(f"{name}: sweep must be a whole number of instants, at least 1, got {sweep!r}")
        self.sweep = sweep
        if clearance not in CLEARANCES:
            raise ControllerError(f"{name}: clearance must be one of {', '.join(CLEARANCES)}, got {clearance!r}")
        self.clearance_mode, self.clearance = clearance, 0.0
        if not isinstance(follow, bool):
            raise ControllerError(f"{name}: follow must be True or False, got {follow!r}")
        self.follow = follow
        try:
            self.user_params = check_density_params(params)
        except ValueError as err:
            raise ControllerError(f"{name}: {err}") from None
        self.params = {**DEFAULT_PARAMS, **CONTROLLER_PARAMS.get(name, {}), **self.user_params}

    def reset(self, robot: Robot, observation: Observation) -> None:
        super().reset(robot, observation)
        self.geometry = geometry_for(robot, self.gait, self.horizon, self.anchor, self.gains, self.sweep)
        self.clearance = link_clearance(robot, self.clearance_mode)  # how much the obstacles the filter sees are grown (m)
        self.lag = abs(self.geometry.phase_lag) / self.gait.omega  # follow-the-leader: joint l takes the head's shape l lags on
        self.params = {**scaled_params(self.geometry), **CONTROLLER_PARAMS.get(self.name, {}), **self.user_params,
                       **({"follow_lag": self.lag} if self.follow else {})}
        model = head_filter_model(self.avoid, gait_dynamics(self.dynamics_sigma, self.gait, self.reflect))
        self.filter = compile_filter(model, particles=self.particles, rounds=3, seed=self.seed, geometry=self.geometry,
                                     params=self.params, near=self.near)
        self.filter.record_factors = True
        self.factor_spreads: list[tuple[float, dict[str, float]]] = []
        self.filter.init(Prior(torch.tensor([[self.gait.amplitude, 0.0]]), torch.tensor([[0.05, 0.05]])))
        self.fitter = ShapeFitter(robot.n_joints, omega=self.gait.omega)
        self.fitter.add(observation.time, observation.joint_angles)
        horizon = self.lag * robot.n_joints + 1.0
        self.head_history: deque[tuple[float, np.ndarray]] = deque(maxlen=max(2, int(horizon / self.update_period) + 2))
        self.head_history.append((observation.time, self.shape[0].copy()))
        self._next_update = observation.time
        self.updates = 0
        self.last_estimate = None

    def _head_at(self, t: float) -> np.ndarray:
        for time_, shape in reversed(self.head_history):
            if time_ <= t + 1e-9:
                return shape
        return self.head_history[0][1]

    def update(self, observation: Observation) -> None:
        self.fitter.add(observation.time, observation.joint_angles)
        if observation.time + 1e-9 < self._next_update:
            return
        self._next_update += self.update_period
        q = self.fitter.shape()
        q_head = None if q is None else torch.as_tensor(q[:1], dtype=torch.float32)
        s = surroundings_from(observation, self.clearance)
        if self.follow:  # what each joint commands now: the followers hold it until the head's new shape reaches them
            s = replace(s, commanded=torch.as_tensor(self.shape, dtype=torch.float32))
        est = self.filter.step(q_head, s)
        self.last_estimate = est
        self.updates += 1
        if "factor_spread" in est.info:
            self.factor_spreads.append((observation.time, est.info["factor_spread"]))
        self.head_history.append((observation.time, est.state[0].numpy().astype(float)))
        t = observation.time
        self.shape = np.stack([self._head_at(t - l * self.lag) for l in range(self.n_joints)])
