"""Experiment (issue 12): DisBC's anchored target term brought level with its obstacle term.

``bench/disbc_anchored_target.py``: DisBC's target term on the anchored body (the centroid anchor
placing the head as CenBC's does, ``target_prediction="anchored"``) tells the particles apart by
32-33 nats per update against the obstacle term's 3.9-4.5, and DisBC then collides more on both
training scenes. PFC's target term had the same excess at the shared parameters (26-30 nats
against 0.2-0.7), and widening its attraction to 0.5 m (with its head repulsion tempered) is what
brought it level and made PFC collide least (``bench/pfc_balance.py``). The spread of (3.13) falls
with ``1 / sigma_a^2``: at 0.5 m, 0.16 of the 0.2 m one's, about 5 nats here, level with the
obstacles'. ``sigma_a = 0.5`` with the head-anchored target (``bench/disbc_width.py``) passed both
training scenes and met the ratio on peg-array but lost runs on random and in the corridor, where
the failed runs show the amplitude collapse that the anchored target is meant to remove. Both of
those results were seen before this candidate was chosen; that is disclosed, not counted.

The protocol, fixed before its runs (2026-12-21, session 26), the one-candidate protocol of
:func:`setting_protocol.one_candidate`:

1. DisBC on both training scenes (ACM-R5), seeds 0-39, seeing and hidden, at the defaults and with
   ``target_prediction="anchored"`` and ``sigma_a = 0.5`` (both act with the obstacles hidden too,
   so its hidden runs are its own).
2. It passes if it helps on both (:func:`setting_protocol.helps`).
3. If it passes: ``peg-array`` and ``random`` (JAW-I), seeds 0-39, and the held-out seeds 40-79
   where a row meets the acceptance; then Fig. 8.2's corridor at every sample size. It becomes
   DisBC's default only if the corridor keeps its success (within 10 points at every size) and on
   both reporting scenes it collides no more seeing than the defaults and succeeds no less often.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/disbc-anchored-balance.md``): it does not
pass. On ``train-pegs`` it helps (6.1 collisions against 8.6, ratio 0.72 against 0.92); on
``train-array`` it collides more (5.4 against 3.8, ratio 0.95 against 0.80). Every run arrives,
seeing or hidden. The target term's spread came to 10.2-10.6 nats per update, not the 5 the
``1 / sigma_a^2`` arithmetic gave (the anchored head's spread does not scale so): level with the
defaults', still twice the obstacle term's 4.9-5.6.

    python bench/disbc_anchored_balance.py [--jobs 2] [--work runs/disbc-anchored-balance] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from setting_protocol import Table, one_candidate_bench  # noqa: E402

CONTROLLER = "disbc"
CANDIDATE = "target_prediction=anchored, sigma_a=0.5"
SETTINGS: Table = {"defaults": ({}, {}, "defaults"),
                   CANDIDATE: ({"sigma_a": 0.5}, {"target_prediction": "anchored"}, CANDIDATE)}


def main() -> int:
    return one_candidate_bench(CONTROLLER, CANDIDATE, SETTINGS, "disbc-anchored-balance",
                               "DisBC's anchored target term brought level with its obstacle term (issue 12)",
                               "`target_prediction = anchored`: each link's target term (3.13) on the head of the body predicted with "
                               "every joint at the link's state, placed by the centroid anchor; `sigma_a = 0.5`: that attraction "
                               "0.5 m wide (0.2 m at the defaults). Both act with the obstacles hidden too.")


if __name__ == "__main__":
    raise SystemExit(main())
