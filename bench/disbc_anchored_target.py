"""Experiment (issue 12): DisBC's target term on the body as the kinematic model's anchor places it.

Every failure of DisBC at its defaults among the 480 runs stored (8 runs) is an amplitude
collapse: once the target falls behind the head, the target term (3.13) on the head predicted
1 s ahead prefers the least forward motion, and the amplitude sinks to the walk's floor, where
the robot no longer turns round (``docs/interaction.md``, *How DisBC's runs fail*). DisBC's target
term attracts ``predict_head``, the head-anchored body's head if every joint took the link's state,
while CenBC's, which never fails so, scores the centroid-anchored body that issue 12's defaults
chose, whose head swings with the wave. ``target_prediction="anchored"`` scores DisBC's on that
body (``DistributedFilter(predictor="anchored")``, tested equal to CenBC's target term on the body
with every joint at the link's state). Before this protocol was written one run was looked at:
peg-array seed 15 seeing, which fails at the defaults (39 collisions) and arrives with the
candidate (6 collisions, 6.6 s); that is disclosed, not counted.

The protocol, fixed before its runs (2026-12-21, session 26), the one-candidate protocol of
:func:`setting_protocol.one_candidate`:

1. DisBC on both training scenes (ACM-R5), seeds 0-39, seeing and hidden, at the defaults and with
   ``target_prediction="anchored"`` (it acts with the obstacles hidden too, so its hidden runs are
   its own).
2. It passes if it helps on both (:func:`setting_protocol.helps`).
3. If it passes: ``peg-array`` and ``random`` (JAW-I), seeds 0-39, and the held-out seeds 40-79
   where a row meets the acceptance; then Fig. 8.2's corridor at every sample size. It becomes
   DisBC's default only if the corridor keeps its success (within 10 points at every size) and on
   both reporting scenes it collides no more seeing than the defaults and succeeds no less often.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/disbc-anchored-target.md``): it does not
pass. Every run arrives, seeing or hidden, but it collides more on both training scenes
(``train-pegs`` 8.9 against 8.6, ratio 0.96 against 0.92; ``train-array`` 7.5 against 3.8, 0.95
against 0.80), hidden too (9.3 and 7.9 against 9.4 and 4.8). The anchored head swings with the wave,
so the target term tells the particles apart by 32-33 nats per update against 9.7-9.8, and the
obstacle term (3.9-4.5 nats) no longer moves the weights against it: the same imbalance PFC had at
the shared parameters. It stays an option (``--target-prediction anchored``).

    python bench/disbc_anchored_target.py [--jobs 2] [--work runs/disbc-anchored-target] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from setting_protocol import Table, one_candidate_bench  # noqa: E402

CONTROLLER = "disbc"
CANDIDATE = "target_prediction=anchored"
SETTINGS: Table = {"defaults": ({}, {}, "defaults"), CANDIDATE: ({}, {"target_prediction": "anchored"}, CANDIDATE)}


def main() -> int:
    return one_candidate_bench(CONTROLLER, CANDIDATE, SETTINGS, "disbc-anchored-target",
                               "DisBC's target term on the anchored body (issue 12)",
                               "`target_prediction = anchored`: each link's target term (3.13) on the head of the body predicted with "
                               "every joint at the link's state, placed by the centroid anchor as CenBC's is (the defaults: the "
                               "head-anchored `predict_head`), with the obstacles hidden too.")


if __name__ == "__main__":
    raise SystemExit(main())
