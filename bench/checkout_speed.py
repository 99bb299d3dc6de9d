"""Benchmark: one controller's closed loop in this checkout against another checkout, side by side.

A speed-up that leaves the runs as they were (the same numbers to the digit) is measured here:
both checkouts run the same specs, one process at a time on one core, alternating A, B, A, B,
so that the machine's drift (it ran 1.5x slower within an hour once) falls on both alike. Each
run reports the simulated seconds over the wall seconds of the whole loop (x real time); the
ratio of the medians is the speed-up. The runs' metrics must agree, which the script checks.

Measured (2026-12-21, session 25): DecBC's nearest-link stimulus with the sweep's four instants
scored in one batch, against one call per instant: 8.2x against 8.3x real time (ratio 0.99; 3
seeds x 10 s x 3 rounds, on a slow stretch of the machine), the runs identical. The batch bought
nothing, so it was taken out again. Session 26: the kinematic model's prediction at the four
instants in one batch (for the scored particles and for the near set's), exact to the bit against
one call per instant: DecBC 7.4x against 5.4x, then 6.5x against 6.2x (ratios 1.37 and 1.04 in two
runs 3 minutes apart, on a slow stretch of the machine: DecBC at 5-7x where it ran 10-13x at other hours), CenBC 8.3x against
8.6x (0.97); the runs identical. Not a speed-up that holds, so not kept. A torch profile of
DecBC's loop puts only about 40 % of the wall time in tensor operations; the rest is Python.
Session 27: all three together, each exact to the bit (the scored particles' prediction at the
four instants, the near set's prediction and its distances in one call over the instants, and
DecBC's nearest-link stimulus over them), with the sensed walls filtered by their boxes: DecBC
11.7x against 9.8x (ratio 1.19) and CenBC 11.4x against 8.7x (1.31) in the closed loop alone,
the open-loop gait 1.03 (3 seeds x 10 s x 4 rounds each, the runs identical; an earlier 5-round
DecBC run on a slow stretch: 1.10). Kept. At the session's end, with the factor spreads batched
too: DecBC 12.9x against 9.8x (1.32, 5 rounds), CenBC 20.7x against 12.8x (1.62, 3 rounds). Each run now reports the loop's own real-time factor
too (the run's ``realtime_factor``), with the imports made before the clock starts: timing the
whole run diluted the ratio with the imports and the set-up.

    git worktree add /tmp/before <commit>
    python bench/checkout_speed.py --other /tmp/before [--controller decbc] [--scene peg-array] [--seeds 3] [--rounds 2]
        [--settings JSON]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ONE_RUN = """
import json, sys, time, torch
torch.set_num_threads(1)
sys.path.insert(0, {root!r})
from pgm_snake.experiments import RunSpec, run_in_simulation
import pgm_snake.simulate, robots.sim.metrics  # imported before the clock starts: the loop is what is timed
spec = RunSpec({controller!r}, {scene!r}, {robot!r}, seed={seed}, seconds={seconds}, settings={settings!r})
t = time.perf_counter()
m = run_in_simulation(spec)
wall = time.perf_counter() - t
print(json.dumps({{"wall": wall, "seconds": {seconds}, "loop": m["realtime_factor"], "collisions": m["unexpected_collisions"],
                  "path": m["path_length"]}}))
"""


def one(root: Path, python: str, a: argparse.Namespace, seed: int) -> dict:
    code = ONE_RUN.format(root=str(root), controller=a.controller, scene=a.scene, robot=a.robot, seed=seed, seconds=a.seconds,
                          settings=json.loads(a.settings))
    out = subprocess.run([python, "-c", code], cwd=root, capture_output=True, text=True, check=True,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--other", required=True, help="the other checkout (e.g. a git worktree at an earlier commit)")
    ap.add_argument("--controller", default="decbc")
    ap.add_argument("--scene", default="peg-array")
    ap.add_argument("--robot", default="acm-r5")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--settings", default="{}", help="the controller's settings as JSON, e.g. '{\"sweep\": 1}'")
    a = ap.parse_args()
    here, other = Path(__file__).resolve().parents[1], Path(a.other).resolve()
    python = sys.executable
    got: dict[str, list[dict]] = {"this": [], "other": []}
    for _ in range(a.rounds):
        for seed in range(a.seeds):
            for name, root in (("this", here), ("other", other)):
                got[name].append({"seed": seed, **one(root, python, a, seed)})
    same = all(x["collisions"] == y["collisions"] and x["path"] == y["path"] for x, y in zip(got["this"], got["other"], strict=True))
    rt = {k: statistics.median(r["seconds"] / r["wall"] for r in v) for k, v in got.items()}
    loop = {k: statistics.median(r["loop"] for r in v) for k, v in got.items()}
    print(f"{a.controller} on {a.scene}, {a.seeds} seeds x {a.seconds:g} s x {a.rounds} rounds, one core, alternating")
    print(f"  the run (set-up, loop, metrics): this checkout {rt['this']:.1f}x real time; the other ({other}) {rt['other']:.1f}x; "
          f"ratio {rt['this'] / rt['other']:.2f}")
    print(f"  the closed loop alone (the run's realtime_factor): this {loop['this']:.1f}x; the other {loop['other']:.1f}x; "
          f"ratio {loop['this'] / loop['other']:.2f}")
    print(f"  the same runs in both: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
