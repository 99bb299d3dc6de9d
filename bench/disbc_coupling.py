"""Experiment (issue 12): DisBC with its inter-link coupling as wide as the robot's joints are coupled.

DisBC's inter-link likelihood (5.9) ties neighbouring links' shapes with ``sigma_c = 0.1`` rad, a
value set by hand for the MNSF (4.15) and shared with DisBC. The learned inter-link density of
issue 15 (``docs/results/learned-densities.md``), fitted on the training data of the joints'
shapes, found the neighbouring links' offsets about 0.28 rad apart (its learned offset std), and
analytic DisBC with ``sigma_c = 0.28`` then arrived in every run on peg-array with fewer
collisions (100 %, 4.6, against 92 %, 7.0; one sample size, no hidden runs, under the defaults of
that day). A coupling three times too tight makes the messages (5.17) outweigh each link's own
input: the message spread fell from 3.2 to 0.5 nats. The value 0.28 is taken from that fit, a
priori; it is not tuned here. Those peg-array seeds (0-39) were seen with it before, under other
defaults; that is disclosed, not counted.

The protocol, fixed before its runs (2026-12-21, session 26), the one-candidate protocol of
:func:`setting_protocol.one_candidate`:

1. DisBC on both training scenes (ACM-R5), seeds 0-39, seeing and hidden, at the defaults and at
   ``sigma_c = 0.28`` (the coupling acts with the obstacles hidden too, so its hidden runs are its
   own).
2. It passes if it helps on both (:func:`setting_protocol.helps`).
3. If it passes: ``peg-array`` and ``random`` (JAW-I), seeds 0-39, and the held-out seeds 40-79
   where a row meets the acceptance; then Fig. 8.2's corridor at every sample size. It becomes
   DisBC's own parameter only if the corridor keeps its success (within 10 points at every size)
   and on both reporting scenes it collides no more seeing than the defaults and succeeds no less
   often.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/disbc-coupling.md``): it does not pass.
On ``train-pegs`` it collides 9.3 times against 8.6 (ratio 0.97 against 0.92), on ``train-array``
5.3 against 3.8 (1.03 against 0.80); success 100 % either way. The wider coupling lets each link's
hypotheses spread as its own terms say (the message spread 0.6 nats per update against 3.0-3.2 here), and DisBC's
obstacle term, on each link's own straight prediction, then acts less, not more.

    python bench/disbc_coupling.py [--jobs 2] [--work runs/disbc-coupling] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from setting_protocol import Table, one_candidate_bench  # noqa: E402

CONTROLLER = "disbc"
#: the learned inter-link density's offset std (docs/results/learned-densities.md), rad
COUPLING = 0.28
CANDIDATE = f"sigma_c={COUPLING}"
SETTINGS: Table = {"defaults": ({}, {}, "defaults"), CANDIDATE: ({"sigma_c": COUPLING}, {}, CANDIDATE)}


def main() -> int:
    return one_candidate_bench(CONTROLLER, CANDIDATE, SETTINGS, "disbc-coupling", "DisBC with the inter-link coupling the joints show (issue 12)",
                               f"`sigma_c = {COUPLING}`: DisBC's inter-link likelihood (5.9) as wide as the learned inter-link density's "
                               "offset std (0.1 rad at the defaults), with the obstacles hidden too.")


if __name__ == "__main__":
    raise SystemExit(main())
