"""Experiment (issue 12): ``weight_r = 3`` for CenBC and DisBC, held to both training scenes.

``bench/obstacle_weight.py`` chose one weight for every controller. ``weight_r = 3`` lost there
because DecBC collided more with it (12.3 against 6.8 on ``train-pegs``). Yet it gave CenBC the
lowest ratio of any row (0.52 against 0.80, 4.3 collisions against 6.6) and lowered DisBC's
(0.75 against 0.89). It was never run on the reporting scenes. ``bench/training_scene_check.py``
found that neither training scene alone predicts peg-array, so this bench asks a setting to
help on both.

The protocol, fixed before its runs (2026-12-21), with no look at ``weight_r = 3`` on
``train-array`` or on a reporting scene before it:

1. CenBC and DisBC at ``weight_r = 3`` on ``train-array``, seeds 0-9, seeing the obstacles.
   The hidden runs and the defaults' rows are ``bench/training_scene_check.py``'s (the same
   specs, read from its run store). The ``train-pegs`` rows are ``obstacle-weight.json``'s.
2. Per controller, ``weight_r = 3`` qualifies if it holds on both training scenes: success
   seeing at least the defaults' less 10 points, and collisions seeing and the seen / hidden
   ratio both lower than the defaults'.
3. For each qualifying controller: ``peg-array`` (ACM-R5) and ``random`` (JAW-I), seeds 0-39,
   seeing and hidden, at the defaults and at ``weight_r = 3``. Reported beside the issue's
   acceptance: a ratio of at most 0.5, with the success no lower than the defaults'. Where a
   row meets it, the same rows on held-out seeds 40-79 confirm it or not.

Exploratory whatever the result: ``weight_r`` is one parameter shared by every controller,
and DecBC collides more at 3.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/weight-both-scenes.md``):

- CenBC did not qualify. On ``train-array`` it collided 8.7 times against 8.1, with a ratio of
  0.76 against 0.71, where ``train-pegs`` had 0.52 against 0.80.
- DisBC qualified on both scenes.
- On ``random`` (JAW-I), DisBC meets the issue's acceptance on seeds 0-39 and on the held-out
  seeds 40-79. Its ratios are 0.34 (0.18-0.51) and 0.28 (0.12-0.54), against 0.49 and 0.52 at
  the defaults, and every run arrives.
- On ``peg-array`` DisBC's ratio is 1.24 against 1.25: no change. Its success is 98 % against
  92 %.

    python bench/weight_both_scenes.py [--jobs 2] [--work runs/weight-both-scenes]
        [--check-work runs/training-scene-check] [--out docs/results]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import protocol_parser, seen_and_hidden, setting_header, setting_line, write_report  # noqa: E402

from pgm_snake.experiments import RunSpec  # noqa: E402

CONTROLLERS = ("cenbc", "disbc")
WEIGHT = 3.0
SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))
KEY = "weight_r"
HEADER = setting_header("weight_r (1: (3.14))")


def row(controller: str, scene: str, robot: str, seeds: range, weight: float, seen_store: Path, hidden_store: Path, jobs: int) -> dict:
    """One controller at one weight, seeing and hidden (the hidden runs without the weight: no obstacle term acts there)."""
    def specs(hidden: bool) -> list[RunSpec]:
        params = {} if hidden or weight == 1.0 else {KEY: weight}
        return [RunSpec(controller, scene, robot, seed=s, params=params, hide_obstacles=hidden) for s in seeds]

    r = seen_and_hidden(controller, KEY, weight, specs, (seen_store, hidden_store), jobs)
    print(scene, setting_line(r, KEY), flush=True)
    return r


def better(setting: dict, base: dict) -> bool:
    """Step 2 on one training scene."""
    return (setting["success"] >= base["success"] - 0.1 and setting["collisions"] < base["collisions"]
            and setting["ratio"]["ratio"] < base["ratio"]["ratio"])


def scene_rows(controller: str, scene: str, robot: str, seeds: range, a, tag: str) -> list[dict]:
    work = Path(a.work)
    base = row(controller, scene, robot, seeds, 1.0, work / f"{controller}-{tag}-defaults-seen", work / f"{controller}-{tag}-hidden", a.jobs)
    w = row(controller, scene, robot, seeds, WEIGHT, work / f"{controller}-{tag}-w{WEIGHT:g}-seen", work / f"{controller}-{tag}-hidden",
            a.jobs)
    w["meets_acceptance"] = w["ratio"]["ratio"] <= 0.5 and w["success"] >= base["success"]
    return [base, w]


def main() -> int:
    ap = protocol_parser("runs/weight-both-scenes", jobs=2, training_seeds=True)
    ap.add_argument("--check-work", default="runs/training-scene-check", help="bench/training_scene_check.py's run store")
    ap.add_argument("--results", default="docs/results", help="where obstacle-weight.json is")
    a = ap.parse_args()
    check, work = Path(a.check_work), Path(a.work)
    pegs = {(r["controller"], r["weight_r"]): r for r in json.loads((Path(a.results) / "obstacle-weight.json").read_text())["sweep"]}
    lines = ["# weight_r = 3 for CenBC and DisBC, held to both training scenes (issue 12, exploratory)", "",
             "Generated by `python bench/weight_both_scenes.py`; the protocol is in its docstring, fixed before its runs. "
             "`weight_r = w`: the log of the obstacle factor times `w`; the hidden runs are run without it. Every other "
             "setting is the controllers' default.", "",
             f"## Training scenes (ACM-R5, seeds 0-{a.training_seeds - 1}; `train-pegs` from `obstacle-weight.json`)", "",
             "| controller | scene | collisions seeing, defaults -> 3 | ratio, defaults -> 3 | success, defaults -> 3 | better |",
             "|---|---|---|---|---|---|"]
    report: dict = {"train": {}, "qualifies": {}, "scenes": {}, "confirm": {}}
    chosen = []
    for c in CONTROLLERS:
        seeds = range(a.training_seeds)
        base = row(c, "train-array", "acm-r5", seeds, 1.0, check / f"{c}-defaults-seen", check / f"{c}-defaults-hidden", a.jobs)
        w = row(c, "train-array", "acm-r5", seeds, WEIGHT, work / f"{c}-train-array-w{WEIGHT:g}-seen", check / f"{c}-defaults-hidden", a.jobs)
        pairs = {"train-pegs": (pegs[c, 1.0], pegs[c, WEIGHT]), "train-array": (base, w)}
        report["train"][c] = {s: {"defaults": p[0], "weight": p[1], "better": better(p[1], p[0])} for s, p in pairs.items()}
        for s, (b, x) in pairs.items():
            lines.append(f"| {c} | {s} | {b['collisions']:.1f} -> {x['collisions']:.1f} | {b['ratio']['ratio']:.2f} -> "
                         f"{x['ratio']['ratio']:.2f} | {b['success']:.0%} -> {x['success']:.0%} | {'yes' if better(x, b) else 'no'} |")
        report["qualifies"][c] = all(v["better"] for v in report["train"][c].values())
        if report["qualifies"][c]:
            chosen.append(c)
    lines += ["", "By step 2, weight_r = 3 qualifies for: " + (", ".join(chosen) if chosen else "none") + ".", ""]
    for scene, robot in SCENES:
        rows = [r for c in chosen for r in scene_rows(c, scene, robot, range(a.seeds), a, scene)]
        if not rows:
            continue
        report["scenes"][scene] = rows
        lines += [f"## `{scene}` ({robot}, seeds 0-{a.seeds - 1})", "", *HEADER, *(setting_line(r, KEY) for r in rows), "",
                  "The issue's acceptance at weight_r = 3: " + ", ".join(
                      f"{r['controller']} {'yes' if r['meets_acceptance'] else 'no'}" for r in rows if r[KEY] == WEIGHT) + ".", ""]
        met = [r["controller"] for r in rows if r.get("meets_acceptance")]
        if met:
            held = range(a.seeds, 2 * a.seeds)
            rows = [r for c in met for r in scene_rows(c, scene, robot, held, a, f"{scene}-seeds{held.start}")]
            report["confirm"][scene] = rows
            lines += [f"### `{scene}`, held-out seeds {held.start}-{held.stop - 1}", "", *HEADER,
                      *(setting_line(r, KEY) for r in rows), "", "Confirmed: " + ", ".join(
                          f"{r['controller']} {'yes' if r['meets_acceptance'] else 'no'}" for r in rows if r[KEY] == WEIGHT) + ".", ""]
    write_report(Path(a.out), "weight-both-scenes", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
