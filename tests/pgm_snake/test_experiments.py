"""Summaries: the confidence intervals against their textbook formulas."""

import json
import math

import numpy as np
import pytest
from scipy import stats

from pgm_snake.experiments import format_table, summarise


def test_means_and_intervals_match_students_t_and_wilson():
    runs = [{"controller": "a", "success": s, "gait_cycles": c, "unexpected_collisions": k, "time_to_target": t,
             "path_length": 1.0, "rmse_to_reference": None, "compute_ms_mean": 0.1, "realtime_factor": 10.0}
            for s, c, t, k in [(True, 3.0, 5.0, 1), (True, 5.0, 7.0, 1), (False, 10.0, None, 9), (True, 6.0, 6.0, 1)]]
    (row,) = summarise(runs)
    c = row["gait_cycles"]
    v = [3.0, 5.0, 10.0, 6.0]
    mean = sum(v) / 4
    sd = math.sqrt(sum((x - mean) ** 2 for x in v) / 3)
    assert c["mean"] == pytest.approx(mean) and c["ci95"] == pytest.approx(stats.t.ppf(0.975, 3) * sd / 2)
    assert row["time_to_target"]["n"] == 3 and row["time_to_target"]["mean"] == pytest.approx(6.0)
    assert row["rmse_to_reference"]["n"] == 0
    p, n, z = 0.75, 4, 1.959964
    wilson = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert row["success"]["mean"] == 0.75 and row["success"]["ci95"] == pytest.approx(wilson)
    assert row["unexpected_collisions"]["mean"] == 3.0  # all runs: (1 + 1 + 9 + 1) / 4
    assert row["collisions_successful"] == {"mean": 1.0, "ci95": 0.0, "n": 3}  # the failed run left out
    table = format_table([row])
    assert "| a | 4 | 75% ± " in table and "| - |" in table


def test_a_run_takes_the_robot_s_joints_and_earlier_stores_stay_valid(tmp_path):
    """RunSpec(joints=N) simulates the preset with N joints (a policy trained at that size runs on
    it); a spec at the default keeps the stored form it had before the field existed."""
    from dataclasses import asdict

    from pgm_snake.experiments import RunSpec, _spec_record, run_in_simulation

    m = run_in_simulation(RunSpec("serpenoid", "train-2", robot="acm-r5", seed=1, seconds=0.3, joints=5), out=tmp_path / "run")
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["joints"] == 5 and m["duration"] == pytest.approx(0.3, abs=0.02)
    assert len(np.load(tmp_path / "run" / "trajectory.npz")["joint_angles"][0]) == 5
    assert "joints5" in RunSpec("serpenoid", joints=5).label() and "joints" not in RunSpec("serpenoid").label()
    plain = RunSpec("serpenoid")
    assert _spec_record(plain) == {k: v for k, v in asdict(plain).items() if k != "joints"}
    with pytest.raises(ValueError, match="joints"):
        RunSpec("serpenoid", joints=0).robot_spec()


def test_a_run_senses_the_walls_unless_asked_not_to_and_earlier_stores_stay_valid():
    """RunSpec() gives the controller the corridor's walls as obstacles (their nearest points to
    the links); with sense_walls=False the walls are physics only. A spec with the walls
    unsensed, as every run was before the default, keeps its stored form."""
    from pgm_snake.experiments import RunSpec, _spec_record, run_in_simulation

    def sensed(spec: RunSpec) -> set[str]:
        names: set[str] = set()
        run_in_simulation(spec, on_step=lambda robot, step, obs: names.update(o.name for o in obs.objects))
        return names

    walls = RunSpec("pfc", "corridor", seconds=0.3, particles=30)
    assert walls.sense_walls is True
    assert {n.split("@")[0] for n in sensed(walls) if n.startswith("wall:")} == {"wall:north", "wall:south"}
    unsensed = RunSpec("pfc", "corridor", seconds=0.3, particles=30, sense_walls=False)
    assert not any(n.startswith("wall:") for n in sensed(unsensed))
    from robots.sim import SensorConfig  # the spec decides, whatever sensors are handed in

    names: set[str] = set()
    run_in_simulation(unsensed, sensors=SensorConfig(walls=True), on_step=lambda robot, step, obs: names.update(o.name for o in obs.objects))
    assert not any(n.startswith("wall:") for n in names)
    assert "walls-unsensed" in unsensed.label() and "walls" not in walls.label()
    assert _spec_record(walls)["sense_walls"] is True and "sense_walls" not in _spec_record(unsensed)
