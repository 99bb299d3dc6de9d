"""Benchmark: per-step latency of the compiled backends, side by side in one run with Pyro's
``SMCFilter`` and a plain vectorised numpy version of the same SIS model (same densities, same
neighbour rule, same systematic resampling). One thread; the SIS step in its generic form and
fused (native C and ``torch.compile``), DecBC generic and fused (native), numpy and Pyro take
their steps in turns of 10.
Also the peak memory one step allocates. Prints a table, writes ``bench/results/filters.json``.

Model: random-walk dynamics, the (3.15) measurement, target attraction (3.13) and obstacle
repulsion (3.14) on predicted link positions, K=20 obstacles of which those within 0.3 m of a
link count, J=3 rounds (Pyro's SMCFilter does its one weighting per step).

    python bench/filters.py [--quick]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import resource
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import pyro  # noqa: E402
import pyro.distributions as pdist  # noqa: E402
import torch  # noqa: E402
from pyro.infer import SMCFilter  # noqa: E402
from torch.profiler import ProfilerActivity, profile  # noqa: E402

import inference  # noqa: E402
from inference import Prior, Surroundings  # noqa: E402
from models import DBN  # noqa: E402
from models.densities import (  # noqa: E402
    BhattacharyyaMeasurement,
    GaussianCoupling,
    GaussianObservation,
    RandomWalk,
    SnakeInput,
    near_obstacles,
    obstacle_repulsion,
    shape_likelihood,
    target_attraction,
)
from models.kinematics import SnakeGeometry, predict_links  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402

torch.set_num_threads(1)
SIGMA, SIGMA_M, SIGMA_A, SIGMA_R, ALPHA_R, RADIUS = 0.05, 0.5, 2.0, 0.15, 1.05, 0.3


def snake_model(L: int, lines: bool = False) -> DBN:
    """The benchmark's model with its densities attached (the peers use the same): CenBC's joint state
    (no lines between links) for sis and decoupled; with ``lines`` DisBC's chain, whose lines carry
    the inter-link likelihood (5.9)."""
    dbn = DBN(plates={"l": L}, roles={"q": "observed", "o": "input"}, name=f"snake-{L}")
    dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]", "x[t,l] -> o[t,l]", "x[t+1,l] -> o[t,l]")
    if lines:
        dbn.add("x[t,l] -- x[t,l+1]").potential("x[t,l] -- x[t,l+1]", GaussianCoupling())
        dbn.density("q[t,l] | x[t,l]", GaussianObservation())  # DisBC's per-link measurement (5.2.3)
    else:
        dbn.density("q[t,l] | x[t,l]", BhattacharyyaMeasurement(sigma_m=SIGMA_M))
    dbn.density("x[t+1,l] | x[t,l]", RandomWalk(SIGMA), event_shape=(2,))
    return dbn.density("o[t,l] | x[t+1,l], x[t,l]", SnakeInput(sigma_a=SIGMA_A, sigma_r=SIGMA_R, alpha_r=ALPHA_R, radius=RADIUS))


def native_build_seconds() -> float | None:
    """What building the native step costs at install: the C source compiled with the install's flags (s)."""
    import shutil
    import subprocess
    import tempfile

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    src = Path(__file__).resolve().parents[1] / "inference" / "kernels" / "sis_step.c"
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        done = subprocess.run([cc, "-O3", "-march=native", "-fno-math-errno", "-fPIC", "-shared", str(src), "-o",
                               str(Path(tmp) / "k.so"), "-lmvec", "-lm"], capture_output=True)
        return time.perf_counter() - t0 if done.returncode == 0 else None


def scene(L: int, K: int = 20, seed: int = 0) -> Surroundings:
    g = torch.Generator().manual_seed(seed)
    xy = torch.stack([torch.tensor([-0.201 * i, 0.0]) for i in range(L + 1)])
    along = -0.201 * L * torch.rand(K, generator=g)
    obstacles = torch.stack([along, 0.25 * (torch.rand(K, generator=g) - 0.5)], dim=1)
    return Surroundings(xy, torch.zeros(L + 1), 0.0, torch.tensor([3.0, 0.5]), obstacles, torch.full((K,), 0.05))


