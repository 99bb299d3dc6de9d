"""Benchmark (issue 17): checking one derivation step numerically on unrollings of 10 to 24 binary
variables (24 is the limit), the HMM forward recursion, one run. Goal: a step over 20 binary
variables in under 1 s; an unrolling over the limit refused with the size it would need.

    python bench/derivation.py
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from models import DBN  # noqa: E402
from models.derivation import check_derivation  # noqa: E402
from models.errors import ClaimError  # noqa: E402

STEP = """
  p(x[t+1] | y[0:t+1])
  ∝_{x[t+1]} p(y[t+1] | x[t+1]) sum_{x[t]} (p(x[t+1] | x[t]) p(x[t] | y[0:t]))
"""


def main() -> int:
    hmm = DBN(roles={"y": "observed"}, name="HMM").add("x[t] -> x[t+1]", "x[t] -> y[t]")
    print(f"{'binary variables':>17} {'s per step (1 draw)':>20}")
    worst = 0.0
    for t in range(3, 11):  # 2 (t + 2) variables: 10 .. 24
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            r = check_derivation(hmm, STEP, draws=1, t=t)
            times.append(time.perf_counter() - t0)
        assert r.holds
        med = statistics.median(times)
        worst = max(worst, med) if r.variables == 20 else worst
        print(f"{r.variables:>17} {med:>20.3f}")
    try:
        check_derivation(hmm, STEP, draws=1, t=11)
    except ClaimError as err:
        print(f"t=11: refused: {err}")
    print(f"goal: a step over 20 binary variables in under 1 s: {worst:.3f} s: {'met' if worst < 1 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
