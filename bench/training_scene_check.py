"""Experiment (issue 12): does a training scene predict what a setting does on peg-array?

The interaction settings are chosen on training scenes, never on the scenes the tables report.
Twice a setting that helped CenBC on ``train-pegs`` made it collide more on ``peg-array``:
``weight_r = 10`` (``bench/obstacle_weight.py``) and ``weight_r = 10`` with the amplitudes moving as
one (``bench/shared_amplitude_weight.py``). ``train-pegs``' lanes between its peg rows are
0.7 m wide; peg-array's are 0.6 m, and its pegs are thinner. ``train-array`` (new) is as dense
as peg-array, with 0.55 m lanes, and laid out unlike it: another origin and another target.
This bench asks which training scene gets the verdicts right.

One exploratory look came before the protocol, to check that the scene runs. It used CenBC on
``train-array``, seeds 20-25, which the protocol does not use: the defaults, both settings with
and without jumps in the walk. Those figures are not reported.

The protocol, fixed before its runs (2026-12-21):

1. The comparisons, each a setting against the controller's defaults, are the ones measured on
   both ``train-pegs`` and ``peg-array`` at today's defaults. They are read from those benches'
   JSON (``obstacle-weight.json``, ``shared-amplitude-weight.json``):
   PFC, CenBC and DisBC at ``weight_r = 10``, and CenBC at ``weight_r = 10`` with
   ``shared_amplitude``. DecBC's rows there predate its product over a group's objects, so
   DecBC is left out.
2. The same rows on ``train-array``, seeds 0-9, the ACM-R5, seeing the obstacles and with them
   hidden (the hidden runs without the weight, as in ``bench/shared_amplitude_weight.py``).
3. A training scene gets a comparison right if two signs match peg-array's: the sign of the
   change in mean collisions seeing, and the sign of the change in the seen / hidden ratio.
   Reported: each scene's count of comparisons right, out of four. No setting is adopted by
   this bench. If ``train-array`` gets more right than ``train-pegs``, the docs say so, and
   later choices should be made on it.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/training-scene-check.md``):
``train-array`` gets 3 of the 4 comparisons right and ``train-pegs`` 2.

- ``train-array`` gets both of CenBC's right. ``weight_r = 10`` takes its ratio from 0.71 to
  1.12 there, against 0.72 to 1.13 on peg-array. The weight with the shared increment takes it
  from 0.71 to 1.00 (peg-array: 1.50).
- It gets DisBC's wrong. There the weight raises the ratio, from 1.05 to 1.33, and on peg-array
  it lowers it, from 1.25 to 0.78.
- Four comparisons cannot show that one scene predicts better than the other. So the docs
  recommend that a later setting must help on both training scenes.

    python bench/training_scene_check.py [--jobs 2] [--work runs/training-scene-check] [--out docs/results]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import protocol_parser, seen_and_hidden, write_report  # noqa: E402

from pgm_snake.experiments import RunSpec  # noqa: E402

WEIGHT = 10.0
#: (controller, setting name, density parameters, controller settings), each against the controller's defaults
COMPARISONS = (("pfc", "weight_r=10", {"weight_r": WEIGHT}, {}),
               ("cenbc", "weight_r=10", {"weight_r": WEIGHT}, {}),
               ("disbc", "weight_r=10", {"weight_r": WEIGHT}, {}),
               ("cenbc", "shared, weight_r=10", {"weight_r": WEIGHT}, {"shared_amplitude": True}))
SCENE = "train-array"


def measured(results: Path) -> dict[tuple[str, str, str], dict]:
    """``(scene, controller, setting) -> row`` of the earlier benches, for train-pegs and peg-array."""
    got = {}
    weight = json.loads((results / "obstacle-weight.json").read_text())
    for scene, rows in (("train-pegs", weight["sweep"]), ("peg-array", weight["scenes"]["peg-array"])):
        for r in rows:
            if r["weight_r"] in (1.0, WEIGHT):
                got[scene, r["controller"], "defaults" if r["weight_r"] == 1.0 else f"weight_r={WEIGHT:g}"] = r
    both = json.loads((results / "shared-amplitude-weight.json").read_text())
    for scene, rows in (("train-pegs", both["train"]["cenbc"]), ("peg-array", both["scenes"]["peg-array"])):
        for r in rows:
            got.setdefault((scene, r["controller"], r["setting"]), r)
    return got


def train_array_row(controller: str, setting: str, params: dict, settings: dict, a) -> dict:
    def specs(hidden: bool) -> list[RunSpec]:
        return [RunSpec(controller, SCENE, "acm-r5", seed=s, params={} if hidden else dict(params), settings=dict(settings),
                        hide_obstacles=hidden) for s in range(a.training_seeds)]

    tag = setting.replace(", ", "-").replace("=", "")
    hidden_tag = "shared" if settings else "defaults"
    stores = (Path(a.work) / f"{controller}-{tag}-seen", Path(a.work) / f"{controller}-{hidden_tag}-hidden")
    r = seen_and_hidden(controller, "setting", setting, specs, stores, a.jobs)
    print(SCENE, controller, setting, r["collisions"], r["ratio"]["ratio"], flush=True)
    return r


def sign(x: float) -> int:
    return (x > 0) - (x < 0)


def changes(rows: dict, scene: str, controller: str, setting: str) -> tuple[int, int, dict, dict]:
    base, row = rows[scene, controller, "defaults"], rows[scene, controller, setting]
    return (sign(row["collisions"] - base["collisions"]), sign(row["ratio"]["ratio"] - base["ratio"]["ratio"]), base, row)


def main() -> int:
    ap = protocol_parser("runs/training-scene-check", jobs=2, training_seeds=True)
    ap.add_argument("--results", default="docs/results", help="where obstacle-weight.json and shared-amplitude-weight.json are")
    a = ap.parse_args()
    rows = measured(Path(a.results))
    for controller, setting, params, settings in (*((c, "defaults", {}, {}) for c in ("pfc", "cenbc", "disbc")), *COMPARISONS):
        rows[SCENE, controller, setting] = train_array_row(controller, setting, params, settings, a)
    lines = ["# Which training scene predicts peg-array? (issue 12)", "",
             "Generated by `python bench/training_scene_check.py`; the protocol is in its docstring, fixed before its runs. "
             f"Each comparison is a setting against the controller's defaults. `train-array`: seeds 0-{a.training_seeds - 1}; "
             "`train-pegs` (seeds 0-9) and `peg-array` (seeds 0-39): from `obstacle-weight.json` and "
             "`shared-amplitude-weight.json`. A cell gives collisions seeing, then the seen / hidden ratio, defaults -> setting.",
             "", "| controller | setting | peg-array | train-pegs | right? | train-array | right? |", "|---|---|---|---|---|---|---|"]
    right = {"train-pegs": 0, SCENE: 0}
    report: dict = {"comparisons": []}
    for controller, setting, _, _ in COMPARISONS:
        truth = changes(rows, "peg-array", controller, setting)
        cells, entry = [], {"controller": controller, "setting": setting}
        for scene in ("peg-array", "train-pegs", SCENE):
            dc, dr, base, row = changes(rows, scene, controller, setting)
            cells.append(f"{base['collisions']:.1f} -> {row['collisions']:.1f}, {base['ratio']['ratio']:.2f} -> {row['ratio']['ratio']:.2f}")
            entry[scene] = {"defaults": {"collisions": base["collisions"], "ratio": base["ratio"]["ratio"]},
                            "setting": {"collisions": row["collisions"], "ratio": row["ratio"]["ratio"]}}
            if scene != "peg-array":
                ok = (dc, dr) == truth[:2]
                entry[scene]["right"] = ok
                right[scene] += ok
                cells.append("yes" if ok else "no")
        report["comparisons"].append(entry)
        lines.append(f"| {controller} | {setting} | " + " | ".join(cells) + " |")
    report["right"] = right
    lines += ["", f"Comparisons right, of {len(COMPARISONS)}: train-pegs {right['train-pegs']}, train-array {right[SCENE]}.", ""]
    write_report(Path(a.out), "training-scene-check", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
