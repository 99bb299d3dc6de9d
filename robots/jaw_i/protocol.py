"""DYNAMIXEL Protocol 2.0 packets: encoding, byte stuffing, CRC-16 (polynomial 0x8005) and a
streaming parser for a bus emulator, which must never crash on noise.

Packet: ``FF FF FD 00 | id | length (2, little endian) | instruction | params | crc (2)``, where
``length`` counts instruction, (stuffed) parameters and CRC, and every ``FF FF FD`` inside the
instruction and parameters gets an extra ``FD`` (byte stuffing). A status packet's instruction
is ``0x55`` followed by an error byte.

>>> pkt = encode(1, PING)
>>> pkt.hex(" ")
'ff ff fd 00 01 03 00 01 19 4e'
>>> list(PacketParser().feed(pkt))[0].instruction == PING
True
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

__all__ = ["PING", "READ", "WRITE", "REG_WRITE", "ACTION", "FACTORY_RESET", "REBOOT", "STATUS", "SYNC_READ",
           "SYNC_WRITE", "BULK_READ", "BULK_WRITE", "BROADCAST_ID", "crc16", "stuff", "unstuff", "encode",
           "Packet", "PacketParser"]

PING, READ, WRITE, REG_WRITE, ACTION, FACTORY_RESET, REBOOT = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x08
STATUS, SYNC_READ, SYNC_WRITE, BULK_READ, BULK_WRITE = 0x55, 0x82, 0x83, 0x92, 0x93
BROADCAST_ID = 0xFE
HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])
MAX_LENGTH = 1024  # longer announced lengths are treated as noise


def _table() -> list[int]:
    out = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x8005) if c & 0x8000 else (c << 1)
        out.append(c & 0xFFFF)
    return out


_CRC = _table()


def crc16(data: bytes) -> int:
    """CRC-16 of Protocol 2.0 (polynomial 0x8005, initial value 0, not reflected)."""
    crc = 0
    for b in data:
        crc = ((crc << 8) ^ _CRC[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert an ``FD`` after every ``FF FF FD`` in the instruction and parameters."""
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def encode(dxl_id: int, instruction: int, params: bytes = b"", error: int | None = None) -> bytes:
    """An instruction packet, or a status packet when ``error`` is given (instruction 0x55)."""
    if not 0 <= dxl_id <= 0xFE:
        raise ValueError(f"id must be 0..254, got {dxl_id}")
    body = bytes([STATUS, error & 0xFF]) + params if error is not None else bytes([instruction]) + params
    body = stuff(body)
    length = len(body) + 2
    head = HEADER + bytes([dxl_id, length & 0xFF, length >> 8])
    crc = crc16(head + body)
    return head + body + bytes([crc & 0xFF, crc >> 8])


@dataclass(frozen=True)
class Packet:
    """A decoded packet; ``error`` is set for status packets, ``crc_ok`` False for corrupted ones."""

    id: int
    instruction: int
    params: bytes
    error: int | None = None
    crc_ok: bool = True


class PacketParser:
    """Feed bytes as they arrive; complete packets come out, noise and corrupted packets are
    skipped (corrupted ones come out with ``crc_ok=False`` so the receiver can count them)."""

    def __init__(self) -> None:
        self.buffer = bytearray()
        self.discarded = 0

    def feed(self, data: bytes) -> Iterator[Packet]:
        self.buffer.extend(data)
        while True:
            start = self.buffer.find(HEADER)
            if start < 0:
                keep = 3  # a header may be split across reads
                self.discarded += max(0, len(self.buffer) - keep)
                del self.buffer[: max(0, len(self.buffer) - keep)]
                return
            if start:
                self.discarded += start
                del self.buffer[:start]
            if len(self.buffer) < 7:
                return
            length = self.buffer[5] | (self.buffer[6] << 8)
            if length < 3 or length > MAX_LENGTH:
                self.discarded += 1
                del self.buffer[:1]  # not a real header: look further
                continue
            end = 7 + length
            if len(self.buffer) < end:
                return
            raw = bytes(self.buffer[:end])
            del self.buffer[:end]
            crc = raw[-2] | (raw[-1] << 8)
            body = unstuff(raw[7:-2])
            ok = crc16(raw[:-2]) == crc
            if not body:
                continue
            if body[0] == STATUS and len(body) >= 2:
                yield Packet(raw[4], STATUS, body[2:], body[1], ok)
            else:
                yield Packet(raw[4], body[0], body[1:], None, ok)
