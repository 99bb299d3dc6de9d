"""Robot presets from the thesis (Tables 2.1 and 2.2) and the checks that keep a robot possible.

Each parameter says where it comes from: the thesis's tables, the XL430-W250 data sheet, or
our own choice (marked *chosen*), documented in ``robots/assets/<robot>/README.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from robots.errors import PresetError

__all__ = ["RobotPreset", "PRESETS", "make_robot", "MIN_JOINTS", "MAX_JOINTS"]

MIN_JOINTS, MAX_JOINTS = 3, 16


@dataclass(frozen=True)
class RobotPreset:
    """A planar snake: ``n_joints`` yaw joints between ``n_joints + 1`` identical links.

    Lengths in metres, masses in kilograms, torques in N m, angles in radians.
    """

    name: str
    n_joints: int
    link_length: float  # along the body
    link_width: float
    link_height: float
    link_mass: float
    link_inertia: float | None  # about the vertical axis (kg m^2); None: from the capsule
    max_torque: float
    joint_limit: float  # symmetric range [-joint_limit, +joint_limit]
    kp: float  # position-servo stiffness (N m / rad)
    joint_damping: float  # N m s / rad
    armature: float  # kg m^2 (rotor inertia reflected through the gears)
    friction_along: float  # sliding friction along a link (passive wheels roll)
    friction_across: float  # sliding friction across a link (wheels skid)
    control_period: float = 0.010  # s (Section 2.1: 10 ms)
    timestep: float = 0.005  # s, physics substeps per control period = control_period / timestep
    wheel_radius: float | None = None
    wheel_width: float | None = None
    wheel_mass: float | None = None
    range_limit: float = math.pi / 2  # the widest joint_limit this hardware allows

    @property
    def n_links(self) -> int:
        return self.n_joints + 1

    @property
    def capsule_radius(self) -> float:
        return min(self.link_width, self.link_height) / 2

    @property
    def substeps(self) -> int:
        return round(self.control_period / self.timestep)

    @property
    def total_link_mass(self) -> float:
        return self.link_mass + (self.wheel_mass or 0.0)


PRESETS: dict[str, RobotPreset] = {
    "acm-r5": RobotPreset(
        name="acm-r5",
        n_joints=8,  # Table 2.1
        link_length=0.201,  # Table 2.1: 124 x 139 x 201 mm; the 201 mm side read as the length
        link_width=0.124,
        link_height=0.139,
        link_mass=0.300,  # Table 2.1
        link_inertia=1.612e-3,  # Table 2.1
        max_torque=10.0,  # Table 2.1
        joint_limit=math.radians(90),  # Table 2.1
        range_limit=math.radians(90),
        kp=60.0,  # chosen: 10 N m at 1/6 rad of error
        joint_damping=0.5,  # chosen
        armature=0.01,  # chosen
        friction_along=0.05,  # chosen: passive wheels (Section 2.1)
        friction_across=1.0,  # chosen
    ),
    "jaw-i": RobotPreset(
        name="jaw-i",
        n_joints=6,  # Table 2.2
        link_length=0.075,  # Table 2.2: 75 x 35 x 65 mm
        link_width=0.035,
        link_height=0.065,
        link_mass=0.072,  # Table 2.2
        link_inertia=None,
        max_torque=1.4,  # XL430-W250 stall torque at 11.1 V (ROBOTIS e-manual)
        joint_limit=math.radians(180),  # Table 2.2
        range_limit=math.radians(180),
        kp=4.0,  # chosen
        joint_damping=0.02,  # chosen
        armature=0.002,  # chosen
        friction_along=0.05,  # chosen: one free wheel with a rubber cover (Section 2.2.1)
        friction_across=1.0,  # chosen
        wheel_radius=0.011,  # Table 2.2
        wheel_width=0.009,  # Table 2.2
        wheel_mass=0.025,  # Table 2.2
    ),
}


def make_robot(preset: str | RobotPreset = "acm-r5", **overrides: float) -> RobotPreset:
    """A preset, optionally with parameters changed (e.g. ``n_joints=12``), checked to be possible.

    >>> make_robot("acm-r5", n_joints=12).n_links
    13
    >>> make_robot("jaw-i", n_joints=2)
    Traceback (most recent call last):
    ...
    robots.errors.PresetError: jaw-i: n_joints must be between 3 and 16, got 2
    """
    if isinstance(preset, str):
        if preset not in PRESETS:
            raise PresetError(f"unknown robot preset {preset!r}; known: {', '.join(PRESETS)}")
        base = PRESETS[preset]
    else:
        base = preset
    names = {f.name for f in fields(RobotPreset)}
    unknown = set(overrides) - names
    if unknown:
        raise PresetError(f"{base.name}: unknown parameter {', '.join(sorted(unknown))}")
    robot = replace(base, **overrides)
    _validate(robot)
    return robot


def _validate(r: RobotPreset) -> None:
    if not isinstance(r.n_joints, int) or not MIN_JOINTS <= r.n_joints <= MAX_JOINTS:
        raise PresetError(f"{r.name}: n_joints must be between {MIN_JOINTS} and {MAX_JOINTS}, got {r.n_joints}")
    if not 0 < r.joint_limit <= r.range_limit + 1e-12:
        raise PresetError(
            f"{r.name}: joint_limit {math.degrees(r.joint_limit):.1f} deg is outside the preset's range "
            f"(0, {math.degrees(r.range_limit):.1f}] deg"
        )
    for name in ("link_length", "link_width", "link_height", "link_mass", "max_torque", "kp", "control_period", "timestep"):
        value = getattr(r, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise PresetError(f"{r.name}: {name} must be a positive number, got {value!r}")
    if r.link_length <= 2 * r.capsule_radius:
        raise PresetError(f"{r.name}: link_length {r.link_length} m must exceed the link's width {2 * r.capsule_radius} m")
    ratio = r.control_period / r.timestep
    if abs(ratio - round(ratio)) > 1e-9:
        raise PresetError(f"{r.name}: control_period must be a whole number of timesteps, got {ratio:.3f}")
    if r.friction_along < 0 or r.friction_across < 0:
        raise PresetError(f"{r.name}: friction coefficients must be non-negative")
