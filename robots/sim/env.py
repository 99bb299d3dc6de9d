"""A gymnasium environment over the simulation: ``PgmSnake/SnakeNav-v0``.

*Action* (``Box(-1, 1, (2 n_joints,))``): per joint, the serpenoid's amplitude and offset for
the next decision period, scaled: ``A = (a + 1) / 2 * max_amplitude`` and
``gamma = g * max_offset`` (rad). The gait (1.11) runs at ``omega`` during the period
(``decision_steps`` control steps of 10 ms).

*Observation* (``Box``, float32): the 4-tuple (6.1) ``(d1, phi1, d2, phi2)`` — distance (m)
and bearing (rad, from the head's heading) to the target and to the nearest obstacle surface
(``d2 = max_range`` when none is within it) — then the joint angles over their limit. With
``state_frame="body"`` the 4-tuple is measured from the whole body instead (:func:`agent_state`:
the obstacle nearest any link, bearings from the body's centroid and mean heading), as the thesis
describes CCRL's state beside DCRL's (7.1) in Section 7.1.2; the reward's ``d2`` is then the
body's gap, and the target is still reached by the head. ``state_frame="body-obstacle"`` keeps the
head's pose and takes the obstacle nearest any link (its gap to that link).

*Shape actions* (``action_mode="shape"``, CCRL's action space, Section 6.1.2): ``MultiDiscrete([3,
3])``, the increments ``<d_alpha, d_gamma>`` each in ``{-increment, 0, +increment}`` (index 0, 1,
2) applied to the whole body's serpenoid ``(A, gamma)``, which the environment holds (kept in
``[min_amplitude, max_amplitude]`` and ``+-max_offset``); the observation is the 4-tuple (6.1)
then the executed shape ``(A / max_amplitude, gamma / max_offset)``, averaged over the joints
(the increments act on it: without it the agent's state is not Markov).

*A driver* (:meth:`SnakeNavEnv.set_driver`, from the next reset on): any controller with
``reset(robot, observation)`` and ``act(observation) -> joint angles`` that commands the joints
each control step instead of the environment's serpenoid, e.g. a coach that owns a filter (the
robot layer itself holds none). Each control step is then the closed loop's: ``act``, command,
advance, observe. ``driver.set_action(increments)``, if it has one, receives each step's
increments (rad) first.

*An observer* (:meth:`SnakeNavEnv.set_observer`, from the next reset on, in the episodes with no
driver): a controller that sees every control step's observation and the increments as a driver
would, while the agent's serpenoid commands the joints; its commands are dropped. A coach watching
the agent's own episodes this way can say what it would have done (``pgm_snake.rl.CoachWrapper``'s
``shadow``).

*Reward* (6.11)-(6.14): ``r1 = -k1`` per step, ``r2 = -k2 / (d2 + 1)`` when ``d2 < th2``,
``r3 = k3`` when the head is within the target (``d1 < target radius``). ``info["reward_terms"]``
holds the three terms, which sum exactly to the reward. The episode terminates at the target;
the registered id adds a time limit (``TimeLimit``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from robots.gaits import serpenoid
from robots.protocol import Observation
from robots.sim.simulation import SensorConfig, SnakeSim

__all__ = ["SnakeNavEnv", "ENV_ID", "STATE_FRAMES", "agent_state", "body_pose", "check_controller", "link_centroid", "relative_state",
           "shape_observation", "drive"]

ENV_ID = "PgmSnake/SnakeNav-v0"

#: the defaults of the environment's gait and sensing, shared with the controller that runs a trained policy
DECISION_STEPS, MAX_AMPLITUDE, MAX_OFFSET, MAX_RANGE, MIN_AMPLITUDE, START_AMPLITUDE = 10, 0.8, 0.4, 3.0, 0.2, 0.6
#: the simulation's control period (s): a decision lasts DECISION_STEPS of them
CONTROL_PERIOD = 0.01
#: what the agent's state (6.1) is measured from (:func:`agent_state`)
STATE_FRAMES = ("head", "body", "body-obstacle")


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def relative_state(obs: Observation, pose: Any, max_range: float,
                   points: np.ndarray | None = None) -> tuple[float, float, float, float]:
    """``(d1, phi1, d2, phi2)`` seen from ``pose`` (x, y, yaw): the distance (m) and bearing (rad,
    from the pose's heading) to the first target and to the nearest obstacle surface
    (``d2 = max_range``, ``phi2 = 0`` when none is within it). ``points`` (``[k, 2]``, default the
    pose's position) are what the obstacle's gap is measured to: the nearest of them."""
    x, y, yaw = (float(v) for v in pose)
    if not obs.targets:
        raise ValueError("the agent's state needs a target in the observation")
    dx, dy = obs.targets[0].position - (x, y)
    d1 = float(math.hypot(dx, dy))
    phi1 = _wrap(math.atan2(dy, dx) - yaw)
    d2, phi2 = max_range, 0.0
    for o in obs.obstacles:
        ox, oy = o.position - (x, y)
        near = math.hypot(ox, oy) if points is None else float(np.min(np.hypot(*(np.asarray(o.position) - points).T)))
        gap = max(near - o.radius, 0.0)
        if gap < d2:
            d2, phi2 = gap, _wrap(math.atan2(oy, ox) - yaw)
    return d1, phi1, d2, phi2


def link_centroid(obs: Observation) -> np.ndarray:
    """The centroid ``(x, y)`` of the link centres (the body's frame, DLDC's progress reward)."""
    return np.asarray(obs.link_poses, dtype=float)[:, :2].mean(axis=0)


def body_pose(obs: Observation) -> np.ndarray:
    """The whole body's frame ``(x, y, yaw)``: the centroid of the link centres and the circular
    mean of the links' headings (the body's "dashed rectangle" of the thesis's Fig. 7.5).

    >>> from robots.protocol import Observation
    >>> poses = np.array([[1.0, 0.0, 0.3], [0.0, 0.0, -0.3]])
    >>> body_pose(Observation(0.0, np.zeros(1), np.zeros(1), poses)).round(6).tolist()
    [0.5, 0.0, 0.0]
    """
    poses = np.asarray(obs.link_poses, dtype=float)
    yaw = math.atan2(float(np.sin(poses[:, 2]).sum()), float(np.cos(poses[:, 2]).sum()))
    return np.array([*link_centroid(obs), yaw])


def agent_state(obs: Observation, max_range: float, frame: str = "head") -> tuple[float, float, float, float]:
    """The agent's state (6.1) ``(d1, phi1, d2, phi2)`` (:func:`relative_state`), measured from
    ``frame`` (:data:`STATE_FRAMES`): ``"head"``, the head link's pose; ``"body"``, the whole
    body, as the thesis's Section 7.1.2 describes CCRL's state: the target's distance and bearing
    from :func:`body_pose`, the obstacle whose surface comes nearest any link centre, its gap to
    that link and its bearing from :func:`body_pose`; ``"body-obstacle"``, the head's pose with
    the obstacle whose surface comes nearest any link centre (its gap to that link, its bearing
    from the head)."""
    if frame == "head":
        return relative_state(obs, obs.head_pose, max_range)
    if frame in ("body", "body-obstacle"):
        pose = body_pose(obs) if frame == "body" else obs.head_pose
        return relative_state(obs, pose, max_range, points=np.asarray(obs.link_poses, dtype=float)[:, :2])
    raise ValueError(f"the agent's state frame must be one of {', '.join(STATE_FRAMES)}, got {frame!r}")


def check_controller(controller: Any, role: str) -> None:
    """Raise ``TypeError`` unless ``controller`` is None or has ``reset(robot, observation)`` and
    ``act(observation)`` (what a driver or an observer needs); ``role`` names it in the message
    (``"a driver"``, ``"an observer"``)."""
    if controller is not None and not (callable(getattr(controller, "reset", None)) and callable(getattr(controller, "act", None))):
        raise TypeError(f"{role} needs reset(robot, observation) and act(observation), got {type(controller).__name__}")


def drive(sim: SnakeSim, driver: Any, obs: Observation, last_command: np.ndarray, steps: int,
          gait: Callable[[float], np.ndarray], observer: Any = None) -> tuple[Observation, np.ndarray]:
    """``steps`` control periods of ``sim``: with a driver, the closed loop's step (act, command,
    advance, observe; a malformed or non-finite command holds the last one, never NaN to an
    actuator); without one, ``gait(time)``'s commands and one observation at the end. An
    ``observer`` (without a driver) acts on every control step's observation as a driver would,
    and its commands are dropped: ``gait`` commands the joints. Returns the latest observation
    and the last command."""
    n = sim.n_joints
    watcher = driver if driver is not None else observer
    for _ in range(steps):
        if driver is not None:
            q = np.asarray(driver.act(obs), dtype=float)
            if q.shape != (n,) or not np.all(np.isfinite(q)):
                q = last_command
        else:
            if observer is not None:
                observer.act(obs)
            q = np.asarray(gait(sim.time), dtype=float)
        sim.command(q)
        last_command = q
        sim.advance()
        if watcher is not None:
            obs = sim.observe()
    return (obs if watcher is not None else sim.observe()), last_command


def shape_observation(obs: Observation, shape: tuple[float, float], max_range: float, max_amplitude: float,
                      max_offset: float, frame: str = "head") -> np.ndarray:
    """What a shape-action agent sees: (6.1) from ``frame`` (:func:`agent_state`), then the
    executed whole-body ``(A, gamma)`` scaled by their maxima (float32, as
    ``SnakeNavEnv(action_mode="shape")`` returns it)."""
    d1, phi1, d2, phi2 = agent_state(obs, max_range, frame)
    amp, off = shape
    return np.array([min(d1, 50.0), phi1, d2, phi2, np.clip(amp / max_amplitude, 0, 1), np.clip(off / max_offset, -1, 1)],
                    dtype=np.float32)


class SnakeNavEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, robot: str = "acm-r5", scene: str = "train-1", decision_steps: int = DECISION_STEPS, omega: float = math.pi,
                 max_amplitude: float = MAX_AMPLITUDE, max_offset: float = MAX_OFFSET, max_range: float = MAX_RANGE,
                 k1: float = 0.01, k2: float = 0.1, k3: float = 20.0, th2: float = 0.5,
                 render_mode: str | None = None, action_mode: str = "joints", increment: float = 0.05,
                 start_amplitude: float = START_AMPLITUDE, min_amplitude: float = MIN_AMPLITUDE,
                 state_frame: str = "head") -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if decision_steps < 1:
            raise ValueError(f"decision_steps must be at least 1, got {decision_steps}")
        if action_mode not in ("joints", "shape"):
            raise ValueError(f"action_mode must be 'joints' or 'shape', got {action_mode!r}")
        if not (math.isfinite(increment) and increment > 0):
            raise ValueError(f"increment must be a positive number of radians, got {increment!r}")
        if state_frame not in STATE_FRAMES:
            raise ValueError(f"state_frame must be one of {', '.join(STATE_FRAMES)}, got {state_frame!r}")
        self.action_mode, self.increment, self.state_frame = action_mode, float(increment), state_frame
        self.driver = None
        self._next_driver = None
        self.observer = None
        self._next_observer = None
        self.render_mode = render_mode
        self.sim = SnakeSim(robot, scene, seed=0, sensors=SensorConfig(sensing_radius=max_range))
        self.decision_steps, self.omega = decision_steps, omega
        lim = self.sim.robot.joint_limit
        self.max_amplitude, self.max_offset = min(max_amplitude, lim), min(max_offset, lim)
        self.max_range = max_range
        self.k1, self.k2, self.k3, self.th2 = k1, k2, k3, th2
        self.min_amplitude = min(min_amplitude, self.max_amplitude)
        self.start_shape = (float(np.clip(start_amplitude, self.min_amplitude, self.max_amplitude)), 0.0)
        self.shape = self.start_shape
        n = self.sim.n_joints
        big = 50.0
        if action_mode == "shape":
            self.action_space = spaces.MultiDiscrete([3, 3])
            low = np.array([0, -math.pi, 0, -math.pi, 0.0, -1.0], dtype=np.float32)
            high = np.array([big, math.pi, max_range, math.pi, 1.0, 1.0], dtype=np.float32)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (2 * n,), dtype=np.float32)
            low = np.array([0, -math.pi, 0, -math.pi] + [-1.0] * n, dtype=np.float32)
            high = np.array([big, math.pi, max_range, math.pi] + [1.0] * n, dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def set_driver(self, driver: Any) -> None:
        """Drive the joints with ``driver`` (a controller: ``reset(robot, observation)``,
        ``act(observation)``) from the next :meth:`reset` on; None: the environment's serpenoid."""
        check_controller(driver, "a driver")
        self._next_driver = driver

    def set_observer(self, observer: Any) -> None:
        """Let ``observer`` (a controller) watch the episodes that have no driver from the next
        :meth:`reset` on (see the module docstring); None: no observer."""
        check_controller(observer, "an observer")
        self._next_observer = observer

    def increments(self, action: Any) -> tuple[float, float]:
        """A shape action's increments ``(d_alpha, d_gamma)`` (rad); a malformed action raises ``ValueError``."""
        a = np.asarray(action)
        if a.shape != (2,) or not np.issubdtype(a.dtype, np.number) or not np.all(np.isin(a, (0, 1, 2))):
            raise ValueError(f"a shape action is two indices in {{0, 1, 2}} (decrease, keep, increase), got {action!r}")
        return ((int(a[0]) - 1) * self.increment, (int(a[1]) - 1) * self.increment)

    def _features(self) -> tuple[np.ndarray, float, float]:
        """The agent's state, the head's distance to the target (the reward's and the termination's
        ``d1``) and the state's ``d2``."""
        obs = self._obs  # the latest reading (one per control step with a driver, one per decision without)
        to_target = float(math.hypot(*(obs.targets[0].position - obs.head_pose[:2])))
        if self.action_mode == "shape":
            vec = shape_observation(obs, self._executed_shape(), self.max_range, self.max_amplitude, self.max_offset,
                                    self.state_frame)
            return vec, to_target, float(vec[2])
        d1, phi1, d2, phi2 = agent_state(obs, self.max_range, self.state_frame)
        tail = np.clip(obs.joint_angles / self.sim.robot.joint_limit, -1, 1)
        vec = np.concatenate([[min(d1, 50.0), phi1, d2, phi2], tail]).astype(np.float32)
        return vec, to_target, d2

    def _executed_shape(self) -> tuple[float, float]:
        """The whole body's ``(A, gamma)`` being executed: the driver's shape averaged over the joints, or the environment's."""
        shape = getattr(self.driver, "shape", None) if self.driver is not None else None
        if shape is not None:
            s = np.asarray(shape, dtype=float).reshape(-1, 2)
            return float(s[:, 0].mean()), float(s[:, 1].mean())
        return self.shape

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        sim_seed = int(self.np_random.integers(2**31 - 1))
        if options and "sim_seed" in options:  # the simulation's own seed (e.g. to match a closed-loop run)
            sim_seed = int(options["sim_seed"])
        self._obs = self.sim.reset(seed=sim_seed)
        self._last_command = np.zeros(self.sim.n_joints)
        self.shape = self.start_shape
        self.driver = self._next_driver
        self.observer = self._next_observer if self.driver is None else None
        for c in (self.driver, self.observer):
            if c is not None:
                c.reset(self.sim, self._obs)
        vec, d1, d2 = self._features()
        return vec, {"distance_to_target": d1, "distance_to_obstacle": d2}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        n = self.sim.n_joints
        if self.action_mode == "shape":
            da, dg = self.increments(action)
            amp, off = self.shape
            self.shape = (float(np.clip(amp + da, self.min_amplitude, self.max_amplitude)),
                          float(np.clip(off + dg, -self.max_offset, self.max_offset)))
            amplitude, offset = np.full(n, self.shape[0]), np.full(n, self.shape[1])
            watcher = self.driver if self.driver is not None else self.observer
            if watcher is not None and callable(getattr(watcher, "set_action", None)):
                watcher.set_action((da, dg))
        else:
            a = np.asarray(action, dtype=float)
            if a.shape != self.action_space.shape or not np.all(np.isfinite(a)):
                raise ValueError(f"action must be {self.action_space.shape} finite values, got {a!r}")
            a = np.clip(a, -1, 1)
            amplitude = (a[:n] + 1) / 2 * self.max_amplitude
            offset = a[n:] * self.max_offset
        self._obs, self._last_command = drive(self.sim, self.driver, self._obs, self._last_command, self.decision_steps,
                                              lambda t: serpenoid(t, amplitude, offset, n, omega=self.omega), self.observer)
        if self.driver is not None and self.action_mode == "shape":
            self.shape = self._executed_shape()  # the coach's shape is the one executed
        vec, d1, d2 = self._features()
        reached = d1 < self.sim.scene.target.radius
        terms = {
            "time": -self.k1,
            "obstacle": -self.k2 / (d2 + 1.0) if d2 < self.th2 else 0.0,
            "target": self.k3 if reached else 0.0,
        }
        reward = terms["time"] + terms["obstacle"] + terms["target"]
        info = {"reward_terms": terms, "distance_to_target": d1, "distance_to_obstacle": d2,
                "collisions": len(self.sim.trajectory.contacts[-1]), "reached": bool(reached)}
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
