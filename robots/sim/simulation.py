"""The MuJoCo snake simulation: the embedded default :class:`~robots.protocol.Robot`.

>>> sim = SnakeSim("jaw-i", "open", seed=0)
>>> obs = sim.reset(seed=0)
>>> obs.joint_angles.shape, obs.link_poses.shape, sim.control_period
((6,), (7, 3), 0.01)
>>> sim.command(np.zeros(6)); sim.advance(); round(sim.observe().time, 3)
0.01
"""

from __future__ import annotations

import copy
import logging
import math
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np

from robots.errors import RobotError, SceneError
from robots.protocol import ClosedOnExit, DetectedObject, Observation, checked_command
from robots.sim.mjcf import actuator_name, joint_name, link_body, scene_xml
from robots.sim.presets import RobotPreset, make_robot
from robots.sim.scenes import Scene, load_scene

_log = logging.getLogger("robots.sim")


def _mujoco_warning(message: str) -> None:
    """MuJoCo's warnings go to the ``robots.sim`` logger instead of a ``MUJOCO_LOG.TXT`` file in
    the working directory (MuJoCo's default)."""
    _log.warning("MuJoCo: %s", message.strip())


mujoco.set_mju_user_warning(_mujoco_warning)

__all__ = ["SensorConfig", "Trajectory", "SnakeSim"]


@dataclass(frozen=True)
class SensorConfig:
    """Sensor imperfections and extras (SI units).

    ``delay_steps`` control steps of latency; ``dropout`` the probability that a step's
    reading is lost (the previous one is held and ``Observation.dropped`` is set);
    ``sensing_radius`` the distance from a link's centre to an object's edge within which the
    object is detected; ``images`` any of ``"camera"`` and ``"lidar"`` (128x128x3, Section 2.1),
    made every ``image_period`` s (0: every step; between two, a reading carries the latest ones).
    ``walls``: the scene's walls are sensed too, each as the point of its centre line nearest to
    every link within ``sensing_radius`` of it, an obstacle of half the wall's thickness named
    ``wall:NAME@LINK`` (off by default: the walls are then physics only, as they always were).
    """

    joint_noise: float = 0.0  # rad
    position_noise: float = 0.0  # m
    yaw_noise: float = 0.0  # rad
    torque_noise: float = 0.0  # N m
    delay_steps: int = 0
    dropout: float = 0.0
    sensing_radius: float = 0.5  # m
    target_always_visible: bool = True  # the target's attraction is global (Section 3.2.1)
    images: tuple[str, ...] = ()
    image_size: int = 128
    lidar_rays: int = 360
    lidar_range: float = 3.0  # m
    image_period: float = 0.0  # s
    walls: bool = False  # sense the walls as obstacles (the nearest point of each to each link)

    def __post_init__(self) -> None:
        for name in ("joint_noise", "position_noise", "yaw_noise", "torque_noise", "sensing_radius", "lidar_range",
                     "image_period"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"SensorConfig.{name} must be a non-negative number, got {v!r}")
        if not (isinstance(self.delay_steps, int) and self.delay_steps >= 0):
            raise ValueError(f"SensorConfig.delay_steps must be a non-negative integer, got {self.delay_steps!r}")
        if not isinstance(self.walls, bool):
            raise ValueError(f"SensorConfig.walls must be True or False, got {self.walls!r}")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"SensorConfig.dropout must be in [0, 1), got {self.dropout!r}")
        unknown = set(self.images) - {"camera", "lidar"}
        if unknown:
            raise ValueError(f"SensorConfig.images: unknown image {', '.join(sorted(unknown))}; use camera, lidar")


