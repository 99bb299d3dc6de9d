"""The obstacle ablation: a controller run with the obstacles hidden from it (the physics keeps
them), and the collisions seen / hidden with a bootstrap interval."""

import math

import pytest

from pgm_snake.controllers import make_controller
from pgm_snake.experiments import ObstaclesHidden, RunSpec, collision_ratio, compare, run_in_simulation


class Recorder:
    """Wraps a real controller and records how many obstacles each observation it gets holds."""

    def __init__(self, inner):
        self.inner, self.seen = inner, []

    def reset(self, robot, observation):
        self.seen.append(len(observation.obstacles))
        self.inner.reset(robot, observation)

    def act(self, observation):
        self.seen.append(len(observation.obstacles))
        return self.inner.act(observation)

    def __getattr__(self, name):
        return getattr(self.inner, name)


@pytest.mark.parametrize("hidden", [False, True])
def test_hidden_obstacles_never_reach_the_controller_but_stay_in_the_physics(hidden):
    rec = Recorder(make_controller("pfc", particles=50))
    spec = RunSpec("pfc", "peg-array", seed=0, seconds=8.0, hide_obstacles=hidden)  # the pegs come within sensing range
    m = run_in_simulation(spec, controller=ObstaclesHidden(rec) if hidden else rec)
    assert rec.seen and (max(rec.seen) == 0) == hidden
    assert m["duration"] > 1.0  # the run happened, in a scene that has obstacles
    assert "obstacles-hidden" in spec.label() if hidden else "hidden" not in spec.label()


def test_collision_ratio_and_its_interval():
    r = collision_ratio([0, 1, 0, 1, 0, 0], [3, 2, 4, 3, 2, 3])
    assert r["ratio"] == pytest.approx(2 / 17) and r["low"] <= r["ratio"] <= r["high"] and r["n"] == 6
    assert math.isnan(collision_ratio([1, 1], [0, 0])["ratio"])  # no collision when blind: no ratio
    assert collision_ratio([1, None], [2, 2])["n"] == 1


def test_compare_with_ablation_reports_the_ratio(tmp_path):
    _, rows = compare(["pfc"], "peg-array", seeds=2, seconds=2.0, out=tmp_path / "cmp", progress=False, ablate=True)
    (row,) = rows
    assert set(row["collisions_seen_over_hidden"]) == {"ratio", "low", "high", "n"}
    assert row["obstacles_hidden"]["success"]["n"] == 2
    assert "seen / hidden" in (tmp_path / "cmp" / "table.md").read_text()


def test_a_run_records_the_amplitude_its_controller_commanded():
    ctl = make_controller("cenbc", particles=40)
    m = run_in_simulation(RunSpec("cenbc", "peg-array", seed=1, seconds=1.5, particles=40), controller=ctl)
    amplitudes = [shape[:, 0].mean() for _, shape in ctl.history]
    assert len(amplitudes) >= 10 and m["mean_amplitude"] == pytest.approx(sum(amplitudes) / len(amplitudes))
    assert ctl.gait.min_amplitude <= m["mean_amplitude"] <= ctl.gait.max_amplitude
    assert run_in_simulation(RunSpec("serpenoid", "open", seconds=0.5))["mean_amplitude"] == 0.6  # the open-loop gait keeps its own
