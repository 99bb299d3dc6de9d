"""Benchmark: closed-loop controllers on ``peg-array`` as a multiple of real time, on one core.

Every controller runs the same scene and seeds in this one process (one torch thread), with
its default sample size (DecBC 300; goal: at least 10x real time), CenBC and DecBC also with
their filters' fused step, and the open-loop gait as the floor (physics and sensing only). Reports the real-time factor (simulated seconds per wall
second over the whole loop: physics, sensing, the controller) and the controller's compute per
10 ms control step (mean, p90, max), and the time per filter update.

Prints a table and writes ``bench/results/controllers.json``.

    python bench/controllers.py [--seeds 3] [--seconds 10]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from pgm_snake.experiments import RunSpec, run_in_simulation  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402

#: (label, controller, settings): CenBC and DecBC also with their filters' fused step (compile_filter(fused=True))
CONTROLLERS = (("serpenoid", "serpenoid", {}), ("scc", "scc", {}), ("bf", "bf", {}), ("pfc", "pfc", {}), ("cenbc", "cenbc", {}),
               ("cenbc fused", "cenbc", {"fused": True}), ("decbc", "decbc", {}), ("decbc fused", "decbc", {"fused": True}),
               ("disbc", "disbc", {}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--scene", default="peg-array")
    args = ap.parse_args()
    rows = []
    print(f"{'controller':>11} {'samples':>7} | {'x real time':>11} | {'ms/step mean':>12} {'p90':>7} {'max':>7} | {'ms/update':>9}")
    for label, name, settings in CONTROLLERS:
        if settings.get("fused"):  # the native step is built (or loaded from the cache) before timing
            run_in_simulation(RunSpec(name, args.scene, seed=0, seconds=0.2, settings=settings))
        runs = [run_in_simulation(RunSpec(name, args.scene, seed=s, seconds=args.seconds, settings=settings))
                for s in range(args.seeds)]
        # the real-time factor of the whole loop, pooled over the seeds
        sim_s = sum(r["simulated_seconds"] for r in runs)
        wall = sum(r["wall_seconds"] for r in runs)
        mean = float(np.mean([r["compute_ms_mean"] for r in runs]))
        p90 = float(np.max([r["compute_ms_p90"] for r in runs]))
        mx = float(np.max([r["compute_ms_max"] for r in runs]))
        updates = sum(r["filter_updates"] for r in runs)
        steps = sum(r["steps"] for r in runs)
        per_update = mean * steps / len(runs) / (updates / len(runs)) if updates else 0.0
        from pgm_snake.controllers import DEFAULT_PARTICLES

        row = {"controller": label, "samples": DEFAULT_PARTICLES.get(name), "realtime_factor": sim_s / wall,
               "compute_ms_mean": mean, "compute_ms_p90": p90, "compute_ms_max": mx, "ms_per_update": per_update,
               "success": [r["success"] for r in runs], "seeds": args.seeds, "seconds": args.seconds}
        rows.append(row)
        print(f"{label:>11} {row['samples'] or '-':>7} | {row['realtime_factor']:>10.1f}x | {mean:>12.3f} {p90:>7.3f} {mx:>7.2f} | "
              f"{per_update:>9.2f}", flush=True)
    dec = next(r for r in rows if r["controller"] == "decbc")
    print(f"\nDecBC (300 samples) closed loop: {dec['realtime_factor']:.1f}x real time (goal >= 10x): "
          f"{'met' if dec['realtime_factor'] >= 10 else 'NOT met'}")
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    write_text_atomic(out / "controllers.json", json.dumps(rows, indent=1))
    print(f"wrote {out / 'controllers.json'}")


if __name__ == "__main__":
    main()
