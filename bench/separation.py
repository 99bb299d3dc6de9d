"""Benchmark: a separation query on a DBN unrolled to T=50 slices with L=12 links, against
networkx's ``is_d_separator`` on the same DAG, in the same run. Prints a table and writes
``bench/results/separation.json``.

Goal (issue 2): within 2x of networkx and under 50 ms per query.

Scaling (issue 14): one chain component of L links per slice (lines between the links), T=6, at
L = 300, 1,000 and 10,000: unrolling, a separation and a witness query that cross the whole
body, and one ``check`` of a claim, beside networkx's ``has_path`` on the same graph already
moralised (a lower bound for a networkx-based check: no anterior set, no moralisation).
Goal: separation and witness under 50 ms at L=1,000 and under 1 s at L=10,000.

    python bench/separation.py [--T 50] [--L 12] [--queries 20] [--repeat 15]
                               [--scaling 300,1000,10000]
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import signal
import statistics
import sys
import time
from pathlib import Path

import networkx as nx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from models import DBN, separated  # noqa: E402
from models.separation import moral_graph, witness  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402


def dag_dbn(L: int) -> DBN:
    """DisBC-like DAG: per-link dynamics, a directed chain along the body, observations, inputs."""
    dbn = DBN(plates={"l": L}, roles={"q": "observed", "o": "input"}, name="bench-dag")
    return dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -> x[t,l+1]", "x[t,l] -> q[t,l]", "o[t,l] -> x[t+1,l]")


def chain_dbn(L: int) -> DBN:
    dbn = DBN(plates={"l": L}, roles={"q": "observed", "o": "input"}, name="bench-chain")
    return dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -- x[t,l+1]", "x[t,l] -> q[t,l]", "o[t,l] -> x[t+1,l]")


def queries(T: int, L: int, n: int, seed: int = 0) -> list[tuple[set, set, set]]:
    rng = random.Random(seed)
    out = [
        ({f"x[{T - 1},1]"}, {f"x[0,{L}]"}, {f"x[{T // 2},{m}]" for m in range(1, L + 1)}),  # separated
        ({f"q[{T - 1},{L // 2}]"}, {"o[0,3]"}, {f"x[{T // 2},{m}]" for m in range(1, L // 2)}),  # connected
    ]
    while len(out) < n:
        t = rng.randrange(2, T)
        x = {f"q[{t},{rng.randint(1, L)}]"}
        y = {f"o[{rng.randrange(0, t - 1)},{rng.randint(1, L)}]"}
        s = rng.randrange(1, t)
        z = {f"x[{s},{m}]" for m in rng.sample(range(1, L + 1), rng.randint(1, L))}
        out.append((x, y, z))
    return out


class Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise Timeout


def networkx_moral_criterion(d: nx.DiGraph, x: set, y: set, z: set) -> bool:
    """The same criterion from networkx's own pieces: ancestral subgraph, ``moral_graph``,
    remove Z, look for a path."""
    an = set(x | y | z)
    for n in x | y | z:
        an |= nx.ancestors(d, n)
    m = nx.moral_graph(d.subgraph(an))
    m.remove_nodes_from(z)
    reach = set()
    for s in x:
        reach |= nx.node_connected_component(m, s)
    return not (reach & y)


def time_call(fn, repeat: int, budget_s: float = 1.0, limit_s: int = 0) -> float:
    """Median seconds over up to ``repeat`` calls, stopping once ``budget_s`` is spent
    (a call that alone takes longer is timed once)."""
    samples = []
    spent = 0.0
    for _ in range(repeat + 1):
        t0 = time.perf_counter()
        if limit_s:
            signal.signal(signal.SIGALRM, _alarm)
            signal.alarm(limit_s)
        try:
            fn()
        except Timeout:
            return float("inf")
        finally:
            if limit_s:
                signal.alarm(0)
        samples.append(time.perf_counter() - t0)
        spent += samples[-1]
        if spent > budget_s:
            break
    if len(samples) > 1:
        samples = samples[1:]  # the first call warms caches
    return statistics.median(samples)


def scaling_table(sizes: list[int], repeat: int) -> list[dict]:
    """Unroll, separate, find a witness and check one claim on long chain components (T=6)."""
    out = []
    if sizes:
        print(f"{'L':>6} {'nodes':>8} {'unroll s':>9} {'separated ms':>13} {'witness ms':>11} {'witness len':>11} "
              f"{'check s':>8} {'nx has_path ms':>15} {'ratio':>6}", flush=True)
    for L in sizes:
        dbn = chain_dbn(L)
        t0 = time.perf_counter()
        g = dbn.unroll(6)
        t_unroll = time.perf_counter() - t0
        x, y, z = {"x[5,1]"}, {f"o[0,{L}]"}, {"x[3,1]"}  # connected around x[3,1] through the body's lines
        assert not separated(g, x, y, z)
        t_sep = time_call(lambda: separated(g, x, y, z), repeat, budget_s=3.0)
        t_wit = time_call(lambda: witness(g, x, y, z), repeat, budget_s=3.0)
        path = witness(g, x, y, z)
        t0 = time.perf_counter()
        dbn.check("q[t,1] _||_ q[t-1,l] | x[t-1,1]", members={"l": [L]})
        t_check = time.perf_counter() - t0
        # the peer: networkx searching the same graph already moralised (our moral_graph, Z removed), a
        # lower bound for any networkx-based check (it leaves out the anterior set and the moralisation)
        # (the moral graph marries the ~2L parents of each slice's component: ~2 L^2 edges, so it is
        # built only up to L = 300; the search here never builds it)
        t_nx = float("nan")
        if L <= 300:
            m = moral_graph(g)
            m.remove_nodes_from(z)
            t_nx = time_call(lambda: nx.has_path(m, next(iter(x)), next(iter(y))), repeat, budget_s=3.0)
        row = {"L": L, "T": 6, "nodes": len(g), "unroll_s": t_unroll, "separated_ms": 1e3 * t_sep, "witness_ms": 1e3 * t_wit,
               "witness_steps": len(path.edges), "check_s": t_check, "networkx_has_path_on_moral_graph_ms": 1e3 * t_nx}
        out.append(row)
        print(f"{L:>6} {len(g):>8} {t_unroll:9.3f} {1e3 * t_sep:13.2f} {1e3 * t_wit:11.2f} {len(path.edges):>11} "
              f"{t_check:8.2f} {1e3 * t_nx:15.2f} {t_sep / t_nx:6.2f}", flush=True)
    for row in out:
        goal = {1000: 50.0, 10000: 1000.0}.get(row["L"])
        if goal is not None:
            met = max(row["separated_ms"], row["witness_ms"]) < goal
            print(f"goal at L={row['L']} (separation and witness under {goal:g} ms):", "met" if met else "NOT met")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--T", type=int, default=50)
    ap.add_argument("--L", type=int, default=12)
    ap.add_argument("--queries", type=int, default=12)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--limit", type=int, default=20, help="seconds after which a networkx call is abandoned")
    ap.add_argument("--scaling", default="300,1000,10000", help="links of the scaling table (comma-separated; empty: none)")
    args = ap.parse_args()
    scaling = scaling_table([int(v) for v in args.scaling.split(",") if v], args.repeat)

    g = dag_dbn(args.L).unroll(args.T)
    d = g.to_networkx()
    cg = chain_dbn(args.L).unroll(args.T)
    qs = queries(args.T, args.L, args.queries)
    rows = []
    print(f"separation query, DBN unrolled to T={args.T}, L={args.L}: {len(g)} nodes, {len(g.directed_edges)} arrows")
    print(f"{'query':<40} {'sep':<5} {'ours ms':>8} {'nx is_d_sep ms':>14} {'ratio':>7} "
          f"{'nx moral ms':>11} {'ratio':>6} {'chain ms':>9}", flush=True)
    for x, y, z in qs:
        ours = separated(g, x, y, z)
        t_ours = time_call(lambda: separated(g, x, y, z), args.repeat)
        t_nx = time_call(lambda: nx.is_d_separator(d, x, y, z), args.repeat, limit_s=args.limit)
        if t_nx != float("inf"):
            assert ours == nx.is_d_separator(d, x, y, z), (x, y, z)
        t_chain = time_call(lambda: separated(cg, x, y, z), args.repeat)
        assert networkx_moral_criterion(d, x, y, z) == ours, (x, y, z)
        t_moral = time_call(lambda: networkx_moral_criterion(d, x, y, z), args.repeat)
        r = {"x": sorted(x), "y": sorted(y), "z_size": len(z), "separated": ours,
             "ours_ms": 1e3 * t_ours, "networkx_ms": 1e3 * t_nx, "chain_graph_ms": 1e3 * t_chain,
             "networkx_moral_ms": 1e3 * t_moral}
        rows.append(r)
        q = f"{r['x'][0]} vs {r['y'][0]} | {r['z_size']} nodes"
        nx_text = f"{r['networkx_ms']:14.3f}" if t_nx != float("inf") else f">{args.limit:>11d} s"
        print(f"{q:<40} {str(ours):<5} {r['ours_ms']:8.3f} {nx_text} {r['ours_ms'] / r['networkx_ms']:7.4f} "
              f"{r['networkx_moral_ms']:11.3f} {r['ours_ms'] / r['networkx_moral_ms']:6.3f} {r['chain_graph_ms']:9.3f}",
              flush=True)
    med = lambda k: statistics.median(r[k] for r in rows)  # noqa: E731
    worst_ratio = max(r["ours_ms"] / r["networkx_ms"] for r in rows)
    summary = {
        "graph": {"T": args.T, "L": args.L, "nodes": len(g), "edges": len(g.directed_edges)},
        "median_ours_ms": med("ours_ms"), "median_networkx_ms": med("networkx_ms"),
        "median_chain_graph_ms": med("chain_graph_ms"), "median_networkx_moral_ms": med("networkx_moral_ms"),
        "median_ratio_ours_over_networkx_moral": statistics.median(r["ours_ms"] / r["networkx_moral_ms"] for r in rows),
        "median_ratio_ours_over_networkx": statistics.median(r["ours_ms"] / r["networkx_ms"] for r in rows),
        "worst_ratio_ours_over_networkx": worst_ratio, "max_ours_ms": max(r["ours_ms"] for r in rows),
        "python": platform.python_version(), "networkx": nx.__version__,
    }
    print(f"median: ours {summary['median_ours_ms']:.3f} ms; networkx is_d_separator {summary['median_networkx_ms']:.1f} ms "
          f"(ratio ours/nx {summary['median_ratio_ours_over_networkx']:.5f}, worst {worst_ratio:.3f}); "
          f"networkx moral-graph criterion {summary['median_networkx_moral_ms']:.3f} ms "
          f"(ratio {summary['median_ratio_ours_over_networkx_moral']:.3f}); "
          f"chain graph (lines between links) {summary['median_chain_graph_ms']:.3f} ms")
    out = write_text_atomic(Path(__file__).parent / "results" / "separation.json",
                            json.dumps({"summary": summary, "rows": rows, "scaling": scaling}, indent=1))
    print(f"wrote {out}")
    goal = summary["median_ratio_ours_over_networkx"] <= 2.0 and summary["max_ours_ms"] < 50
    print("goal (within 2x of networkx, under 50 ms):", "met" if goal else "NOT met")
    return 0


if __name__ == "__main__":
    sys.exit(main())
