"""Runs on the JAW-I robot (or its bus emulator): the run loop on a
:class:`~robots.jaw_i.robot.JawI`, a log of what the servos reported, and a run folder.

The folder holds ``config.json`` (``"complete": false`` until the run ends), ``metrics.json``
(the loop's counts, the bus's retries and errors, the robot's safety events), ``log.npz``
(time, joint angles, loads, commands) and ``joints.png`` (angles and loads per joint, as
Figs. 4.13 and 5.5). The robot is closed (torque off) whatever happens. A run that ends early
(a lost bus: ``BusLost``; SIGINT or SIGTERM) keeps ``"complete": false`` and says what stopped it
in ``"stopped_by"``; its ``metrics.json`` counts the safe stops.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from pgm_snake.files import write_bytes_atomic, write_text_atomic
from pgm_snake.loop import LoopStats, run_loop
from pgm_snake.runs import deferred_signals, open_run_folder

__all__ = ["JointLog", "run_on_robot"]


class JointLog:
    """Collects each step's observation and command (an ``on_step`` callback of the run loop)."""

    def __init__(self) -> None:
        self.time: list[float] = []
        self.angles: list[np.ndarray] = []
        self.loads: list[np.ndarray] = []
        self.poses: list[np.ndarray] = []

    def __call__(self, robot, k: int, obs) -> None:
        self.time.append(obs.time)
        self.angles.append(np.asarray(obs.joint_angles, dtype=float))
        self.loads.append(np.asarray(obs.joint_torques, dtype=float))
        self.poses.append(np.asarray(obs.link_poses, dtype=float))

    def arrays(self) -> dict[str, np.ndarray]:
        return {"time": np.asarray(self.time), "joint_angles": np.asarray(self.angles), "joint_loads": np.asarray(self.loads),
                "link_poses": np.asarray(self.poses)}


def _write(folder: Path, config: dict[str, Any], metrics: dict[str, Any], log: JointLog, complete: bool) -> None:
    """The run folder, ``config.json`` last; the plot only for a run that ended by itself."""
    from pgm_snake.simulate import plot_joint_panels

    folder.mkdir(parents=True, exist_ok=True)
    write_text_atomic(folder / "metrics.json", json.dumps(metrics, indent=1, default=str))
    a = log.arrays()
    buf = io.BytesIO()
    np.savez_compressed(buf, **a)
    write_bytes_atomic(folder / "log.npz", buf.getvalue())
    if len(log.time) > 1 and "stopped_by" not in config:
        import matplotlib

        matplotlib.use("Agg", force=False)
        plot_joint_panels(folder / "joints.png", a["time"], np.degrees(a["joint_angles"]), a["joint_loads"],
                          "joint angle (deg)", "load (N m)")
    write_text_atomic(folder / "config.json", json.dumps({**config, "complete": complete}, indent=1))


def run_on_robot(robot, controller, seconds: float, out: str | Path | None = None, progress: bool = False,
                 config: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run ``controller`` on ``robot`` (a JawI) and close it; returns the metrics (and writes ``out``)."""
    log, stats = JointLog(), LoopStats()
    folder = Path(out) if out is not None else None
    config = dict(config or {})

    def metrics() -> dict[str, Any]:
        m = stats.summary()
        m.update(bus_counts=dict(robot.bus.counts), safety_events=list(robot.events), safe_stops=robot.safe_stops,
                 watchdog_tripped=robot.watchdog_tripped)
        return m

    if folder is not None:
        open_run_folder(folder, config)
    try:
        with robot:
            run_loop(robot, controller, seconds, progress=progress, stats=stats, on_step=log)
        m = metrics()
        if folder is not None:
            _write(folder, config, m, log, complete=True)
    except BaseException as err:
        if folder is not None:
            with deferred_signals():
                why = getattr(err, "signal", None) or f"{type(err).__name__}: {err}"
                _write(folder, {**config, "stopped_by": why}, metrics(), log, complete=False)
        raise
    finally:
        controller.close()
    return m
