"""A bus emulator: a pseudo-terminal that answers as six XL430-W250 servos would (Protocol 2.0),
each servo's position driven by the MuJoCo simulation of JAW-I (hardware in the loop).

It handles PING (also broadcast), READ, WRITE, SYNC_READ, SYNC_WRITE and REBOOT, keeps a
control table per servo (:data:`~robots.jaw_i.control_table.XL430_W250`), answers with status
packets (CRC, error byte: access error for an EEPROM write with torque on, data range error
for a value outside a register's limits, the alert bit when a hardware error is latched), and
turns a servo limp when its torque is off. The simulation advances one control period per
SYNC_WRITE of goal positions (``clock="lockstep"``: reproducible, for tests) or at wall-clock
rate in a thread (``clock="realtime"``); the period is ``control_period`` (0.05 s, JAW-I's).

Fault injection (:class:`Faults`): dropped instructions (no answer), corrupted answers (one
byte flipped: a CRC error), late answers (sent after ``late_delay``), servos that stop
answering, and an overload (hardware error bit 5: the servo latches the error and drops its
torque until rebooted). ``emulator.injected`` counts what was injected.

>>> with BusEmulator(scene="open", seed=0) as bus:
...     bus.port.startswith("/dev/pts/")
True
"""

from __future__ import annotations

import math
import os
import select
import threading
import time
import tty
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from robots.jaw_i.control_table import MODEL_NUMBER, XL430_W250, radians_to_ticks
from robots.jaw_i.protocol import (
    BROADCAST_ID,
    PING,
    READ,
    REBOOT,
    STATUS,
    SYNC_READ,
    SYNC_WRITE,
    WRITE,
    PacketParser,
    encode,
)
from robots.protocol import ClosedOnExit

__all__ = ["Faults", "BusEmulator", "SimulationTracker", "ERR_RESULT_FAIL", "ERR_INSTRUCTION", "ERR_CRC", "ERR_DATA_RANGE",
           "ERR_DATA_LENGTH", "ERR_ACCESS", "ERR_ALERT"]

# the status packet's error byte (Protocol 2.0)
ERR_RESULT_FAIL, ERR_INSTRUCTION, ERR_CRC, ERR_DATA_RANGE, ERR_DATA_LENGTH, ERR_ACCESS = 1, 2, 3, 4, 5, 7
ERR_ALERT = 0x80
OVERLOAD_BIT = 1 << 5
STALL_TORQUE = 1.4  # N m: what a present load of 100 % stands for


#: the control table's other values at power-up (XL430-W250 e-manual defaults, a servo at rest)
_FACTORY = {
    "firmware_version": 46, "operating_mode": 3, "protocol_type": 2, "temperature_limit": 72,
    "max_voltage_limit": 140, "min_voltage_limit": 60, "velocity_limit": 265, "max_position_limit": 4095,
    "min_position_limit": 0, "shutdown": 52, "status_return_level": 2, "position_p_gain": 800,
    "present_input_voltage": 120, "present_temperature": 30,
}


@dataclass
class Faults:
    """Probabilities per instruction (0..1), and servos that are dead or overloaded (by ID)."""

    drop: float = 0.0
    corrupt: float = 0.0
    late: float = 0.0
    late_delay: float = 0.2  # s: longer than the driver's timeout
    dead: set[int] = field(default_factory=set)
    overload: set[int] = field(default_factory=set)

    def __post_init__(self) -> None:
        for name in ("drop", "corrupt", "late"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"Faults.{name} must be a probability in [0, 1], got {p!r}")


