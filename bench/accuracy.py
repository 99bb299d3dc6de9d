"""Benchmark of the thesis's claim for DisBC (Chapter 5): as the robot grows, per-link filters are
more accurate than the joint-state filter at the same compute. One thread, one run.

The model (a linear-Gaussian chain, so the exact posterior is a Kalman filter's): each link's
state (2 components) follows a random walk, x[t+1,l] = x[t,l] + N(0, sigma_d^2); each link is
observed, q[t,l] ~ N(x[t,l], sigma_o^2); and each line between neighbouring links is the
coupling N(x[t,l+1]; x[t,l], sigma_c^2) of (5.9), taken as an observation of their difference
(zero, with variance sigma_c^2), which is what the joint-state filter weighs by and what the
exact filter conditions on. Both filters compile from the one model with these densities
attached: ``sis`` runs the joint state ``[N, L, 2]`` (one round, the proposal the dynamics, the
lines' potential a factor of the slice); ``distributed`` runs DisBC's per-link filters with their
messages (5.17) (the default scheme: exact while links x particles^2 <= 2e6, Gaussian above).

For L = 4 ... 64 and several sample sizes, the error is the root mean square over links, steps
and seeds of (estimate - exact mean) / exact std; the time is the median wall time per step.
Writes ``docs/results/accuracy-vs-compute.{md,json,png}``.

    python bench/accuracy.py [--links 4,8,16,32,64] [--steps 30] [--seeds 3] [--out docs/results]
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

import inference  # noqa: E402
from inference import Prior  # noqa: E402
from models import DBN  # noqa: E402
from models.densities import GaussianCoupling, GaussianObservation, RandomWalk  # noqa: E402
from pgm_snake.files import write_bytes_atomic, write_text_atomic  # noqa: E402

torch.set_num_threads(1)
SIGMA_D, SIGMA_O, SIGMA_C, D = 0.05, 0.1, 0.1, 2
SIS_SIZES = (100, 300, 1000, 3000, 10000)
DISBC_SIZES = (30, 100, 300, 1000, 3000)


def chain_model(L: int) -> DBN:
    """The chain with its densities attached: both backends compile from it."""
    dbn = DBN(plates={"l": L}, roles={"q": "observed"}, name=f"chain-{L}")
    dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]", "x[t,l] -- x[t,l+1]")
    dbn.density("x[t+1,l] | x[t,l]", RandomWalk(SIGMA_D), event_shape=(D,))
    dbn.density("q[t,l] | x[t,l]", GaussianObservation(sigma_o=SIGMA_O))
    return dbn.potential("x[t,l] -- x[t,l+1]", GaussianCoupling(sigma_c=SIGMA_C))


def kalman(qs: np.ndarray, m0: np.ndarray, s0: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact filtering means and stds ``[T, L, D]``: per component (independent), state ``[L]``,
    observations: each link (variance sigma_o^2) and each line's difference (0, variance sigma_c^2)."""
    T, L, _ = qs.shape
    H = np.vstack([np.eye(L), np.eye(L, k=1)[: L - 1] - np.eye(L)[: L - 1]])
    R = np.diag([SIGMA_O**2] * L + [SIGMA_C**2] * (L - 1))
    means, stds = np.zeros(qs.shape), np.zeros(qs.shape)
    for d in range(D):
        m, P = m0[:, d].copy(), np.eye(L) * s0**2
        for t in range(T):
            P = P + np.eye(L) * SIGMA_D**2
            y = np.concatenate([qs[t, :, d], np.zeros(L - 1)])
            S = H @ P @ H.T + R
            K = np.linalg.solve(S, H @ P).T
            m = m + K @ (y - H @ m)
            P = (np.eye(L) - K @ H) @ P
            means[t, :, d], stds[t, :, d] = m, np.sqrt(np.diag(P))
    return means, stds


