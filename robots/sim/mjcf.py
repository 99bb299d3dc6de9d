"""MJCF for the snake and its scenes, generated from a small template in a loop.

The snake is a chain of capsules along the body axis joined by yaw hinges (as dm_control's
swimmer builds its bodies). The head carries a free joint. Each joint is a ``<position>``
servo with the preset's stiffness, torque limit and armature. The passive wheels are modelled
by anisotropic sliding friction: one ``<contact><pair>`` per link with the floor, whose first
friction coefficient acts along the capsule and the second across it (the capsule-plane
contact frame is aligned with the capsule). Links do not touch the floor through the default
collision filter (``contype``/``conaffinity``), only through these pairs.

Collision bits: floor 1; robot 2; walls and obstacles 3 (they touch both).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

from robots.sim.presets import RobotPreset
from robots.sim.scenes import Scene

__all__ = ["robot_element", "scene_xml", "write_menagerie_folder", "link_body", "joint_name", "actuator_name"]

ROBOT_RGBA = "0.4 0.4 0.43 1"  # the links are grey; each carries a coloured tag on top
HEAD_RGBA = "0.95 0.85 0.1 1"  # tags: a yellow head, green body links, as JAW-I's (Section 2.2.1)
BODY_TAG_RGBA = "0.2 0.75 0.25 1"
TARGET_RGBA = "0.9 0.1 0.1 1"
OBSTACLE_RGBA = "0.15 0.3 0.9 1"
WALL_RGBA = "0.55 0.55 0.6 1"


def link_body(i: int) -> str:
    return f"link{i}"


def joint_name(i: int) -> str:
    """Joint ``i`` (1-based, from the head) sits between links ``i-1`` and ``i``."""
    return f"joint{i}"


def actuator_name(i: int) -> str:
    return f"servo{i}"


def _f(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def robot_element(robot: RobotPreset, start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> tuple[ET.Element, ET.Element, ET.Element, ET.Element]:
    """(default, body, actuator, sensor) elements of the snake with its head at ``start``."""
    r = robot.capsule_radius
    L = robot.link_length
    default = ET.Element("default")
    cls = ET.SubElement(default, "default", {"class": "snake"})
    ET.SubElement(cls, "joint", {
        "type": "hinge", "axis": "0 0 1", "limited": "true", "range": _f(-robot.joint_limit, robot.joint_limit),
        "damping": _f(robot.joint_damping), "armature": _f(robot.armature),
    })
    ET.SubElement(cls, "geom", {"type": "capsule", "size": _f(r), "contype": "2", "conaffinity": "2", "group": "1",
                                "rgba": ROBOT_RGBA, "friction": "0.5 0.005 0.0001"})
    ET.SubElement(cls, "position", {"kp": _f(robot.kp), "forcelimited": "true",
                                    "forcerange": _f(-robot.max_torque, robot.max_torque),
                                    "ctrllimited": "true", "ctrlrange": _f(-robot.joint_limit, robot.joint_limit)})

    x, y, heading = start
    root = ET.Element("body", {"name": link_body(0), "pos": _f(x, y, r + 1e-3), "euler": _f(0, 0, heading),
                               "childclass": "snake"})
    ET.SubElement(root, "freejoint", {"name": "root"})
    parent = root
    mass = robot.total_link_mass
    for i in range(robot.n_links):
        body = parent if i == 0 else ET.SubElement(parent, "body", {"name": link_body(i), "pos": _f(-L, 0, 0)})
        if i > 0:
            ET.SubElement(body, "joint", {"name": joint_name(i)})
        geom = {"name": f"{link_body(i)}_geom", "fromto": _f(-r, 0, 0, -L + r, 0, 0)}
        if robot.link_inertia is not None:
            izz = robot.link_inertia
            ixx = mass * r * r / 2
            ET.SubElement(body, "inertial", {"pos": _f(-L / 2, 0, 0), "mass": _f(mass), "diaginertia": _f(ixx, izz, izz)})
            geom["mass"] = "0"
        else:
            geom["mass"] = _f(mass)
        ET.SubElement(body, "geom", geom)
        ET.SubElement(body, "geom", {"name": f"{link_body(i)}_tag", "type": "cylinder", "size": _f(0.7 * r, 0.002),
                                     "pos": _f(-L / 2, 0, r + 0.002), "contype": "0", "conaffinity": "0", "mass": "0",
                                     "rgba": HEAD_RGBA if i == 0 else BODY_TAG_RGBA})
        ET.SubElement(body, "site", {"name": f"{link_body(i)}_centre", "pos": _f(-L / 2, 0, 0), "size": _f(r / 4),
                                     "rgba": "0 0 0 0", "group": "4"})
        parent = body
    actuator = ET.Element("actuator")
    sensor = ET.Element("sensor")
    for i in range(1, robot.n_links):
        ET.SubElement(actuator, "position", {"name": actuator_name(i), "joint": joint_name(i), "class": "snake"})
        ET.SubElement(sensor, "jointpos", {"name": f"{joint_name(i)}_pos", "joint": joint_name(i)})
        ET.SubElement(sensor, "jointvel", {"name": f"{joint_name(i)}_vel", "joint": joint_name(i)})
        ET.SubElement(sensor, "actuatorfrc", {"name": f"{actuator_name(i)}_torque", "actuator": actuator_name(i)})
    return default, root, actuator, sensor


def _friction_pairs(robot: RobotPreset) -> ET.Element:
    contact = ET.Element("contact")
    for i in range(robot.n_links):
        ET.SubElement(contact, "pair", {
            "geom1": "floor", "geom2": f"{link_body(i)}_geom", "condim": "3",
            "friction": _f(robot.friction_along, robot.friction_across, 0.005, 0.0001, 0.0001),
        })
    return contact


def _floor_and_light(world: ET.Element, half: tuple[float, float]) -> None:
    ET.SubElement(world, "light", {"name": "sun", "pos": "0 0 6", "dir": "0 0 -1", "directional": "true"})
    ET.SubElement(world, "geom", {"name": "floor", "type": "plane", "size": _f(half[0] + 1, half[1] + 1, 0.1),
                                  "material": "grid", "contype": "1", "conaffinity": "1", "group": "0"})


def _assets(root: ET.Element) -> None:
    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", {"name": "grid", "type": "2d", "builtin": "checker", "width": "256", "height": "256",
                                     "rgb1": "0.62 0.62 0.6", "rgb2": "0.52 0.52 0.5"})
    ET.SubElement(asset, "material", {"name": "grid", "texture": "grid", "texrepeat": "10 10", "reflectance": "0"})


def scene_xml(robot: RobotPreset, scene: Scene) -> str:
    """One MJCF document: options, the scene (floor, walls, obstacles, target, camera) and the robot."""
    root = ET.Element("mujoco", {"model": f"{robot.name} in {scene.name}"})
    ET.SubElement(root, "compiler", {"angle": "radian", "autolimits": "true"})
    ET.SubElement(root, "option", {"timestep": _f(robot.timestep), "integrator": "implicitfast"})
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", {"offwidth": "256", "offheight": "256"})
    _assets(root)
    default, body, actuator, sensor = robot_element(robot, scene.start)
    root.append(default)
    world = ET.SubElement(root, "worldbody")
    aw, ah = scene.arena
    _floor_and_light(world, (aw / 2, ah / 2))
    fovy = 45.0
    height = 1.05 * max(aw, ah) / 2 / math.tan(math.radians(fovy) / 2)
    ET.SubElement(world, "camera", {"name": "overhead", "pos": _f(0, 0, height), "xyaxes": "1 0 0 0 1 0", "fovy": _f(fovy)})
    for w in scene.walls:
        (x0, y0), (x1, y1) = w.start, w.end
        length = math.hypot(x1 - x0, y1 - y0)
        ET.SubElement(world, "geom", {
            "name": f"wall:{w.name}", "type": "box", "pos": _f((x0 + x1) / 2, (y0 + y1) / 2, w.height / 2),
            "size": _f(length / 2 + w.thickness / 2, w.thickness / 2, w.height / 2),
            "euler": _f(0, 0, math.atan2(y1 - y0, x1 - x0)), "contype": "3", "conaffinity": "3", "group": "2",
            "rgba": WALL_RGBA,
        })
    for o in scene.obstacles:
        geom = {"name": f"obstacle:{o.name}", "contype": "3", "conaffinity": "3", "group": "2", "rgba": OBSTACLE_RGBA,
                "friction": "0.3 0.005 0.0001"}
        if o.shape == "cylinder":
            geom.update({"type": "cylinder", "size": _f(o.size[0], o.height / 2)})
        else:
            geom.update({"type": "box", "size": _f(o.size[0], o.size[1], o.height / 2)})
        pos = _f(o.position[0], o.position[1], o.height / 2 + (1e-3 if o.movable else 0.0))
        if o.movable:
            b = ET.SubElement(world, "body", {"name": f"obstacle:{o.name}", "pos": pos, "euler": _f(0, 0, o.yaw)})
            ET.SubElement(b, "freejoint", {"name": f"obstacle:{o.name}:free"})
            geom["mass"] = _f(o.mass)
            ET.SubElement(b, "geom", geom)
        else:
            geom.update({"pos": pos, "euler": _f(0, 0, o.yaw)})
            ET.SubElement(world, "geom", geom)
    target = ET.SubElement(world, "body", {"name": "target", "mocap": "true",
                                           "pos": _f(scene.target.position[0], scene.target.position[1], 0.002)})
    ET.SubElement(target, "geom", {"name": "target", "type": "cylinder", "size": _f(scene.target.radius, 0.002),
                                   "contype": "0", "conaffinity": "0", "group": "3", "rgba": TARGET_RGBA})
    world.append(body)
    root.append(_friction_pairs(robot))
    root.append(actuator)
    root.append(sensor)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def write_menagerie_folder(robot: RobotPreset, folder: Path) -> list[Path]:
    """Write ``<robot>.xml`` and ``scene.xml`` (flat ground, including the robot) into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    stem = robot.name.replace("-", "_")
    default, body, actuator, sensor = robot_element(robot)
    model = ET.Element("mujoco", {"model": robot.name})
    ET.SubElement(model, "compiler", {"angle": "radian", "autolimits": "true"})
    model.append(default)
    world = ET.SubElement(model, "worldbody")
    world.append(body)
    model.append(actuator)
    model.append(sensor)
    ET.indent(model)
    scene = ET.Element("mujoco", {"model": f"{robot.name} scene"})
    ET.SubElement(scene, "include", {"file": f"{stem}.xml"})
    ET.SubElement(scene, "option", {"timestep": _f(robot.timestep), "integrator": "implicitfast"})
    _assets(scene)
    sworld = ET.SubElement(scene, "worldbody")
    _floor_and_light(sworld, (2.5, 2.5))
    scene.append(_friction_pairs(robot))
    ET.indent(scene)
    paths = [folder / f"{stem}.xml", folder / "scene.xml"]
    header = "<!-- Generated by robots.sim.mjcf.write_menagerie_folder; see README.md for each parameter. -->\n"
    for path, element in zip(paths, (model, scene), strict=True):
        path.write_text(header + ET.tostring(element, encoding="unicode") + "\n", encoding="utf-8")
    return paths
