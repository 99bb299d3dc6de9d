"""What every controller shares: the serpenoid gait (1.11) driven by a shape state
``[n_joints, 2]`` (amplitude, offset per joint), clamped so that no command leaves the joint limits.

A controller is reset with the robot it drives and its first observation, then asked for joint
angles once per control period: ``act(observation) -> np.ndarray`` (rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robots.gaits import serpenoid
from robots.protocol import Observation, Robot

__all__ = ["ControllerError", "GaitSettings", "GaitController", "clamp_shape"]


class ControllerError(ValueError):
    """A controller was configured with something it cannot use; the message names it."""


@dataclass(frozen=True)
class GaitSettings:
    """The serpenoid gait's constants and the range the shape state is kept in (rad, rad/s).

    The amplitude is capped at the nominal gait's: the target attraction (3.13) rewards speed,
    and a wider swing hits more pegs (measured on peg-array, 5 seeds: with a cap of 0.9 rad
    CenBC and DecBC averaged 10 and 11 collisions, with 0.6 rad 3.6 and 3.8, and reached the
    target sooner). The filters steer with the offsets; they do not lower the amplitude near
    obstacles (CenBC on peg-array, seeds 0-7: a mean amplitude of 0.571 rad seeing the obstacles
    and 0.571 with them hidden), though a narrower wave is as fast and collides less
    (``docs/results/gait-calibration.md``, ``speed-model-closed-loop.md``)."""

    amplitude: float = 0.6  # the initial amplitude A (rad)
    omega: float = math.pi  # temporal frequency (rad/s)
    beta: float | None = None  # phase lag (rad); None: -2 pi / n_joints (head first)
    min_amplitude: float = 0.2
    max_amplitude: float = 0.6  # the nominal gait's: see the class docstring
    max_offset: float = 0.5

    def __post_init__(self) -> None:
        for name in ("amplitude", "omega", "min_amplitude", "max_amplitude", "max_offset"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ControllerError(f"gait {name} must be a non-negative number, got {v!r}")
        if self.min_amplitude > self.max_amplitude:
            raise ControllerError(f"gait min_amplitude {self.min_amplitude} exceeds max_amplitude {self.max_amplitude}")


def clamp_shape(shape: np.ndarray, gait: GaitSettings, joint_limits: np.ndarray) -> np.ndarray:
    """Keep amplitude in ``[min_amplitude, max_amplitude]``, the offset within ``+-max_offset`` and
    the joint's range, and ``|A| + |gamma|`` inside the range (the amplitude gives way); non-finite
    entries fall back to (A0, 0)."""
    s = np.array(shape, dtype=float, copy=True)
    bad = ~np.isfinite(s)
    if bad.any():
        s[:, 0] = np.where(bad[:, 0], gait.amplitude, s[:, 0])
        s[:, 1] = np.where(bad[:, 1], 0.0, s[:, 1])
    reach = np.minimum(-joint_limits[:, 0], joint_limits[:, 1])
    s[:, 0] = np.clip(s[:, 0], gait.min_amplitude, gait.max_amplitude)
    bound = np.minimum(gait.max_offset, reach)
    s[:, 1] = np.clip(s[:, 1], -bound, bound)
    over = s[:, 0] + np.abs(s[:, 1]) - reach
    s[:, 0] = np.where(over > 0, np.maximum(s[:, 0] - over, 0.0), s[:, 0])
    return s


class GaitController:
    """The serpenoid gait with a shape state per joint; subclasses update ``self.shape`` in ``update``."""

    name = "serpenoid"

    def __init__(self, gait: GaitSettings | None = None):
        self.gait = gait or GaitSettings()
        self.shape: np.ndarray | None = None
        self.history: list[tuple[float, np.ndarray]] = []  # (time, shape) after each update

    def reset(self, robot: Robot, observation: Observation) -> None:
        self.n_joints = robot.n_joints
        self.limits = np.asarray(robot.joint_limits, dtype=float)
        self.control_period = robot.control_period
        self.shape = np.tile([self.gait.amplitude, 0.0], (self.n_joints, 1))
        self.shape = clamp_shape(self.shape, self.gait, self.limits)
        self.history = []

    def update(self, observation: Observation) -> None:
        """Change ``self.shape`` from the observation (the open-loop gait keeps it)."""

    def act(self, observation: Observation) -> np.ndarray:
        """Joint angles (rad) for the next control period, inside the joint limits."""
        if self.shape is None:
            raise ControllerError(f"{self.name}: call reset(robot, observation) before act()")
        before = self.shape
        self.update(observation)
        if self.shape is not before:
            self.shape = clamp_shape(self.shape, self.gait, self.limits)
            self.history.append((observation.time, self.shape.copy()))
        q = serpenoid(observation.time + self.control_period, self.shape[:, 0], self.shape[:, 1], self.n_joints,
                      omega=self.gait.omega, beta=self.gait.beta)
        return np.clip(q, self.limits[:, 0], self.limits[:, 1])

    def close(self) -> None:
        """Release what the controller holds (worker processes); the default holds nothing."""
