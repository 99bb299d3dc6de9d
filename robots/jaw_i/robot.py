"""``JawI``: the JAW-I robot (Section 2.2) behind the :class:`~robots.protocol.Robot` protocol, so the
controllers that run in simulation run on it unchanged.

Start-up (:meth:`JawI.reset`): open the port, ping every ID and check the model (XL430-W250),
torque off, position mode, position limits from the joint limits (through the calibration),
torque on, goals at the present positions. Every control period: one SYNC_WRITE of the six goal
positions and one SYNC_READ of load, velocity and position. Commands are refused when not
finite, clamped to the joint limits and rate-limited (``max_rate``). A watchdog thread holds the
last safe pose and, when no command has come for ``watchdog_timeout`` seconds, disables the
torque. If the bus stops answering (a transaction still failing after its retries), the robot
comes to a safe stop (torque off where the servos still listen) and :class:`BusLost` is raised;
:meth:`close` (also on Ctrl-C or any exception, as a context manager) disables the torque.

Link poses and objects come from ``camera`` (an object with ``detect() -> (link_poses, objects)``:
:class:`~robots.jaw_i.camera.TagCamera` on a real overhead camera, or the emulator's
``tracker()``); without one, the poses are the body's shape in its own frame (head at the
origin, heading +x), from the joint angles, and no objects are seen.
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robots.jaw_i.control_table import OPERATING_MODES, XL430_W250, radians_to_ticks, ticks_to_radians
from robots.jaw_i.driver import BusError, XL430Bus
from robots.protocol import ClosedOnExit, Observation, checked_command

__all__ = ["Calibration", "JawI", "BusLost", "chain_poses", "calibrate_straight"]

STALL_TORQUE = 1.4  # N m at 11.1 V: a present load of 100 %
LOAD_UNIT = XL430_W250["present_load"].unit  # 0.1 % per raw unit


class BusLost(BusError):
    """A transaction failed after its retries (a silent servo, a hardware error, a dead bus): the
    robot was brought to a safe stop; the message says what failed."""


@dataclass(frozen=True)
class Calibration:
    """Per joint: the raw angle (rad) at which the joint is straight, and the direction (+1 or -1).
    ``joint angle = sign * (raw angle - offset)``. Stored as JSON:
    ``{"offsets_deg": [...], "signs": [...]}``."""

    offsets: tuple[float, ...] = (0.0,) * 6
    signs: tuple[int, ...] = (1,) * 6

    def __post_init__(self) -> None:
        if len(self.offsets) != len(self.signs):
            raise ValueError(f"calibration: {len(self.offsets)} offsets but {len(self.signs)} signs")
        if any(s not in (1, -1) for s in self.signs):
            raise ValueError(f"calibration signs must be +1 or -1, got {self.signs}")
        if not all(math.isfinite(o) and abs(o) < math.pi for o in self.offsets):
            raise ValueError(f"calibration offsets must be finite and within +-180 deg, got {self.offsets}")

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        try:
            data = json.loads(Path(path).read_text())
            return cls(tuple(math.radians(float(v)) for v in data["offsets_deg"]), tuple(int(s) for s in data["signs"]))
        except (OSError, KeyError, TypeError, ValueError, json.JSONDecodeError) as err:
            raise ValueError(f"calibration file {path}: {err}") from None

    def save(self, path: str | Path) -> Path:
        """Write the calibration as JSON (atomically: a temporary file, then a rename)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps({"offsets_deg": [math.degrees(o) for o in self.offsets], "signs": list(self.signs)}, indent=1))
        tmp.replace(path)
        return path

    def to_raw(self, angles: np.ndarray) -> np.ndarray:
        return np.asarray(self.offsets) + np.asarray(self.signs) * angles

    def from_raw(self, raw: np.ndarray) -> np.ndarray:
        return np.asarray(self.signs) * (raw - np.asarray(self.offsets))


def calibrate_straight(port: str, baud: int = 57600, ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6),
                       signs: tuple[int, ...] | None = None) -> Calibration:
    """Read the servos with their torque off while the robot lies straight: each joint's raw angle
    then is its offset. ``signs`` (+1/-1 per joint) say which way each servo is mounted."""
    with XL430Bus(port, baud, ids) as bus:
        bus.check_models()
        bus.torque(False)
        data = bus.sync_read(["present_position"])
    offsets = tuple(ticks_to_radians(data[i]["present_position"]) for i in ids)
    return Calibration(offsets, tuple(signs) if signs else (1,) * len(ids))


