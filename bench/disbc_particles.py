"""Experiment (issue 12): DisBC with 300 particles per link, the sample size CenBC and DecBC use
for the whole body, against its default 90.

DisBC's ratio of 0.5 is the acceptance it still misses at the defaults (peg-array 1.25, random
0.49 / 0.52). Its successful runs on peg-array collide 4.1 times against its hidden twin's 4.5, so
its per-link obstacle term barely steers even when it arrives. Each link's filter holds 90
hypotheses of its own amplitude and offset; the question is whether more hypotheses per link let
the per-link obstacle factor find the ones that avoid. The candidate is fixed a priori: 300, the
whole-body filters' sample size, not a value searched for.

The protocol, fixed before its runs (2026-12-22, session 27), the one-candidate protocol of
:func:`setting_protocol.one_candidate`:

1. DisBC on both training scenes (ACM-R5), seeds 0-39, seeing and hidden, at the defaults and
   with 300 particles per link (the sample size acts with the obstacles hidden too, so its hidden
   runs are its own).
2. It passes if it helps on both (:func:`setting_protocol.helps`).
3. If it passes: ``peg-array`` and ``random`` (JAW-I), seeds 0-39, and the held-out seeds 40-79
   where a row meets the acceptance; then Fig. 8.2's corridor at every sample size (which sets the
   sample size itself, so there it is the defaults' sweep). It becomes DisBC's default sample size
   only if on both reporting scenes it collides no more seeing than the defaults and succeeds no
   less often.

After the run (2026-12-22, MuJoCo 4.2.0, ``docs/results/disbc-particles.md``): it does not pass.
It collides more on both training scenes: ``train-pegs`` 9.7 against 8.6 (ratio 0.97 against
0.92, 95 % success against 100 %), ``train-array`` 4.1 against 3.8 (0.92 against 0.80). Its
obstacle term spreads a little more (4.9-5.3 nats per update against 4.3-4.4), and so does its
target term (10.8-10.9 against 9.7-9.8): more hypotheses per link sharpen both, and the balance
between them stays where it was.

    python bench/disbc_particles.py [--jobs 2] [--work runs/disbc-particles] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from setting_protocol import Table, one_candidate_bench  # noqa: E402

CONTROLLER = "disbc"
#: the sample size CenBC and DecBC use for the whole body (pgm_snake.controllers.DEFAULT_PARTICLES)
PARTICLES = 300
CANDIDATE = f"particles={PARTICLES}"
SETTINGS: Table = {"defaults": ({}, {}, "defaults"), CANDIDATE: ({}, {"particles": PARTICLES}, CANDIDATE)}


def main() -> int:
    return one_candidate_bench(CONTROLLER, CANDIDATE, SETTINGS, "disbc-particles", "DisBC with 300 particles per link (issue 12)",
                               f"`particles = {PARTICLES}` per link (90 at the defaults), with the obstacles hidden too.")


if __name__ == "__main__":
    raise SystemExit(main())