def timed(fn, steps: int) -> tuple[float, float]:
    fn()
    samples = []
    for _ in range(steps):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    samples.sort()
    return 1e3 * statistics.median(samples), 1e3 * samples[int(0.9 * (len(samples) - 1))]


def timed_together(fns: dict, steps: int, block: int = 10) -> dict[str, tuple[float, float]]:
    """Like :func:`timed` for several peers, in turns of ``block`` steps each (a x10, b x10, c x10,
    a x10, ...): the shared machine's slow spells fall on all of them alike, while each peer runs
    with its own data in the CPU caches, as a filter stepping in a loop does. (Alternating single
    steps instead measures each peer after the others flushed the caches, which mostly measures
    the others' memory traffic.)"""
    for fn in fns.values():
        fn()
    samples: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(-(-steps // block)):
        for k, fn in fns.items():
            for _ in range(block):
                t0 = time.perf_counter()
                fn()
                samples[k].append(time.perf_counter() - t0)
    out = {}
    for k, v in samples.items():
        v.sort()
        out[k] = (1e3 * statistics.median(v), 1e3 * v[int(0.9 * (len(v) - 1))])
    return out


# ----------------------------------------------------------------------------- numpy peer
class NumpySIS:
    """The same SIS step, vectorised in numpy (float32)."""

    def __init__(self, n: int, L: int, geo: SnakeGeometry, s: Surroundings, rounds: int = 3, seed: int = 0):
        self.rng = np.random.default_rng(seed)
        self.n, self.L, self.geo, self.rounds = n, L, geo, rounds
        self.x = (0.3 + 0.1 * self.rng.standard_normal((n, L, 2))).astype(np.float32)
        self.logw = np.full(n, -math.log(n), dtype=np.float32)
        self.s = {k: (None if v is None else v.numpy()) for k, v in vars(s).items() if k != "time"}
        mask = near_obstacles(s.link_xy, s.obstacles, s.radii, RADIUS).numpy()
        self.li, self.ki = np.nonzero(mask)

    def predict(self, x):
        g = self.geo
        amp, off = x[..., 0], x[..., 1]
        yaw = self.s["link_yaw"]
        travel = np.arctan2(np.sin(yaw).mean(), np.cos(yaw).mean())  # the body's direction of travel
        heading = travel - g.turn_gain * off.mean(-1) * g.horizon
        mid = 0.5 * (travel + heading)
        step = (g.speed_offset + g.speed_gain * amp.mean(-1)) * g.horizon  # models.kinematics.forward_speed, in numpy
        head = self.s["link_xy"][0] + np.stack([step * np.cos(mid), step * np.sin(mid)], -1)
        lidx = np.arange(1, g.n_joints + 1, dtype=np.float32)
        theta = amp * np.sin(g.omega * g.horizon + lidx * g.phase_lag) + off
        rel = np.concatenate([np.zeros_like(theta[:, :1]), np.cumsum(theta, -1)], -1)
        lh = heading[:, None] + rel - rel.mean(-1, keepdims=True)
        d = np.stack([np.cos(lh), np.sin(lh)], -1)
        steps = 0.5 * g.link_length * (d[:, :-1] + d[:, 1:])
        back = np.concatenate([np.zeros_like(steps[:, :1]), np.cumsum(steps, 1)], 1)
        return head[:, None, :] - back

    def step(self, q):
        x_new = self.x + SIGMA * self.rng.standard_normal(self.x.shape).astype(np.float32)
        logw = self.logw
        xy = self.predict(x_new)  # factors once per step, re-indexed after resampling (as ours)
        lp = -((xy[:, 0] - self.s["target"]) ** 2).sum(-1) / SIGMA_A**2
        diff = xy[:, self.li, :] - self.s["obstacles"][self.ki]
        dd = np.maximum(np.sqrt((diff * diff).sum(-1)) - self.s["radii"][self.ki], 0)
        lp = lp + np.log1p(-np.exp(-np.minimum(dd * dd / SIGMA_R**2, 60.0)) / ALPHA_R).sum(-1)
        v = 0.01  # the Bhattacharyya distance of equal variances: (mu1-mu2)^2 / (8 v)
        db = ((x_new - q) ** 2 / (8 * v)).sum((1, 2))
        lp = lp - db**2 / SIGMA_M**2
        for j in range(self.rounds):
            logw = logw + lp
            logw = logw - np.logaddexp.reduce(logw)
            w = np.exp(logw)
            if j < self.rounds - 1 or 1 / (w * w).sum() < 0.5 * self.n:
                cdf = np.cumsum(w)
                u = (np.arange(self.n) + self.rng.random()) / self.n
                idx = np.minimum(np.searchsorted(cdf / cdf[-1], u, side="right"), self.n - 1)
                x_new, lp = x_new[idx], lp[idx]
                logw = np.full(self.n, -math.log(self.n), dtype=np.float32)
        self.x, self.logw = x_new, logw
        return np.einsum("n,nld->ld", np.exp(logw), x_new)


# ----------------------------------------------------------------------------- Pyro peer
class PyroModel:
    def __init__(self, L, geo, s):
        self.L, self.geo, self.s = L, geo, s
        self.mask = near_obstacles(s.link_xy, s.obstacles, s.radii, RADIUS)
        self.pairs = self.mask.nonzero(as_tuple=True)  # as our InputInfluence does: the same code path

    def init(self, state, initial):
        self.t = 0
        state["x"] = pyro.sample("x_init", pdist.Normal(initial, 0.1).to_event(2))

    def step(self, state, q=None):
        self.t += 1
        x = pyro.sample(f"x_{self.t}", pdist.Normal(state["x"], SIGMA).to_event(2))
        state["x"] = x
        xy = predict_links(x, self.s.link_xy[0], 0.0, 0.0, self.geo)
        pyro.factor(f"input_{self.t}", target_attraction(xy, self.s.target, SIGMA_A)
                    + obstacle_repulsion(xy, self.s.obstacles, self.s.radii, self.mask, SIGMA_R, ALPHA_R, self.pairs))
        pyro.factor(f"measure_{self.t}", shape_likelihood(x, q, SIGMA_M))


class PyroGuide:
    def init(self, state, initial):
        self.t = 0
        pyro.sample("x_init", pdist.Normal(initial, 0.1).to_event(2))

    def step(self, state, q=None):
        self.t += 1
        pyro.sample(f"x_{self.t}", pdist.Normal(state["x"], SIGMA).to_event(2))


@contextlib.contextmanager
def quiet_stderr():
    """The profiler's C++ log lines (and its allocator warnings) go to file descriptor 2: silenced
    while it runs, so that the benchmark prints its tables only."""
    sys.stderr.flush()
    saved = os.dup(2)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def peak_step_bytes(step, numpy_peer: bool = False) -> int:
    """Peak memory one step allocates beyond what it started with (bytes): torch's allocations from
    the profiler's memory events (a running sum of allocations and frees in time order), numpy's
    from :mod:`tracemalloc`."""
    if numpy_peer:
        tracemalloc.start()
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        step()
        peak = tracemalloc.get_traced_memory()[1] - base
        tracemalloc.stop()
        return peak
    with quiet_stderr(), profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
        step()
    events = sorted((e.time_range.start if e.name == "[memory]" else e.time_range.end,
                     e.cpu_memory_usage if e.name == "[memory]" else e.self_cpu_memory_usage) for e in prof.events())
    live = peak = 0
    for _, change in events:
        live += change
        peak = max(peak, live)
    return peak


def bench_config(n: int, L: int, steps: int) -> dict:
    geo = SnakeGeometry(n_joints=L)
    s = scene(L)
    q = torch.full((L, 2), 0.3)
    prior = Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1))
    row: dict[str, object] = {"N": n, "L": L}
    model = snake_model(L)
    peers, memory = {}, {}
    for name, backend, fused, rounds in (("sis", "sis", False, 3), ("sis_j1", "sis", False, 1), ("sis_native", "sis", "native", 3),
                                         ("sis_compiled", "sis", "compiled", 3), ("decoupled", "decoupled", False, 3),
                                         ("decoupled_native", "decoupled", "native", 3)):
        f = inference.compile(model, backend=backend, particles=n, rounds=rounds, geometry=geo, check=False, fused=fused)
        f.init(prior)
        t0 = time.perf_counter()
        f.step(q, s)  # the compiled step compiles on its first call
        row[f"{name}_first_step_s"] = time.perf_counter() - t0
        peers[name] = lambda f=f: f.step(q, s)
        memory[name] = peak_step_bytes(peers[name]) + getattr(f.fused, "scratch_bytes", 0)  # the native step's fixed scratch
    npf = NumpySIS(n, L, geo, s)
    qn = q.numpy()
    peers["numpy_sis"] = lambda: npf.step(qn)
    memory["numpy_sis"] = peak_step_bytes(peers["numpy_sis"], numpy_peer=True)
    pyro.set_rng_seed(0)
    smc = SMCFilter(PyroModel(L, geo, s), PyroGuide(), num_particles=n, max_plate_nesting=0)
    smc.init(initial=torch.full((L, 2), 0.3))
    peers["pyro_smc"] = lambda: smc.step(q)
    memory["pyro_smc"] = peak_step_bytes(peers["pyro_smc"])
    row.update(timed_together(peers, steps))  # the peers in turns
    dist_f = inference.compile(snake_model(L, lines=True), backend="distributed", particles=n, geometry=geo, check=False)
    dist_f.init(prior)
    dist_steps = steps if n * L <= 500 * 64 else 2  # O(L N^2) messages
    row["distributed"] = timed(lambda: dist_f.step(q, s), dist_steps)
    # (at N=5000 a step takes about a minute under the profiler: not measured there; see the N=1000, L=64 run)
    memory["distributed"] = peak_step_bytes(lambda: dist_f.step(q, s)) if n * L <= 500 * 64 else None
    row["peak_step_bytes"] = memory
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps per configuration")
    args = ap.parse_args()
    steps = 10 if args.quick else 40
    rows = []
    cols = ("sis", "sis_j1", "sis_native", "sis_compiled", "decoupled", "decoupled_native", "distributed", "numpy_sis", "pyro_smc")
    print(f"{'N':>5} {'L':>3} | " + " ".join(f"{c:>13}" for c in cols) + " | pyro/native numpy/native pyro/sis"
          "   (median ms, p90 ms)")
    for n in (100, 500, 5000):
        for L in (8, 64):
            r = bench_config(n, L, steps if n < 5000 else max(5, steps // 4))
            rows.append(r)
            cell = lambda k: f"{r[k][0]:6.2f},{r[k][1]:6.2f}"  # noqa: E731
            print(f"{n:>5} {L:>3} | " + " ".join(f"{cell(c):>13}" for c in cols)
                  + f" | {r['pyro_smc'][0] / r['sis_native'][0]:11.2f} {r['numpy_sis'][0] / r['sis_native'][0]:12.2f}"
                  f" {r['pyro_smc'][0] / r['sis'][0]:9.2f}", flush=True)
            kib = lambda b: "-" if b is None else f"{b / 1024:.0f}"  # noqa: E731
            print(f"{'':>9} peak KiB per step: " + " ".join(f"{c} {kib(r['peak_step_bytes'][c])}" for c in cols), flush=True)
    # distributed scaling with L at N=100 per link
    sizes = {}
    for L in (8, 16, 32, 64):  # the sizes in turns too, so that a slow spell does not fall on one of them
        f = inference.compile(snake_model(L, lines=True), backend="distributed", particles=100, geometry=SnakeGeometry(n_joints=L),
                              check=False)
        f.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))
        sizes[L] = lambda f=f, L=L: f.step(torch.full((L, 2), 0.3), scene(L))  # new surroundings every step, as in a run
    scaling = {L: ms for L, (ms, _) in timed_together(sizes, steps).items()}
    print("distributed, N=100 per link: " + ", ".join(f"L={L}: {ms:.2f} ms" for L, ms in scaling.items())
          + f"; cost ratio L=64/L=8 = {scaling[64] / scaling[8]:.2f} (linear would be 8)")
    # memory of the [L, N, N'] messages at N=1000, L=64
    L, n = 64, 1000
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    chain = DBN(plates={"l": L}, roles={"q": "observed"}, name="chain").add("x[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]",
                                                                             "x[t,l] -- x[t,l+1]")
    chain.density("x[t+1,l] | x[t,l]", RandomWalk(SIGMA), event_shape=(2,)).density("q[t,l] | x[t,l]", GaussianObservation())
    big = inference.compile(chain.potential("x[t,l] -- x[t,l+1]", GaussianCoupling()), backend="distributed", particles=n,
                            messages="exact", check=False)
    big.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))
    t0 = time.perf_counter()
    big.step(torch.full((L, 2), 0.3))
    big_ms = 1e3 * (time.perf_counter() - t0)
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(f"distributed N=1000, L=64: one step {big_ms:.0f} ms; message chunk peak {big.peak_message_bytes / 2**20:.0f} MiB "
          f"(unchunked it would be {2 * (L - 1) * n * n * 4 * 3 / 2**30:.2f} GiB); process max RSS grew {(rss1 - rss0) / 1024:.0f} MiB")
    r500 = next(r for r in rows if r["N"] == 500 and r["L"] == 8)
    r5000 = next(r for r in rows if r["N"] == 5000 and r["L"] == 64)
    goals = {  # the SIS backend in its native fused form (compile(..., fused="native"))
        "sis_vs_pyro_N500_L8": r500["pyro_smc"][0] / r500["sis_native"][0],
        "sis_vs_numpy_N500_L8": r500["numpy_sis"][0] / r500["sis_native"][0],
        "sis_vs_pyro_N5000_L64": r5000["pyro_smc"][0] / r5000["sis_native"][0],
        "distributed_L64_over_L8": scaling[64] / scaling[8],
    }
    generic = {k.replace("sis_vs", "generic_sis_vs"): r[p][0] / r["sis"][0]
               for k, r, p in (("sis_vs_pyro_N500_L8", r500, "pyro_smc"), ("sis_vs_numpy_N500_L8", r500, "numpy_sis"),
                               ("sis_vs_pyro_N5000_L64", r5000, "pyro_smc"))}
    generic["generic_sis_j1_vs_pyro_N500_L8"] = r500["pyro_smc"][0] / r500["sis_j1"][0]
    print("goals (SIS, native fused step): >= 5x Pyro at N=500,L=8: {:.2f}x; >= 2x numpy: {:.2f}x; >= 2x Pyro at "
          "N=5000,L=64: {:.2f}x; distributed L=64/L=8 <= 8: {:.2f}".format(*goals.values()))
    print("the generic (unfused) SIS step, J=3: {:.2f}x Pyro, {:.2f}x numpy at N=500,L=8; {:.2f}x Pyro at N=5000,L=64; "
          "J=1 (one weighting, Pyro's algorithm; goal >= 2x): {:.2f}x Pyro at N=500,L=8".format(*generic.values()))
    goals.update(generic)
    build = native_build_seconds()
    forms = [("sis (generic)", "none", "CPU or any torch device"),
             ("sis native", f"C compiled at install: {build:.1f} s" if build is not None else "not built (no C compiler)",
              "CPU, float32 (Linux, glibc libmvec)"),
             ("sis compiled", f"torch.compile on the first step: {r500['sis_compiled_first_step_s']:.1f} s (N=500, L=8)",
              "CPU here; a GPU device is untested (none lent)"),
             ("decoupled native", "the same C library", "CPU, float32")]
    print("\n| form | cost to build | where it runs |\n|---|---|---|")
    for form, cost, where in forms:
        print(f"| {form} | {cost} | {where} |")
    out = {"rows": rows, "distributed_scaling_ms": scaling, "big_distributed": {"step_ms": big_ms, "peak_message_bytes": big.peak_message_bytes,
           "max_rss_growth_mib": (rss1 - rss0) / 1024}, "goals": goals, "threads": torch.get_num_threads(),
           "native_build_s": build}
    print(f"wrote {write_text_atomic(Path(__file__).parent / 'results' / 'filters.json', json.dumps(out, indent=1))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
