"""Images of Section 2.1: a bird's-eye RGB camera and a LiDAR scan projected to the ground plane.

Both are ``(size, size, 3)`` uint8 arrays. The camera needs an OpenGL backend (EGL or OSMesa,
from Debian's ``libegl1``/``libegl-mesa0`` or ``libosmesa6``); :func:`rendering_available` says
whether one works, and :class:`~robots.errors.RenderingUnavailable` names what is missing. The
LiDAR uses MuJoCo's ray casting (``mj_multiRay``) and needs no OpenGL.
"""

from __future__ import annotations

import os
from functools import lru_cache
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from robots.errors import RenderingUnavailable

if TYPE_CHECKING:  # pragma: no cover
    from robots.sim.simulation import SnakeSim

__all__ = ["rendering_available", "camera_image", "lidar_scan", "lidar_image", "floor_view"]

_OBSTACLE_GROUPS = np.array([0, 0, 1, 1, 0, 0], dtype=np.uint8)  # walls/obstacles (2) and the target (3)


@lru_cache(maxsize=1)
def rendering_available() -> tuple[bool, str]:
    """(True, backend) when an offscreen OpenGL context can be made, else (False, the reason)."""
    backend = os.environ.get("MUJOCO_GL", "")
    try:
        m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='.1'/></worldbody></mujoco>")
        r = mujoco.Renderer(m, 8, 8)
        r.update_scene(mujoco.MjData(m))
        r.render()
        r.close()
    except Exception as err:  # noqa: BLE001 - any failure means no usable backend
        return False, (
            f"no OpenGL backend for MuJoCo rendering (MUJOCO_GL={backend or 'unset'}): {type(err).__name__}: {err}. "
            "Install Debian's libegl1 and libegl-mesa0 (MUJOCO_GL=egl) or libosmesa6 (MUJOCO_GL=osmesa)."
        )
    return True, backend or "default"


def camera_image(sim: SnakeSim, camera: str = "overhead") -> np.ndarray:
    """The bird's-eye RGB image of the whole arena."""
    ok, why = rendering_available()
    if not ok:
        raise RenderingUnavailable(why)
    size = sim.sensors.image_size
    if sim._renderer is None:
        sim._renderer = mujoco.Renderer(sim.model, size, size)
    sim._renderer.update_scene(sim.data, camera=camera)
    return sim._renderer.render().copy()


def lidar_scan(sim: SnakeSim) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays in the ground plane from the head link's centre: (angles, distances, hit geom ids).

    Distances are -1 where nothing lies within ``sensors.lidar_range``.
    """
    s = sim.sensors
    n = s.lidar_rays
    angles = np.linspace(-np.pi, np.pi, n, endpoint=False)
    vec = np.zeros((n, 3))
    vec[:, 0], vec[:, 1] = np.cos(angles), np.sin(angles)
    pnt = np.array([*sim.data.site_xpos[sim._centres[0], :2], sim.robot.capsule_radius])
    geomid = np.full(n, -1, dtype=np.int32)
    dist = np.full(n, -1.0)
    mujoco.mj_multiRay(sim.model, sim.data, pnt, vec.ravel(), _OBSTACLE_GROUPS, 1, -1, geomid, dist, None, n, s.lidar_range)
    return angles, dist, geomid


def lidar_image(sim: SnakeSim) -> np.ndarray:
    """The LiDAR points projected onto a ground-plane image centred on the head (x right, y up):
    red for obstacles and walls, green for the target, blue for the robot's own link centres."""
    s = sim.sensors
    size = s.image_size
    img = np.zeros((size, size, 3), dtype=np.uint8)
    angles, dist, geomid = lidar_scan(sim)
    centre = sim.data.site_xpos[sim._centres[0], :2]
    scale = (size / 2) / s.lidar_range

    def to_px(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rel = (xy - centre) * scale
        cols = np.floor(size / 2 + rel[:, 0]).astype(int)
        rows = np.floor(size / 2 - rel[:, 1]).astype(int)
        keep = (cols >= 0) & (cols < size) & (rows >= 0) & (rows < size)
        return rows[keep], cols[keep]

    hit = dist >= 0
    pts = centre + dist[hit, None] * np.column_stack([np.cos(angles[hit]), np.sin(angles[hit])])
    target_id = sim.model.geom("target").id
    is_target = geomid[hit] == target_id
    r, c = to_px(pts[~is_target])
    img[r, c, 0] = 255
    r, c = to_px(pts[is_target])
    img[r, c, 1] = 255
    r, c = to_px(sim.data.site_xpos[sim._centres, :2])
    img[r, c, 2] = 255
    return img


def floor_view(sim: SnakeSim, centre: tuple[float, float], height: float = 5.0, size: int = 640,
               fovy: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """A camera straight above ``centre`` (m) at ``height`` (m) with vertical field of view ``fovy``
    (deg): ``(image (size, size, 3) uint8, K)`` where ``K`` maps floor points to pixels through the
    pinhole model, ``[u, v, 1] ~ K [x, y, 1]`` (x to the right, y up the image). Stands in for
    JAW-I's overhead camera; ``K`` gives the floor points a calibration would measure."""
    ok, why = rendering_available()
    if not ok:
        raise RenderingUnavailable(why)
    m = sim.model
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, size)
    m.vis.global_.offheight = max(m.vis.global_.offheight, size)
    saved = float(m.vis.global_.fovy)
    m.vis.global_.fovy = fovy
    try:
        renderer = mujoco.Renderer(m, size, size)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = (centre[0], centre[1], 0.0)
        cam.distance, cam.azimuth, cam.elevation = height, 90.0, -90.0
        option = mujoco.MjvOption()
        option.geomgroup[:] = 1  # the target (group 3) too
        renderer.update_scene(sim.data, camera=cam, scene_option=option)
        image = renderer.render().copy()
        renderer.close()
    finally:
        m.vis.global_.fovy = saved
    f = (size / 2) / np.tan(np.radians(fovy) / 2) / height  # pixels per metre on the floor
    K = np.array([[f, 0.0, size / 2 - f * centre[0]], [0.0, -f, size / 2 + f * centre[1]], [0.0, 0.0, 1.0]])
    return image, K
