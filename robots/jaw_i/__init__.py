"""JAW-I (Section 2.2): six DYNAMIXEL XL430-W250 servos on a serial bus and an overhead camera.

Layers, bottom up: ``control_table`` (the XL430-W250 registers as data), ``protocol`` (Protocol
2.0 packets and a streaming parser, used by the emulator), ``driver`` (the servo group on
ROBOTIS's dynamixel-sdk, typed exceptions), ``robot`` (``JawI``, the ``Robot`` protocol with
start-up, clamping, rate limits, a watchdog and safe stops), ``camera`` (the coloured-tag
detector with a floor homography) and ``emulator`` (six servos on a pseudo-terminal, driven by
the MuJoCo simulation, with fault injection).
"""
