"""JAW-I over a real pseudo-terminal: the emulator answers as six XL430-W250 servos driven by
the simulation; the driver, the robot adapter and its safety rules are tested against it."""

import math
import threading
import time

import numpy as np
import pytest

from robots.jaw_i.control_table import XL430_W250, radians_to_ticks
from robots.jaw_i.driver import BusError, BusTimeout, CRCError, PortError, ServoError, ServoHardwareError, XL430Bus
from robots.jaw_i.emulator import BusEmulator, Faults
from robots.jaw_i.robot import BusLost, Calibration, JawI, chain_poses


@pytest.fixture
def emulator():
    with BusEmulator("desk", seed=0) as emu:
        yield emu


def goals(emu):
    return {i: s.get("goal_position") for i, s in emu.servos.items()}


def test_start_up_sets_position_mode_limits_and_torque(emulator):
    with JawI(emulator.port, pace=False, joint_limit=math.radians(60)) as robot:
        obs = robot.reset()
        assert all(emulator.torque_states().values())
        for s in emulator.servos.values():
            assert s.get("operating_mode") == 3
            assert s.get("min_position_limit") == radians_to_ticks(-math.radians(60))
            assert s.get("max_position_limit") == radians_to_ticks(math.radians(60))
        assert obs.joint_angles.shape == (6,) and obs.link_poses.shape == (7, 3)
    assert not any(emulator.torque_states().values())  # shut-down: torque off


def test_typed_errors_for_a_missing_port_a_silent_servo_a_wrong_model_and_an_overload(emulator):
    with pytest.raises(PortError, match="/dev/ttyNOPE"):
        XL430Bus("/dev/ttyNOPE").open()
    with XL430Bus(emulator.port) as bus:
        emulator.servos[4].put("model_number", 1020)
        with pytest.raises(ServoError, match="servo 4.*1020, not an XL430-W250"):
            bus.check_models()
        emulator.servos[4].put("model_number", 1060)
        bus.torque(True)
        with pytest.raises(ServoError, match="access error"):
            bus.write(2, "operating_mode", 3)  # EEPROM with torque on
        with pytest.raises(ValueError, match="goal_position must be in 0..4095"):
            bus.write(2, "goal_position", 5000)
        emulator.overload(3)
        with pytest.raises(ServoHardwareError, match="overload error") as err:
            bus.sync_read(["present_position"])
        assert err.value.id == 3 and err.value.bits == ["overload error"]
        bus.reboot(3)
        assert bus.read(3, "hardware_error_status") == 0
        emulator.kill(5)
        with pytest.raises(BusTimeout, match="servo 5"):
            bus.ping(5)
        assert bus.counts["retry"] == bus.retries  # a timeout is retried before it is raised


def test_corrupted_answers_raise_crc_errors_after_retries():
    with BusEmulator("desk", seed=0, faults=Faults(corrupt=1.0)) as emu, XL430Bus(emu.port) as bus:
        with pytest.raises(CRCError):
            bus.read(1, "present_position")
        assert bus.counts["crc"] == bus.retries + 1 and emu.injected["corrupt"] >= bus.retries + 1


def test_a_run_survives_dropped_corrupted_and_late_answers_and_never_sends_out_of_range():
    faults = Faults(drop=0.03, corrupt=0.03, late=0.02, late_delay=0.1)
    limit = math.radians(60)
    sent = []
    with BusEmulator("desk", seed=1, faults=faults) as emu, JawI(emu.port, pace=False, joint_limit=limit, retries=3) as robot:
        robot.reset()
        written = []
        original = robot.bus.sync_write
        robot.bus.sync_write = lambda name, values: (written.append(dict(values)), original(name, values))[1]
        lo, hi = radians_to_ticks(-limit), radians_to_ticks(limit)
        for k in range(60):
            q = 2.0 * np.sin(0.3 * k + np.arange(6))  # beyond the limits on purpose
            robot.command(q)
            sent.append(goals(emu))
            robot.observe()
            robot.advance()
        injected = sum(emu.injected.values())
        assert injected > 0 and robot.bus.counts["retry"] > 0
        assert all(lo <= g <= hi for step in sent for g in step.values())
        # rate limit: no goal the driver wrote moved more than max_rate * period from the one before
        # (what arrives can jump twice as far after a dropped SYNC_WRITE: a real bus does that too)
        ticks = np.array([[s[i] for i in sorted(s)] for s in written], dtype=float)
        step = robot.max_rate * robot.control_period * 4096 / (2 * math.pi)
        assert np.abs(np.diff(ticks, axis=0)).max() <= step + 1


def test_nan_never_reaches_the_bus(emulator):
    with JawI(emulator.port, pace=False) as robot:
        robot.reset()
        before = dict(emulator.instructions)
        with pytest.raises(ValueError, match="non-finite"):
            robot.command(np.array([0.1, np.nan, 0, 0, 0, 0]))
        assert dict(emulator.instructions) == before


