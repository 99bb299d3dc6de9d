"""A Pythonic driver for a group of XL430-W250 servos, on ROBOTIS's ``dynamixel-sdk``.

The layers (``docs/design.md``): the serial port and the Protocol 2.0 packets are the SDK's
(``PortHandler``, ``PacketHandler``, ``GroupSyncWrite``, ``GroupSyncRead``); this module is the
servo group and raises typed exceptions instead of the SDK's integer codes:
:class:`PortError` (the port does not open), :class:`BusTimeout` (no answer),
:class:`CRCError` (a corrupted answer), :class:`ServoError` (the status packet's error byte,
decoded), :class:`ServoHardwareError` (a latched hardware error, with its bits decoded) and
:class:`PortLost` (the port itself failed mid-transaction: a pulled cable, a bus adapter or an
emulator that went away; whatever pyserial, termios or the SDK raised is wrapped in it, so that
no raw ``serial.SerialException`` or ``termios.error`` leaves the driver).

Registers are named from :data:`~robots.jaw_i.control_table.XL430_W250`, never written as
literals. Reads, and writes that can be repeated without harm, are retried ``retries`` times on
a timeout or CRC error (``bus.counts`` says how often).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping

from robots.errors import RobotError
from robots.jaw_i.control_table import HARDWARE_ERROR_BITS, MODEL_NUMBER, XL430_W250, Register

__all__ = ["BusError", "PortError", "PortLost", "BusTimeout", "CRCError", "ServoError", "ServoHardwareError", "XL430Bus",
           "STATUS_ERRORS"]

#: the status packet's error byte (its low 7 bits), Protocol 2.0
STATUS_ERRORS = {1: "result fail", 2: "instruction error", 3: "CRC error", 4: "data range error",
                 5: "data length error", 6: "data limit error", 7: "access error"}


class BusError(RobotError):
    """The servo bus failed; subclasses say how."""


class PortError(BusError):
    """The serial port does not open (a wrong path, a missing adapter, no permission)."""


class PortLost(BusError):
    """The serial port failed during a transaction (the device is gone or answers with I/O errors)."""


class BusTimeout(BusError):
    """A servo did not answer in time."""


class CRCError(BusError):
    """An answer arrived corrupted (bad CRC or a truncated packet)."""


class ServoError(BusError):
    """A servo answered with an error in its status packet."""

    def __init__(self, dxl_id: int, code: int, what: str):
        self.id, self.code = dxl_id, code
        super().__init__(f"servo {dxl_id}: {STATUS_ERRORS.get(code, f'error {code}')} on {what}")


class ServoHardwareError(BusError):
    """A servo latched a hardware error (its torque is off until a reboot); ``bits`` are decoded."""

    def __init__(self, dxl_id: int, status: int):
        self.id, self.status = dxl_id, status
        self.bits = [name for bit, name in HARDWARE_ERROR_BITS.items() if status & (1 << bit)]
        super().__init__(f"servo {dxl_id}: hardware error {', '.join(self.bits) or hex(status)} (status 0x{status:02x}); "
                         "it has dropped its torque and needs a reboot")


def _encode(r: Register, value: int) -> list[int]:
    if (r.low is not None and value < r.low) or (r.high is not None and value > r.high):
        raise ValueError(f"{r.name} must be in {r.low}..{r.high}, got {value}")
    return list(int(value).to_bytes(r.size, "little", signed=value < 0))


def _decode(r: Register, data: Iterable[int]) -> int:
    return int.from_bytes(bytes(data), "little", signed=r.signed)


class XL430Bus:
    """Servos ``ids`` on ``port`` at ``baud``; open with :meth:`open` (or as a context manager)."""

    def __init__(self, port: str, baud: int = 57600, ids: Iterable[int] = (1, 2, 3, 4, 5, 6), retries: int = 2):
        self.port_name, self.baud, self.ids, self.retries = port, baud, tuple(ids), retries
        if not self.ids or len(set(self.ids)) != len(self.ids) or not all(0 <= i <= 252 for i in self.ids):
            raise ValueError(f"ids must be distinct servo IDs in 0..252, got {self.ids}")
        self.counts: Counter[str] = Counter()
        self.port = None

    # ---------------------------------------------------------------- the port
    def open(self) -> XL430Bus:
        import serial
        from dynamixel_sdk import PacketHandler, PortHandler

        self.port = PortHandler(self.port_name)
        self.packets = PacketHandler(2.0)
        try:
            ok = self.port.openPort() and self.port.setBaudRate(self.baud)
        except (serial.SerialException, OSError, ValueError) as err:
            self.port = None
            raise PortError(f"serial port {self.port_name!r} does not open: {err}") from None
        if not ok:
            self.port = None
            raise PortError(f"serial port {self.port_name!r}: baud rate {self.baud} is not supported")
        return self

    def close(self) -> None:
        if self.port is not None:
            try:
                self.port.closePort()
            except Exception:  # noqa: BLE001 - a port that is already gone cannot be closed any further
                pass
            finally:
                self.port = None

    def __enter__(self) -> XL430Bus:
        return self.open() if self.port is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- results
    def _check(self, result: int, error: int, dxl_id: int, what: str) -> None:
        from dynamixel_sdk import COMM_RX_CORRUPT, COMM_RX_TIMEOUT, COMM_SUCCESS

        if result == COMM_RX_TIMEOUT:
            self.counts["timeout"] += 1
            raise BusTimeout(f"servo {dxl_id} did not answer {what} on {self.port_name}")
        if result == COMM_RX_CORRUPT:
            self.counts["crc"] += 1
            raise CRCError(f"servo {dxl_id}: corrupted answer to {what}")
        if result != COMM_SUCCESS:
            self.counts["bus"] += 1
            raise BusError(f"servo {dxl_id}: {self.packets.getTxRxResult(result)} on {what}")
        if error & 0x80:
            self.counts["hardware"] += 1
            status = self._raw_read(dxl_id, XL430_W250["hardware_error_status"])
            raise ServoHardwareError(dxl_id, status)
        if error & 0x7F:
            self.counts["servo"] += 1
            raise ServoError(dxl_id, error & 0x7F, what)

    def _io(self, what: str, fn, *args):
        """Call the SDK (``fn(*args)``); any exception from the port beneath it becomes :class:`PortLost`."""
        try:
            return fn(*args)
        except BusError:
            raise
        except Exception as err:  # noqa: BLE001 - serial.SerialException, OSError, termios.error, ...
            self.counts["port"] += 1
            if self.port is not None:
                self.port.is_using = False  # the SDK leaves its port marked busy when an exception passes through
            kind = type(err).__qualname__ if type(err).__module__ == "builtins" else f"{type(err).__module__}.{type(err).__qualname__}"
            raise PortLost(f"the serial port {self.port_name!r} failed during {what}: {kind}: {err}") from err
        except BaseException:  # Ctrl-C or SIGTERM mid-transaction: the port must stay usable for the torque-off
            if self.port is not None:
                self.port.is_using = False
            raise

    def _retry(self, fn, *args):
        for attempt in range(self.retries + 1):
            try:
                return fn(*args)
            except (BusTimeout, CRCError):
                if attempt == self.retries:
                    raise
                self.counts["retry"] += 1

    def _need_open(self) -> None:
        if self.port is None:
            raise BusError(f"the bus on {self.port_name!r} is not open; call open() first")

    # ---------------------------------------------------------------- single servos
    def _raw_read(self, dxl_id: int, r: Register) -> int:
        data, result, error = self._io(f"reading {r.name}", self.packets.readTxRx, self.port, dxl_id, r.address, r.size)
        self._check(result, error & 0x7F, dxl_id, f"reading {r.name}")  # no recursion on the alert bit
        return _decode(r, data)

    def ping(self, dxl_id: int) -> int:
        """The servo's model number (1060 for an XL430-W250)."""
        self._need_open()

        def once() -> int:
            model, result, error = self._io("ping", self.packets.ping, self.port, dxl_id)
            self._check(result, error, dxl_id, "ping")
            return model

        return self._retry(once)

    def read(self, dxl_id: int, name: str) -> int:
        """A register's raw value."""
        self._need_open()
        r = XL430_W250[name]

        def once() -> int:
            data, result, error = self._io(f"reading {name}", self.packets.readTxRx, self.port, dxl_id, r.address, r.size)
            self._check(result, error, dxl_id, f"reading {name}")
            return _decode(r, data)

        return self._retry(once)

    def write(self, dxl_id: int, name: str, value: int) -> None:
        """Write a register (range-checked against the table first); repeated on a lost answer."""
        self._need_open()
        r = XL430_W250[name]
        if r.access != "RW":
            raise ValueError(f"{name} is read-only")
        data = _encode(r, int(value))

        def once() -> None:
            result, error = self._io(f"writing {name}", self.packets.writeTxRx, self.port, dxl_id, r.address, r.size, data)
            self._check(result, error, dxl_id, f"writing {name}")

        self._retry(once)

    def reboot(self, dxl_id: int) -> None:
        """Reboot a servo (clears a latched hardware error; its torque comes back off)."""
        self._need_open()
        result, error = self._io("reboot", self.packets.reboot, self.port, dxl_id)
        self._check(result, error & 0x7F, dxl_id, "reboot")

    # ---------------------------------------------------------------- the group, one transaction each
    def sync_write(self, name: str, values: Mapping[int, int]) -> None:
        """One SYNC_WRITE of ``name`` to several servos (no answers come back)."""
        from dynamixel_sdk import COMM_SUCCESS, GroupSyncWrite

        self._need_open()
        r = XL430_W250[name]
        group = GroupSyncWrite(self.port, self.packets, r.address, r.size)
        for i, v in values.items():
            group.addParam(i, _encode(r, int(v)))
        result = self._io(f"sync write of {name}", group.txPacket)
        if result != COMM_SUCCESS:
            self.counts["bus"] += 1
            raise BusError(f"sync write of {name}: {self.packets.getTxRxResult(result)}")

    def sync_read(self, names: Iterable[str], ids: Iterable[int] | None = None) -> dict[int, dict[str, int]]:
        """One SYNC_READ of the contiguous span covering ``names``; every servo's error byte is checked,
        and a servo whose answer is lost or corrupted is asked again on its own (READ, with retries)."""
        from dynamixel_sdk import GroupSyncRead

        self._need_open()
        regs = [XL430_W250[n] for n in names]
        start = min(r.address for r in regs)
        length = max(r.address + r.size for r in regs) - start
        ids = tuple(ids or self.ids)

        def decode(data) -> dict[str, int]:
            return {r.name: _decode(r, data[r.address - start: r.address - start + r.size]) for r in regs}

        def single(i: int) -> dict[str, int]:
            data, result, error = self._io("reading after a failed sync read", self.packets.readTxRx, self.port, i, start, length)
            self._check(result, error, i, "reading after a failed sync read")
            return decode(data)

        group = GroupSyncRead(self.port, self.packets, start, length)
        for i in ids:
            group.addParam(i)

        def send() -> None:
            self._check(self._io("sync read", group.txPacket), 0, ids[0], "sync read")

        self._retry(send)
        out, missed = {}, []
        for i in ids:
            data, result, error = self._io("sync read", self.packets.readRx, self.port, i, length)
            try:
                self._check(result, error, i, "sync read")
            except (BusTimeout, CRCError):
                missed.append(i)  # asked again on its own below (a read is safe to repeat)
                continue
            out[i] = decode(data)
        for i in missed:
            self.counts["retry"] += 1
            out[i] = self._retry(single, i)
        return {i: out[i] for i in ids}

    def torque(self, enable: bool, ids: Iterable[int] | None = None) -> None:
        """Torque on or off for the servos (each one written and acknowledged)."""
        for i in ids or self.ids:
            self.write(i, "torque_enable", int(bool(enable)))

    def check_models(self) -> dict[int, int]:
        """Ping every servo and check it is an XL430-W250; returns {id: model number}."""
        models = {}
        for i in self.ids:
            try:
                models[i] = self.ping(i)
            except BusTimeout:
                raise BusTimeout(f"servo {i} does not answer a ping on {self.port_name} at {self.baud} baud "
                                 "(check its ID, the baud rate, power and the cable)") from None
            if models[i] != MODEL_NUMBER:
                raise ServoError(i, 0, f"ping: model number {models[i]}, not an XL430-W250 ({MODEL_NUMBER})")
        return models
