"""How wide the trained policies keep the wave on the routing scene, and whether their collisions
grow with it (issue 13; the protocol is in ``bench/coach_rl.py``, *The commanded amplitude*).

    python bench/policy_amplitude.py docs/results/table-6.2-....json [more routing reports]

Reads routing reports (``pgm_snake.rl.experiment.routing_experiment``'s ``.json``) whose rows
record ``mean_amplitude``; prints, per report and method, the mean commanded amplitude with its
quartiles over the policies, the mean collisions, and Spearman's rank correlation between a
policy's mean amplitude and its mean collisions (each policy's evaluation runs averaged), over
each method's policies and over all the report's policies together.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr


def per_policy(rows: list[dict]) -> dict[str, dict[str, list[float]]]:
    """method -> {"amplitude": [...], "collisions": [...]}, one entry per policy (its runs averaged)."""
    runs: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in rows:
        if r.get("mean_amplitude") is None:
            raise ValueError(f"a row of policy {r['policy']!r} records no mean_amplitude: route the policies again")
        runs[(r["method"], r["policy"])].append(r)
    out: dict[str, dict[str, list[float]]] = defaultdict(lambda: {"amplitude": [], "collisions": []})
    for (method, _), rs in sorted(runs.items()):
        out[method]["amplitude"].append(float(np.mean([r["mean_amplitude"] for r in rs])))
        out[method]["collisions"].append(float(np.mean([r["collisions"] for r in rs])))
    return dict(out)


def _rho(a: list[float], c: list[float]) -> str:
    if len(a) < 3 or len(set(a)) < 2 or len(set(c)) < 2:
        return "-"
    res = spearmanr(a, c)
    return f"{res.statistic:+.2f} (p {res.pvalue:.3f})"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("reports", nargs="+", type=Path)
    a = ap.parse_args()
    print("| report | method | policies | amplitude, mean [quartiles] (rad) | collisions per run | rank correlation, amplitude-collisions |")
    print("|---|---|---|---|---|---|")
    for path in a.reports:
        groups = per_policy(json.loads(path.read_text())["runs"])
        for method, g in groups.items():
            q = np.percentile(g["amplitude"], [25, 75])
            print(f"| {path.stem} | {method.upper()} | {len(g['amplitude'])} | {np.mean(g['amplitude']):.2f} [{q[0]:.2f}, {q[1]:.2f}] | "
                  f"{np.mean(g['collisions']):.1f} | {_rho(g['amplitude'], g['collisions'])} |")
        amp = [x for g in groups.values() for x in g["amplitude"]]
        col = [x for g in groups.values() for x in g["collisions"]]
        print(f"| {path.stem} | all | {len(amp)} | {np.mean(amp):.2f} | {np.mean(col):.1f} | {_rho(amp, col)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
