"""Open-loop runs in the simulation: the serpenoid baseline (1.11), its metrics and plots.

A run folder holds ``config.json``, ``metrics.json``, ``trajectory.npz``, ``top_view.png``
and ``joints.png``; every file is written atomically, and ``config.json`` says
``"complete": false`` until the run has finished (:mod:`pgm_snake.runs`: it exists from the
start; an interrupted run keeps it at false, with its metrics and trajectory so far and no plots).
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pgm_snake.files import write_bytes_atomic, write_text_atomic
from pgm_snake.loop import control_steps
from robots.gaits import serpenoid
from robots.sim import SnakeSim
from robots.sim.metrics import RunMetrics, compute_metrics, reference_path
from robots.sim.plotting import plot_top_view

__all__ = ["GaitParams", "run_open_loop", "write_run", "plot_joint_panels", "GifRecorder"]


@dataclass(frozen=True)
class GaitParams:
    amplitude: float = 0.6  # rad
    offset: float = 0.0  # rad
    omega: float = math.pi  # rad/s
    beta: float | None = None  # rad; None: -2 pi / n_joints (head first)


def run_open_loop(sim: SnakeSim, seconds: float, gait: GaitParams = GaitParams(), progress: bool = False,
                  on_step=None) -> RunMetrics:
    """Drive ``sim`` with the serpenoid gait for ``seconds`` (stopping at the target);
    ``on_step(sim, k)`` is called after each control step (e.g. to grab video frames)."""
    steps = control_steps(seconds, sim.control_period)
    target_r = sim.scene.target.radius
    for k in tqdm(range(steps), disable=not progress, desc=f"{sim.robot.name} on {sim.scene.name}", unit="step"):
        q = serpenoid(sim.time, gait.amplitude, gait.offset, sim.n_joints, omega=gait.omega, beta=gait.beta)
        sim.command(q)
        sim.advance()
        if on_step is not None:
            on_step(sim, k)
        head = sim.trajectory.link_xy[-1][0]
        if np.hypot(*(head - sim.trajectory.target_xy[-1])) <= target_r:
            break
    return compute_metrics(sim.trajectory, sim.scene, omega=gait.omega)


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def write_run(folder: Path, sim: SnakeSim, metrics: RunMetrics | dict | None, config: dict, complete: bool,
              shapes: list[tuple[float, np.ndarray]] | None = None, plots: bool = True,
              spreads: list[tuple[float, dict[str, float]]] | None = None) -> Path:
    """Write the run folder (see the module docstring), ``config.json`` last; ``shapes`` (the
    controller's shape state over time) adds ``shape.png`` and ``shape_time``/``shape`` arrays;
    ``plots=False`` (an interrupted run, which must end at once) draws no PNGs and stores
    ``trajectory.npz`` uncompressed. ``spreads`` (each filter update's factor spreads over the
    particles) adds ``factor_spread.png`` and the arrays ``spread_time`` and ``spread_<factor>``."""
    folder.mkdir(parents=True, exist_ok=True)
    if metrics is not None:
        payload = metrics if isinstance(metrics, dict) else metrics.as_dict()
        write_text_atomic(folder / "metrics.json", json.dumps(payload, indent=1))
    arrays = sim.trajectory.arrays() if sim.trajectory.steps() else {}
    if shapes:
        arrays["shape_time"] = np.array([t for t, _ in shapes])
        arrays["shape"] = np.stack([s for _, s in shapes])
    if spreads:
        arrays["spread_time"] = np.array([t for t, _ in spreads])
        for kind in sorted({k for _, d in spreads for k in d}):
            arrays[f"spread_{kind}"] = np.array([d.get(kind, np.nan) for _, d in spreads])
    if arrays:
        buf = io.BytesIO()
        (np.savez_compressed if plots else np.savez)(buf, **arrays)  # an interrupted run is not kept waiting
        write_bytes_atomic(folder / "trajectory.npz", buf.getvalue())
    if plots and "time" in arrays:
        _plot_run(folder, sim, arrays, config, shapes)
        if spreads:
            _plot_spreads(folder, arrays, config)
    elif not plots:
        config = {**config, "plots": "not drawn: the run was interrupted (trajectory.npz holds the data)"}
    write_text_atomic(folder / "config.json", json.dumps({**config, "complete": complete}, indent=1))
    return folder


def _plot_spreads(folder: Path, arrays: dict[str, np.ndarray], config: dict) -> None:
    """``factor_spread.png``: each factor's spread over the particles at every filter update (nats);
    a factor that stays near zero does not move the weights."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3))
    t = arrays["spread_time"]
    for key in sorted(k for k in arrays if k.startswith("spread_") and k != "spread_time"):
        ax.plot(t, np.maximum(arrays[key], 1e-6), lw=0.8, label=key.removeprefix("spread_"))
    ax.axhline(0.1, color="0.6", lw=0.6, ls="--")
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("spread over particles (nats)")
    ax.set_title(f"{config.get('controller', '')}: how much each factor moves the weights")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    write_bytes_atomic(folder / "factor_spread.png", _png(fig))
    plt.close(fig)


def _plot_run(folder: Path, sim: SnakeSim, arrays: dict[str, np.ndarray], config: dict,
              shapes: list[tuple[float, np.ndarray]] | None) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 7 * sim.scene.arena[1] / sim.scene.arena[0]))
    plot_top_view(sim.trajectory, sim.scene, ax=ax, reference=reference_path(sim.scene, arrays["link_xy"][0, 0]),
                  title=f"{config.get('controller', 'serpenoid')}: {sim.robot.name} on {sim.scene.name}")
    write_bytes_atomic(folder / "top_view.png", _png(fig))
    plt.close(fig)
    t = arrays["time"]
    plot_joint_panels(folder / "joints.png", t, np.degrees(arrays["joint_angles"]), arrays["joint_torques"],
                      "joint angle (deg)", "joint torque (N m)")
    if shapes:
        plot_joint_panels(folder / "shape.png", arrays["shape_time"], arrays["shape"][:, :, 0], arrays["shape"][:, :, 1],
                          "amplitude A (rad)", "offset gamma (rad)")


def plot_joint_panels(path: Path, t: np.ndarray, top: np.ndarray, bottom: np.ndarray, top_label: str,
                      bottom_label: str) -> Path:
    """Two stacked panels of per-joint series ``[steps, joints]`` against time, saved as PNG."""
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for j in range(top.shape[1]):
        axs[0].plot(t, top[:, j], lw=0.8, label=f"joint {j + 1}")
        axs[1].plot(t, bottom[:, j], lw=0.8)
    axs[0].set_ylabel(top_label)
    axs[1].set_ylabel(bottom_label)
    axs[1].set_xlabel("time (s)")
    axs[0].legend(ncol=4, fontsize=7)
    out = write_bytes_atomic(path, _png(fig))
    plt.close(fig)
    return out


class GifRecorder:
    """Frames of the overhead camera every ``every`` control steps, saved as an animated GIF."""

    def __init__(self, every: int = 5):
        self.every = every
        self.frames: list[np.ndarray] = []

    def __call__(self, sim: SnakeSim, k: int) -> None:
        if k % self.every == 0:
            from robots.sim.rendering import camera_image

            self.frames.append(camera_image(sim))

    def save(self, path: Path, control_period: float) -> Path:
        from PIL import Image

        images = [Image.fromarray(f) for f in self.frames]
        buf = io.BytesIO()
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:],
                       duration=round(1000 * control_period * self.every), loop=0)
        return write_bytes_atomic(path, buf.getvalue())
