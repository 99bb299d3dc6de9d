"""Experiment (issue 12): DisBC with a target attraction half-way between the default's width and 0.5 m.

``bench/disbc_width.py`` found that a 0.5 m wide attraction (``sigma_a``; 0.2 m at the defaults)
passes both training scenes and meets the issue's ratio on peg-array on both sets of seeds (0.34,
0.40), but loses runs: on random 90 % against 100 % (the failed runs wander 7-8 m near the target
without reaching it) and in Fig. 8.2's corridor 72-90 % against 98-100 % (in its 43 failed runs, medians:
the target term spreads the particles by 1.7 nats per update against the walls' 6.9, and the
commanded amplitude falls to 0.30 rad: the wave shrinks and stalls). The target term's spread
falls with ``1 / sigma_a^2``; half-way in that scale, where it is about 2.5 times the 0.5 m
one's, the wider attraction may keep its ratio and lose fewer runs. The candidate, fixed a priori,
is the geometric mean of 0.2 and 0.5 m, rounded: ``sigma_a = 0.32``. That this follows a
candidate that was seen to fail on the reporting scenes is disclosed here; the training scenes
decide as before, and the reporting scenes and the corridor are run only if it passes them.

The protocol, fixed before its runs (2026-12-21, session 26), the one-candidate protocol of
:func:`setting_protocol.one_candidate`:

1. DisBC on both training scenes (ACM-R5), seeds 0-39, seeing and hidden, at the defaults and at
   ``sigma_a = 0.32`` (it acts with the obstacles hidden too, so its hidden runs are its own).
2. It passes if it helps on both (:func:`setting_protocol.helps`).
3. If it passes: ``peg-array`` and ``random`` (JAW-I), seeds 0-39, and the held-out seeds 40-79
   where a row meets the acceptance; then Fig. 8.2's corridor at every sample size. It becomes
   DisBC's own parameter only if the corridor keeps its success (within 10 points at every size)
   and on both reporting scenes it collides no more seeing than the defaults and succeeds no less
   often.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/disbc-midwidth.md``): it does not pass.
On ``train-pegs`` it helps a little (8.0 collisions against 8.6, ratio 0.91 against 0.92); on
``train-array`` it collides more (6.0 against 3.8) and arrives in 95 % of the runs against 100 %
(80 % with the obstacles hidden, where 0.5 m had also lost runs). The target term's spread is 5.0-5.6
nats per update, between the defaults' 9.7-9.8 and 0.5 m's 2.6-2.9, as planned, but the collisions
are not between: on ``train-array`` 0.32 m collides more than either (0.5 m: 3.4).

    python bench/disbc_midwidth.py [--jobs 2] [--work runs/disbc-midwidth] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from setting_protocol import Table, one_candidate_bench  # noqa: E402

CONTROLLER = "disbc"
#: the geometric mean of the default 0.2 m and the 0.5 m of bench/disbc_width.py, rounded
WIDTH = 0.32
CANDIDATE = f"sigma_a={WIDTH}"
SETTINGS: Table = {"defaults": ({}, {}, "defaults"), CANDIDATE: ({"sigma_a": WIDTH}, {}, CANDIDATE)}


def main() -> int:
    return one_candidate_bench(CONTROLLER, CANDIDATE, SETTINGS, "disbc-midwidth", "DisBC with a target attraction half-way to 0.5 m (issue 12)",
                               f"`sigma_a = {WIDTH}`: the target attraction (3.13) {WIDTH} m wide (0.2 m at the defaults), with the "
                               "obstacles hidden too.")


if __name__ == "__main__":
    raise SystemExit(main())
