"""The simulation against physical expectations: the serpenoid gait moves the robot forward,
an offset steers it, lateral slip is small; every scene steps cleanly; seeds repeat."""

import numpy as np
import pytest

from robots import Robot
from robots.errors import SceneError
from robots.gaits import serpenoid
from robots.sim import PRESETS, SensorConfig, SnakeSim, load_scene, scene_names
from robots.sim.metrics import lateral_slip_ratio


def run_gait(robot, scene="open", seconds=6.0, offset=0.0, amplitude=0.6, seed=0, **kw):
    sim = SnakeSim(robot, scene, seed=seed, **kw)
    for _ in range(round(seconds / sim.control_period)):
        sim.command(serpenoid(sim.time, amplitude, offset, sim.n_joints))
        sim.advance()
    return sim


def body_heading(xy):
    axis = xy[:, 0] - xy[:, -1]
    return np.unwrap(np.arctan2(axis[:, 1], axis[:, 0]))


@pytest.mark.parametrize("robot", sorted(PRESETS))
def test_serpenoid_moves_forward_with_small_lateral_slip(robot):
    sim = run_gait(robot)
    a = sim.trajectory.arrays()
    xy = a["link_xy"]
    heading = sim.scene.start[2]
    disp = xy[-1].mean(axis=0) - xy[0].mean(axis=0)
    forward = disp @ np.array([np.cos(heading), np.sin(heading)])
    body = sim.robot.n_links * sim.robot.link_length
    assert forward > 0.5 * body, f"{robot} moved {forward:.2f} m forward in 6 s"
    assert lateral_slip_ratio(xy, a["time"]) < 0.3


@pytest.mark.parametrize("robot", sorted(PRESETS))
def test_offset_steers_clockwise_when_positive(robot):
    straight = body_heading(run_gait(robot, seconds=4.0).trajectory.arrays()["link_xy"])
    right = body_heading(run_gait(robot, seconds=4.0, offset=0.1).trajectory.arrays()["link_xy"])
    left = body_heading(run_gait(robot, seconds=4.0, offset=-0.1).trajectory.arrays()["link_xy"])
    turn = lambda h: h[-100:].mean() - h[:100].mean()  # noqa: E731
    assert turn(right) < -0.3 < 0.3 < turn(left)
    assert abs(turn(straight)) < 0.3


@pytest.mark.parametrize("robot", sorted(PRESETS))
@pytest.mark.parametrize("scene", scene_names())
def test_every_scene_steps_five_seconds_without_warnings(robot, scene):
    sim = run_gait(robot, scene, seconds=5.0, seed=1)
    assert sim.warnings() == {}
    assert np.all(np.isfinite(sim.data.qpos))


