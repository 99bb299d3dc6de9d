"""The ``Robot`` protocol shared by the MuJoCo simulation and the JAW-I robot.

Units are SI; angles are radians; poses are planar ``(x, y, yaw)`` in the world frame with
links numbered from the head (link 0) to the tail.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

import numpy as np

__all__ = ["DetectedObject", "Observation", "Robot", "ClosedOnExit", "checked_command"]


@dataclass(frozen=True)
class DetectedObject:
    """An object seen by the robot: ``kind`` is ``"target"`` or ``"obstacle"``.

    ``near_links`` lists the links within sensing radius of it (the link-object interactions
    that DecBC groups, Section 4.2).
    """

    kind: Literal["target", "obstacle"]
    position: np.ndarray  # (2,) metres
    radius: float  # metres
    name: str = ""
    near_links: tuple[int, ...] = ()
    movable: bool = False


@dataclass(frozen=True)
class Observation:
    """What the robot reports at one control step."""

    time: float  # seconds
    joint_angles: np.ndarray  # (n_joints,) radians
    joint_torques: np.ndarray  # (n_joints,) N m (the servo's load, for the real robot)
    link_poses: np.ndarray  # (n_links, 3): x, y (m), yaw (rad)
    objects: tuple[DetectedObject, ...] = ()
    images: dict[str, np.ndarray] = field(default_factory=dict)  # e.g. "camera", "lidar": (128, 128, 3) uint8
    dropped: bool = False  # True when the sensors dropped this step and the values are held

    @property
    def head_pose(self) -> np.ndarray:
        return self.link_poses[0]

    @property
    def targets(self) -> tuple[DetectedObject, ...]:
        return tuple(o for o in self.objects if o.kind == "target")

    @property
    def obstacles(self) -> tuple[DetectedObject, ...]:
        return tuple(o for o in self.objects if o.kind == "obstacle")


@runtime_checkable
class Robot(Protocol):
    """A snake robot that a controller drives at a fixed control period."""

    @property
    def n_joints(self) -> int: ...

    @property
    def joint_limits(self) -> np.ndarray:  # (n_joints, 2) radians
        ...

    @property
    def control_period(self) -> float:  # seconds
        ...

    def reset(self, seed: int | None = None) -> Observation: ...

    def observe(self) -> Observation: ...

    def command(self, joint_angles: np.ndarray) -> None: ...

    def advance(self) -> None: ...

    def close(self) -> None: ...


class ClosedOnExit:
    """Mixin: ``with thing:`` calls ``thing.close()`` on the way out (also after an exception)."""

    def close(self) -> None:  # pragma: no cover - every user defines it
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def checked_command(joint_angles, n_joints: int) -> np.ndarray:
    """A command as ``[n_joints]`` float angles (rad); a wrong shape or a non-finite angle is refused
    with a ``ValueError`` that names the joints (what every :class:`Robot`'s ``command`` does first)."""
    q = np.asarray(joint_angles, dtype=float)
    if q.shape != (n_joints,):
        raise ValueError(f"command needs {n_joints} joint angles, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"command contains non-finite joint angles at joints {np.flatnonzero(~np.isfinite(q)) + 1}")
    return q