@dataclass
class Trajectory:
    """Ground truth recorded at every control step (for metrics and plots)."""

    time: list[float] = field(default_factory=list)
    link_xy: list[np.ndarray] = field(default_factory=list)  # (n_links, 2)
    head_yaw: list[float] = field(default_factory=list)
    joint_angles: list[np.ndarray] = field(default_factory=list)
    joint_velocities: list[np.ndarray] = field(default_factory=list)
    joint_torques: list[np.ndarray] = field(default_factory=list)
    commands: list[np.ndarray] = field(default_factory=list)
    contacts: list[frozenset[str]] = field(default_factory=list)  # obstacles and walls touching the robot
    target_xy: list[np.ndarray] = field(default_factory=list)

    _SERIES = ("time", "link_xy", "head_yaw", "joint_angles", "joint_velocities", "joint_torques", "commands", "contacts",
               "target_xy")

    def append(self, *row: object) -> None:
        """Record one step (a value for each series, in the order of the fields)."""
        for name, value in zip(self._SERIES, row, strict=True):
            getattr(self, name).append(value)

    def steps(self) -> int:
        """Steps recorded in every series (a step cut short by an interrupt is not one)."""
        return min(len(getattr(self, name)) for name in self._SERIES)

    def arrays(self) -> dict[str, np.ndarray]:
        """The recorded series as arrays (contacts as a boolean matrix over ``contact_names``)."""
        n = self.steps()
        contacts = self.contacts[:n]
        names = sorted(set().union(*contacts)) if contacts else []
        contact = np.array([[c_ in c for c_ in names] for c in contacts], dtype=bool).reshape(len(contacts), len(names))
        return {
            "time": np.asarray(self.time[:n]), "link_xy": np.asarray(self.link_xy[:n]), "head_yaw": np.asarray(self.head_yaw[:n]),
            "joint_angles": np.asarray(self.joint_angles[:n]), "joint_velocities": np.asarray(self.joint_velocities[:n]),
            "joint_torques": np.asarray(self.joint_torques[:n]), "commands": np.asarray(self.commands[:n]),
            "target_xy": np.asarray(self.target_xy[:n]), "contact": contact, "contact_names": np.asarray(names, dtype=str),
        }


