"""Experiment (issue 12): a wider target attraction for both robots, on held-out training seeds.

``bench/target_scale.py`` made the attraction's width (3.13) the scene's, ``sigma_a = 0.2`` m for
either robot, and on the JAW-I (whose bodies are 0.5 m long) the obstacle terms then halved its
collisions on ``random``. On the ACM-R5 (1.8 m long) 0.2 m is a ninth of the body, and
``bench/target_sharpness.py`` found ``sigma_a = 0.5`` m qualifying on ``train-pegs`` seeds 0-9
(mean ratio 0.86 against 0.94, 5.9 collisions against 7.0), where its rule took another setting.
Those seeds have been seen, so this asks again on new ones. The question: does ``sigma_a =
0.5`` m, for both robots, let the obstacle terms change what the robots do?

The protocol, fixed before any run (2026-12-21):

1. ``train-pegs`` (a training scene), seeds 10-19 (held out from every earlier sweep), with the
   ACM-R5 and with the JAW-I: PFC, CenBC, DecBC and DisBC at ``sigma_a`` 0.2 m (the default) and
   0.5 m (chosen a priori, above), each seeing the obstacles and with them hidden.
2. One value for both robots and all controllers, by ``bench/target_sharpness.py``'s rule over
   the eight (robot, controller) rows (:func:`interaction_params.choose_shared`): 0.5 m
   qualifies if every row's success seeing is at least its success at the default less 10
   points; it is a candidate if the mean ratio over the rows is below the default's and the mean
   collisions seeing are no higher.
3. A candidate becomes the default only if in Fig. 8.2's ``corridor`` (the ACM-R5, seeds 0-39,
   each controller's default sample size) every controller's success seeing is within 10 points
   of its success at the default.
4. Reported whatever step 3 decides, on ``peg-array`` (ACM-R5) and ``random`` (JAW-I), seeds
   0-39, both values, seeing and hidden, beside the issue's acceptance.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/target-width.md``): on the held-out
training seeds 0.5 m qualified and was the candidate (mean ratio over the eight rows 0.34
against 0.65, mean collisions 2.4 against 4.5). In Fig. 8.2's corridor DisBC's success fell to
72 % from 100 % and CenBC's collisions rose to 12.6 from 3.9, so **the default stays 0.2 m**.
Counted afterwards on seeds 0-9: DisBC's body touched the corridor's walls 37 times at 0.5 m
and never at 0.2 m, CenBC's 35 times against never. The filters do not sense the walls, but
sensed as obstacles (``bench/corridor_walls.py``) the contacts stay. On the reporting scenes (exploratory): peg-array DisBC 0.33 (0.18-0.53) with 100 %
success, DecBC 0.59, CenBC 0.84, PFC 0.99; random CenBC 0.10 (0.00-0.23), DisBC 0.31 with 90 %
success, PFC 0.57, DecBC 0.76.

    python bench/target_width.py [--jobs 2] [--work runs/target-width] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import choose_shared, protocol_parser, score_lines, setting_header, setting_line, setting_row, write_report  # noqa: E402

from pgm_snake.experiments import RunSpec, run_many  # noqa: E402

CONTROLLERS = ("pfc", "cenbc", "decbc", "disbc")
DEFAULT, WIDER = 0.2, 0.5  # m
ROBOTS = ("acm-r5", "jaw-i")
SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))
TRAINING_SEEDS = range(10, 20)
KEY = "sigma_a"
HEADER = setting_header("sigma_a (m)")


def pair(controller: str, scene: str, robot: str, seeds: range, sigma_a: float, jobs: int, stores: tuple[Path, Path]) -> dict:
    params = {} if sigma_a == DEFAULT else {KEY: sigma_a}
    got = [run_many([RunSpec(controller, scene, robot, seed=s, params=dict(params), hide_obstacles=hidden) for s in seeds],
                    jobs=jobs, progress=False, store=store) for hidden, store in zip((False, True), stores, strict=True)]
    return {**setting_row(controller, KEY, sigma_a, *got), "robot": robot}


def rows_for(scene: str, robot: str, seeds: range, a, work: Path) -> list[dict]:
    rows = []
    for c in CONTROLLERS:
        for value in (DEFAULT, WIDER):
            tag = f"{c}-{scene}-{robot}-a{value:g}-seeds{seeds.start}"
            rows.append(pair(c, scene, robot, seeds, value, a.jobs, (work / f"{tag}-seen", work / f"{tag}-hidden")))
            print(scene, robot, seeds, setting_line(rows[-1], KEY), flush=True)
        d, r = rows[-2], rows[-1]
        r["meets_acceptance"] = r["ratio"]["ratio"] <= 0.5 and r["success"] >= d["success"]
    return rows


def main() -> int:
    ap = protocol_parser("runs/target-width", jobs=2, training_seeds=False)
    a = ap.parse_args()
    work = Path(a.work)
    sweep = [r for robot in ROBOTS for r in rows_for("train-pegs", robot, TRAINING_SEEDS, a, work)]
    for r in sweep:
        r["controller"] = f"{r['controller']} ({r['robot']})"  # the rule's rows: one per (robot, controller)
    adopted, candidate, scores = choose_shared(sweep, lambda r: r[KEY], DEFAULT)
    c, f = scores[DEFAULT], scores[WIDER]
    lines = ["# A wider target attraction for both robots (issue 12)", "",
             "Generated by `python bench/target_width.py`; the protocol is in its docstring, fixed before any run. "
             "`sigma_a` (3.13) at 0.2 m (the default, the scene's width for either robot) or 0.5 m; every other setting the "
             "controllers' default (MuJoCo 4.2.0).", "",
             f"## Training scene `train-pegs`, seeds {TRAINING_SEEDS.start}-{TRAINING_SEEDS.stop - 1} (held out)", "", *HEADER,
             *(setting_line(r, KEY) for r in sweep), "", *score_lines("sigma_a (m)", scores), ""]
    report = {"sweep": sweep, "scores": {f"{s:g}": v for s, v in scores.items()}, "candidate": adopted == WIDER,
              "corridor": {}, "adopted": False, "scenes": {}}
    if adopted == WIDER:
        cor = {}
        for ctl in CONTROLLERS:
            for value in (DEFAULT, WIDER):
                params = {} if value == DEFAULT else {KEY: value}
                got = run_many([RunSpec(ctl, "corridor", "acm-r5", seed=s, params=dict(params)) for s in range(a.seeds)],
                               jobs=a.jobs, progress=False, store=work / f"{ctl}-corridor-a{value:g}")
                cor[f"{ctl} {value:g}"] = {"success": sum(r["success"] for r in got) / len(got),
                                           "collisions": sum(r["unexpected_collisions"] for r in got) / len(got)}
                print("corridor", ctl, value, cor[f"{ctl} {value:g}"], flush=True)
        report["corridor"] = cor
        report["adopted"] = all(cor[f"{x} {WIDER:g}"]["success"] >= cor[f"{x} {DEFAULT:g}"]["success"] - 0.1 for x in CONTROLLERS)
        lines += [f"By the rule (step 2) 0.5 m is the candidate (mean ratio {f['mean_ratio']:.2f} against {c['mean_ratio']:.2f}). "
                  f"Step 3, Fig. 8.2's corridor (seeds 0-{a.seeds - 1}), success seeing (collisions) at 0.2 / 0.5 m: "
                  + "; ".join(f"{x} {cor[f'{x} 0.2']['success']:.0%} ({cor[f'{x} 0.2']['collisions']:.1f}) / "
                              f"{cor[f'{x} 0.5']['success']:.0%} ({cor[f'{x} 0.5']['collisions']:.1f})" for x in CONTROLLERS)
                  + (". Every controller keeps its success: 0.5 m becomes the default." if report["adopted"] else
                     ". A controller loses more than 10 points there: the default stays 0.2 m."), ""]
    else:
        lines += [f"By the rule (step 2) the default stays 0.2 m (mean ratio {f['mean_ratio']:.2f} against {c['mean_ratio']:.2f}, "
                  f"mean collisions {f['mean_collisions']:.1f} against {c['mean_collisions']:.1f}"
                  + ("" if f["qualifies"] else "; 0.5 m does not qualify") + "); the reporting rows are exploratory.", ""]
    for scene, robot in SCENES:
        rows = rows_for(scene, robot, range(a.seeds), a, work)
        report["scenes"][scene] = rows
        lines += [f"## `{scene}` ({robot}, seeds 0-{a.seeds - 1})", "", *HEADER, *(setting_line(r, KEY) for r in rows), "",
                  "The issue's acceptance at 0.5 m (ratio at most 0.5, success no lower than at 0.2 m): "
                  + ", ".join(f"{r['controller']} {'yes' if r['meets_acceptance'] else 'no'}" for r in rows if r[KEY] == WIDER)
                  + ".", ""]
    write_report(Path(a.out), "target-width", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