def test_a_lost_bus_brings_a_safe_stop(emulator):
    with JawI(emulator.port, pace=False, retries=1) as robot:
        robot.reset()
        emulator.kill(2)
        with pytest.raises(BusLost, match="safe stop while .*servos \\[2\\] did not answer it"):
            robot.observe()
        states = emulator.torque_states()
        assert states[2] is True  # the dead servo cannot hear the torque-off
        assert not any(v for i, v in states.items() if i != 2)
        assert robot.safe_stops == 1 and "servos [2] did not answer" in robot.events[-1]


def test_the_watchdog_disables_torque_when_commands_stop(emulator):
    with JawI(emulator.port, pace=False, watchdog_timeout=0.2) as robot:
        robot.reset()
        robot.command(np.zeros(6))
        time.sleep(0.6)
        assert robot.watchdog_tripped and not any(emulator.torque_states().values())
        with pytest.raises(BusLost, match="watchdog"):
            robot.command(np.zeros(6))


def test_no_exception_escapes_with_torque_on(emulator):
    from pgm_snake.loop import run_loop

    class Broken:
        name = "broken"

        def reset(self, robot, obs):
            self.k = 0

        def act(self, obs):
            self.k += 1
            if self.k == 5:
                raise RuntimeError("controller bug")
            return np.zeros(6)

    with pytest.raises(RuntimeError, match="controller bug"):
        with JawI(emulator.port, pace=False) as robot:
            run_loop(robot, Broken(), seconds=1.0)
    assert not any(emulator.torque_states().values())


def test_decbc_through_jaw_i_reaches_the_target_in_the_emulated_scene(emulator):
    from pgm_snake.controllers import make_controller
    from pgm_snake.loop import run_loop

    with JawI(emulator.port, camera=emulator.tracker(), pace=False) as robot:
        stats = run_loop(robot, make_controller("decbc", particles=200), seconds=20.0, reset_seed=0)
        assert robot.safe_stops == 0
    assert stats.reached_target and stats.rejected == 0
    assert emulator.steps >= stats.steps  # every command moved the simulated servos
    assert not any(emulator.torque_states().values())


def test_bus_noise_never_crashes_the_driver():
    """Arbitrary bytes answered on the bus: the driver raises a BusError or decodes, nothing else."""
    import os
    import tty

    from hypothesis import given, settings
    from hypothesis import strategies as st

    master, slave = os.openpty()
    tty.setraw(slave)
    bus = XL430Bus(os.ttyname(slave), retries=0).open()
    try:
        @settings(max_examples=40, deadline=None)
        @given(st.binary(max_size=64), st.sampled_from(["ping", "read", "sync_read"]))
        def check(noise, op):
            def answer():
                time.sleep(0.002)
                os.write(master, noise)

            t = threading.Thread(target=answer)
            t.start()
            try:
                if op == "ping":
                    bus.ping(1)
                elif op == "read":
                    bus.read(1, "present_position")
                else:
                    bus.sync_read(["present_position"])
            except BusError:
                pass
            finally:
                t.join()
                while True:  # drain what the driver sent
                    import select

                    if not select.select([master], [], [], 0)[0]:
                        break
                    os.read(master, 4096)

        check()
    finally:
        bus.close()
        os.close(master)
        os.close(slave)


def test_calibration_round_trip_and_errors(tmp_path):
    c = Calibration(tuple(math.radians(v) for v in (1, -2, 0, 3, 0, 0)), (1, -1, 1, 1, -1, 1))
    p = c.save(tmp_path / "cal.json")
    back = Calibration.load(p)
    np.testing.assert_allclose(back.offsets, c.offsets)
    assert back.signs == c.signs
    q = np.array([0.1, -0.2, 0.3, 0.0, 0.5, -0.4])
    np.testing.assert_allclose(c.from_raw(c.to_raw(q)), q)
    (tmp_path / "bad.json").write_text('{"offsets_deg": [0, 0]}')
    with pytest.raises(ValueError, match="bad.json"):
        Calibration.load(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="signs"):
        Calibration((0.0,) * 6, (1, 2, 1, 1, 1, 1))


def test_chain_poses_without_a_camera():
    p = chain_poses(np.zeros(3), 0.1)
    np.testing.assert_allclose(p[:, 0], [0.0, -0.1, -0.2, -0.3], atol=1e-12)
    p = chain_poses(np.array([math.pi / 2, 0, 0]), 0.1)
    assert p[1, 2] == pytest.approx(math.pi / 2)


def test_goal_register_is_the_table_s():
    assert XL430_W250["goal_position"].address == 116 and XL430_W250["present_position"].address == 132
