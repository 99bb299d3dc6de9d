"""The run loop's guards: NaN and malformed commands never reach the robot, limits hold,
late steps are counted and (when enforced) hold the last safe command, interrupts keep counts."""

import time

import numpy as np
import pytest

from pgm_snake.controllers import make_controller
from pgm_snake.experiments import RunSpec, run_in_simulation
from pgm_snake.loop import LoopStats, run_loop
from robots.sim import SnakeSim


class RecordingSim(SnakeSim):
    def command(self, joint_angles):
        self.sent = [*getattr(self, "sent", []), np.array(joint_angles, dtype=float)]
        super().command(joint_angles)


class Scripted:
    """A controller that returns what a script says at each step."""

    name = "scripted"

    def __init__(self, script):
        self.script, self.k = script, 0

    def reset(self, robot, obs):
        self.n = robot.n_joints

    def act(self, obs):
        out = self.script(self.k, self.n)
        self.k += 1
        return out


def test_nan_wrong_shape_and_out_of_range_commands_are_caught():
    sim = RecordingSim("jaw-i", "open", seed=0)
    bad = {1: lambda n: np.full(n, np.nan), 2: lambda n: np.zeros(n + 1), 3: lambda n: np.full(n, 10.0), 4: lambda n: [np.inf] * n}
    stats = run_loop(sim, Scripted(lambda k, n: bad.get(k, lambda n: np.full(n, 0.1))(n)), seconds=0.1, reset_seed=0)
    assert stats.rejected == 3 and stats.clamped == 1 and stats.steps == 10
    sent = np.stack(sim.sent)
    assert np.all(np.isfinite(sent)) and np.all(np.abs(sent) <= sim.robot.joint_limit)
    np.testing.assert_allclose(sent[1], sent[0])  # NaN: the last safe command again
    np.testing.assert_allclose(sent[3], np.full(sim.n_joints, sim.robot.joint_limit))


def test_late_steps_are_counted_and_hold_the_last_command_when_enforced():
    def slow(k, n):
        if k == 2:
            time.sleep(0.03)
        return np.full(n, 0.05 * k)

    sim = RecordingSim("jaw-i", "open", seed=0)
    stats = run_loop(sim, Scripted(slow), seconds=0.05, reset_seed=0, deadline=0.01, enforce_deadline=True)
    assert stats.late >= 1 and stats.held == stats.late
    np.testing.assert_allclose(sim.sent[2], sim.sent[1])
    sim2 = RecordingSim("jaw-i", "open", seed=0)
    stats2 = run_loop(sim2, Scripted(slow), seconds=0.05, reset_seed=0, deadline=0.01)  # a simulation waits
    assert stats2.late >= 1 and stats2.held == 0
    np.testing.assert_allclose(sim2.sent[2], np.full(6, 0.1))


def test_interrupted_run_writes_a_partial_folder(tmp_path):
    controller = make_controller("serpenoid")
    original = controller.act
    calls = {"n": 0}

    def act(obs):
        calls["n"] += 1
        if calls["n"] == 30:
            raise KeyboardInterrupt
        return original(obs)

    controller.act = act
    with pytest.raises(KeyboardInterrupt):
        run_in_simulation(RunSpec("serpenoid", "open", seed=0, seconds=2), out=tmp_path / "run", controller=controller)
    import json

    config = json.loads((tmp_path / "run" / "config.json").read_text())
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert config["complete"] is False and config["interrupted_at"] > 0
    assert metrics["interrupted"] is True and metrics["steps"] == 29
    assert {"trajectory.npz", "metrics.json", "config.json"} == {p.name for p in (tmp_path / "run").iterdir()}  # no plots: it ends at once
    assert not list((tmp_path / "run").glob("*.tmp*"))


def test_loop_rejects_bad_durations_and_keeps_stats():
    with pytest.raises(ValueError, match="seconds"):
        run_loop(SnakeSim("jaw-i", "open", seed=0), make_controller("serpenoid"), seconds=float("nan"))
    stats = LoopStats()
    run_loop(SnakeSim("jaw-i", "open", seed=0), make_controller("serpenoid"), seconds=0.2, stats=stats)
    s = stats.summary()
    assert s["steps"] == 20 and s["compute_ms_median"] >= 0 and s["realtime_factor"] > 0
