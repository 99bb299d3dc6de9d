"""Whether trained shape-action policies steer by the obstacle they see (issue 13; the protocol is
in ``bench/coach_rl.py``, *the better coach on the direction labels*).

    python bench/policy_obstacle_response.py RUN_PREFIX [RUN_PREFIX ...] [--runs runs/coach-rl-session12] [--seeds 10]

For each run prefix (a setting's run folders without ``-seedS``), each seed's final policy is asked
for its deterministic action at 4,000 agent states (6.1) drawn once (seed 0) from the ranges a
policy meets near obstacles: the target 0.3-4 m away at bearings within 1.5 rad, the nearest
obstacle's surface 0.02-0.5 m away at any bearing, the executed shape anywhere in its range.
Printed, the mean over the policies (and their range) of the share of states where

- the offset action changes when the obstacle is taken out of range (``d2 = max_range``);
- the amplitude action changes likewise;
- the offset action changes when the obstacle's bearing is mirrored (``phi2 -> -phi2``): a policy
  that steers away from the obstacle's side answers a mirrored obstacle differently.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robots.sim.env import MAX_RANGE  # noqa: E402

STATES = 4000


def probe_states(n: int = STATES, seed: int = 0) -> np.ndarray:
    """``[n, 6]`` agent states: (6.1) then the executed shape over its maxima."""
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(0.3, 4.0, n), rng.uniform(-1.5, 1.5, n), rng.uniform(0.02, 0.5, n),
                     rng.uniform(-np.pi, np.pi, n), rng.uniform(0.25, 1.0, n), rng.uniform(-0.8, 0.8, n)], 1).astype(np.float32)


def responses(policy_zip: Path, states: np.ndarray) -> tuple[float, float, float]:
    """(offset changed without the obstacle, amplitude changed likewise, offset changed with it mirrored)."""
    from stable_baselines3 import A2C

    model = A2C.load(policy_zip, device="cpu")
    if model.observation_space.shape != (states.shape[1],):
        raise SystemExit(f"error: {policy_zip} takes states of shape {model.observation_space.shape}; the probe is for the "
                         f"whole-body agent's (6.1) and shape, {states.shape[1]} values (CCRL, MFRL without --observe-coach)")
    hidden, mirrored = states.copy(), states.copy()
    hidden[:, 2], hidden[:, 3] = MAX_RANGE, 0.0
    mirrored[:, 3] = -states[:, 3]
    a = model.predict(states, deterministic=True)[0]
    h = model.predict(hidden, deterministic=True)[0]
    m = model.predict(mirrored, deterministic=True)[0]
    return float(np.mean(a[:, 1] != h[:, 1])), float(np.mean(a[:, 0] != h[:, 0])), float(np.mean(a[:, 1] != m[:, 1]))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("prefixes", nargs="+")
    ap.add_argument("--runs", default="runs/coach-rl-session12")
    ap.add_argument("--seeds", type=int, default=10)
    a = ap.parse_args()
    states = probe_states()
    print("| policies | offset answers the obstacle | amplitude answers it | offset answers its side |")
    print("|---|---|---|---|")
    for prefix in a.prefixes:
        zips = [Path(a.runs) / f"{prefix}-seed{s}" / "policy.zip" for s in range(a.seeds)]
        missing = [str(z) for z in zips if not z.is_file()]
        if missing:
            print(f"error: no final policy at {', '.join(missing)}", file=sys.stderr)
            return 2
        r = np.array([responses(z, states) for z in zips])
        cells = " | ".join(f"{r[:, j].mean():.2f} [{r[:, j].min():.2f}-{r[:, j].max():.2f}]" for j in range(3))
        print(f"| {prefix} | {cells} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