class SnakeSim(ClosedOnExit):
    """A planar snake robot in a MuJoCo scene, driven by joint-angle commands every control period."""

    def __init__(
        self,
        robot: str | RobotPreset = "acm-r5",
        scene: str | Path | Scene = "open",
        seed: int | None = None,
        sensors: SensorConfig | None = None,
        **robot_overrides: float,
    ) -> None:
        self.robot = make_robot(robot, **robot_overrides)
        self._scene_spec = scene
        self.sensors = sensors or SensorConfig()
        self._seed = seed
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self._renderer = None
        self.clamped_commands = 0
        self.reset(seed)

    # ----------------------------------------------------------------- protocol
    @property
    def n_joints(self) -> int:
        return self.robot.n_joints

    @property
    def joint_limits(self) -> np.ndarray:
        lim = self.robot.joint_limit
        return np.tile([-lim, lim], (self.n_joints, 1))

    @property
    def control_period(self) -> float:
        return self.robot.control_period

    @property
    def time(self) -> float:
        return float(self.data.time)

    def reset(self, seed: int | None = None) -> Observation:
        """Rebuild the scene (randomised by ``seed``) and put the robot at its start pose."""
        if seed is None:
            seed = self._seed
        self._seed = seed
        spec = self._scene_spec
        self.scene = spec if isinstance(spec, Scene) else load_scene(spec, seed=seed)
        self._wall_geometry = None  # built from the scene's walls when first sensed
        self._check_fits(self.scene)
        xml = scene_xml(self.robot, self.scene)
        try:
            self.model = mujoco.MjModel.from_xml_string(xml)
        except ValueError as err:  # pragma: no cover - the generator is tested; this guards edits
            raise SceneError(f"MuJoCo rejected the model of {self.robot.name} in {self.scene.name}: {err}") from None
        self.data = mujoco.MjData(self.model)
        self._index()
        mujoco.mj_forward(self.model, self.data)
        overlap = self._touching()
        if overlap:
            raise SceneError(
                f"scene {self.scene.name}: the {self.robot.name} start pose overlaps {', '.join(sorted(overlap))}"
            )
        self.rng = np.random.default_rng(seed)
        self.trajectory = Trajectory()
        self._pending: deque[Observation] = deque()
        self._last: Observation | None = None
        self._command = np.zeros(self.n_joints)
        self.clamped_commands = 0
        self._images: dict[str, np.ndarray] | None = None  # the latest images and when the next are due
        self._next_image = float(self.data.time)
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._record()
        return self.observe()

    def command(self, joint_angles: np.ndarray) -> None:
        """Set the joint-angle targets (rad), clamped to the joint limits; NaN is refused."""
        q = checked_command(joint_angles, self.n_joints)
        lim = self.robot.joint_limit
        clipped = np.clip(q, -lim, lim)
        if np.any(clipped != q):
            self.clamped_commands += 1
        self._command = clipped
        self.data.ctrl[self._act] = clipped

    def advance(self) -> None:
        """One control period of physics (several substeps)."""
        m, d = self.model, self.data
        tx, ty = self.scene.target.position_at(d.time + self.control_period)
        d.mocap_pos[self._target_mocap, :2] = (tx, ty)
        mujoco.mj_step(m, d, nstep=self.robot.substeps)
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            raise RobotError(f"the simulation of {self.robot.name} in {self.scene.name} became unstable at t={d.time:.3f} s")
        self._record()

    def observe(self) -> Observation:
        """The sensors' reading for the latest step (with the configured noise, delay, drop-outs)."""
        truth = self._measure()
        self._pending.append(truth)
        while len(self._pending) > self.sensors.delay_steps + 1:
            self._pending.popleft()
        obs = self._pending[0]
        if self._last is not None and self.sensors.dropout > 0 and self.rng.random() < self.sensors.dropout:
            return replace(self._last, dropped=True)
        self._last = obs
        return obs

    def fork(self) -> SnakeSim:
        """A copy of the simulation at its current state, for look-ahead: it shares the (read-only)
        model, owns a copy of the physics state and an empty trajectory, senses without noise or
        delay and renders nothing; advancing it leaves this simulation as it was. A fork driven by
        the same commands steps exactly as this simulation would (tested)."""
        other = object.__new__(SnakeSim)
        other.__dict__.update(self.__dict__)
        other.data = copy.copy(self.data)
        other.sensors = SensorConfig(sensing_radius=self.sensors.sensing_radius,
                                     target_always_visible=self.sensors.target_always_visible, walls=self.sensors.walls)
        other.rng = np.random.default_rng(0)
        other.trajectory = Trajectory()
        other._pending, other._last = deque(), None
        other._command = self._command.copy()
        other._object_xy = self._object_xy.copy()
        other._poses_time = -1.0
        other._renderer, other._images = None, None
        return other

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters that are non-zero (e.g. ``mjWARN_BADQACC``)."""
        out = {}
        for i in range(int(mujoco.mjtWarning.mjNWARNING)):
            n = int(self.data.warning[i].number)
            if n:
                out[mujoco.mjtWarning(i).name] = n
        return out

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


    # ----------------------------------------------------------------- internals
    def _check_fits(self, scene: Scene) -> None:
        x, y, h = scene.start
        length = self.robot.n_links * self.robot.link_length
        tail = (x - length * math.cos(h), y - length * math.sin(h))
        aw, ah = scene.arena
        if abs(tail[0]) > aw / 2 or abs(tail[1]) > ah / 2:
            raise SceneError(
                f"scene {scene.name}: the {self.robot.name} ({length:.2f} m long) does not fit behind its start pose; "
                f"its tail would be at ({tail[0]:.2f}, {tail[1]:.2f}), outside the {aw} x {ah} m arena"
            )

    def _index(self) -> None:
        m = self.model
        n = self.robot.n_links
        self._links = np.array([m.body(link_body(i)).id for i in range(n)])
        self._centres = np.array([m.site(f"{link_body(i)}_centre").id for i in range(n)])
        self._act = np.array([m.actuator(actuator_name(i)).id for i in range(1, n)])
        self._qpos = np.array([m.sensor(f"{joint_name(i)}_pos").adr[0] for i in range(1, n)])
        self._qvel = np.array([m.sensor(f"{joint_name(i)}_vel").adr[0] for i in range(1, n)])
        self._tau = np.array([m.sensor(f"{actuator_name(i)}_torque").adr[0] for i in range(1, n)])
        self._target_mocap = m.body_mocapid[m.body("target").id]
        robot_geoms = {m.geom(f"{link_body(i)}_geom").id for i in range(n)}
        self._robot_geom = np.zeros(m.ngeom, dtype=bool)
        self._robot_geom[list(robot_geoms)] = True
        self._geom_link = np.full(m.ngeom, -1, dtype=int)  # geom id -> link index (robot geoms only)
        for i in range(n):
            self._geom_link[m.geom(f"{link_body(i)}_geom").id] = i
        self._obstacle_geom = np.array([m.geom(g).name.startswith("obstacle:") for g in range(m.ngeom)], dtype=bool)
        self._object_index = np.full(m.ngeom, -1, dtype=int)  # geom id -> index into _geom_object_names
        self._geom_object_names: list[str] = []
        for g in range(m.ngeom):
            name = m.geom(g).name
            if name.startswith(("obstacle:", "wall:")):
                self._object_index[g] = len(self._geom_object_names)
                self._geom_object_names.append(name)
        obstacles = self.scene.obstacles
        self._poses_time = -1.0
        self._object_names = ["target", *(o.name for o in obstacles)]
        self._object_radius = np.array([self.scene.target.radius, *(o.radius for o in obstacles)])
        self._object_movable = [False, *(o.movable for o in obstacles)]
        self._object_xy = np.array([self.scene.target.position, *(o.position for o in obstacles)], dtype=float)
        self._movable_rows = np.array([k + 1 for k, o in enumerate(obstacles) if o.movable], dtype=int)
        self._movable_bodies = np.array([m.body(f"obstacle:{o.name}").id for o in obstacles if o.movable], dtype=int)

    def _touching(self) -> frozenset[str]:
        """The obstacles and walls in contact with the robot now."""
        d = self.data
        if d.ncon == 0:
            return frozenset()
        pairs = d.contact.geom[: d.ncon]
        a, b = pairs[:, 0], pairs[:, 1]
        idx = self._object_index
        hits = np.concatenate([idx[b[self._robot_geom[a]]], idx[a[self._robot_geom[b]]]])
        hits = hits[hits >= 0]
        if hits.size == 0:
            return frozenset()
        return frozenset(self._geom_object_names[i] for i in np.unique(hits))

    def touching_links(self) -> np.ndarray:
        """``(n_links,)`` bool: which links touch an obstacle now (walls not counted): the contact
        labels of the learned object-link stimulus (:mod:`pgm_snake.density_data`)."""
        d = self.data
        out = np.zeros(self.robot.n_links, dtype=bool)
        if d.ncon == 0:
            return out
        pairs = d.contact.geom[: d.ncon]
        a, b = pairs[:, 0], pairs[:, 1]
        for robot, other in ((a, b), (b, a)):
            hit = self._robot_geom[robot] & self._obstacle_geom[other]
            out[self._geom_link[robot[hit]]] = True
        return out

    def touching_pairs(self) -> frozenset[tuple[int, str]]:
        """The (link index, obstacle or wall name) pairs in contact now: which link touches what
        (link 0 is the head). Every object of ``trajectory.contacts`` appears with its links."""
        d = self.data
        if d.ncon == 0:
            return frozenset()
        pairs = d.contact.geom[: d.ncon]
        out: set[tuple[int, str]] = set()
        for robot, other in ((pairs[:, 0], pairs[:, 1]), (pairs[:, 1], pairs[:, 0])):
            hit = self._robot_geom[robot] & (self._object_index[other] >= 0)
            out.update((int(self._geom_link[r]), self._geom_object_names[self._object_index[o]])
                       for r, o in zip(robot[hit], other[hit], strict=True))
        return frozenset(out)

    def _link_poses(self) -> np.ndarray:
        """(n_links, 3) ground-truth link-centre poses, computed once per step."""
        d = self.data
        if self._poses_time == d.time:
            return self._poses.copy()
        poses = np.empty((self.robot.n_links, 3))
        poses[:, :2] = d.site_xpos[self._centres, :2]
        mats = d.xmat[self._links]
        poses[:, 2] = np.arctan2(mats[:, 3], mats[:, 0])
        self._poses, self._poses_time = poses, float(d.time)
        return poses.copy()

    def _record(self) -> None:
        d = self.data
        poses = self._link_poses()
        sensed = d.sensordata
        row = (float(d.time), poses[:, :2], float(poses[0, 2]), sensed[self._qpos], sensed[self._qvel],  # fancy indexing copies
               sensed[self._tau], self._command, self._touching(), d.mocap_pos[self._target_mocap, :2].copy())
        self.trajectory.append(*row)  # everything measured first: an interrupt cannot leave a half-recorded step

    def object_positions(self) -> np.ndarray:
        """(K+1, 2) positions of the target (row 0) and the obstacles, as they are now (m)."""
        d = self.data
        pos = self._object_xy
        pos[0] = d.mocap_pos[self._target_mocap, :2]
        if self._movable_rows.size:
            pos[self._movable_rows] = d.xpos[self._movable_bodies, :2]
        return pos.copy()

    def _measure(self) -> Observation:
        d, s = self.data, self.sensors
        poses = self._link_poses()
        q = d.sensordata[self._qpos].copy()
        tau = d.sensordata[self._tau].copy()
        rng = self.rng
        if s.joint_noise:
            q = q + rng.normal(0, s.joint_noise, q.shape)
        if s.torque_noise:
            tau = tau + rng.normal(0, s.torque_noise, tau.shape)
        if s.position_noise:
            poses[:, :2] += rng.normal(0, s.position_noise, (len(poses), 2))
        if s.yaw_noise:
            poses[:, 2] += rng.normal(0, s.yaw_noise, len(poses))
        objects = []
        xy = self.object_positions()
        centres = poses[:, :2]
        diff = centres[:, None, :] - xy[None, :, :]
        near = np.sqrt((diff * diff).sum(axis=2)) - self._object_radius[None, :] <= s.sensing_radius  # [links, K+1]
        seen = near.any(axis=0)
        seen[0] |= s.target_always_visible
        for k in np.flatnonzero(seen):
            objects.append(DetectedObject(
                "target" if k == 0 else "obstacle", xy[k], float(self._object_radius[k]), self._object_names[k],
                tuple(near[:, k].nonzero()[0].tolist()), self._object_movable[k],
            ))
        if s.walls:
            objects.extend(self._sensed_walls(centres, s.sensing_radius))
        images = {}
        due = self._images is None or s.image_period == 0 or d.time + 1e-9 >= self._next_image
        if s.images and due:
            from robots.sim.rendering import camera_image, lidar_image

            if "camera" in s.images:
                images["camera"] = camera_image(self)
            if "lidar" in s.images:
                images["lidar"] = lidar_image(self)
            self._images = images
            while s.image_period > 0 and self._next_image <= d.time + 1e-9:  # the grid of image_period from the reset
                self._next_image += s.image_period
        elif s.images:
            images = self._images
        return Observation(float(d.time), q, tau, poses, tuple(objects), images)

    def _sensed_walls(self, centres: np.ndarray, radius: float) -> list[DetectedObject]:
        """Each wall as obstacles: for every link whose centre is within ``radius`` of the wall's
        surface, the point of its centre line nearest to that link, of half its thickness. The
        walls near the links' box at once (the sim loop calls it every control step); their geometry
        is built once."""
        walls = self.scene.walls
        if not walls:
            return []
        geometry = getattr(self, "_wall_geometry", None)
        if geometry is None:
            a = np.array([w.start for w in walls], dtype=float)  # [W, 2]
            ab = np.array([w.end for w in walls], dtype=float) - a
            length2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
            half = np.array([0.5 * w.thickness for w in walls])
            box = (np.minimum(a, a + ab), np.maximum(a, a + ab))  # each wall's centre line's bounding box
            geometry = self._wall_geometry = (a, ab, length2, half, box)
        a, ab, length2, half, (box_lo, box_hi) = geometry
        # only the walls whose box, grown by the reach, meets the links' box: a link within reach
        # of a wall's centre line lies in that line's box grown by the reach (the others cannot be sensed)
        reach = (radius + half)[:, None]
        candidate = np.flatnonzero(((box_lo - reach <= centres.max(axis=0)) & (box_hi + reach >= centres.min(axis=0))).all(axis=1))
        if candidate.size == 0:
            return []
        if candidate.size < len(walls):
            a, ab, length2, half = a[candidate], ab[candidate], length2[candidate], half[candidate]
        rel = centres[None, :, :] - a[:, None, :]  # [W', links, 2]
        t = np.clip((rel[..., 0] * ab[:, None, 0] + rel[..., 1] * ab[:, None, 1]) / length2[:, None], 0.0, 1.0)
        points = a[:, None, :] + t[..., None] * ab[:, None, :]  # [W, links, 2]
        gap = np.linalg.norm(centres[None, :, :] - points, axis=2) - half[:, None]
        return [DetectedObject("obstacle", points[k, i].copy(), float(half[k]), f"wall:{walls[candidate[k]].name}@{i}", (int(i),))
                for k, i in zip(*np.nonzero(gap <= radius), strict=True)]

    def __repr__(self) -> str:
        return f"SnakeSim({self.robot.name!r}, scene={self.scene.name!r}, seed={self._seed}, t={self.time:.2f} s)"
