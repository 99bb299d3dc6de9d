import math

import numpy as np
import pytest

from robots.gaits import serpenoid
from robots.sim import SnakeSim, load_scene
from robots.sim.metrics import collision_onsets, compute_metrics, path_rmse, reference_path
from robots.sim.scenes import parse_scene


def test_collision_onsets_count_transitions_per_object():
    contact = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [1, 1], [0, 0]], dtype=bool)
    assert collision_onsets(contact) == 3  # object 0: two onsets, object 1: one
    assert collision_onsets(np.zeros((0, 0), dtype=bool)) == 0
    # object 0 resumes after a one-step gap: merged with merge_steps >= 1, not with 0
    assert collision_onsets(contact, merge_steps=1) == 2
    assert collision_onsets(contact, merge_steps=5) == 2


def test_collision_merging_agrees_with_a_loop_over_gaps():
    rng = np.random.default_rng(3)
    for _ in range(50):
        c = rng.random((40, 3)) < 0.3
        for gap in (0, 1, 2, 4):
            expected = 0
            for j in range(3):
                last_on = None
                for t in range(40):
                    if c[t, j]:
                        if last_on is None or t - last_on - 1 > gap:
                            expected += 1
                        last_on = t
            assert collision_onsets(c, merge_steps=gap) == expected


def test_path_rmse_exact_on_a_line():
    ref = np.array([[0.0, 0.0], [10.0, 0.0]])
    path = np.array([[1.0, 1.0], [2.0, -1.0], [3.0, 3.0]])
    assert path_rmse(path, ref) == pytest.approx(math.sqrt((1 + 1 + 9) / 3))
    assert path_rmse(ref, ref) == 0.0


def test_reference_path_reaches_the_target_around_an_obstacle():
    scene = load_scene("train-1")
    path = reference_path(scene)
    assert np.linalg.norm(path[-1] - scene.target.position) <= scene.target.radius + 0.03
    (o,) = scene.obstacles
    assert np.min(np.linalg.norm(path - o.position, axis=1)) > o.radius


def test_metrics_of_a_short_run():
    sim = SnakeSim("acm-r5", "train-1", seed=0)
    for _ in range(300):
        sim.command(serpenoid(sim.time, 0.6, 0.0, sim.n_joints))
        sim.advance()
    m = compute_metrics(sim.trajectory, sim.scene)
    assert m.duration == pytest.approx(3.0)
    assert m.gait_cycles == pytest.approx(1.5)  # omega = pi: a cycle every 2 s
    assert m.path_length > 0.5 and m.mean_head_speed == pytest.approx(m.path_length / 3.0)
    assert 0 < m.mean_abs_torque <= m.peak_abs_torque <= sim.robot.max_torque + 1e-9
    assert m.energy > 0 and m.rmse_to_reference is not None and not m.success
    assert set(m.as_dict()) >= {"unexpected_collisions", "time_to_target", "success"}


def test_success_and_collisions_are_detected():
    scene = parse_scene({"arena": [6, 6], "start": {"position": [0, 0]}, "target": {"position": [0.05, 0.0], "radius": 0.3},
                         "obstacles": [{"name": "block", "position": [-0.3, 0.12], "radius": 0.05}]})
    sim = SnakeSim("jaw-i", scene, seed=0)
    for _ in range(200):
        sim.command(serpenoid(sim.time, 0.8, 0.0, sim.n_joints))
        sim.advance()
    m = compute_metrics(sim.trajectory, scene)
    assert m.success and m.time_to_target == 0.0
    assert m.unexpected_collisions >= 1
