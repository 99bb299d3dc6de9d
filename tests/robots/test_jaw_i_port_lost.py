"""A servo bus whose pseudo-terminal disappears mid-run (the emulator closed: as a pulled USB
cable looks to software) ends in a safe stop and BusLost, never in a raw pyserial/termios error."""

import math

import numpy as np
import pytest

from robots.jaw_i.driver import BusError, PortLost, XL430Bus
from robots.jaw_i.emulator import BusEmulator
from robots.jaw_i.robot import BusLost, JawI


def test_every_transaction_on_a_vanished_port_raises_port_lost():
    emu = BusEmulator("desk", seed=0)
    bus = XL430Bus(emu.port).open()
    assert bus.ping(1) == 1060
    emu.close()
    for call in (lambda: bus.ping(1), lambda: bus.read(2, "present_position"), lambda: bus.write(3, "torque_enable", 0),
                 lambda: bus.sync_write("goal_position", dict.fromkeys(range(1, 7), 2048)),
                 lambda: bus.sync_read(["present_position"])):
        with pytest.raises(PortLost, match="failed during") as err:
            call()
        assert isinstance(err.value, BusError)
    assert bus.counts["port"] == 5
    bus.close()  # closing a port that is gone does not raise
    assert bus.port is None


@pytest.mark.parametrize("fails_in", ["command", "observe"])
def test_a_vanished_port_mid_run_is_a_safe_stop(fails_in):
    emu = BusEmulator("desk", seed=0)
    robot = JawI(emu.port, pace=False)
    try:
        obs = robot.reset()
        q = np.asarray(obs.joint_angles)
        for k in range(5):
            robot.command(q + 0.05 * math.sin(k))
            robot.advance()
            robot.observe()
        if fails_in == "command":
            emu.close()
            with pytest.raises(BusLost, match="safe stop while writing goals.*serial port"):
                robot.command(q)
        else:
            robot.command(q)
            emu.close()
            with pytest.raises(BusLost, match="safe stop while reading the servos.*serial port"):
                robot.observe()
        assert robot.safe_stops == 1
        assert "did not answer" in robot.events[-1]  # no servo can hear the torque-off: said so, not claimed done
        with pytest.raises(BusError):  # stopped: no further command is accepted
            robot.command(q)
    finally:
        robot.close()  # no exception from a port that is gone
        emu.close()