class _Servo:
    def __init__(self, dxl_id: int, baud_index: int) -> None:
        self.mem = bytearray(256)
        self.id = dxl_id
        for name, value in {"model_number": MODEL_NUMBER, "id": dxl_id, "baud_rate": baud_index, **_FACTORY}.items():
            self.put(name, value)

    def put(self, name: str, value: int) -> None:
        r = XL430_W250[name]
        self.mem[r.address: r.address + r.size] = int(value).to_bytes(r.size, "little", signed=value < 0)

    def get(self, name: str) -> int:
        r = XL430_W250[name]
        return int.from_bytes(self.mem[r.address: r.address + r.size], "little", signed=r.signed)

    @property
    def torque(self) -> bool:
        return bool(self.mem[XL430_W250["torque_enable"].address])

    @property
    def hardware_error(self) -> int:
        return self.mem[XL430_W250["hardware_error_status"].address]


_BY_ADDRESS = {r.address: r for r in XL430_W250.values()}


class BusEmulator(ClosedOnExit):
    """Six (``ids``) emulated XL430-W250 servos on a pseudo-terminal; ``port`` is its device path."""

    def __init__(self, scene: str = "open", seed: int | None = 0, ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6),
                 baud: int = 57600, clock: str = "lockstep", faults: Faults | None = None, sim=None,
                 control_period: float = 0.05) -> None:
        from robots.sim import SnakeSim

        if clock not in ("lockstep", "realtime"):
            raise ValueError(f"clock must be 'lockstep' or 'realtime', got {clock!r}")
        self.sim = sim if sim is not None else SnakeSim("jaw-i", scene, seed=seed)
        if len(ids) != self.sim.n_joints:
            raise ValueError(f"the simulated robot has {self.sim.n_joints} joints, got {len(ids)} IDs")
        self.ids = tuple(ids)
        self.clock = clock
        self.substeps = max(1, round(control_period / self.sim.control_period))  # sim periods per goal write
        self.faults = faults or Faults()
        self.rng = np.random.default_rng(seed)
        baud_index = {9600: 0, 57600: 1, 115200: 2, 1000000: 3, 2000000: 4, 3000000: 5, 4000000: 6, 4500000: 7}.get(baud, 1)
        self.servos = {i: _Servo(i, baud_index) for i in self.ids}
        self.injected: Counter[str] = Counter()
        self.instructions: Counter[str] = Counter()
        self.steps = 0
        self._lock = threading.RLock()
        self._kp = self.sim.model.actuator_gainprm[self.sim._act, 0].copy()
        self._goal = np.asarray(self.sim.observe().joint_angles, dtype=float)
        self._limp(np.ones(len(self.ids), dtype=bool))
        self._refresh()
        for s in self.servos.values():
            s.put("goal_position", s.get("present_position"))
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.port = os.ttyname(self.slave)
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._serve, name="bus-emulator", daemon=True)]
        if clock == "realtime":
            self._threads.append(threading.Thread(target=self._tick, name="bus-emulator-clock", daemon=True))
        for t in self._threads:
            t.start()

    # ---------------------------------------------------------------- the simulation
    def _limp(self, limp: np.ndarray) -> None:
        """Torque off: the position servo's gain (and its bias) go to zero for those joints."""
        m, act = self.sim.model, self.sim._act
        m.actuator_gainprm[act, 0] = np.where(limp, 0.0, self._kp)
        m.actuator_biasprm[act, 1] = np.where(limp, 0.0, -self._kp)

    def _refresh(self) -> None:
        d = self.sim.data
        q = d.sensordata[self.sim._qpos]
        qd = d.sensordata[self.sim._qvel]
        tau = d.sensordata[self.sim._tau]
        for k, i in enumerate(self.ids):
            s = self.servos[i]
            s.put("present_position", radians_to_ticks(float(q[k])))
            s.put("present_velocity", int(round(qd[k] / XL430_W250["present_velocity"].unit)))
            s.put("present_load", int(np.clip(round(1000 * tau[k] / STALL_TORQUE), -1000, 1000)))
            s.put("moving", int(abs(qd[k]) > 0.02))

    def step(self) -> None:
        """One control period of the simulation with the servos' current goals and torque states."""
        with self._lock:
            limp = np.array([not self.servos[i].torque for i in self.ids])
            self._limp(limp)
            hold = np.asarray(self.sim.data.sensordata[self.sim._qpos], dtype=float)
            goal = np.where(limp, hold, self._goal)
            lim = self.sim.robot.joint_limit
            self.sim.command(np.clip(goal, -lim, lim))
            for _ in range(self.substeps):
                self.sim.advance()
            self.steps += 1
            self._refresh()

    def _tick(self) -> None:
        period = self.sim.control_period * self.substeps
        next_t = time.perf_counter()
        while not self._stop.is_set():
            self.step()
            next_t += period
            self._stop.wait(max(0.0, next_t - time.perf_counter()))

    # ---------------------------------------------------------------- faults
    def kill(self, dxl_id: int) -> None:
        """The servo stops answering (a broken cable, a burnt servo)."""
        self.faults.dead.add(dxl_id)

    def overload(self, dxl_id: int) -> None:
        """Latch an overload error on a servo: its torque drops until it is rebooted."""
        with self._lock:
            s = self.servos[dxl_id]
            s.mem[XL430_W250["hardware_error_status"].address] |= OVERLOAD_BIT
            s.put("torque_enable", 0)
            self.injected["overload"] += 1

    def tracker(self) -> SimulationTracker:
        """A stand-in for the overhead camera that reports the simulation's ground truth."""
        return SimulationTracker(self)

    def torque_states(self) -> dict[int, bool]:
        with self._lock:
            return {i: s.torque for i, s in self.servos.items()}

    # ---------------------------------------------------------------- the bus
    def _send(self, data: bytes) -> None:
        f = self.faults
        if f.corrupt and self.rng.random() < f.corrupt:
            b = bytearray(data)
            k = int(self.rng.integers(7, len(b)))
            b[k] ^= 0x5A
            data = bytes(b)
            self.injected["corrupt"] += 1
        if f.late and self.rng.random() < f.late:
            self.injected["late"] += 1
            threading.Timer(f.late_delay, self._write, (data,)).start()
            return
        self._write(data)

    def _write(self, data: bytes) -> None:
        try:
            os.write(self.master, data)
        except OSError:  # closed meanwhile
            pass

    def _status(self, s: _Servo, error: int, params: bytes = b"") -> bytes:
        if s.hardware_error:
            error |= ERR_ALERT
        return encode(s.id, STATUS, params, error=error)

    def _answering(self, dxl_id: int) -> bool:
        return dxl_id in self.servos and dxl_id not in self.faults.dead

    def _write_register(self, s: _Servo, address: int, data: bytes) -> int:
        """Apply a WRITE to a servo's table; returns the error byte (0: done)."""
        end = address + len(data)
        touched = [r for r in XL430_W250.values() if r.address < end and address < r.address + r.size]
        if not touched or any(r.access != "RW" for r in touched):
            return ERR_ACCESS
        if s.torque and any(r.eeprom for r in touched):
            return ERR_ACCESS
        if s.hardware_error and any(r.name == "torque_enable" for r in touched) and data[touched[0].address - address:][:1] == b"\x01":
            return ERR_ACCESS  # torque cannot come back on before a reboot
        for r in touched:
            if r.address < address or r.address + r.size > end:
                return ERR_DATA_LENGTH
            raw = int.from_bytes(data[r.address - address: r.address - address + r.size], "little", signed=r.signed)
            if (r.low is not None and raw < r.low) or (r.high is not None and raw > r.high):
                return ERR_DATA_RANGE
        with self._lock:
            s.mem[address:end] = data
            if any(r.name == "goal_position" for r in touched):
                k = self.ids.index(s.id)
                self._goal[k] = (s.get("goal_position") - 2048) * 2 * math.pi / 4096
        return 0

    def _handle(self, pkt) -> None:
        f = self.faults
        names = {PING: "ping", READ: "read", WRITE: "write", SYNC_READ: "sync_read", SYNC_WRITE: "sync_write", REBOOT: "reboot"}
        self.instructions[names.get(pkt.instruction, "other")] += 1
        if not pkt.crc_ok:  # a real servo stays silent on a corrupted instruction
            return
        if f.drop and self.rng.random() < f.drop:
            self.injected["drop"] += 1
            return
        targets = list(self.ids) if pkt.id == BROADCAST_ID else [pkt.id]
        if pkt.instruction == PING:
            for i in targets:
                if self._answering(i):
                    s = self.servos[i]
                    self._send(self._status(s, 0, s.get("model_number").to_bytes(2, "little") + bytes([s.get("firmware_version")])))
        elif pkt.instruction == READ and len(pkt.params) == 4 and self._answering(pkt.id):
            s = self.servos[pkt.id]
            address, length = int.from_bytes(pkt.params[:2], "little"), int.from_bytes(pkt.params[2:], "little")
            with self._lock:
                data = bytes(s.mem[address: address + length])
            self._send(self._status(s, 0 if len(data) == length else ERR_DATA_RANGE, data))
        elif pkt.instruction == WRITE and len(pkt.params) > 2:
            address = int.from_bytes(pkt.params[:2], "little")
            for i in targets:
                if self._answering(i):
                    err = self._write_register(self.servos[i], address, pkt.params[2:])
                    if pkt.id != BROADCAST_ID:
                        self._send(self._status(self.servos[i], err))
        elif pkt.instruction == SYNC_WRITE and len(pkt.params) > 4:
            address, length = int.from_bytes(pkt.params[:2], "little"), int.from_bytes(pkt.params[2:4], "little")
            body = pkt.params[4:]
            goal = XL430_W250["goal_position"].address
            for k in range(0, len(body) - length, length + 1):
                i = body[k]
                if self._answering(i):
                    self._write_register(self.servos[i], address, body[k + 1: k + 1 + length])
            if self.clock == "lockstep" and address == goal:
                self.step()
        elif pkt.instruction == SYNC_READ and len(pkt.params) > 4:
            address, length = int.from_bytes(pkt.params[:2], "little"), int.from_bytes(pkt.params[2:4], "little")
            for i in pkt.params[4:]:
                if self._answering(i):
                    s = self.servos[i]
                    with self._lock:
                        data = bytes(s.mem[address: address + length])
                    self._send(self._status(s, 0, data))
        elif pkt.instruction == REBOOT and self._answering(pkt.id):
            s = self.servos[pkt.id]
            with self._lock:
                s.mem[XL430_W250["hardware_error_status"].address] = 0
                s.put("torque_enable", 0)
            self._send(self._status(s, 0))
        elif pkt.id != BROADCAST_ID and self._answering(pkt.id):
            self._send(self._status(self.servos[pkt.id], ERR_INSTRUCTION))

    def _serve(self) -> None:
        parser = PacketParser()
        for i in list(self.faults.overload):
            self.overload(i)
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.master], [], [], 0.05)
                if not ready:
                    continue
                data = os.read(self.master, 4096)
            except OSError:
                return
            for pkt in parser.feed(data):
                try:
                    self._handle(pkt)
                except Exception as err:  # noqa: BLE001 - the emulator must keep serving; count it
                    self.injected[f"emulator_error:{type(err).__name__}"] += 1

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=1.0)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self.sim.close()



class SimulationTracker:
    """What a perfect overhead camera would report on the emulated scene: the simulation's link
    poses and the objects near the robot (with the target always), in metres. It stands in for
    :class:`~robots.jaw_i.camera.TagCamera` when only the bus is under test; the tag detector
    itself is tested on the simulation's rendered frames."""

    def __init__(self, emulator: BusEmulator):
        self.emulator = emulator

    def detect(self):
        with self.emulator._lock:
            obs = self.emulator.sim.observe()
        return obs.link_poses, obs.objects
