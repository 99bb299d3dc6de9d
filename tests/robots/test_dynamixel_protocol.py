"""The Protocol 2.0 layer against ROBOTIS's dynamixel-sdk: the same bytes, the same CRC; and
arbitrary bytes from the bus never crash the parser (hypothesis)."""

import struct

from dynamixel_sdk import GroupSyncWrite, PacketHandler
from hypothesis import given
from hypothesis import strategies as st

from robots.jaw_i.control_table import XL430_W250, radians_to_ticks, ticks_to_radians
from robots.jaw_i.protocol import PING, SYNC_WRITE, WRITE, PacketParser, crc16, encode


class RecordingPort:
    """Just enough of the SDK's PortHandler to capture what it would send."""

    def __init__(self):
        self.is_using = False
        self.sent = []

    def clearPort(self):  # noqa: N802 - the SDK's name
        pass

    def writePort(self, packet):  # noqa: N802
        self.sent.append(bytes(packet))
        self.is_using = False
        return len(packet)


def test_crc_matches_the_sdk():
    sdk = PacketHandler(2.0)
    for data in (b"", b"\x01", bytes(range(256)), b"\xff\xff\xfd\x00\x01\x03\x00\x01"):
        assert crc16(data) == sdk.updateCRC(0, list(data), len(data))


def test_write_and_sync_write_packets_are_byte_identical_to_the_sdk():
    port, sdk = RecordingPort(), PacketHandler(2.0)
    goal = XL430_W250["goal_position"]
    sdk.write4ByteTxOnly(port, 3, goal.address, 3000)
    ours = encode(3, WRITE, struct.pack("<HI", goal.address, 3000))
    assert port.sent[-1] == ours
    assert encode(1, PING) == bytes.fromhex("ff ff fd 00 01 03 00 01 19 4e")  # e-manual example
    group = GroupSyncWrite(port, sdk, goal.address, goal.size)
    for i in range(1, 7):
        group.addParam(i, list(struct.pack("<I", 2048 + 100 * i)))
    group.txPacket()
    params = struct.pack("<HH", goal.address, goal.size) + b"".join(bytes([i]) + struct.pack("<I", 2048 + 100 * i) for i in range(1, 7))
    assert port.sent[-1] == encode(0xFE, SYNC_WRITE, params)


def test_byte_stuffing_round_trips_through_the_parser():
    params = b"\xff\xff\xfd\x10\xff\xff\xfd"
    pkt = encode(5, WRITE, params)
    (p,) = PacketParser().feed(pkt)
    assert p.crc_ok and p.params == params and p.id == 5


def test_status_packets_and_corruption_are_reported():
    status = encode(2, 0, b"\x00\x08\x00\x00", error=0x80)
    (p,) = PacketParser().feed(status)
    assert p.error == 0x80 and p.params == b"\x00\x08\x00\x00"
    bad = bytearray(encode(2, PING))
    bad[-1] ^= 0xFF
    (q,) = PacketParser().feed(bytes(bad))
    assert not q.crc_ok


def test_split_reads_and_noise():
    parser = PacketParser()
    stream = b"\x00\x13\xff" + encode(1, PING) + b"\xfe\xfd" + encode(2, PING)
    got = []
    for i in range(0, len(stream), 3):
        got += list(parser.feed(stream[i : i + 3]))
    assert [p.id for p in got] == [1, 2] and all(p.crc_ok for p in got)


@given(st.binary(max_size=300), st.lists(st.integers(0, 300), max_size=5))
def test_arbitrary_bus_bytes_never_crash_the_parser(data, cuts):
    parser = PacketParser()
    pieces, last = [], 0
    for c in sorted(cuts):
        pieces.append(data[last:c])
        last = c
    pieces.append(data[last:])
    for piece in pieces:
        for p in parser.feed(piece):
            assert 0 <= p.id <= 255 and isinstance(p.params, bytes)
    assert len(parser.buffer) <= len(data)


def test_ticks_and_radians():
    assert radians_to_ticks(ticks_to_radians(1000)) == 1000
    assert radians_to_ticks(100.0) == 4095 and radians_to_ticks(-100.0) == 0


def test_nan_never_becomes_a_position():
    import math

    import pytest

    with pytest.raises(ValueError, match="finite"):
        radians_to_ticks(math.nan)
