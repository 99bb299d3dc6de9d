"""Experiment (issue 12): DisBC's obstacle term on the whole body, the other joints at their estimates.

DisBC scores a link's obstacles on the link moved straight ahead from its own state
(``obstacle_prediction="local"``). Its ratio stays above the issue's 0.5 at the defaults (peg-array
1.25, random 0.49 / 0.52). The body prediction in which *every* joint takes the link's state
(``"body"``) collided more on both training scenes, with or without the sweep
(``disbc-obstacle-prediction.md``, ``disbc-body-swept.md``): that body is not one the robot will
have, because the other joints keep their own states. ``"conditional"`` scores the body the robot
will have if the link's joint takes the particle's state and every other joint keeps its current
estimate: CenBC's repulsion (3.14) over the whole body's near (link, obstacle) pairs, the same
function (:func:`inference.terms.body_obstacle_log_factor`), in its coordinate-wise (mean-field)
form. CenBC's factor with the sweep gives CenBC 0.48 on peg-array.

The protocol, fixed before its runs (2026-12-21, session 25; no run of either candidate had been
looked at):

1. DisBC on both training scenes (ACM-R5), seeds 0-39, seeing and hidden, at the defaults and at
   two candidates: ``conditional`` (``sweep = 1``, DisBC's) and ``conditional, sweep=4`` (CenBC's
   sweep). Both act on obstacles only, so the hidden runs are the defaults'.
2. A candidate passes if it helps on both training scenes (:func:`setting_protocol.helps`). If
   both pass, the one with the lower mean of its two training ratios goes on.
3. If one passes: ``peg-array`` and ``random`` (JAW-I), seeds 0-39, and the held-out seeds 40-79
   where a row meets the acceptance; then Fig. 8.2's corridor at every sample size. It becomes
   DisBC's default only if the corridor keeps its success (within 10 points) and its ratio on both
   reporting scenes is below the defaults'.

After steps 1-2 (2026-12-21, MuJoCo 4.2.0, ``docs/results/disbc-conditional.md``): neither
passes; both make DisBC collide more on both training scenes. ``conditional``: ``train-pegs`` 10.1
collisions against 8.6 (ratio 1.07 against 0.92), ``train-array`` 7.2 against 3.8 (1.51 against
0.80), with a smaller obstacle spread than the defaults' (1.8-2.4 nats against 4.3-4.4).
``conditional, sweep=4``: 21.4 and 19.1 collisions, 42 % and 70 % success, paths of 8-9 m.

Step 4, written after those rows and before its runs. Every link takes the whole body's factor
as if its joint alone would move, and all the links update at once. So each joint moves to clear
the whole of a contact the others are also moving to clear: J joints overshoot by up to J times
(a Jacobi coordinate update without damping). ``conditional-share`` gives each of the J links a
1/J share of the body's factor, so that the links' factors multiply to the body's factor once
(J = 8 on the ACM-R5, 5 on the JAW-I). The share is fixed by that count, not tuned.

4. Steps 1-3 again with the candidates ``conditional-share`` and ``conditional-share, sweep=4``,
   the same rule, seeds and reporting steps.

After step 4 (2026-12-21, the same report): neither passes. Shared, the factor barely moves the
weights (0.2-1.0 nats of obstacle spread) and DisBC collides about as it does blind (ratios
1.05-1.09), more than at the defaults on both scenes (``train-pegs`` 9.8-10.3 against 8.6,
``train-array`` 5.2 against 3.8). So step 3 did not run and DisBC's defaults stay: of every
obstacle prediction tried for DisBC, its own straight local one is the only one that lowers its
collisions on the training scenes (ratios 0.80-0.92).

Step 5, written after step 4's rows and before its runs. The planner on the true physics
(``oracle-bound.md``) collides 3.0 times per run on peg-array steering with the offsets and 1.1
with the amplitude free as well: narrowing the wave among the pegs is worth more than steering.
DisBC is the one filter with an amplitude per link, so a link near a peg could narrow its own
swing. In ``conditional-amplitude`` a link's obstacle factor varies its amplitude alone, its
offset held at its estimate: the obstacles set how wide each link swings and the offsets steer
by the target, so the links no longer all turn to clear one contact.

5. Steps 1-3 again with ``conditional-amplitude`` and ``conditional-amplitude, sweep=4``, whole
   (no share), the same rule, seeds and reporting steps.

After step 5 (the same report): neither passes. One link's amplitude barely moves the predicted
body: the obstacle spread is 0.2-0.8 nats, the commanded amplitude stays at 0.58-0.59 rad (no
narrowing), and DisBC collides a little more than at the defaults (``train-pegs`` 9.2-9.7 against
8.6, ``train-array`` 4.1 against 3.8).

    python bench/disbc_conditional.py [--jobs 2] [--work runs/disbc-conditional] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import protocol_parser, setting_header, setting_line, write_report  # noqa: E402
from setting_protocol import Table, corridor, corridor_lines, helps, reporting, row  # noqa: E402

CONTROLLER = "disbc"
STEPS = {1: ("conditional", "conditional, sweep=4"), 4: ("conditional-share", "conditional-share, sweep=4"),
         5: ("conditional-amplitude", "conditional-amplitude, sweep=4")}
SETTINGS: Table = {"defaults": ({}, {}, "defaults"),
                   **{name: ({}, {"obstacle_prediction": prediction, **({"sweep": 4} if name.endswith("sweep=4") else {})}, "defaults")
                      for prediction in ("conditional", "conditional-share", "conditional-amplitude")
                      for name in (prediction, f"{prediction}, sweep=4")}}
TRAINING = ("train-pegs", "train-array")
SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))
HEADER = setting_header("setting")


def chosen(report: dict, candidates: tuple[str, ...]) -> str | None:
    """Step 2: the candidate that helps on both training scenes (of two that do, the lower mean ratio)."""
    passing = [c for c in candidates if all(report["helps"][scene][c] for scene in TRAINING)]
    mean_ratio = {c: sum(report["train"][scene][c]["ratio"]["ratio"] for scene in TRAINING) / len(TRAINING) for c in passing}
    return min(passing, key=mean_ratio.__getitem__) if passing else None


def main() -> int:
    ap = protocol_parser("runs/disbc-conditional", jobs=2, training_seeds=True)
    ap.add_argument("--fig-8-2", default="docs/results/fig-8.2.json", help="Fig. 8.2's figures at the defaults")
    a = ap.parse_args()
    work, seeds = Path(a.work), range(40)
    lines = ["# DisBC's obstacle term on the whole body, the other joints at their estimates (issue 12)", "",
             "Generated by `python bench/disbc_conditional.py`; the protocol is in its docstring, each step fixed before its "
             "runs. `conditional`: a link's particle scored by CenBC's repulsion (3.14) on the whole body predicted with the "
             "link's joint at the particle's state and the other joints at their estimates; `conditional-share`: each of the "
             "J links takes a 1/J share of that factor (step 4); `conditional-amplitude`: the link's amplitude alone varies "
             "(step 5); `sweep=4`: at 4 instants over the horizon. The hidden runs are the defaults'.", ""]
    report: dict = {"train": {}, "helps": {}, "chosen": {}, "scenes": {}, "confirm": {}, "corridor": {}}
    for step, candidates in STEPS.items():
        lines += [f"## Step {step}: {', '.join(f'`{c}`' for c in candidates)} on the training scenes (ACM-R5, seeds "
                  f"{seeds.start}-{seeds.stop - 1})", ""]
        for scene in TRAINING:
            rows = {name: row(CONTROLLER, scene, "acm-r5", seeds, name, SETTINGS, work, a.jobs) for name in ("defaults", *candidates)}
            report["train"].setdefault(scene, {}).update(rows)
            report["helps"].setdefault(scene, {}).update({c: helps(rows[c], rows["defaults"]) for c in candidates})
            lines += [f"### `{scene}`", "", *HEADER, *(setting_line(r, "setting") for r in rows.values()), ""]
        report["chosen"][step] = pick = chosen(report, candidates)
        lines += ["Helps (step 2's rule): " + "; ".join(f"{c}: " + ", ".join(f"{s} {'yes' if report['helps'][s][c] else 'no'}"
                                                                            for s in TRAINING) for c in candidates)
                  + (f"; so `{pick}` goes on." if pick else "; so neither passes."), ""]
        if pick:
            lines += reporting([(CONTROLLER, pick)], SCENES, SETTINGS, a.seeds, work, a.jobs, HEADER, report)
            report["corridor"][pick] = got = corridor(CONTROLLER, SETTINGS, pick, a.seeds, Path(a.fig_8_2), work, a.jobs)
            lines += corridor_lines(CONTROLLER, got, pick)
    write_report(Path(a.out), "disbc-conditional", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
