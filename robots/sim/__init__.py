"""The MuJoCo simulation: generated N-link snakes, the thesis's scenes, sensors, metrics, gymnasium.

Importing this package picks a headless OpenGL backend (EGL) for camera images when none is
set and there is no display; physics needs no OpenGL.
"""

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from robots.sim.env import ENV_ID, SnakeNavEnv, register  # noqa: E402
from robots.sim.presets import PRESETS, RobotPreset, make_robot  # noqa: E402
from robots.sim.scenes import Scene, load_scene, scene_names  # noqa: E402
from robots.sim.simulation import SensorConfig, SnakeSim, Trajectory  # noqa: E402

register()

__all__ = ["PRESETS", "RobotPreset", "make_robot", "Scene", "load_scene", "scene_names", "SensorConfig", "SnakeSim", "Trajectory", "ENV_ID", "SnakeNavEnv"]
