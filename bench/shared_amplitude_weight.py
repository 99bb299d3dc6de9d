"""Experiment (issue 12): the obstacle factor tempered (``weight_r``) with the joints' amplitudes moving as one.

Two settings were each measured alone and rejected. ``weight_r = 10``
(``bench/obstacle_weight.py``) made the obstacle terms outweigh the target term, but CenBC
collided more on peg-array (8.4 against 5.3) and left the corridor's line; its commanded
amplitude fell unevenly over the joints. ``shared_amplitude`` (``bench/shared_amplitude.py``)
keeps the wave's shape (one amplitude increment per particle for every joint), but at the
default weight the obstacle term is too weak to change what the filter does. The question:
with the wave held in shape, does the ten-times repulsion steer the body clear of the pegs?
CenBC and DecBC only, the two filters that take ``shared_amplitude``.

One exploratory look came before the protocol. It used CenBC on ``train-pegs``, seeds 20-25,
which the protocol below does not use. Seen / hidden ratios: 0.41 with both settings, 0.95
with ``weight_r = 10`` alone, 0.57 at the defaults. The commanded amplitude was 0.57 rad seeing
and hidden. Those figures only prompted the protocol; they are not reported.

The protocol, fixed before any of its runs (2026-12-21):

1. ``train-pegs``, seeds 0-9, the ACM-R5: CenBC and DecBC at four settings, each seeing the
   obstacles and with them hidden: the defaults; ``weight_r = 10``; ``shared_amplitude``; both.
   A hidden run evaluates no obstacle term, so the hidden runs are run without the weight.
2. Per controller, both settings together qualify if three things hold. Their success seeing
   is at least the defaults' less 10 points. Their seen / hidden ratio is below the defaults'
   and below each setting's alone. Their mean collisions seeing are no higher than the
   defaults'.
3. For each qualifying controller: ``peg-array`` (ACM-R5) and ``random`` (JAW-I), seeds 0-39,
   seeing and hidden, with both settings and at the defaults. Reported beside the issue's
   acceptance: a ratio of at most 0.5, with the success no lower than the defaults'. Where a
   row meets it, the same rows on held-out seeds 40-79 confirm it or not.
4. For each qualifying controller: Fig. 8.2's corridor, with both settings, at its five sample
   sizes and 40 seeds. It is compared with ``docs/results/fig-8.2.json``, the defaults. The
   setting keeps the corridor if every sample size's success is within 10 points of the
   defaults'.

No default can change by this bench. ``weight_r`` is one density parameter shared by every
controller, and at ``weight_r = 10`` DisBC's success in the corridor fell to 85 % at 500
samples, against 100 % at the defaults (``fig-8.2-weight_r10.md``). That fails step 4 of
``bench/obstacle_weight.py``'s rule for any setting with that weight. So every row here is
exploratory: it shows whether the two settings together make the obstacle terms work.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/shared-amplitude-weight.md``):

- ``train-pegs``: both settings together qualified for CenBC (ratio 0.67 against 0.80 at the
  defaults, 0.79 with the weight alone and 0.91 with the shared increment alone; 5.0 collisions
  against 6.6). They did not qualify for DecBC (0.83 against 0.66 at the defaults).
- ``random`` (JAW-I), CenBC: ratio 0.04 (0.00-0.09) on seeds 0-39 and 0.13 (0.03-0.23) on the
  held-out seeds 40-79, against 0.51 and 0.48 at the defaults, every run arriving. This is the
  issue's acceptance, confirmed on held-out seeds, for the first time for a filter on a
  reporting scene.
- ``peg-array``, CenBC: 8.8 collisions seeing against 5.3 at the defaults, ratio 1.50
  (1.21-1.88). Its hidden twin collides 5.8 times. The obstacle term moves the weights by more
  than 0.1 nats in 99.6 % of the updates there (median spread 15 nats), against 54 % on random
  (median 1.0). The body takes 10.4 s to the target against 7.3 s, on a 6.3 m path against
  5.3 m. So it spends longer among the pegs, and touches them at 0.85 onsets per second against
  0.73. About two thirds of the extra collisions come from the longer time.
- The corridor: CenBC's success is 60-75 % against 98-100 %, with 21-24 collisions against 4-5.
  That is what ``weight_r = 10`` alone gave (68-82 %, 22-30). Holding the wave in shape does
  not keep the body on the corridor's line.
- So the two together make the obstacle term work where the obstacles are sparse (random), and
  not where they are dense (peg-array, the corridor's posts and crates). Train-pegs did not
  predict peg-array here, as it did not for ``weight_r = 10`` alone (0.79 there, 1.13 on
  peg-array). No default changes.

    python bench/shared_amplitude_weight.py [--jobs 2] [--work runs/shared-amplitude-weight] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import protocol_parser, setting_header, setting_line, write_report  # noqa: E402
from setting_protocol import KEY, Table, corridor, corridor_lines, qualifies, reporting, row  # noqa: E402

CONTROLLERS = ("cenbc", "decbc")
WEIGHT = 10.0
BOTH = f"shared, weight_r={WEIGHT:g}"
#: the four settings of step 1 (the hidden runs without the weight)
SETTINGS: Table = {"defaults": ({}, {}, "defaults"),
                   f"weight_r={WEIGHT:g}": ({"weight_r": WEIGHT}, {}, "defaults"),
                   "shared": ({}, {"shared_amplitude": True}, "shared"),
                   BOTH: ({"weight_r": WEIGHT}, {"shared_amplitude": True}, "shared")}
SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))
HEADER = setting_header("setting")


def main() -> int:
    ap = protocol_parser("runs/shared-amplitude-weight", jobs=2, training_seeds=True)
    ap.add_argument("--fig-8-2", default="docs/results/fig-8.2.json", help="Fig. 8.2's figures at the defaults")
    a = ap.parse_args()
    work = Path(a.work)
    report: dict = {"train": {}, "qualifies": {}, "scenes": {}, "confirm": {}, "corridor": {}}
    lines = ["# The obstacle factor tempered, with the amplitudes moving as one (issue 12, exploratory)", "",
             "Generated by `python bench/shared_amplitude_weight.py`; the protocol is in its docstring, fixed before its "
             f"runs. `weight_r={WEIGHT:g}`: the log of every obstacle factor times {WEIGHT:g}; `shared`: one amplitude increment "
             "per particle for every joint. The hidden runs are run without the weight (no obstacle term is evaluated "
             "there). Every other setting is the controllers' default.", "",
             f"## Training scene `train-pegs` (ACM-R5, seeds 0-{a.training_seeds - 1})", "", *HEADER]
    chosen = []
    for c in CONTROLLERS:
        rows = {s: row(c, "train-pegs", "acm-r5", range(a.training_seeds), s, SETTINGS, work, a.jobs) for s in SETTINGS}
        report["train"][c] = list(rows.values())
        report["qualifies"][c] = qualifies(rows, BOTH)
        lines += [setting_line(r, KEY) for r in rows.values()]
        if report["qualifies"][c]:
            chosen.append(c)
    lines += ["", "By step 2, both settings together qualify for: " + (", ".join(chosen) if chosen else "none") + ".", ""]
    lines += reporting([(c, BOTH) for c in chosen], SCENES, SETTINGS, a.seeds, work, a.jobs, HEADER, report)
    for c in chosen:
        report["corridor"][c] = got = corridor(c, SETTINGS, BOTH, a.seeds, Path(a.fig_8_2), work, a.jobs)
        lines += corridor_lines(c, got, "both settings (step 4)")
    write_report(Path(a.out), "shared-amplitude-weight", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
