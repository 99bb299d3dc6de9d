"""Benchmark: DisBC's inter-link message schemes (5.17) side by side in one run, one thread.

For each size (L links in a chain, N particles per link), every scheme computes the messages of
one step from the same particles and weights: the median time per step's messages, the ratio to
the exact messages, and the error, the largest total-variation distance of a link's weights from
those the exact messages give. Prints a table, writes ``bench/results/messages.json``.

    python bench/messages.py [--sizes 8x1000,8x5000,64x1000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from inference.base import Prior  # noqa: E402
from inference.distributed import DistributedFilter  # noqa: E402
from inference.resampling import normalise_log_weights  # noqa: E402
from models.densities import RandomWalk  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402

torch.set_num_threads(1)
SCHEMES = (("exact", 0), ("subsample", 128), ("subsample", 512), ("gaussian", 0))


def run_size(L: int, n: int, repeat: int) -> list[dict]:
    neighbours = {i: tuple(j for j in (i - 1, i + 1) if 0 <= j < L) for i in range(L)}
    filters = {(m, k): DistributedFilter(n, neighbours, RandomWalk(0.05), sigma_c=0.1, messages=m, message_samples=max(k, 1))
               for m, k in SCHEMES}
    g = torch.Generator().manual_seed(0)
    mean = 0.3 + 0.1 * torch.randn(L, 2, generator=g)
    for f in filters.values():
        f.init(Prior(mean, torch.full((L, 2), 0.1)))
    x, prev, obs = filters[("exact", 0)].propagate(mean + 0.05 * torch.randn(L, 2, generator=g))
    times: dict = {key: [] for key in filters}
    weights = {}
    for r in range(repeat + 1):  # in turns, the first round warms up
        for key, f in filters.items():
            if key[0] == "exact" and r > 1 and n * n * L > 2e8:
                continue  # the exact messages at this size take seconds: timed twice
            t0 = time.perf_counter()
            msg = f.messages(x, prev, obs, set())
            if r:
                times[key].append(time.perf_counter() - t0)
            weights[key] = torch.exp(normalise_log_weights(prev + obs + msg))
    exact = weights[("exact", 0)]
    t_exact = statistics.median(times[("exact", 0)])
    rows = []
    for key in filters:
        t = statistics.median(times[key])
        err = 0.5 * (weights[key] - exact).abs().sum(-1).max().item()
        name = key[0] + (f" M={key[1]}" if key[1] else "")
        rows.append({"L": L, "N": n, "scheme": name, "ms": 1e3 * t, "speed_up_over_exact": t_exact / t, "tv_from_exact": err})
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="8x1000,8x5000,64x1000")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rows = []
    print(f"{'L':>4} {'N':>6} {'scheme':<16} {'ms / step':>10} {'x exact':>9} {'TV from exact':>14}", flush=True)
    for size in args.sizes.split(","):
        L, n = (int(v) for v in size.split("x"))
        for r in run_size(L, n, args.repeat):
            rows.append(r)
            print(f"{r['L']:>4} {r['N']:>6} {r['scheme']:<16} {r['ms']:10.2f} {r['speed_up_over_exact']:9.1f} "
                  f"{r['tv_from_exact']:14.4f}", flush=True)
    out = write_text_atomic(Path(__file__).parent / "results" / "messages.json", json.dumps({"rows": rows}, indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
