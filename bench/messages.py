"""Benchmark: DisBC's inter-link message schemes (5.17) side by side in one run, one thread.

For each size (L links in a chain, N particles per link), every scheme computes the messages of
one step from the same particles and weights: the median time per step's messages, the ratio to
the exact messages, and the error, the largest total-variation distance of a link's weights from
those the exact messages give. Then whole steps (propagate, messages, the per-link inputs with
20 obstacles and a target, normalising, resampling) with the default scheme beside the exact
one, for the issue's goals: N=1000, L=64 at most 20 ms; N=5000, L=64 at most 100 ms; the cost
linear in L (8 to 64: ratio at most 8) and in N (1000 to 5000: ratio at most 6). Prints tables,
writes ``bench/results/messages.json``.

    python bench/messages.py [--sizes 8x1000,8x5000,64x1000] [--repeat 5] [--steps 8x1000,...] [--no-processes]

Last, the process mode (one worker per link) against the batched filter at L=8, N=1000 with the
exact messages (goal: at least 1.6x on this 2-core machine).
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

import inference  # noqa: E402
from inference.base import Prior, Surroundings  # noqa: E402
from inference.resampling import normalise_log_weights  # noqa: E402
from models import DBN  # noqa: E402
from models.densities import GaussianCoupling, GaussianObservation, RandomWalk, SnakeInput  # noqa: E402
from models.kinematics import SnakeGeometry  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402

torch.set_num_threads(1)
SCHEMES = (("exact", 0), ("subsample", 128), ("subsample", 512), ("gaussian", 0))


def chain(L: int, inputs: bool = False) -> DBN:
    """L links in a chain with the benchmark's densities: random walk 0.05 rad, the Gaussian
    observation (sigma_o = 0.1), the inter-link likelihood (5.9) (sigma_c = 0.1) and, with
    ``inputs``, the snake input density."""
    dbn = DBN(plates={"l": L}, roles={"q": "observed", **({"o": "input"} if inputs else {})}, name=f"chain-{L}")
    dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]", "x[t,l] -- x[t,l+1]")
    dbn.density("x[t+1,l] | x[t,l]", RandomWalk(0.05), event_shape=(2,))
    dbn.density("q[t,l] | x[t,l]", GaussianObservation(sigma_o=0.1)).potential("x[t,l] -- x[t,l+1]", GaussianCoupling(sigma_c=0.1))
    if inputs:
        dbn.add("x[t,l] -> o[t,l]", "x[t+1,l] -> o[t,l]").density("o[t,l] | x[t+1,l], x[t,l]", SnakeInput())
    return dbn


def run_size(L: int, n: int, repeat: int) -> list[dict]:
    filters = {(m, k): inference.compile(chain(L), backend="distributed", particles=n, messages=m, message_samples=max(k, 1),
                                         check=False) for m, k in SCHEMES}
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


def step_times(L: int, n: int, repeat: int, schemes: tuple[str, ...]) -> dict[str, float]:
    """Median seconds per whole step for each scheme, the schemes taking their steps in turns."""
    g = torch.Generator().manual_seed(0)
    obstacles = torch.stack([-0.2 * L * torch.rand(20, generator=g), 0.3 * (torch.rand(20, generator=g) - 0.5)], dim=1)
    xy = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(L + 1)])
    s = Surroundings(xy, torch.zeros(L + 1), 0.0, torch.tensor([3.0, 0.5]), obstacles, torch.full((20,), 0.05))
    q = torch.full((L, 2), 0.3)
    filters = {m: inference.compile(chain(L, inputs=True), backend="distributed", particles=n, messages=m,
                                    geometry=SnakeGeometry(n_joints=L), check=False) for m in schemes}
    times: dict[str, list[float]] = {m: [] for m in schemes}
    for f in filters.values():
        f.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))
    for r in range(repeat + 2):
        for m, f in filters.items():
            if m == "exact" and r > 2 and n * n * L > 2e8:
                continue
            t0 = time.perf_counter()
            f.step(q, s)
            if r:
                times[m].append(time.perf_counter() - t0)
    return {m: statistics.median(v) for m, v in times.items()}


def _in_turns(a, b, q: torch.Tensor, repeat: int) -> tuple[float, float]:
    """Median seconds per step of filters ``a`` and ``b``, stepping in turns (the first turn warms up)."""
    ta, tb = [], []
    for r in range(repeat + 1):
        t0 = time.perf_counter()
        a.step(q)
        t1 = time.perf_counter()
        b.step(q)
        t2 = time.perf_counter()
        if r:
            ta.append(t1 - t0)
            tb.append(t2 - t1)
    return statistics.median(ta), statistics.median(tb)


def process_mode(L: int, n: int, repeat: int) -> dict[str, float]:
    """At L links, N particles: the batched filter in this process against the worker processes
    (one per core, exact messages) and, where Ray is installed, against Ray actors (one per link,
    exact and Gaussian messages), steps taken in turns."""
    from inference.ray_workers import ray_available

    prior = Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1))
    q = torch.full((L, 2), 0.3)
    out: dict[str, float] = {"L": L, "N": n, "cores": os.cpu_count() or 1}
    modes = [("processes", "exact")]
    if ray_available()[0]:
        modes += [("ray", "exact"), ("ray", "gaussian")]
    for name, scheme in modes:
        batched = inference.compile(chain(L), backend="distributed", particles=n, messages=scheme, check=False)
        batched.init(prior)
        with inference.compile(chain(L), backend="distributed", particles=n, messages=scheme, check=False, workers=name) as other:
            other.init(prior)
            t_batched, t_other = _in_turns(batched, other, q, repeat)
        key = "processes" if name == "processes" else f"ray_{scheme}"
        out[f"{key}_ms"] = 1e3 * t_other
        out["batched_ms" if name == "processes" else f"batched_{scheme}_ms"] = 1e3 * t_batched
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="8x1000,8x5000,64x1000")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--steps", default="8x1000,8x5000,64x1000,64x5000")
    ap.add_argument("--no-processes", dest="processes", action="store_false", help="skip the process-mode comparison")
    args = ap.parse_args()
    rows = []
    print(f"{'L':>4} {'N':>6} {'scheme':<16} {'ms / step':>10} {'x exact':>9} {'TV from exact':>14}", flush=True)
    for size in args.sizes.split(","):
        L, n = (int(v) for v in size.split("x"))
        for r in run_size(L, n, args.repeat):
            rows.append(r)
            print(f"{r['L']:>4} {r['N']:>6} {r['scheme']:<16} {r['ms']:10.2f} {r['speed_up_over_exact']:9.1f} "
                  f"{r['tv_from_exact']:14.4f}", flush=True)
    steps = []
    print(f"\n{'L':>4} {'N':>6} {'auto scheme':<12} {'ms / step':>10} {'exact ms / step':>16} {'x exact':>8}", flush=True)
    for size in (s for s in args.steps.split(",") if s):
        L, n = (int(v) for v in size.split("x"))
        from inference.distributed import message_scheme_for

        auto = message_scheme_for("auto", n, L)
        schemes = (auto,) if n * n * L > 1e9 else tuple(dict.fromkeys((auto, "exact")))
        t = step_times(L, n, args.repeat, schemes)
        exact = t.get("exact", float("nan"))
        steps.append({"L": L, "N": n, "scheme": auto, "ms": 1e3 * t[auto], "exact_ms": 1e3 * exact})
        print(f"{L:>4} {n:>6} {auto:<12} {1e3 * t[auto]:10.2f} {1e3 * exact:16.2f} {exact / t[auto]:8.1f}", flush=True)
    proc = process_mode(8, 1000, args.repeat) if args.processes else None
    if proc is not None:
        print(f"\nprocess mode, exact messages, L=8, N=1000 on {proc['cores']} cores: batched {proc['batched_ms']:.1f} ms, "
              f"one worker per core {proc['processes_ms']:.1f} ms ({proc['batched_ms'] / proc['processes_ms']:.2f}x)")
        for scheme in ("exact", "gaussian"):
            if f"ray_{scheme}_ms" in proc:
                print(f"Ray mode (local Ray, one actor per link), {scheme} messages: {proc[f'ray_{scheme}_ms']:.1f} ms per step "
                      f"against {proc[f'batched_{scheme}_ms']:.1f} ms batched")
    by = {(r["L"], r["N"]): r["ms"] for r in steps}
    goals = []
    if (64, 1000) in by:
        goals.append(("N=1000, L=64 at most 20 ms", by[(64, 1000)] <= 20))
    if (64, 5000) in by:
        goals.append(("N=5000, L=64 at most 100 ms", by[(64, 5000)] <= 100))
    if (8, 1000) in by and (64, 1000) in by:
        goals.append((f"linear in L (8 to 64 at N=1000: ratio {by[(64, 1000)] / by[(8, 1000)]:.2f}, at most 8)",
                      by[(64, 1000)] / by[(8, 1000)] <= 8))
    if (64, 1000) in by and (64, 5000) in by:
        goals.append((f"linear in N (1000 to 5000 at L=64: ratio {by[(64, 5000)] / by[(64, 1000)]:.2f}, at most 6)",
                      by[(64, 5000)] / by[(64, 1000)] <= 6))
    if proc is not None:
        ratio = proc["batched_ms"] / proc["processes_ms"]
        goals.append((f"process mode at least 1.6x the batched one (L=8, N=1000, exact: {ratio:.2f}x)", ratio >= 1.6))
    for text, met in goals:
        print(f"goal {text}:", "met" if met else "NOT met")
    out = write_text_atomic(Path(__file__).parent / "results" / "messages.json",
                            json.dumps({"rows": rows, "steps": steps, "process_mode": proc, "goals": [{"goal": t, "met": m} for t, m in goals]},
                                       indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":  # the guard matters: the process mode spawns workers that import this file
    sys.exit(main())
