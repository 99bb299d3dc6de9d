"""Experiment (issue 12, Table 5.1 / Fig. 8.2): why CenBC does not degrade with few samples here.

The thesis reports CenBC collapsing at 90 samples (18.8 collisions against 3.8 at 300, Table
5.1) and much worse with few samples in Fig. 8.2; ours is flat from 90 to 600 samples within the
intervals (docs/results/table-5.1.md, fig-8.2.md). A sample size matters through the Monte Carlo
error of what the filter hands the gait: the weighted mean of the shape particles. This bench
measures that error directly, on fixed inputs, so the closed loop's chaos does not hide it.

The protocol, fixed before it ran:

1. Record: CenBC at its defaults (300 particles) on ``peg-array`` (ACM-R5), seeds 0-4; at every
   filter update, the observation and the surroundings the filter is handed.
2. Replay each recorded sequence to CenBC's filter (the same settings) at N = 30, 90, 300 and
   1000 particles, 8 filter seeds each, and at N = 10000 with 2 filter seeds as the reference.
3. Report per N: the executed shape's error against the reference (RMS over updates and joints,
   amplitude and offset apart, rad); the effective sample size after the last weighting as a
   fraction of N (median and 5th percentile over updates); and, for scale, how much the
   reference shape moves over a run (the RMS of its change from one update to the next) and the
   reference cloud's std, and the reference's own Monte Carlo error (its two seeds apart).

After the first run, one measure was added (the rest unchanged): the filter's ESS after the last
weighting counts the copies that the resampling between the J = 3 rounds made, so the ESS over
distinct particles (the weights of copies summed) is reported beside it.

    python bench/sample_size.py [--seeds 5] [--out docs/results]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sweep_closed_loop import versions  # noqa: E402

from pgm_snake.controllers import make_controller  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402
from pgm_snake.loop import run_loop  # noqa: E402
from robots.sim.simulation import SnakeSim  # noqa: E402

SIZES = (30, 90, 300, 1000)
REFERENCE, REFERENCE_SEEDS, FILTER_SEEDS = 10_000, 2, 8
SCENE, ROBOT = "peg-array", "acm-r5"


def record(seed: int) -> list[tuple]:
    """The (observation, surroundings) pairs CenBC's filter is handed in one closed-loop run."""
    c = make_controller("cenbc")
    inputs: list[tuple] = []
    step = c._filter_step

    def recording(q, objects):
        inputs.append((q, objects))
        return step(q, objects)

    c._filter_step = recording
    with SnakeSim(ROBOT, SCENE, seed=seed) as sim:
        run_loop(sim, c, seconds=30.0, reset_seed=seed)
    c.close()
    return inputs


