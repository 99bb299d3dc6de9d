"""The overhead-camera tag detector on frames rendered by the simulation (same tag colours as
JAW-I's), its error measured against the simulation's ground truth."""

import math

import numpy as np
import pytest

from robots.gaits import serpenoid
from robots.jaw_i.camera import CameraError, TagCamera, TagDetector
from robots.sim import SnakeSim
from robots.sim.rendering import floor_view, rendering_available

ok, why = rendering_available()
pytestmark = pytest.mark.skipif(not ok, reason=f"camera frames need OpenGL: {why}")

CENTRE = (-0.15, 0.0)
FLOOR = np.array([[-1.0, -0.8], [0.8, -0.8], [0.8, 0.8], [-1.0, 0.8], [0.0, 0.3]])


def calibrated(K):
    px = np.column_stack([FLOOR, np.ones(len(FLOOR))]) @ K.T
    return TagDetector.calibrate(px[:, :2] / px[:, 2:], FLOOR, n_links=7, link_length=0.075)


def test_link_poses_and_objects_within_a_centimetre_of_the_truth():
    sim = SnakeSim("jaw-i", "desk", seed=0)
    errors, yaw_errors = [], []
    for _ in range(4):
        for _ in range(40):
            sim.command(serpenoid(sim.time, 0.6, 0.0, 6))
            sim.advance()
        image, K = floor_view(sim, CENTRE, height=6.0)
        poses, objects = calibrated(K).detect_image(image)
        truth = sim.observe().link_poses
        assert poses is not None
        errors.append(np.linalg.norm(poses[:, :2] - truth[:, :2], axis=1).max())
        yaw_errors.append(np.abs(np.angle(np.exp(1j * (poses[:, 2] - truth[:, 2])))).max())
        (target,) = [o for o in objects if o.kind == "target"]
        assert np.linalg.norm(target.position - [0.7, 0.1]) < 0.01 and target.radius == pytest.approx(0.08, rel=0.1)
        for o in objects:
            if o.kind == "obstacle":
                near = min(np.linalg.norm(o.position - ob.position) for ob in sim.scene.obstacles)
                assert near < 0.01 and o.radius == pytest.approx(0.02, rel=0.3) and o.near_links
    assert max(errors) < 0.01  # metres
    assert max(yaw_errors) < math.radians(25)  # central differences across bent joints


def test_a_frame_without_the_head_tag_gives_no_pose_and_bad_calibrations_are_refused():
    sim = SnakeSim("jaw-i", "desk", seed=0)
    image, K = floor_view(sim, CENTRE, height=6.0)
    det = calibrated(K)
    px = K @ np.array([*sim.observe().link_poses[0, :2], 1.0])
    u, v = (px[:2] / px[2]).round().astype(int)
    covered = image.copy()
    covered[v - 6: v + 7, u - 6: u + 7] = 128  # grey over the yellow tag
    poses, objects = det.detect_image(covered)
    assert poses is None and any(o.kind == "target" for o in objects)
    with pytest.raises(ValueError, match="n >= 4"):
        TagDetector.calibrate(FLOOR[:3], FLOOR[:3], n_links=7, link_length=0.075)
    with pytest.raises(CameraError, match="RGB frame"):
        det.detect_image(np.zeros((10, 10)))


def test_tag_camera_reads_a_video_file(tmp_path):
    import cv2

    sim = SnakeSim("jaw-i", "desk", seed=0)
    path = str(tmp_path / "frames.avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 10, (640, 640))
    for _ in range(3):
        image, K = floor_view(sim, CENTRE, height=6.0)
        writer.write(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        for _ in range(10):
            sim.command(serpenoid(sim.time, 0.6, 0.0, 6))
            sim.advance()
    writer.release()
    cam = TagCamera(path, calibrated(K))
    poses, objects = cam.detect()
    assert poses.shape == (7, 3) and any(o.kind == "target" for o in objects)
    cam.detect()
    cam.detect()
    with pytest.raises(CameraError, match="no frame"):
        cam.detect()
    cam.close()
    with pytest.raises(CameraError, match="does not open"):
        TagCamera(str(tmp_path / "missing.avi"), calibrated(K))
