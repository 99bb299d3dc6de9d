"""The run loop: a controller and a :class:`~robots.protocol.Robot` joined at the control period.

Every period the loop asks the controller for joint angles and checks them before they reach
the robot: a command that is not finite or has the wrong shape is replaced by the last safe
command (``rejected``), every command is clamped to the joint limits (``clamped``), and the
controller's compute time is measured against the ``deadline`` (default: the control period).
A step over the deadline is counted (``late``); when the deadline is enforced (by default on a
robot that runs in real time, ``robot.realtime``; a simulation waits for its controller, so its
runs stay reproducible) a late step also holds the last safe command (``held``).

>>> from robots.sim import SnakeSim
>>> from pgm_snake.controllers import make_controller
>>> sim = SnakeSim("jaw-i", "open", seed=0)
>>> stats = run_loop(sim, make_controller("serpenoid"), seconds=0.5, reset_seed=0)
>>> stats.steps, stats.rejected, stats.reached_target
(50, 0, False)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
from tqdm import tqdm

from robots.protocol import Observation, Robot

__all__ = ["LoopStats", "run_loop", "reached_target", "control_steps"]


@dataclass
class LoopStats:
    """What the loop counted; compute times in milliseconds per control step."""

    steps: int = 0
    late: int = 0
    held: int = 0
    rejected: int = 0
    clamped: int = 0
    reached_target: bool = False
    interrupted: bool = False
    wall_seconds: float = 0.0
    simulated_seconds: float = 0.0
    compute_ms: list[float] = field(default_factory=list, repr=False)

    def summary(self) -> dict[str, float | int | bool]:
        c = np.asarray(self.compute_ms) if self.compute_ms else np.zeros(1)
        out = {k: v for k, v in asdict(self).items() if k != "compute_ms"}
        out.update(compute_ms_median=float(np.median(c)), compute_ms_p90=float(np.percentile(c, 90)),
                   compute_ms_max=float(c.max()), compute_ms_mean=float(c.mean()),
                   realtime_factor=self.simulated_seconds / self.wall_seconds if self.wall_seconds > 0 else 0.0)
        return out


def control_steps(seconds: float, period: float) -> int:
    """How many control periods ``seconds`` lasts; refuses a duration that is not a positive
    number or is shorter than one period.

    >>> control_steps(2.0, 0.01)
    200
    >>> control_steps(1e-9, 0.01)
    Traceback (most recent call last):
    ...
    ValueError: seconds=1e-09 is shorter than one control period (0.01 s)
    """
    if isinstance(seconds, bool) or not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be a positive number, got {seconds!r}")
    steps = round(seconds / period)
    if steps < 1:
        raise ValueError(f"seconds={seconds!r} is shorter than one control period ({period} s)")
    return steps


def reached_target(obs: Observation) -> bool:
    """The head's centre is within the first target's radius."""
    if not obs.targets:
        return False
    t = obs.targets[0]
    return bool(np.hypot(*(obs.link_poses[0, :2] - t.position)) <= t.radius)


def run_loop(robot: Robot, controller, seconds: float, reset_seed: int | None = None, deadline: float | None = None,
             enforce_deadline: bool | None = None, stop_at_target: bool = True, progress: bool = False,
             on_step: Callable[[Robot, int, Observation], None] | None = None, stats: LoopStats | None = None) -> LoopStats:
    """Run ``controller`` on ``robot`` for ``seconds`` (or until the head reaches the target).

    ``stats`` may be passed in so that a caller keeps the counts when the run is interrupted
    (``KeyboardInterrupt`` propagates after ``stats.interrupted`` is set).
    """
    period = robot.control_period
    steps = control_steps(seconds, period)
    deadline = period if deadline is None else deadline
    enforce = bool(getattr(robot, "realtime", False)) if enforce_deadline is None else enforce_deadline
    limits = np.asarray(robot.joint_limits, dtype=float)
    stats = stats if stats is not None else LoopStats()
    obs = robot.reset(reset_seed)
    controller.reset(robot, obs)
    safe = np.clip(np.nan_to_num(np.asarray(obs.joint_angles, dtype=float)), limits[:, 0], limits[:, 1])
    start_time = obs.time
    t_start = time.perf_counter()
    name = getattr(controller, "name", type(controller).__name__)
    try:
        for k in tqdm(range(steps), disable=not progress, desc=name, unit="step", mininterval=0.5):
            t0 = time.perf_counter()
            q = controller.act(obs)
            elapsed = time.perf_counter() - t0
            stats.compute_ms.append(1000 * elapsed)
            q = np.asarray(q, dtype=float)
            if q.shape != safe.shape or not np.all(np.isfinite(q)):
                stats.rejected += 1
                q = safe
            if elapsed > deadline:
                stats.late += 1
                if enforce:
                    stats.held += 1
                    q = safe
            clipped = np.clip(q, limits[:, 0], limits[:, 1])
            if np.any(clipped != q):
                stats.clamped += 1
            safe = clipped
            robot.command(clipped)
            robot.advance()
            obs = robot.observe()
            stats.steps += 1
            if on_step is not None:
                on_step(robot, k, obs)
            if stop_at_target and reached_target(obs):
                stats.reached_target = True
                break
    except KeyboardInterrupt:
        stats.interrupted = True
        raise
    finally:
        stats.wall_seconds = time.perf_counter() - t_start
        stats.simulated_seconds = obs.time - start_time if stats.steps else 0.0
    return stats
