"""Plots of a run: the top view (obstacles, target, head and link paths) as in Figs. 3.3 and 4.7."""

from __future__ import annotations

from typing import Any

import numpy as np

from robots.sim.scenes import Scene
from robots.sim.simulation import Trajectory

__all__ = ["plot_top_view"]


def plot_top_view(traj: Trajectory, scene: Scene, ax: Any = None, reference: np.ndarray | None = None,
                  title: str | None = None, every: int = 200) -> Any:
    """Draw the scene and the run from above; the body is drawn every ``every`` steps."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle, Rectangle

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 6 * scene.arena[1] / scene.arena[0]))
    a = traj.arrays()
    xy = a["link_xy"]
    for w in scene.walls:
        ax.plot([w.start[0], w.end[0]], [w.start[1], w.end[1]], color="0.45", lw=3, solid_capstyle="butt")
    patches, colours = [], []
    for o in scene.obstacles:  # one collection: a scene may hold thousands of obstacles
        colours.append("#6baed6" if o.movable else "#2171b5")
        if o.shape == "cylinder":
            patches.append(Circle(o.position, o.size[0]))
        else:
            sx, sy = o.size
            patches.append(Rectangle((o.position[0] - sx, o.position[1] - sy), 2 * sx, 2 * sy, angle=np.degrees(o.yaw),
                                     rotation_point="center"))
    if patches:
        ax.add_collection(PatchCollection(patches, facecolors=colours, edgecolors="none"))
    targets = {tuple(p) for p in a["target_xy"]} or {scene.target.position}
    for p in targets:
        ax.add_patch(Circle(p, scene.target.radius, color="#de2d26", alpha=0.6))
    if reference is not None:
        ax.plot(reference[:, 0], reference[:, 1], color="black", lw=1.2, ls="--", label="reference path")
    for i in range(1, xy.shape[1]):
        ax.plot(xy[:, i, 0], xy[:, i, 1], color="#74c476", lw=0.4, alpha=0.5)
    ax.plot(xy[:, 0, 0], xy[:, 0, 1], color="#238b45", lw=1.6, label="head")
    for k in range(0, len(xy), max(1, every)):
        ax.plot(xy[k, :, 0], xy[k, :, 1], color="0.2", lw=1, alpha=0.35)
    ax.plot(xy[-1, :, 0], xy[-1, :, 1], color="black", lw=2, label="final body")
    aw, ah = scene.arena
    ax.set_xlim(-aw / 2, aw / 2)
    ax.set_ylim(-ah / 2, ah / 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or scene.name)
    ax.legend(loc="upper left", fontsize=8)
    return ax
