"""Experiment (issue 12): the obstacle factor (3.14) tempered, an exponent ``weight_r`` on it.

(3.14), ``log(1 - exp(-d^2 / sigma_r^2) / alpha_r)``, is bounded by its shape: at the defaults
(``sigma_r = 0.15`` m, ``alpha_r = 1.001``) it is -6.9 nats at contact and -0.46 nats one
``sigma_r`` away, while the target attraction (3.13) at ``sigma_a = 0.2`` m separates two
particles whose predicted heads lie 0.1 m apart along the way to a target 3 m off by 15 nats.
``alpha_r`` only sharpens the factor at contact (it is a log barrier there), and
``bench/interaction_params.py`` chose ``sigma_r`` and ``alpha_r`` within that shape. ``weight_r
= w`` (:func:`models.densities.repulsion_log_factor`; every backend, the fused steps refuse it)
multiplies the factor's log: the obstacle terms weigh ``w`` times as much against the target
term at every gap. The question: do the obstacle terms then change what the robot does (the
seen / hidden collision ratio falls) while every controller still arrives?

The protocol, fixed before any result was seen (2026-12-21). One smoke run came first, to check
that every backend takes the parameter: seed 0 of ``train-pegs`` at ``w = 5`` (not a candidate)
and at the defaults, for each controller; its figures were printed and are not used.

1. ``train-pegs``, seeds 0-9, the ACM-R5: PFC, CenBC, DecBC and DisBC at ``weight_r`` in (3,
   10), chosen a priori: 3 puts (3.14) at contact (-21 nats) beyond the target term's 15 nats
   per 0.1 m of predicted progress, 10 puts it beyond it one ``sigma_r`` from the edge (-4.6
   nats) as well. Each seeing the obstacles and with them hidden (the hidden runs do not depend
   on the weight: no obstacle term is evaluated there); every other setting the default. The
   defaults' rows (``weight_r = 1``) are ``bench/target_sharpness.py``'s (the same code and
   seeds), read from its run store.
2. ``weight_r`` is shared by the controllers (one home, one default), so one setting is chosen
   for all, by ``bench/target_sharpness.py``'s rule (:func:`interaction_params.choose_shared`):
   a setting qualifies if every controller's success seeing is at least its success at the
   defaults less 10 points; among those, the lowest mean over the controllers of the seen /
   hidden ratio. It is a candidate for the default only if that mean is below the defaults' and
   the mean collisions seeing are no higher.
3. The qualifying setting with the lowest mean ratio on ``peg-array`` (ACM-R5) and ``random``
   (JAW-I), seeds 0-39, seeing and hidden; the defaults' rows are ``bench/oracle_bound.py``'s,
   read from its run store. Reported beside the issue's acceptance: a ratio of at most 0.5 with
   the success kept, per controller and scene.
4. Learned from ``bench/attraction_reach.py`` (whose adopted setting failed in Fig. 8.2's
   corridor, a scene the rule never saw): a candidate for the default becomes it only if Fig.
   8.2's corridor (``pgm-snake reproduce fig-8.2 --param weight_r=W``) keeps every controller's
   success within 10 points of the default's at every sample size. Where a controller meets
   the acceptance in step 3, the same rows on held-out seeds 40-79 confirm it or not.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/obstacle-weight.md``): on ``train-pegs``
``w = 10`` had the lowest mean ratio (0.87 against 0.94 at the defaults, 6.5 collisions seeing
against 7.0), so it was the rule's candidate. On the reporting scenes it lowered the ratio of
PFC and DisBC on both (peg-array 0.85 and 0.78 against 0.95 and 1.25, DisBC's success 100 %
against 92 %; random 0.71 and 0.41 against 1.02 and 0.78) and CenBC's on random (0.64 against
0.88), raised CenBC's on peg-array (1.13 against 0.72), and left DecBC's where it was: DecBC's
obstacle spread stays at 0.2-0.3 nats, and so it does with the stimulus on the nearest link
(``bench/decbc_stimulus_weight.py``): the MNSF sums over a group's objects (4.13), so a
particle reaching one of two objects keeps the other's factor near 1 and loses at most log 2
nats, whatever the weight. DisBC met the acceptance
on random (0.41, 0.28-0.57); on the held-out seeds 40-79 it gets 0.71 (0.52-0.90), so step 4
does not confirm it. In Fig. 8.2's corridor (step 4, ``docs/results/fig-8.2-weight_r10.md``)
CenBC's success fell to 68-82 % at the sample sizes, against 98-100 %, with 22-30 collisions
against 4-5, and DisBC's collisions rose to 4-6 from 2: the posts' and crates' repulsion, ten
times stronger, throws the body off its line into the corridor's walls (counted afterwards,
CenBC seeds 0-9: 74 wall contacts against 0, and about as many with the walls sensed,
``bench/corridor_walls.py``; 10-12 gait cycles to the target against
3). **So the default stays** ``weight_r = 1``; ``--param weight_r=10`` gives the setting.

    python bench/obstacle_weight.py [--jobs 2] [--work runs/obstacle-weight] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import choose_shared, protocol_parser, score_lines, seen_and_hidden, setting_header, setting_line, write_report  # noqa: E402

from pgm_snake.experiments import RunSpec  # noqa: E402

CONTROLLERS = ("pfc", "cenbc", "decbc", "disbc")
WEIGHTS = (3.0, 10.0)
DEFAULT = 1.0
SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))
KEY = "weight_r"
HEADER = setting_header("weight_r (1: (3.14))")
#: step 4's outcome for the rule's candidate (see the docstring)
STEP4 = ("Step 4: in Fig. 8.2's corridor with weight_r = 10 (`fig-8.2-weight_r10.md`) CenBC's success fell to 68-82 % "
         "against 98-100 % at the defaults, and DisBC's rows that met the acceptance on random were not confirmed on the "
         "held-out seeds (below). So the default stays weight_r = 1; `--param weight_r=10` gives the setting.")


def pair(controller: str, scene: str, robot: str, seeds: range, weight: float, jobs: int, store: Path, tag: str) -> dict:
    params = {} if weight == DEFAULT else {KEY: weight}
    specs = lambda hidden: [RunSpec(controller, scene, robot, seed=s, params=dict(params), hide_obstacles=hidden)  # noqa: E731
                            for s in seeds]
    return seen_and_hidden(controller, KEY, weight, specs, (store / f"{tag}-seen", store / f"{tag}-hidden"), jobs)


def scene_rows(scene: str, robot: str, seeds: range, best: float, a, defaults: Path, work: Path, suffix: str = "") -> list[dict]:
    rows = []
    for c in CONTROLLERS:
        for w, store, tag in ((DEFAULT, defaults, f"{c}-{scene}{suffix}"), (best, work, f"{c}-{scene}{suffix}-w{best:g}")):
            rows.append(pair(c, scene, robot, seeds, w, a.jobs, store, tag))
            print(scene, suffix, setting_line(rows[-1], KEY), flush=True)
        d, r = rows[-2], rows[-1]
        r["meets_acceptance"] = r["ratio"]["ratio"] <= 0.5 and r["success"] >= d["success"]
    return rows


def acceptance(rows: list[dict], best: float) -> str:
    return ("The issue's acceptance (ratio at most 0.5, success no lower than at the defaults): "
            + ", ".join(f"{r['controller']} {'yes' if r['meets_acceptance'] else 'no'}" for r in rows if r[KEY] == best) + ".")


def main() -> int:
    ap = protocol_parser("runs/obstacle-weight", jobs=2, training_seeds=True)
    ap.add_argument("--defaults-train", default="runs/target-sharpness", help="bench/target_sharpness.py's run store")
    ap.add_argument("--defaults-store", default="runs/oracle-bound", help="bench/oracle_bound.py's run store")
    a = ap.parse_args()
    work = Path(a.work)
    sweep = []
    for c in CONTROLLERS:
        for w in (DEFAULT, *WEIGHTS):
            store, tag = ((Path(a.defaults_train), f"{c}-train-pegs-a0.2-nominal") if w == DEFAULT
                          else (work, f"{c}-train-pegs-w{w:g}"))
            sweep.append(pair(c, "train-pegs", "acm-r5", range(a.training_seeds), w, a.jobs, store, tag))
            print(setting_line(sweep[-1], KEY), flush=True)
    candidate, best, scores = choose_shared(sweep, lambda r: r[KEY], DEFAULT)
    lines = ["# The obstacle factor tempered: an exponent on (3.14) (issue 12)", "",
             "Generated by `python bench/obstacle_weight.py`; the protocol is in its docstring, fixed before any result was "
             "seen. `weight_r = w`: the log of the repulsion (3.14) times `w` (`models.densities.repulsion_log_factor`), "
             "in every controller's obstacle term (DecBC's MNSF object-link stimulus); every other setting the "
             "controllers' default.", "",
             f"## Training scene `train-pegs` (ACM-R5, {a.training_seeds} seeds)", "", *HEADER,
             *(setting_line(r, KEY) for r in sweep), "",
             *score_lines('weight_r', scores)]
    lines += ["", "By the rule: " + (f"weight_r = {candidate:g} is the candidate for the default (step 4 decides). {STEP4}"
                                     if candidate != DEFAULT else
                                     "the default stays (weight_r = 1)" + (f"; weight_r = {best:g}, the qualifying setting with "
                                                                           "the lowest mean ratio, is reported below as exploratory."
                                                                           if best is not None else "; no setting qualified.")), ""]
    report = {"sweep": sweep, "scores": {f"{s:g}": v for s, v in scores.items()}, "candidate": candidate, "reported": best,
              "scenes": {}, "confirm": {}}
    if best is not None:
        label = "the rule's candidate" if best == candidate else "exploratory"
        for scene, robot in SCENES:
            rows = scene_rows(scene, robot, range(a.seeds), best, a, Path(a.defaults_store), work)
            report["scenes"][scene] = rows
            lines += [f"## `{scene}` ({robot}, seeds 0-{a.seeds - 1}; weight_r = {best:g}, {label})", "", *HEADER,
                      *(setting_line(r, KEY) for r in rows), "", acceptance(rows, best), ""]
            met = [r["controller"] for r in rows if r.get("meets_acceptance")]
            if met:  # step 4: held-out seeds for the rows that met it
                held = range(a.seeds, 2 * a.seeds)
                rows = scene_rows(scene, robot, held, best, a, work, work, suffix=f"-seeds{held.start}")
                report["confirm"][scene] = rows
                lines += [f"### `{scene}`, held-out seeds {held.start}-{held.stop - 1} (step 4; met on seeds 0-{a.seeds - 1}: "
                          f"{', '.join(met)})", "", *HEADER, *(setting_line(r, KEY) for r in rows), "", acceptance(rows, best), ""]
    write_report(Path(a.out), "obstacle-weight", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