def data(L: int, T: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Observations of a smooth body: a common random walk plus small per-link walks."""
    rng = np.random.default_rng(seed)
    common = np.cumsum(rng.normal(0, SIGMA_D, (T, 1, D)), axis=0)
    own = np.cumsum(rng.normal(0, SIGMA_D / 3, (T, L, D)), axis=0)
    truth = 0.3 + common + own
    return truth + rng.normal(0, SIGMA_O, truth.shape), truth


def run(backend: str, L: int, n: int, qs: np.ndarray, prior: Prior, seed: int) -> tuple[np.ndarray, list[float]]:
    f = inference.compile(chain_model(L), backend=backend, particles=n, rounds=1, seed=seed, check=False)
    f.init(prior)
    out, times = [], []
    for q in qs:
        t0 = time.perf_counter()
        est = f.step(torch.as_tensor(q, dtype=torch.float32))
        times.append(time.perf_counter() - t0)
        out.append(est.state.numpy())
    return np.stack(out), times


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", default="4,8,16,32,64")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "results"))
    args = ap.parse_args()
    rows = []
    print(f"{'L':>3} {'backend':<12} {'N':>6} {'ms / step':>10} {'error (exact stds)':>19}", flush=True)
    for L in (int(v) for v in args.links.split(",")):
        for backend, sizes in (("sis", SIS_SIZES), ("distributed", DISBC_SIZES)):
            for n in sizes:
                errs, times = [], []
                for seed in range(args.seeds):
                    qs, _ = data(L, args.steps, seed)
                    m0, s0 = np.full((L, D), 0.3), 0.1
                    exact_m, exact_s = kalman(qs, m0, s0)
                    prior = Prior(torch.as_tensor(m0, dtype=torch.float32), torch.full((L, D), s0))
                    est, ts = run(backend, L, n, qs, prior, seed)
                    errs.append(((est - exact_m) / exact_s)[5:] ** 2)
                    times += ts[2:]
                err = float(math.sqrt(np.mean(np.concatenate(errs))))
                rows.append({"L": L, "backend": backend, "N": n, "ms": 1e3 * statistics.median(times), "error": err})
                print(f"{L:>3} {backend:<12} {n:>6} {rows[-1]['ms']:10.2f} {err:19.3f}", flush=True)
    verdicts = []
    for L in sorted({r["L"] for r in rows}):
        sis = sorted((r for r in rows if r["L"] == L and r["backend"] == "sis"), key=lambda r: r["ms"])
        dis = [r for r in rows if r["L"] == L and r["backend"] == "distributed"]
        wins = []
        for r in dis:  # SIS's error at DisBC's time, interpolated in log time (within SIS's range)
            ts = [math.log(s["ms"]) for s in sis]
            if ts[0] <= math.log(r["ms"]) <= ts[-1]:
                sis_err = float(np.interp(math.log(r["ms"]), ts, [s["error"] for s in sis]))
                wins.append((r["N"], r["ms"], r["error"], sis_err))
        better = [w for w in wins if w[2] < w[3]]
        verdicts.append({"L": L, "compared": len(wins), "distributed_better": len(better),
                         "points": [{"N": n, "ms": ms, "distributed": e, "sis_at_same_time": s} for n, ms, e, s in wins]})
        print(f"L={L}: at equal time per step, distributed more accurate than sis at {len(better)} of {len(wins)} "
              "matched sample sizes", flush=True)
    out = Path(args.out)
    payload = {"model": {"sigma_d": SIGMA_D, "sigma_o": SIGMA_O, "sigma_c": SIGMA_C, "dim": D}, "steps": args.steps,
               "seeds": args.seeds, "rows": rows, "verdicts": verdicts}
    write_text_atomic(out / "accuracy-vs-compute.json", json.dumps(payload, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    Ls = sorted({r["L"] for r in rows})
    fig, axs = plt.subplots(1, len(Ls), figsize=(3.2 * len(Ls), 3.2), sharey=True)
    for ax, L in zip(np.atleast_1d(axs), Ls, strict=True):
        for backend, colour in (("sis", "C0"), ("distributed", "C2")):
            rs = sorted((r for r in rows if r["L"] == L and r["backend"] == backend), key=lambda r: r["ms"])
            ax.plot([r["ms"] for r in rs], [r["error"] for r in rs], "o-", color=colour, label=backend)
            for r in rs:
                ax.annotate(str(r["N"]), (r["ms"], r["error"]), fontsize=6, xytext=(2, 2), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_title(f"L = {L}")
        ax.set_xlabel("ms per step")
    np.atleast_1d(axs)[0].set_ylabel("error against the Kalman filter (stds)")
    np.atleast_1d(axs)[0].legend(fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    write_bytes_atomic(out / "accuracy-vs-compute.png", buf.getvalue())
    lines = ["# Accuracy at equal compute: `sis` against `distributed` as the chain grows", "",
             f"Generated by `python bench/accuracy.py`: {args.seeds} seeds x {args.steps} steps per point, one thread. "
             "The error is the root mean square of (estimate - exact mean) / exact std over links, steps 5 on and seeds; "
             "the exact answer is a Kalman filter on the joint state. See the script's docstring for the model.", "",
             "| L | backend | N | ms / step | error |", "|---|---|---|---|---|"]
    lines += [f"| {r['L']} | {r['backend']} | {r['N']} | {r['ms']:.2f} | {r['error']:.3f} |" for r in rows]
    lines += ["", "At equal wall time per step (SIS's error interpolated at DisBC's time, in log time):", ""]
    lines += [f"- L = {v['L']}: `distributed` more accurate at {v['distributed_better']} of {v['compared']} matched sizes"
              for v in verdicts]
    lines += ["", "DisBC's messages are exact while links x particles^2 <= 2e6 and Gaussian above (the default), which is "
              "why a smaller sample can take longer than a larger one. The points are labelled with N.", "",
              "![error against time per step](accuracy-vs-compute.png)", ""]
    write_text_atomic(out / "accuracy-vs-compute.md", "\n".join(lines))
    print(f"wrote {out}/accuracy-vs-compute.md, .json, .png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
