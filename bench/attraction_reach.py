"""Experiment (issue 12): a target attraction whose pull stops growing with the distance.

The attraction (3.13), ``-d^2 / sigma_a^2``, pulls by ``2 d / sigma_a^2`` per metre of predicted
progress: 150 nats 3 m from the target at ``sigma_a = 0.2`` m, against at most 6.9 nats for the
repulsion (3.14) at contact. ``bench/target_sharpness.py`` weakened it everywhere (``sigma_a =
1`` m): PFC's seen / hidden ratio fell to 0.49 on peg-array, but the per-joint filters wandered
or stopped arriving (CenBC 85 % success), since near the target the pull was weak too.
``reach_a = r`` (:func:`models.densities.attraction_log_factor`) keeps (3.13) within ``r`` of
the target and continues it linearly beyond, so the far pull is ``2 r / sigma_a^2`` (25 nats per
metre at ``r = 0.5`` m) and the pull that brings the head onto the target is unchanged. The
question: do the obstacle terms then change what the robot does (the seen / hidden collision
ratio falls) while every controller still arrives?

The protocol, fixed before any result was seen (2026-12-20):

1. ``train-pegs``, seeds 0-9, the ACM-R5: PFC, CenBC, DecBC and DisBC at ``reach_a`` in (0.5,
   1.0) m, chosen a priori: 0.5 m is the interaction radius and about the distance the body
   travels in the 1 s horizon (0.63 m at the measured speed), 1.0 m twice it. Each seeing the
   obstacles and with them hidden; every other setting the default. The defaults' rows
   (``reach_a = 0``) are ``bench/target_sharpness.py``'s (the same code and seeds), read from
   its run store.
2. ``reach_a`` is shared by the controllers (one home, one default), so one setting is chosen
   for all, by ``bench/target_sharpness.py``'s rule: a setting qualifies if every controller's
   success seeing is at least its success at the defaults less 10 points; among those, the
   lowest mean over the controllers of the seen / hidden ratio. It becomes the default only if
   that mean is below the defaults' and the mean collisions seeing are no higher.
3. The qualifying setting with the lowest mean ratio (labelled adopted or exploratory by step
   2) on ``peg-array`` (ACM-R5) and ``random`` (JAW-I), seeds 0-39, seeing and hidden; the
   defaults' rows are ``bench/oracle_bound.py``'s, read from its run store. Reported beside the
   issue's acceptance: a ratio of at most 0.5 with the success kept, per controller and scene.

After the run (2026-12-20, MuJoCo 4.2.0): the rule adopted ``reach_a = 0.5`` m (mean ratio 0.89
against 0.94, 6.0 collisions seeing against 7.0), and the tables of ``docs/results`` were re-run
with it. Fig. 8.2's corridor then showed DisBC reaching the target in 38-48 % of its runs at
every sample size, against 98-100 % with (3.13) everywhere, and CenBC colliding more
(6.2-9.0 against 3.9-4.8; ``docs/results/fig-8.2-reach0.5.md``): with the far pull
weakened, DisBC's links wander off along the corridor (its failing runs' paths 18-19 m, against
4.5 m). The rule
checks the success on ``train-pegs`` only, which has no such scene. **The default was put back
to** ``reach_a = 0``, a departure from step 2 stated here (:data:`DEPARTURE`); ``--param
reach_a=0.5`` gives the setting.

    python bench/attraction_reach.py [--jobs 2] [--work runs/attraction-reach] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import choose_shared, protocol_parser, score_lines, setting_header, setting_line, setting_row, write_report  # noqa: E402

from pgm_snake.experiments import RunSpec, run_many  # noqa: E402

CONTROLLERS = ("pfc", "cenbc", "decbc", "disbc")
REACHES = (0.5, 1.0)
DEFAULT = 0.0
SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))
#: what followed the rule's adoption (see the docstring)
DEPARTURE = ("Not kept: after the rule adopted it, Fig. 8.2's corridor showed DisBC reaching the target in 38-48 % of its "
             "runs with it against 98-100 % without (`fig-8.2-reach0.5.md`), so the default stays reach_a = 0, a departure "
             "from the rule stated in the bench's docstring; `--param reach_a=0.5` gives the setting.")


def runs(controller: str, scene: str, robot: str, seeds: int, reach: float, hidden: bool, jobs: int, store: Path) -> list[dict]:
    params = {} if reach == DEFAULT else {"reach_a": reach}
    specs = [RunSpec(controller, scene, robot, seed=s, params=dict(params), hide_obstacles=hidden) for s in range(seeds)]
    return run_many(specs, jobs=jobs, progress=False, store=store)


def row(controller: str, reach: float, seen: list[dict], hidden: list[dict]) -> dict:
    return setting_row(controller, "reach_a", reach, seen, hidden)


def line(r: dict) -> str:
    return setting_line(r, "reach_a")


HEADER = setting_header("reach_a (m; 0: (3.13))")


def main() -> int:
    ap = protocol_parser("runs/attraction-reach", jobs=2, training_seeds=True)
    ap.add_argument("--defaults-train", default="runs/target-sharpness", help="bench/target_sharpness.py's run store")
    ap.add_argument("--defaults-store", default="runs/oracle-bound", help="bench/oracle_bound.py's run store")
    a = ap.parse_args()
    work, n = Path(a.work), a.training_seeds
    sweep = []
    for c in CONTROLLERS:
        for reach in (DEFAULT, *REACHES):
            if reach == DEFAULT:
                store, tag = Path(a.defaults_train), f"{c}-train-pegs-a0.2-nominal"
            else:
                store, tag = work, f"{c}-train-pegs-r{reach:g}"
            seen = runs(c, "train-pegs", "acm-r5", n, reach, False, a.jobs, store / f"{tag}-seen")
            hidden = runs(c, "train-pegs", "acm-r5", n, reach, True, a.jobs, store / f"{tag}-hidden")
            sweep.append(row(c, reach, seen, hidden))
            print(line(sweep[-1]), flush=True)
    adopted, best, scores = choose_shared(sweep, lambda r: r["reach_a"], DEFAULT)
    lines = ["# A target attraction whose pull stops growing with the distance (issue 12)", "",
             "Generated by `python bench/attraction_reach.py`; the protocol is in its docstring, fixed before any result was "
             "seen. `reach_a = r`: the attraction (3.13) within `r` of the target, linear beyond "
             "(`models.densities.attraction_log_factor`); every other setting the controllers' default.", "",
             f"## Training scene `train-pegs` (ACM-R5, {n} seeds)", "", *HEADER, *map(line, sweep), "",
             *score_lines('reach_a (m)', scores)]
    lines += ["", "By the rule: " + (f"reach_a = {adopted:g} m is adopted. {DEPARTURE}" if adopted != DEFAULT else
                                     "the default stays (reach_a = 0)" + (f"; reach_a = {best:g} m, the qualifying setting with "
                                                                          "the lowest mean ratio, is reported below as exploratory."
                                                                          if best is not None else "; no setting qualified.")), ""]
    report = {"sweep": sweep, "scores": {f"{s:g}": v for s, v in scores.items()}, "adopted": adopted, "reported": best,
              "scenes": {}}
    if best is not None:
        for scene, robot in SCENES:
            rows = []
            for c in CONTROLLERS:
                for reach, store, tag in ((DEFAULT, Path(a.defaults_store), f"{c}-{scene}"), (best, work, f"{c}-{scene}-r{best:g}")):
                    seen = runs(c, scene, robot, a.seeds, reach, False, a.jobs, store / f"{tag}-seen")
                    hidden = runs(c, scene, robot, a.seeds, reach, True, a.jobs, store / f"{tag}-hidden")
                    rows.append(row(c, reach, seen, hidden))
                    print(scene, line(rows[-1]), flush=True)
                d, r = rows[-2], rows[-1]
                r["meets_acceptance"] = r["ratio"]["ratio"] <= 0.5 and r["success"] >= d["success"]
            report["scenes"][scene] = rows
            label = "adopted by the rule, not kept" if best == adopted else "exploratory"
            lines += [f"## `{scene}` ({robot}, {a.seeds} seeds; reach_a = {best:g} m {label})", "", *HEADER, *map(line, rows), "",
                      "The issue's acceptance (ratio at most 0.5, success no lower than at the defaults): "
                      + ", ".join(f"{r['controller']} {'yes' if r['meets_acceptance'] else 'no'}" for r in rows if r["reach_a"] == best)
                      + ".", ""]
    out = Path(a.out)
    write_report(out, "attraction-reach", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
