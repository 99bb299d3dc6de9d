import numpy as np
import pytest

from robots.errors import RenderingUnavailable
from robots.sim import SensorConfig, SnakeSim, load_scene
from robots.sim.rendering import camera_image, lidar_image, lidar_scan, rendering_available


def test_lidar_sees_the_obstacle_at_the_right_range():
    sim = SnakeSim("acm-r5", "train-1", seed=None, sensors=SensorConfig(lidar_rays=720, lidar_range=3.0))
    (o,) = load_scene("train-1").obstacles
    angles, dist, _ = lidar_scan(sim)
    head = sim.data.site_xpos[sim._centres[0], :2]
    rel = np.asarray(o.position) - head
    k = np.argmin(np.abs(np.angle(np.exp(1j * (angles - np.arctan2(rel[1], rel[0]))))))
    assert dist[k] == pytest.approx(np.linalg.norm(rel) - o.radius, abs=0.01)
    img = lidar_image(sim)
    assert img.shape == (128, 128, 3) and img.dtype == np.uint8
    assert img[..., 0].any() and img[..., 2].any()


def test_camera_image_or_an_honest_skip():
    ok, why = rendering_available()
    if not ok:
        with pytest.raises(RenderingUnavailable, match="OpenGL"):
            camera_image(SnakeSim("jaw-i", "open", seed=0))
        pytest.skip(why)
    sim = SnakeSim("acm-r5", "peg-array", seed=0, sensors=SensorConfig(images=("camera", "lidar")))
    obs = sim.observe()
    img = obs.images["camera"]
    assert img.shape == (128, 128, 3) and img.dtype == np.uint8
    assert img.std() > 5  # a scene, not a blank frame
    blue = (img[..., 2] > 150) & (img[..., 0] < 100)
    assert blue.any()  # the obstacles are blue


def test_images_are_made_every_image_period():
    sim = SnakeSim("acm-r5", "train-1", seed=0, sensors=SensorConfig(images=("lidar",), image_period=0.05))
    try:
        last = sim.reset(0).images["lidar"]  # made at t = 0
        fresh = []
        for step in range(1, 13):  # 10 ms steps: new images at 0.05 and 0.10 s, the latest carried between
            sim.advance()
            image = sim.observe().images["lidar"]
            if image is not last:
                fresh.append(step)
            last = image
        assert fresh == [5, 10], fresh
    finally:
        sim.close()
    with pytest.raises(ValueError, match="image_period"):
        SensorConfig(image_period=-1.0)
