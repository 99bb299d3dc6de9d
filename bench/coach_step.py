"""Benchmark (issue 13): one decision of ``PgmSnake/SnakeNav-v0`` (shape actions; 10 control steps
of 10 ms physics) without a coach and with CCRL's coach (CenBC with the action, 300 particles,
one filter update per decision), side by side in one run, on one core. Goal: a coached step
under 5 ms.

    python bench/coach_step.py [--steps 200]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from pgm_snake.controllers import BayesianSettings, CoachController  # noqa: E402
from robots.sim import SnakeNavEnv  # noqa: E402


def per_step_ms(env: SnakeNavEnv, steps: int, rng: np.random.Generator) -> list[float]:
    env.reset(seed=0, options={"sim_seed": 5})
    out = []
    for _ in range(steps):
        a = rng.integers(0, 3, 2)
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        out.append(1000 * (time.perf_counter() - t0))
        if term or trunc:
            env.reset(seed=0, options={"sim_seed": 5})
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--particles", type=int, default=300)
    a = ap.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    plain = SnakeNavEnv(scene="train-coach", action_mode="shape")
    coached = SnakeNavEnv(scene="train-coach", action_mode="shape")
    coach = CoachController(1.0, BayesianSettings(particles=a.particles))
    coached.set_driver(coach)
    per_step_ms(plain, 20, rng), per_step_ms(coached, 20, rng)  # warm up
    rows = {}
    for name, env in (("uncoached", plain), (f"coached ({a.particles} particles)", coached)):
        ms = per_step_ms(env, a.steps, rng)
        rows[name] = (statistics.median(ms), float(np.percentile(ms, 90)))
    print(f"{'environment step':<28} {'median ms':>10} {'p90 ms':>8}")
    for name, (med, p90) in rows.items():
        print(f"{name:<28} {med:>10.2f} {p90:>8.2f}")
    (m0, _), (m1, _) = rows.values()
    print(f"coached / uncoached: {m1 / m0:.2f}x; goal: a coached step under 5 ms: {m1:.2f} ms: {'met' if m1 < 5 else 'NOT met'}")
    coach.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
