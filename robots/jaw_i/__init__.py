"""JAW-I (Section 2.2): six DYNAMIXEL XL430-W250 servos on a serial bus.

So far: the XL430-W250 control table as data and the Protocol 2.0 packet layer (encoding,
byte stuffing, CRC, a streaming parser that never crashes on bus noise). The bus emulator,
the driver and the ``Robot`` adapter are not written yet (issue 6).
"""