def replay(seed: int, inputs: list[tuple], particles: int, filter_seed: int) -> dict[str, np.ndarray]:
    """The filter's estimates on ``inputs``: states [T, L, 2], ESS fractions [T], cloud std [T, L, 2]."""
    c = make_controller("cenbc", particles=particles, seed=filter_seed)
    with SnakeSim(ROBOT, SCENE, seed=seed) as sim:
        c.reset(sim, sim.reset(seed))
    states, ess, distinct, spread = [], [], [], []
    for q, objects in inputs:
        est = c._filter_step(q, objects)
        w = torch.softmax(est.log_weights, 0)[:, None, None]
        mean = (w * est.particles).sum(0)
        states.append(est.state.numpy().astype(float))
        ess.append(est.ess / particles)
        # the ESS over distinct particles: the rounds before the last resample, and a copy is no new sample
        _, which = torch.unique(est.particles.reshape(particles, -1), dim=0, return_inverse=True)
        mass = torch.zeros(int(which.max()) + 1, dtype=w.dtype).index_add_(0, which, w[:, 0, 0])
        distinct.append(float(1.0 / (mass * mass).sum()) / particles)
        spread.append(torch.sqrt((w * (est.particles - mean) ** 2).sum(0)).numpy().astype(float))
    c.close()
    return {"state": np.array(states), "ess": np.array(ess), "distinct": np.array(distinct), "spread": np.array(spread)}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", default="docs/results")
    a = ap.parse_args()
    torch.set_num_threads(1)
    rows = {n: {"amplitude": [], "offset": [], "ess_median": [], "ess_p5": [], "distinct_median": [], "distinct_p5": []}
            for n in SIZES}
    scale = {"change_amplitude": [], "change_offset": [], "spread_amplitude": [], "spread_offset": [], "reference_amplitude": [],
             "reference_offset": []}
    for seed in range(a.seeds):
        inputs = record(seed)
        refs = [replay(seed, inputs, REFERENCE, 1000 + s) for s in range(REFERENCE_SEEDS)]
        ref = np.mean([r["state"] for r in refs], axis=0)  # [T, L, 2]
        step = np.diff(ref, axis=0)
        scale["change_amplitude"].append(float(np.sqrt((step[..., 0] ** 2).mean())))
        scale["change_offset"].append(float(np.sqrt((step[..., 1] ** 2).mean())))
        scale["spread_amplitude"].append(float(refs[0]["spread"][..., 0].mean()))
        scale["spread_offset"].append(float(refs[0]["spread"][..., 1].mean()))
        gap = refs[0]["state"] - refs[1]["state"]  # the reference's own Monte Carlo error: its two seeds apart
        scale["reference_amplitude"].append(float(np.sqrt((gap[..., 0] ** 2).mean()) / 2))
        scale["reference_offset"].append(float(np.sqrt((gap[..., 1] ** 2).mean()) / 2))
        for n in SIZES:
            for fs in range(FILTER_SEEDS):
                r = replay(seed, inputs, n, fs)
                err = r["state"] - ref
                rows[n]["amplitude"].append(float(np.sqrt((err[..., 0] ** 2).mean())))
                rows[n]["offset"].append(float(np.sqrt((err[..., 1] ** 2).mean())))
                rows[n]["ess_median"].append(float(np.median(r["ess"])))
                rows[n]["ess_p5"].append(float(np.percentile(r["ess"], 5)))
                rows[n]["distinct_median"].append(float(np.median(r["distinct"])))
                rows[n]["distinct_p5"].append(float(np.percentile(r["distinct"], 5)))
        print(json.dumps({"seed": seed, "updates": len(inputs),
                          **{f"n{n}": round(statistics.mean(rows[n]["offset"][-FILTER_SEEDS:]), 4) for n in SIZES}}), flush=True)
    mean = statistics.mean
    lines = ["# Why CenBC does not degrade with few samples here (Table 5.1, Fig. 8.2)", "",
             "Generated by `python bench/sample_size.py`; the protocol is in its docstring. CenBC's filter at its defaults is "
             f"replayed on the inputs it was handed in closed loop ({SCENE}, ACM-R5, seeds 0-{a.seeds - 1}), at each sample size "
             f"with {FILTER_SEEDS} filter seeds, against a reference at N = {REFERENCE} ({REFERENCE_SEEDS} filter seeds). "
             f"Measured with {', '.join(f'{k} {v}' for k, v in versions().items())}.", "",
             "| particles | shape error against the reference, amplitude / offset (rad, RMS) | ESS / N after the last weighting: "
             "median, 5th percentile | ESS / N over distinct particles: median, 5th percentile |", "|---|---|---|---|"]
    for n in SIZES:
        r = rows[n]
        lines.append(f"| {n} | {mean(r['amplitude']):.4f} / {mean(r['offset']):.4f} | {mean(r['ess_median']):.2f}, "
                     f"{mean(r['ess_p5']):.2f} | {mean(r['distinct_median']):.3f}, {mean(r['distinct_p5']):.3f} |")
    lines += ["", f"For scale, the reference shape changes by {mean(scale['change_amplitude']):.4f} rad (amplitude) and "
              f"{mean(scale['change_offset']):.4f} rad (offset) from one update to the next (RMS), and its cloud's std is "
              f"{mean(scale['spread_amplitude']):.4f} / {mean(scale['spread_offset']):.4f} rad. The reference's own Monte Carlo "
              f"error (half the RMS between its two filter seeds): {mean(scale['reference_amplitude']):.4f} / "
              f"{mean(scale['reference_offset']):.4f} rad.", ""]
    out = Path(a.out)
    write_text_atomic(out / "sample-size.md", "\n".join(lines))
    write_text_atomic(out / "sample-size.json", json.dumps({"rows": rows, "scale": scale, "versions": versions()}, indent=1) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