def chain_poses(joint_angles: np.ndarray, link_length: float) -> np.ndarray:
    """``(n_joints + 1, 3)`` link-centre poses of a planar chain in the head's frame (head at the
    origin, heading +x; joint ``i`` turns link ``i`` against link ``i - 1``)."""
    yaw = np.concatenate([[0.0], np.cumsum(joint_angles)])
    d = np.stack([np.cos(yaw), np.sin(yaw)], axis=1)
    steps = 0.5 * link_length * (d[:-1] + d[1:])
    xy = -np.concatenate([[[0.0, 0.0]], np.cumsum(steps, axis=0)])
    return np.column_stack([xy, yaw])


class JawI(ClosedOnExit):
    """The JAW-I robot on a serial port; see the module docstring."""

    realtime = True  # the run loop holds the last safe command when a step misses its deadline
    preset_name = "jaw-i"  # the simulation preset it matches (the controllers take its measured gait gains)

    def __init__(self, port: str, baud: int = 57600, ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6), camera=None,
                 calibration: Calibration | str | Path | None = None, joint_limit: float = math.radians(90),
                 max_rate: float = 4.0, control_period: float = 0.05, watchdog_timeout: float = 0.5,
                 pace: bool = True, link_length: float = 0.075, retries: int = 2) -> None:
        if not 0 < joint_limit <= math.pi:
            raise ValueError(f"joint_limit must be in (0, pi] rad, got {joint_limit}")
        if not (max_rate > 0 and control_period > 0 and watchdog_timeout > control_period):
            raise ValueError("max_rate and control_period must be positive and watchdog_timeout longer than a period")
        self.bus = XL430Bus(port, baud, ids, retries=retries)
        self.ids = tuple(ids)
        if isinstance(calibration, (str, Path)):
            calibration = Calibration.load(calibration)
        self.calibration = calibration or Calibration((0.0,) * len(ids), (1,) * len(ids))
        if len(self.calibration.offsets) != len(ids):
            raise ValueError(f"calibration has {len(self.calibration.offsets)} joints, the robot {len(ids)}")
        self.camera = camera
        self._limit, self.max_rate, self._period = joint_limit, max_rate, control_period
        self.watchdog_timeout, self.pace, self.link_length = watchdog_timeout, pace, link_length
        self.events: list[str] = []  # what the robot did on its own: retries, holds, safe stops
        self.watchdog_tripped = False
        self.safe_stops = 0
        self._lock = threading.RLock()
        self._watchdog: threading.Thread | None = None
        self._stop = threading.Event()
        self._last: np.ndarray | None = None
        self._started = False

    # ---------------------------------------------------------------- protocol
    @property
    def n_joints(self) -> int:
        return len(self.ids)

    @property
    def joint_limits(self) -> np.ndarray:
        return np.tile([-self._limit, self._limit], (self.n_joints, 1))

    @property
    def control_period(self) -> float:
        return self._period

    def reset(self, seed: int | None = None) -> Observation:
        """Start-up (see the module docstring); ``seed`` is ignored (the world is real)."""
        with self._lock:
            if self.bus.port is None:
                self.bus.open()
            self.bus.check_models()
            self.bus.torque(False)
            lo = self.calibration.to_raw(np.full(self.n_joints, -self._limit))
            hi = self.calibration.to_raw(np.full(self.n_joints, self._limit))
            for k, i in enumerate(self.ids):
                self.bus.write(i, "operating_mode", OPERATING_MODES["position"])
                a, b = sorted((radians_to_ticks(float(lo[k])), radians_to_ticks(float(hi[k]))))
                self.bus.write(i, "min_position_limit", a)
                self.bus.write(i, "max_position_limit", b)
            state = self._read()
            self._last = np.clip(state[0], -self._limit, self._limit)
            self.bus.sync_write("goal_position", self._ticks(self._last))
            self.bus.torque(True)
            self._started = True
            self.watchdog_tripped = False
            self._steps = 0
            self._t0 = time.perf_counter()
            self._last_command = time.perf_counter()
        self._start_watchdog()
        return self.observe()

    def _ticks(self, angles: np.ndarray) -> dict[int, int]:
        raw = self.calibration.to_raw(angles)
        return {i: radians_to_ticks(float(r)) for i, r in zip(self.ids, raw, strict=True)}

    def _read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        data = self.bus.sync_read(["present_load", "present_velocity", "present_position"])
        raw = np.array([ticks_to_radians(data[i]["present_position"]) for i in self.ids])
        angles = self.calibration.from_raw(raw)
        signs = np.asarray(self.calibration.signs)
        loads = signs * np.array([data[i]["present_load"] * LOAD_UNIT * STALL_TORQUE for i in self.ids])
        vel = signs * np.array([data[i]["present_velocity"] * XL430_W250["present_velocity"].unit for i in self.ids])
        return angles, vel, loads

    def observe(self) -> Observation:
        """One SYNC_READ of the servos, and the camera's poses and objects (see the module docstring)."""
        with self._lock:
            try:
                angles, _, loads = self._read()
            except BusError as err:
                done = self._safe_stop(f"reading the servos failed: {err}")
                raise BusLost(f"safe stop while reading the servos ({err}); {done}") from err
        if self.camera is not None:
            poses, objects = self.camera.detect()
            poses = np.asarray(poses, dtype=float)
        else:
            poses, objects = chain_poses(angles, self.link_length), ()
        return Observation(self._steps * self._period, angles, loads, poses, tuple(objects))

    def command(self, joint_angles: np.ndarray) -> None:
        """Clamp, rate-limit and send the goal positions in one SYNC_WRITE; NaN is refused."""
        q = checked_command(joint_angles, self.n_joints)
        with self._lock:
            if self.watchdog_tripped:
                raise BusLost("the watchdog disabled the torque (no command in time); reset() to start again")
            if not self._started:
                raise BusError("JawI: call reset() (start-up) before command()")
            step = self.max_rate * self._period
            q = np.clip(q, -self._limit, self._limit)
            q = np.clip(q, self._last - step, self._last + step)
            try:
                self.bus.sync_write("goal_position", self._ticks(q))
            except BusError as err:
                done = self._safe_stop(f"writing goals failed: {err}")
                raise BusLost(f"safe stop while writing goals ({err}); {done}") from err
            self._last = q
            self._last_command = time.perf_counter()

    def advance(self) -> None:
        """Wait for the next control period (``pace=False``: return at once, e.g. on a lock-step emulator)."""
        self._steps += 1
        if self.pace:
            delay = self._t0 + self._steps * self._period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)

    def close(self) -> None:
        """Disable the torque (where the servos answer) and close the port; safe to call twice."""
        self._stop.set()
        if self._watchdog is not None and self._watchdog is not threading.current_thread():
            self._watchdog.join(timeout=1.0)
        with self._lock:
            if self.bus.port is not None:
                self._torque_off_everywhere()
                self.bus.close()
            self._started = False


    # ---------------------------------------------------------------- safety
    def _torque_off_everywhere(self) -> list[int]:
        """Torque off on every servo that answers; returns the IDs that did not."""
        silent = []
        for i in self.ids:
            try:
                self.bus.write(i, "torque_enable", 0)
            except BusError:
                silent.append(i)
        return silent

    def _safe_stop(self, why: str) -> str:
        """Torque off everywhere, stop accepting commands, record the event; returns what was done."""
        self.safe_stops += 1
        silent = self._torque_off_everywhere()
        self._started = False
        done = (f"torque-off sent; servos {silent} did not answer it (no bus: they keep their last goal until "
                "power is cut)" if silent else "torque was disabled on every servo")
        self.events.append(f"safe stop: {why}; {done}")
        return done

    def _start_watchdog(self) -> None:
        self._stop.clear()
        if self._watchdog is not None and self._watchdog.is_alive():
            return
        self._watchdog = threading.Thread(target=self._watch, name="jaw-i-watchdog", daemon=True)
        self._watchdog.start()

    def _watch(self) -> None:
        while not self._stop.wait(self._period):
            with self._lock:
                if not self._started or self.watchdog_tripped:
                    continue
                idle = time.perf_counter() - self._last_command
                if idle > self.watchdog_timeout:
                    self.watchdog_tripped = True
                    self._safe_stop(f"no command for {idle:.2f} s (watchdog {self.watchdog_timeout} s)")
