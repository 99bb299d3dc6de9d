"""Run metrics shared by every comparison (Tables 4.2, 5.1, 6.1-6.2, 7.1-7.2; Fig. 3.4).

All from the ground truth a :class:`~robots.sim.simulation.Trajectory` records at each control
step. Units: seconds, metres, N m, joules.

- *unexpected collisions*: onsets of contact between the robot and an obstacle or wall (a
  contact with the same object that continues, or resumes within ``COLLISION_MERGE`` = 0.25 s,
  is one collision);
- *gait cycles*: elapsed time times ``omega / 2 pi`` of the gait (until the target is reached);
- *time to target* and *success*: the first time the head is within the target's radius;
- *path length* and *head speed* of the head link's centre;
- *torques* (mean and peak absolute) and *energy* (the integral of the absolute mechanical
  power ``sum |tau * qdot|``);
- *RMSE* of the head path against a reference path: gradient descent on the potential field of
  (3.13)-(3.14) (attraction to the target, repulsion from obstacles near the path), as Fig. 3.4.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from robots.sim.scenes import Scene
from robots.sim.simulation import Trajectory

#: contacts with the same object less than this apart (s) are one collision
COLLISION_MERGE = 0.25

__all__ = ["COLLISION_MERGE", "RunMetrics", "compute_metrics", "collision_onsets", "reference_path", "path_rmse"]


@dataclass(frozen=True)
class RunMetrics:
    duration: float
    success: bool
    time_to_target: float | None
    gait_cycles: float
    unexpected_collisions: int
    path_length: float
    mean_head_speed: float
    mean_abs_torque: float
    peak_abs_torque: float
    energy: float
    rmse_to_reference: float | None
    lateral_slip_ratio: float

    def as_dict(self) -> dict[str, float | int | bool | None]:
        return asdict(self)


def collision_onsets(contact: np.ndarray, merge_steps: int = 0) -> int:
    """Number of 0 -> 1 transitions, per object, in a [steps, objects] boolean contact matrix; a
    contact that resumes within ``merge_steps`` steps of ending continues the same collision
    (a body rubbing along a peg chatters on and off at the physics rate)."""
    if contact.size == 0:
        return 0
    c = np.asarray(contact, dtype=bool)
    if merge_steps > 0:  # contact at t, or within merge_steps before t: close the short gaps
        run = np.cumsum(np.vstack([np.zeros((1, c.shape[1]), dtype=int), c.astype(int)]), axis=0)
        lo = np.maximum(np.arange(1, len(c) + 1) - 1 - merge_steps, 0)
        recent = (run[1:] - run[lo]) > 0
        ended_long_ago = ~recent
        onset = c & np.vstack([np.ones((1, c.shape[1]), dtype=bool), ended_long_ago[:-1]])
        return int(np.count_nonzero(onset))
    padded = np.vstack([np.zeros((1, c.shape[1]), dtype=bool), c])
    return int(np.count_nonzero(padded[1:] & ~padded[:-1]))


def reference_path(scene: Scene, start: np.ndarray | None = None, step: float = 0.02, max_steps: int = 5000,
                   sigma_r: float = 0.35, gain_r: float = 1.5) -> np.ndarray:
    """A gradient-descent path on the potential field: quadratic attraction to the target plus
    a Gaussian hill of width ``sigma_r`` on each obstacle (the log of (3.13) and (3.14)),
    walked in steps of ``step`` m from ``start`` (the head's start) until within the target."""
    pos = np.array(scene.start[:2] if start is None else start, dtype=float)
    target = np.array(scene.target.position, dtype=float)
    obs = np.array([o.position for o in scene.obstacles], dtype=float).reshape(-1, 2)
    radius = np.array([o.radius for o in scene.obstacles], dtype=float)
    path = [pos.copy()]
    # a hill further than 6 sigma_r from its edge pushes by less than 1e-15: only the obstacles
    # within that reach of the point enter (found with a k-d tree: scenes may hold thousands)
    tree = cKDTree(obs) if len(obs) > 64 else None
    reach = 6 * sigma_r + (float(radius.max()) if len(obs) else 0.0)
    for _ in range(max_steps):
        to_target = target - pos
        dist = np.linalg.norm(to_target)
        if dist <= scene.target.radius:
            break
        grad = -to_target / max(dist, 1e-9)  # unit pull towards the target
        if tree is None:
            near, near_r = obs, radius
        else:
            idx = tree.query_ball_point(pos, reach)
            near, near_r = obs[idx], radius[idx]
        if len(near):
            rel = pos - near
            d = np.maximum(np.linalg.norm(rel, axis=1) - near_r, 0.0)
            push = gain_r * np.exp(-(d**2) / sigma_r**2)[:, None] * rel / np.maximum(np.linalg.norm(rel, axis=1), 1e-9)[:, None]
            grad = grad - push.sum(axis=0)
        n = np.linalg.norm(grad)
        if n < 1e-9:
            break  # a saddle: stop rather than wander
        pos = pos - step * grad / n
        path.append(pos.copy())
    return np.asarray(path)


def path_rmse(path: np.ndarray, reference: np.ndarray) -> float:
    """Root mean square of the distance from each point of ``path`` to the polyline ``reference``."""
    if len(reference) == 1:
        return float(np.sqrt(np.mean(np.sum((path - reference[0]) ** 2, axis=1))))
    a, b = reference[:-1], reference[1:]
    ab = b - a
    n2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
    rows = max(1, 2_000_000 // len(a))  # points per block: the [points, segments] arrays stay ~50 MB
    d = np.empty(len(path))
    for s in range(0, len(path), rows):
        p = path[s : s + rows]
        ap = p[:, None, :] - a[None, :, :]
        u = np.clip((ap * ab[None]).sum(axis=2) / n2[None], 0.0, 1.0)
        closest = a[None] + u[..., None] * ab[None]
        d[s : s + rows] = np.linalg.norm(p[:, None, :] - closest, axis=2).min(axis=1)
    return float(np.sqrt(np.mean(d**2)))


def lateral_slip_ratio(link_xy: np.ndarray, time: np.ndarray) -> float:
    """Mean |velocity across a link| over mean |velocity along it|, over links and steps.

    Link axes are taken from neighbouring link centres (the chord through them)."""
    if len(time) < 3:
        return 0.0
    v = np.diff(link_xy, axis=0) / np.diff(time)[:, None, None]  # [T-1, L, 2]
    axis = np.zeros_like(link_xy)
    axis[:, 1:-1] = link_xy[:, :-2] - link_xy[:, 2:]
    axis[:, 0] = link_xy[:, 0] - link_xy[:, 1]
    axis[:, -1] = link_xy[:, -2] - link_xy[:, -1]
    axis /= np.maximum(np.linalg.norm(axis, axis=2, keepdims=True), 1e-12)
    axis = axis[1:]
    along = np.abs((v * axis).sum(axis=2))
    across = np.abs(v[..., 0] * axis[..., 1] - v[..., 1] * axis[..., 0])
    return float(across.mean() / max(along.mean(), 1e-12))


def compute_metrics(traj: Trajectory, scene: Scene, omega: float = math.pi, reference: bool = True) -> RunMetrics:
    """The metrics of a run; ``omega`` is the gait's temporal frequency (rad/s)."""
    a = traj.arrays()
    t = a["time"]
    head = a["link_xy"][:, 0, :]
    target = a["target_xy"]
    dist = np.linalg.norm(head - target, axis=1)
    reached = np.flatnonzero(dist <= scene.target.radius)
    success = bool(reached.size)
    t_target = float(t[reached[0]] - t[0]) if success else None
    duration = float(t[-1] - t[0]) if len(t) else 0.0
    active = t_target if success else duration
    steps = np.linalg.norm(np.diff(head, axis=0), axis=1)
    dt = np.diff(t)
    tau, qd = a["joint_torques"], a["joint_velocities"]
    power = np.abs(tau * qd).sum(axis=1)
    energy = float(np.sum(0.5 * (power[1:] + power[:-1]) * dt)) if len(dt) else 0.0
    end = reached[0] + 1 if success else len(t)
    rmse = path_rmse(head[:end], reference_path(scene, head[0])) if reference and len(t) > 1 else None
    return RunMetrics(
        duration=duration,
        success=success,
        time_to_target=t_target,
        gait_cycles=float(active * omega / (2 * math.pi)),
        unexpected_collisions=collision_onsets(a["contact"], merge_steps=round(COLLISION_MERGE / float(np.median(dt))) if len(dt) else 0),
        path_length=float(steps.sum()),
        mean_head_speed=float(steps.sum() / duration) if duration > 0 else 0.0,
        mean_abs_torque=float(np.abs(tau).mean()) if tau.size else 0.0,
        peak_abs_torque=float(np.abs(tau).max()) if tau.size else 0.0,
        energy=energy,
        rmse_to_reference=rmse,
        lateral_slip_ratio=lateral_slip_ratio(a["link_xy"], t),
    )
