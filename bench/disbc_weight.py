"""Experiment (issue 12): ``weight_r = 3`` as DisBC's own default, on fresh training seeds.

``bench/weight_both_scenes.py`` (exploratory, seeds 0-9 of both training scenes, before the walls
were sensed) found that ``weight_r = 3`` lowered DisBC's collisions and ratio on both training
scenes (``train-pegs`` 7.2 against 8.5, ``train-array`` 4.3 against 4.5), met the issue's ratio on
``random`` (JAW-I) on both sets of seeds (0.34 and 0.28 against 0.49 and 0.52) and left
``peg-array`` as it was (1.24 against 1.25). It was never made DisBC's default: ``weight_r`` was one
parameter for every controller then, and ten seeds of a training scene have misled twice since.
``CONTROLLER_DEFAULTS`` now gives a controller its own settings, and ``weight_r`` is a density
parameter of one home (``SnakeInput``), so DisBC's own default would be a per-controller parameter.
Those reporting rows are known; this protocol says so and does not count them as evidence.

The protocol, fixed before its runs (2026-12-21, session 25):

1. DisBC on both training scenes (ACM-R5), fresh seeds 10-39 (no run of ``weight_r = 3`` used
   them), seeing, at the defaults and at ``weight_r = 3`` (it acts on obstacles only: the hidden
   runs are the defaults').
2. It passes if it helps on both (:func:`setting_protocol.helps`).
3. If it passes: ``peg-array`` and ``random`` (JAW-I), seeds 0-39 at today's defaults (the walls
   sensed), and held-out seeds 40-79 where a row meets the acceptance; then Fig. 8.2's corridor at
   every sample size. It becomes DisBC's default if the corridor keeps its success (within 10
   points at every size) and on both reporting scenes its collisions seeing are no higher than
   the defaults' and its success no lower.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/disbc-weight.md``): it does not pass. On
the fresh seeds it collides more on both training scenes: ``train-pegs`` 9.4 against 8.6 (ratio
1.01 against 0.92, 93 % success against 100 %), ``train-array`` 4.2 against 3.6 (0.85 against
0.72). Seeds 0-9 had said the opposite on both, a third time that ten seeds misled. Step 3 did
not run; DisBC keeps ``weight_r = 1``.

    python bench/disbc_weight.py [--jobs 2] [--work runs/disbc-weight] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from setting_protocol import Table, one_candidate_bench  # noqa: E402

CONTROLLER = "disbc"
CANDIDATE = "weight_r=3"
SETTINGS: Table = {"defaults": ({}, {}, "defaults"), CANDIDATE: ({"weight_r": 3.0}, {}, "defaults")}


def main() -> int:
    return one_candidate_bench(CONTROLLER, CANDIDATE, SETTINGS, "disbc-weight", "`weight_r = 3` as DisBC's own default (issue 12)",
                               "`weight_r = 3`: the log of DisBC's per-link obstacle factor (3.14) times 3. The hidden runs are the defaults'.",
                               seeds=range(10, 40), tag="-seeds10")


if __name__ == "__main__":
    raise SystemExit(main())
