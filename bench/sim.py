"""Benchmark: the MuJoCo simulation's speed and the gait's measured behaviour.

- physics plus sensing (no images) for ``acm-r5`` on ``peg-array`` as a multiple of real time
  (goal: at least 50x on one core), with the gait's commands computed each step;
- a LiDAR image and a camera image, timed separately (the camera only with an OpenGL backend);
- for each preset on ``open``: forward speed and lateral slip under the serpenoid gait.

Prints a table and writes ``bench/results/sim.json``.

    python bench/sim.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from pgm_snake.files import write_text_atomic  # noqa: E402
from robots.gaits import serpenoid  # noqa: E402
from robots.sim import PRESETS, SensorConfig, SnakeSim  # noqa: E402
from robots.sim.metrics import lateral_slip_ratio  # noqa: E402
from robots.sim.rendering import camera_image, lidar_image, rendering_available  # noqa: E402


def real_time_factor(robot: str, scene: str, seconds: float, repeats: int = 3) -> float:
    best = 0.0
    for r in range(repeats):
        sim = SnakeSim(robot, scene, seed=r)
        steps = round(seconds / sim.control_period)
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.command(serpenoid(sim.time, 0.6, 0.0, sim.n_joints))
            sim.advance()
            sim.observe()
        best = max(best, seconds / (time.perf_counter() - t0))
    return best


def per_call_ms(fn, n: int = 50) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return 1e3 * (time.perf_counter() - t0) / n


def gait(robot: str, seconds: float = 8.0) -> dict[str, float]:
    sim = SnakeSim(robot, "open", seed=0)
    for _ in range(round(seconds / sim.control_period)):
        sim.command(serpenoid(sim.time, 0.6, 0.0, sim.n_joints))
        sim.advance()
    a = sim.trajectory.arrays()
    xy = a["link_xy"]
    h = sim.scene.start[2]
    disp = xy[-1].mean(axis=0) - xy[0].mean(axis=0)
    forward = float(disp @ np.array([np.cos(h), np.sin(h)]))
    return {"forward_speed_m_s": forward / seconds, "lateral_slip_ratio": lateral_slip_ratio(xy, a["time"]),
            "body_lengths_per_s": forward / seconds / (sim.robot.n_links * sim.robot.link_length)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    out: dict[str, object] = {}
    rtf = real_time_factor("acm-r5", "peg-array", args.seconds)
    out["acm_r5_peg_array_real_time_factor"] = rtf
    print(f"physics + sensing, acm-r5 on peg-array, {args.seconds:.0f} s simulated: {rtf:.0f}x real time "
          f"(goal 50x: {'met' if rtf >= 50 else 'NOT met'})")
    sim = SnakeSim("acm-r5", "peg-array", seed=0, sensors=SensorConfig())
    out["lidar_image_ms"] = per_call_ms(lambda: lidar_image(sim))
    print(f"LiDAR image (360 rays, 128x128): {out['lidar_image_ms']:.2f} ms per image")
    ok, why = rendering_available()
    if ok:
        out["camera_image_ms"] = per_call_ms(lambda: camera_image(sim), n=20)
        print(f"camera image (128x128, {why}): {out['camera_image_ms']:.2f} ms per image")
    else:
        out["camera_image_ms"] = None
        print(f"camera image: not timed, {why}")
    out["gait"] = {}
    for robot in PRESETS:
        g = gait(robot)
        out["gait"][robot] = g
        print(f"gait on open, {robot}: {g['forward_speed_m_s']:.2f} m/s ({g['body_lengths_per_s']:.2f} body lengths/s), "
              f"lateral slip ratio {g['lateral_slip_ratio']:.3f}")
    path = write_text_atomic(Path(__file__).parent / "results" / "sim.json", json.dumps(out, indent=1))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
