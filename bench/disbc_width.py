"""Experiment (issue 12): DisBC with the wider target attraction, now that every run senses the walls.

``bench/target_width.py`` (exploratory, before the walls were sensed) found that a 0.5 m wide
attraction (``sigma_a``; 0.2 m at the defaults) lowered DisBC's ratio on ``train-pegs`` seeds 10-19
(0.57 against 0.84) and brought it to 0.33 on peg-array, and that Fig. 8.2's corridor then lost
DisBC's success (72 % against 100 %): its body left the corridor's line and touched the walls,
which it did not sense. Every closed-loop run senses the walls now (``RunSpec(sense_walls=True)``,
chosen for CenBC's corridor), and PFC's own parameters (``bench/pfc_balance.py``) showed what
balancing the target term against the obstacle term does for a filter whose target term dominates.
DisBC's target term spreads its particles by 9.7 nats per update, its obstacle term by 4.3
(``disbc-conditional.md``, the defaults' rows). Seeds 10-19 of ``train-pegs`` were seen with this
setting before (under other defaults); that is disclosed, not counted.

The protocol, fixed before its runs (2026-12-21, session 25):

1. DisBC on both training scenes (ACM-R5), seeds 0-39, seeing and hidden, at the defaults and at
   ``sigma_a = 0.5`` (it acts with the obstacles hidden too, so its hidden runs are its own).
2. It passes if it helps on both (:func:`setting_protocol.helps`).
3. If it passes: ``peg-array`` and ``random`` (JAW-I), seeds 0-39, and the held-out seeds 40-79
   where a row meets the acceptance; then Fig. 8.2's corridor at every sample size. It becomes
   DisBC's own parameter only if the corridor keeps its success (within 10 points at every size)
   and on both reporting scenes it collides no more seeing than the defaults and succeeds no less
   often.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/disbc-width.md``): it passes the training
scenes (``train-pegs`` 4.9 collisions against 8.6, ratio 0.49 against 0.92; ``train-array`` 3.4
against 3.8, 0.30 against 0.80) and meets the issue's ratio on peg-array on both sets of seeds
(2.5 collisions against 5.7, ratio 0.34 (0.18-0.54); held-out 0.40 (0.23-0.71) against 1.74), but
it is not adopted: on random it arrives in 90 % of the runs against 100 %, and in the corridor in
72-90 % against 98-100 %, with 4.9-10.5 collisions against 1.6-2.8, the walls sensed or not.

    python bench/disbc_width.py [--jobs 2] [--work runs/disbc-width] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from setting_protocol import Table, one_candidate_bench  # noqa: E402

CONTROLLER = "disbc"
CANDIDATE = "sigma_a=0.5"
SETTINGS: Table = {"defaults": ({}, {}, "defaults"), CANDIDATE: ({"sigma_a": 0.5}, {}, CANDIDATE)}


def main() -> int:
    return one_candidate_bench(CONTROLLER, CANDIDATE, SETTINGS, "disbc-width", "DisBC with the wider target attraction, the walls sensed (issue 12)",
                               "`sigma_a = 0.5`: the target attraction (3.13) 0.5 m wide (0.2 m at the defaults), with the obstacles hidden "
                               "too.")


if __name__ == "__main__":
    raise SystemExit(main())
