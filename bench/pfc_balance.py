"""Experiment (issue 12): PFC's head repulsion brought level with its target term.

PFC's run folders now record its two input terms apart (``HeadInput.log_parts``). On peg-array
its head repulsion spreads the particles' log-weights by 0.2-0.4 nats per update (median), its
target attraction by 26-30 (``head-collisions.md``, ``pfc-follow.md``): every joint takes the
head's shape in its prediction, so one offset turns the whole body and the target term tells the
particles apart a hundred times more strongly. Each lever alone moved one side of that by less
than the gap: a wider attraction (``sigma_a = 0.5`` m) shrinks the target's spread about five
times, and left PFC at 0.99 on peg-array (``target-width.md``); the tempered repulsion
(``weight_r = 10``) grows the obstacles' ten times, and brought it to 0.85 (``obstacle-weight.md``).
Together they would bring the two terms to about the same size (some 3-5 nats each). Neither
combination has been run.

The protocol, fixed before its runs (2026-12-21, session 25):

1. PFC on both training scenes (ACM-R5), seeds 0-39, seeing and hidden, at the defaults and at
   ``sigma_a = 0.5, weight_r = 10`` (the attraction acts with the obstacles hidden too, so its
   hidden runs are ``sigma_a = 0.5``'s). The defaults' runs are ``bench/pfc_follow.py``'s (the
   same specs; copy its store's ``pfc-train-*-defaults-*`` folders into this one to reuse them).
2. It passes if it helps on both (:func:`setting_protocol.helps`).
3. If it passes: ``peg-array`` and ``random`` (JAW-I), seeds 0-39, and the held-out seeds 40-79
   where a row meets the acceptance; then the corridor, 40 seeds, PFC's defaults beside it. It
   would become PFC's default only if the corridor keeps its success (within 10 points) and on
   both reporting scenes it collides no more seeing than the defaults and succeeds no less often.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/pfc-balance.md``): it passes and is
adopted (``CONTROLLER_PARAMS["pfc"]``). Training: ``train-pegs`` 2.6 collisions against 6.0 (ratio
0.40 against 1.11), ``train-array`` 6.2 against 9.6 (0.85 against 1.22, 100 % success against
85 %). ``peg-array``: 2.2 against 4.7, ratio 0.51 (0.37-0.68) against 0.99, 100 % success against
98 %. ``random``: 0.3 against 1.0, ratio 0.25 (0.09-0.46), held-out 0.45 (0.15-0.92), every run
arriving. The corridor: 100 % success and 4.6 collisions either way. The obstacle spread rises to
2.1-3.3 nats per update, the target's falls to 6 from 26-29.

    python bench/pfc_balance.py [--jobs 2] [--work runs/pfc-balance] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from setting_protocol import Table, one_candidate_bench  # noqa: E402

CONTROLLER = "pfc"
CANDIDATE = "sigma_a=0.5, weight_r=10"
#: PFC's parameters when this ran, the shared ones, stated since PFC took its own (CONTROLLER_PARAMS),
#: so that a re-run reproduces the report
SHARED = {"sigma_a": 0.2, "weight_r": 1.0}
SETTINGS: Table = {"defaults": (SHARED, {}, "defaults"), "sigma_a=0.5": ({**SHARED, "sigma_a": 0.5}, {}, "sigma_a=0.5"),
                   CANDIDATE: ({"sigma_a": 0.5, "weight_r": 10.0}, {}, "sigma_a=0.5")}


def main() -> int:
    return one_candidate_bench(CONTROLLER, CANDIDATE, SETTINGS, "pfc-balance", "PFC's head repulsion brought level with its target term (issue 12)",
                               "`sigma_a = 0.5`: the target attraction (3.13) 0.5 m wide (0.2 m at the defaults); `weight_r = 10`: the log of "
                               "the head's repulsion (3.14) times 10. The hidden runs of the candidate are `sigma_a = 0.5`'s.")


if __name__ == "__main__":
    raise SystemExit(main())