def test_same_seed_same_trajectory():
    a = run_gait("jaw-i", "random", seconds=2.0, seed=5).trajectory.arrays()["link_xy"]
    b = run_gait("jaw-i", "random", seconds=2.0, seed=5).trajectory.arrays()["link_xy"]
    c = run_gait("jaw-i", "random", seconds=2.0, seed=6).trajectory.arrays()["link_xy"]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_robot_protocol_and_commands():
    sim = SnakeSim("jaw-i", "open", seed=0)
    assert isinstance(sim, Robot)
    assert sim.joint_limits.shape == (6, 2) and sim.control_period == 0.01
    with pytest.raises(ValueError, match="non-finite"):
        sim.command(np.array([0, 0, np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="needs 6 joint angles"):
        sim.command(np.zeros(5))
    sim.command(np.full(6, 10.0))
    assert sim.clamped_commands == 1
    np.testing.assert_allclose(sim.data.ctrl, np.pi)


def test_a_robot_that_does_not_fit_is_named():
    with pytest.raises(SceneError, match="does not fit behind its start pose"):
        SnakeSim("acm-r5", "open", seed=0, n_joints=16)


def test_target_moves_on_schedule(tmp_path):
    import json

    path = tmp_path / "moving.json"
    path.write_text(json.dumps({"arena": [4, 4], "start": {"position": [0, 0]},
                                "target": {"position": [1, 1], "shifts": [{"time": 0.05, "position": [-1, 1.5]}]}}))
    sim = SnakeSim("jaw-i", path, seed=0)
    for _ in range(6):
        sim.advance()
    (target,) = sim.observe().targets
    np.testing.assert_allclose(target.position, [-1, 1.5])


def test_detections_name_the_links_near_each_object():
    sim = SnakeSim("acm-r5", "train-1", seed=0, sensors=SensorConfig(sensing_radius=0.3))
    obs = sim.observe()
    (target,) = obs.targets
    assert target.near_links == ()  # far, but the target is always visible
    head = obs.link_poses[0, :2]
    scene = load_scene("train-1", seed=0)
    (o,) = scene.obstacles
    expected = np.linalg.norm(obs.link_poses[:, :2] - o.position, axis=1) - o.radius <= 0.3
    found = {d.name: d.near_links for d in obs.obstacles}
    assert found.get("obstacle", ()) == tuple(np.flatnonzero(expected))
    assert np.linalg.norm(head - o.position) > 0


def test_sensor_noise_delay_and_dropout():
    clean = SnakeSim("jaw-i", "open", seed=0)
    noisy = SnakeSim("jaw-i", "open", seed=0, sensors=SensorConfig(joint_noise=0.05, position_noise=0.01))
    for sim in (clean, noisy):
        for _ in range(20):
            sim.command(serpenoid(sim.time, 0.5, 0, 6))
            sim.advance()
    d = noisy.observe().joint_angles - clean.observe().joint_angles
    assert 0.01 < np.std(d) < 0.15

    delayed = SnakeSim("jaw-i", "open", seed=0, sensors=SensorConfig(delay_steps=3))
    times = []
    for _ in range(6):
        delayed.advance()
        times.append(delayed.observe().time)
    np.testing.assert_allclose(times[3:], [0.01, 0.02, 0.03], atol=1e-9)

    lossy = SnakeSim("jaw-i", "open", seed=0, sensors=SensorConfig(dropout=0.5))
    flags = []
    for _ in range(200):
        lossy.advance()
        obs = lossy.observe()
        flags.append(obs.dropped)
        assert np.all(np.isfinite(obs.joint_angles))
    assert 0.3 < np.mean(flags) < 0.7
    with pytest.raises(ValueError, match="dropout"):
        SensorConfig(dropout=1.5)
    with pytest.raises(ValueError, match="unknown image"):
        SensorConfig(images=("sonar",))


def test_the_links_touching_an_obstacle_agree_with_the_recorded_contacts():
    """touching_links (the learned stimulus's labels) names a link exactly when the robot touches an
    obstacle, and the link touching it is one of the nearest to it."""
    sim = SnakeSim("acm-r5", "train-pegs", seed=0)
    touched = 0
    for _ in range(round(10.0 / sim.control_period)):
        sim.command(serpenoid(sim.time, 0.6, 0.1, sim.n_joints))
        sim.advance()
        links = sim.touching_links()
        obstacles = {n for n in sim.trajectory.contacts[-1] if n.startswith("obstacle:")}
        assert links.shape == (sim.robot.n_links,)
        assert bool(links.any()) == bool(obstacles)
        pairs = sim.touching_pairs()  # which link touches what: the same objects, the same links
        assert {o for _, o in pairs} == set(sim.trajectory.contacts[-1])
        assert {k for k, o in pairs if o.startswith("obstacle:")} == set(np.flatnonzero(links).tolist())
        if links.any():
            touched += 1
            xy = sim.trajectory.link_xy[-1]
            for k in np.flatnonzero(links):
                gaps = [np.linalg.norm(xy[k] - np.asarray(o.position[:2])) - o.radius for o in sim.scene.obstacles]
                assert min(gaps) < sim.robot.link_length  # within a link length of an obstacle's edge
    assert touched > 0  # the gait runs into the pegs


def test_a_fork_steps_as_the_simulation_would_and_leaves_it_as_it_was():
    sim = SnakeSim("acm-r5", "peg-array", seed=3, sensors=SensorConfig(joint_noise=0.05, delay_steps=2))
    n = sim.n_joints
    rng = np.random.default_rng(7)
    shapes = rng.uniform([0.2, -0.4], [0.6, 0.4], (3, 2))

    def drive(s, steps, shape):
        for _ in range(steps):
            s.command(serpenoid(s.time + s.control_period, np.full(n, shape[0]), np.full(n, shape[1]), n))
            s.advance()

    drive(sim, 120, shapes[0])
    before = (sim.time, sim.trajectory.steps(), sim.data.qpos.copy())
    fork = sim.fork()
    drive(fork, 150, shapes[1])
    assert (sim.time, sim.trajectory.steps()) == before[:2] and np.array_equal(sim.data.qpos, before[2])
    assert fork.trajectory.steps() == 150 and fork.observe().joint_angles.shape == (n,)
    drive(sim, 150, shapes[1])
    assert np.array_equal(sim.trajectory.link_xy[-1], fork.trajectory.link_xy[-1])
    assert sim.trajectory.contacts[-150:] == fork.trajectory.contacts
    np.testing.assert_array_equal(fork.observe().joint_angles, sim.data.sensordata[sim._qpos])  # the fork senses without noise


def test_walls_are_sensed_as_their_nearest_points_only_when_asked():
    """SensorConfig(walls=True): each wall within sensing radius of a link's centre is reported as
    the point of its centre line nearest to that link, an obstacle of half its thickness; by
    default the walls are physics only (none of the observation's obstacles is a wall)."""
    plain = SnakeSim("acm-r5", "corridor", seed=0)
    assert not any(o.name.startswith("wall:") for o in plain.reset(0).obstacles)
    sim = SnakeSim("acm-r5", "corridor", seed=0, sensors=SensorConfig(walls=True, sensing_radius=0.6))
    obs = sim.reset(0)
    walls = [o for o in obs.obstacles if o.name.startswith("wall:")]
    north = {w.start[1] for w in sim.scene.walls if w.name == "north"}.pop()
    thickness = {w.thickness for w in sim.scene.walls if w.name == "north"}.pop()
    centres = obs.link_poses[:, :2]
    expected = [i for i, c in enumerate(centres) if abs(north - c[1]) - thickness / 2 <= 0.6]
    got = sorted(int(o.name.rsplit("@", 1)[1]) for o in walls if o.name.startswith("wall:north@"))
    assert got == expected and got  # the corridor's north wall is 0.6 m off the start line
    for o in walls:
        if o.name.startswith("wall:north@"):
            i = int(o.name.rsplit("@", 1)[1])
            np.testing.assert_allclose(o.position, [centres[i, 0], north], atol=1e-9)  # straight across from the link
            assert o.radius == thickness / 2 and o.near_links == (i,) and not o.movable
    with pytest.raises(ValueError, match="walls must be True or False"):
        SensorConfig(walls="yes")


def test_sensed_walls_are_each_walls_nearest_point_to_each_near_link_at_drawn_geometry():
    """The walls sensed at once (one array over the walls within reach of the links' box) against
    the point-to-segment distance worked out wall by wall, link by link, at drawn walls (oblique
    ones and points), link centres (spread out, or bunched where most walls are out of reach) and
    radii."""
    from types import SimpleNamespace

    from robots.sim.scenes import Wall
    from robots.sim.simulation import SnakeSim

    rng = np.random.default_rng(3)
    for trial in range(50):
        walls = []
        for k in range(int(rng.integers(1, 6))):
            a = rng.uniform(-2, 2, 2)
            b = a if k == 0 and trial % 5 == 0 else rng.uniform(-2, 2, 2)  # now and then a wall of zero length
            walls.append(Wall(f"w{k}", tuple(a), tuple(b), thickness=float(rng.uniform(0.01, 0.2))))
        holder = SimpleNamespace(scene=SimpleNamespace(walls=tuple(walls)))
        n_links = int(rng.integers(1, 12))
        if trial % 2:  # links spread over the walls' span, or a body bunched up somewhere (most walls then out of reach)
            centres = rng.uniform(-2.5, 2.5, (n_links, 2))
        else:
            centres = rng.uniform(-4, 4, 2) + rng.uniform(-0.5, 0.5, (n_links, 2))
        radius = float(rng.uniform(0.1, 1.5)) if trial % 4 else float(rng.uniform(0.01, 0.2))
        got = SnakeSim._sensed_walls(holder, centres, radius)
        want = []
        for w in walls:
            a, b = np.array(w.start), np.array(w.end)
            for i, c in enumerate(centres):
                L2 = float((b - a) @ (b - a))
                t = 0.0 if L2 < 1e-12 else min(max(float((c - a) @ (b - a)) / L2, 0.0), 1.0)
                p = a + t * (b - a)
                if np.hypot(*(c - p)) - w.thickness / 2 <= radius:
                    want.append((f"wall:{w.name}@{i}", p, w.thickness / 2))
        assert [o.name for o in got] == [n for n, _, _ in want]
        for o, (_, p, r) in zip(got, want, strict=True):
            np.testing.assert_allclose(o.position, p, atol=1e-9)
            assert o.radius == pytest.approx(r) and o.kind == "obstacle"
