"""Typed errors of the robot layer; each message names the problem."""

from __future__ import annotations

__all__ = ["RobotError", "PresetError", "SceneError", "RenderingUnavailable"]


class RobotError(RuntimeError):
    """Base class of the robot layer's errors."""


class PresetError(RobotError, ValueError):
    """An unknown preset or an impossible robot (too few joints, a limit outside the range)."""


class SceneError(RobotError, ValueError):
    """A malformed or unknown scene file."""


class RenderingUnavailable(RobotError):
    """No OpenGL backend (EGL or OSMesa) could be set up for camera images."""
