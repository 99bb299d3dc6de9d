"""Experiment (issue 12): the obstacle factors' gaps measured from the links' surface, not their centres.

Every obstacle factor, (3.14) in CenBC, PFC and DisBC and the MNSF's (4.15) in DecBC, scores
the gap from a predicted link's *centre* to an obstacle's edge. A link is a capsule (the ACM-R5's
0.062 m in radius, 0.201 m long): one touching a peg sideways has its centre 0.062 m from the
peg's edge, where (3.14) at the defaults (``sigma_r = 0.15`` m, ``alpha_r = 1.001``) is -1.9
nats, against -0.4 nats 0.1 m further out; the factor's floor (-6.9 nats at gap 0) is never
reached by a real contact. ``clearance="surface"`` (:func:`pgm_snake.controllers.bayesian.link_clearance`)
grows every obstacle the filter sees by the robot's capsule radius, so the gaps run from the
link's surface (a disc about its centre) and a touching link is at the floor: -6.9 nats against
-1.0 nats 0.1 m out. The question: do the obstacle terms then change what the robot does?

The protocol, fixed before the runs below (2026-12-21). One smoke run came first, to check that
every controller takes the setting (seed 0 of ``train-pegs``, each controller, both settings);
its figures were printed and are not used.

1. ``train-pegs``, seeds 0-9, the ACM-R5: PFC, CenBC, DecBC and DisBC with ``clearance`` in
   (``"centre"``, the default; ``"surface"``), seeing the obstacles, every other setting the
   default. The hidden runs are the defaults' for both (with the obstacles hidden the filter sees
   none to grow).
2. One setting for all, by ``bench/target_sharpness.py``'s rule
   (:func:`interaction_params.choose_shared`): ``"surface"`` qualifies if every controller's
   success seeing is at least its success at the default less 10 points; it is a candidate for
   the default if the mean over the controllers of the seen / hidden ratio is below the
   default's and the mean collisions seeing are no higher.
3. A candidate becomes the default only if in Fig. 8.2's ``corridor`` (the ACM-R5, seeds 0-39,
   each controller's default sample size) every controller's success seeing is within 10
   points of its success at the default (learned from ``bench/attraction_reach.py`` and
   ``bench/obstacle_weight.py``, whose candidates failed there).
4. Reported whatever step 3 decides, on ``peg-array`` (ACM-R5) and ``random`` (JAW-I, capsule
   radius 0.0175 m), seeds 0-39, both settings, seeing and hidden, beside the issue's acceptance
   (ratio at most 0.5, success no lower than at the default). Where a controller meets it, the
   same rows on held-out seeds 40-79 confirm it or not.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/link-clearance.md``): on ``train-pegs``
the surface lowered CenBC's ratio (0.71 against 0.80) and DisBC's (0.77 against 0.89) and raised
PFC's (1.33 against 1.24) and DecBC's (1.07 against 0.66); the mean ratio was 0.97 against
0.90, the mean collisions seeing 7.2 against 6.7, so **the default stays** the centre (step 3
did not run). It doubles the obstacle term's spread over the particles (CenBC 6.1 against 3.3
nats, DisBC 5.3 against 4.0) without changing the collisions beyond their intervals. On the
reporting scenes (exploratory) no controller reaches the acceptance: peg-array PFC 0.85, CenBC
0.73, DecBC 0.78, DisBC 1.33 (against 0.95, 0.72, 0.87, 1.25); random 0.87, 0.68, 1.01, 0.68
(against 1.02, 0.88, 0.76, 0.78).

    python bench/link_clearance.py [--jobs 2] [--work runs/link-clearance] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import choose_shared, protocol_parser, score_lines, seen_and_hidden, setting_header, setting_line, write_report  # noqa: E402

from pgm_snake.experiments import RunSpec, run_many  # noqa: E402

CONTROLLERS = ("pfc", "cenbc", "decbc", "disbc")
DEFAULT, SURFACE = "centre", "surface"
SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))
KEY = "clearance"
HEADER = setting_header("gaps from the links'")


def specs(controller: str, scene: str, robot: str, seeds: range, clearance: str, hidden: bool) -> list[RunSpec]:
    settings = {} if clearance == DEFAULT or hidden else {KEY: clearance}  # hidden: no obstacle to grow, the default's runs
    return [RunSpec(controller, scene, robot, seed=s, settings=dict(settings), hide_obstacles=hidden) for s in seeds]


def pair(controller: str, scene: str, robot: str, seeds: range, clearance: str, jobs: int, store: Path, tag: str) -> dict:
    return seen_and_hidden(controller, KEY, clearance, lambda hidden: specs(controller, scene, robot, seeds, clearance, hidden),
                           (store / f"{tag}-{clearance}-seen", store / f"{tag}-hidden"), jobs)


def scene_rows(scene: str, robot: str, seeds: range, a, work: Path) -> list[dict]:
    rows = []
    for c in CONTROLLERS:
        tag = f"{c}-{scene}" + ("" if seeds.start == 0 else f"-seeds{seeds.start}")
        for clearance in (DEFAULT, SURFACE):
            rows.append(pair(c, scene, robot, seeds, clearance, a.jobs, work, tag))
            print(scene, seeds, setting_line(rows[-1], KEY), flush=True)
        d, r = rows[-2], rows[-1]
        r["meets_acceptance"] = r["ratio"]["ratio"] <= 0.5 and r["success"] >= d["success"]
    return rows


def acceptance(rows: list[dict]) -> str:
    return ("The issue's acceptance with the gaps from the surface (ratio at most 0.5, success no lower than at the "
            "default): " + ", ".join(f"{r['controller']} {'yes' if r['meets_acceptance'] else 'no'}"
                                    for r in rows if r[KEY] == SURFACE) + ".")


def corridor(a, work: Path) -> dict[str, dict[str, float]]:
    """Step 3: each controller's success and collisions seeing in Fig. 8.2's corridor, both settings."""
    out = {}
    for c in CONTROLLERS:
        for clearance in (DEFAULT, SURFACE):
            got = run_many(specs(c, "corridor", "acm-r5", range(a.seeds), clearance, False), jobs=a.jobs, progress=False,
                           store=work / f"{c}-corridor-{clearance}")
            out[f"{c} {clearance}"] = {"success": sum(r["success"] for r in got) / len(got),
                                       "collisions": sum(r["unexpected_collisions"] for r in got) / len(got)}
            print("corridor", c, clearance, out[f"{c} {clearance}"], flush=True)
    return out


def main() -> int:
    ap = protocol_parser("runs/link-clearance", jobs=2, training_seeds=True)
    a = ap.parse_args()
    work = Path(a.work)
    sweep = []
    for c in CONTROLLERS:
        for clearance in (DEFAULT, SURFACE):
            sweep.append(pair(c, "train-pegs", "acm-r5", range(a.training_seeds), clearance, a.jobs, work, f"{c}-train-pegs"))
            print(setting_line(sweep[-1], KEY), flush=True)
    adopted, candidate, scores = choose_shared(sweep, lambda r: r[KEY], DEFAULT)
    lines = ["# The obstacle factors' gaps from the links' surface (issue 12)", "",
             "Generated by `python bench/link_clearance.py`; the protocol is in its docstring, fixed before the runs. "
             "`clearance=\"surface\"`: every obstacle the filter sees grown by the robot's capsule radius (ACM-R5 0.062 m, "
             "JAW-I 0.0175 m), so every obstacle factor's gap runs from the link's surface; `\"centre\"`, the default, from "
             "its centre. Every other setting the controllers' default (MuJoCo 4.2.0).", "",
             f"## Training scene `train-pegs` (ACM-R5, {a.training_seeds} seeds)", "", *HEADER,
             *(setting_line(r, KEY) for r in sweep), "",
             *score_lines("gaps from the links'", scores)]
    report = {"sweep": sweep, "scores": scores, "candidate": adopted if adopted != DEFAULT else None, "corridor": {},
              "adopted": False, "scenes": {}, "confirm": {}}
    if adopted == SURFACE:
        report["corridor"] = corridor(a, work)
        cor = report["corridor"]
        report["adopted"] = all(cor[f"{c} {SURFACE}"]["success"] >= cor[f"{c} {DEFAULT}"]["success"] - 0.1 for c in CONTROLLERS)
        lines += ["", "By the rule (step 2) the surface is the candidate for the default. Step 3, Fig. 8.2's corridor "
                  f"(seeds 0-{a.seeds - 1}, default sample sizes), success seeing (collisions): "
                  + "; ".join(f"{c} {cor[f'{c} {DEFAULT}']['success']:.0%} ({cor[f'{c} {DEFAULT}']['collisions']:.1f}) at the centre, "
                              f"{cor[f'{c} {SURFACE}']['success']:.0%} ({cor[f'{c} {SURFACE}']['collisions']:.1f}) at the surface"
                              for c in CONTROLLERS) + ". "
                  + ("Every controller keeps its success: the surface becomes the default." if report["adopted"] else
                     "A controller loses more than 10 points there: the default stays the centre.")]
    else:
        c, f = scores[DEFAULT], scores[SURFACE]
        lines += ["", "By the rule (step 2) the default stays the centre: the surface "
                  + (f"qualifies, but its mean ratio is {f['mean_ratio']:.2f} against {c['mean_ratio']:.2f} and its mean "
                     f"collisions seeing {f['mean_collisions']:.1f} against {c['mean_collisions']:.1f}."
                     if f["qualifies"] else "does not qualify.") + " The reporting scenes below are exploratory."]
    lines.append("")
    for scene, robot in SCENES:
        rows = scene_rows(scene, robot, range(a.seeds), a, work)
        report["scenes"][scene] = rows
        lines += [f"## `{scene}` ({robot}, seeds 0-{a.seeds - 1})", "", *HEADER, *(setting_line(r, KEY) for r in rows), "",
                  acceptance(rows), ""]
        met = [r["controller"] for r in rows if r.get("meets_acceptance")]
        if met:  # step 4: held-out seeds for the rows that met it
            held = range(a.seeds, 2 * a.seeds)
            rows = scene_rows(scene, robot, held, a, work)
            report["confirm"][scene] = rows
            lines += [f"### `{scene}`, held-out seeds {held.start}-{held.stop - 1} (met on seeds 0-{a.seeds - 1}: "
                      f"{', '.join(met)})", "", *HEADER, *(setting_line(r, KEY) for r in rows), "", acceptance(rows), ""]
    write_report(Path(a.out), "link-clearance", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
