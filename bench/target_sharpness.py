"""Experiment (issue 12): the target attraction's width against the obstacle terms, in closed loop.

``bench/oracle_bound.py`` found that a planner on the true physics reaches a seen / hidden
collision ratio of 0.44 on peg-array when it may narrow the wave, and 0.60 when it steers with
the offsets at the gait's amplitude only, as our controllers do: their amplitude stays at
0.57 rad seeing the obstacles and with them hidden. The target attraction (3.13),
``-d^2 / sigma_a^2`` with ``sigma_a = 0.2`` m, changes by ``2 d / sigma_a^2`` = 150 nats per metre
of predicted progress 3 m from the target; with the nominal speed gain (``1.05 A`` m/s) 0.1 rad
less amplitude costs about 16 nats, where the repulsion (3.14) is at most 6.9 nats deep at
contact. The question: with a wider attraction (and the measured gains, under which the speed
hardly depends on the amplitude), do the obstacle terms narrow the wave and steer the body
where it matters?

The protocol, fixed before any result was seen:

1. ``train-pegs``, seeds 0-9, the ACM-R5: PFC, CenBC, DecBC and DisBC at ``sigma_a`` in
   (0.2, 0.5, 1.0) m and the gains ``nominal`` and ``measured`` (every other setting the
   default), each seeing the obstacles and with them hidden.
2. ``sigma_a`` and the gains are shared by every controller (one home, one default), so one
   setting is chosen for all: a setting qualifies if every controller's success seeing is at
   least its success at the defaults less 10 points; among those, the lowest mean over the
   controllers of the seen / hidden ratio. It becomes the default only if that mean is below the
   defaults' and the mean collisions seeing are no higher than at the defaults.
3. The chosen setting on ``peg-array`` (ACM-R5) and ``random`` (JAW-I), seeds 0-39, seeing and
   hidden; the defaults' rows on those scenes are ``bench/oracle_bound.py``'s (the same code, the
   same seeds), read from its run store.

Added after step 1's table was seen (exploratory, labelled so in the output): ``sigma_a = 1`` m
with the nominal gains, which failed the rule on CenBC's success (80 % against 100 %) but gave
the lowest mean ratio on ``train-pegs`` (0.52), on the two reporting scenes as in step 3.

Step 4, written after the exploratory rows were seen, before these runs: PFC met the issue's
acceptance in them (peg-array 0.49, random 0.33, success kept). To test that on seeds no run has
used, PFC at its defaults and at ``sigma_a = 1`` m on ``peg-array`` and ``random``, seeds 40-79,
seeing and hidden (``--confirm``). It is confirmed if on both scenes the ratio is at most 0.5 and
the success seeing is no lower than at the defaults.

The rule of step 2 chose the measured gains at ``sigma_a = 0.2`` m (mean ratio 0.82 against
0.94, fewer collisions). They are not adopted, a departure from step 2 stated here: the same
setting on the same training scene and seeds had been rejected by the rule of
``bench/speed_model_closed_loop.py`` (collisions lower for 4 of 5 controllers), and adopting a
setting by the second of two rules that disagree is a choice made by trying rules until one
passes.

    python bench/target_sharpness.py [--jobs 2] [--work runs/target-sharpness] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import choose_shared, protocol_parser, spreads, summary, write_report  # noqa: E402

from pgm_snake.experiments import RunSpec, collision_ratio, run_many  # noqa: E402

CONTROLLERS = ("pfc", "cenbc", "decbc", "disbc")
SIGMA_A = (0.2, 0.5, 1.0)
GAINS = ("nominal", "measured")
DEFAULT = (0.2, "nominal")
SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))
#: settings reported after step 1's table was seen (see the docstring)
EXPLORATORY = ((1.0, "nominal"),)


def runs(controller: str, scene: str, robot: str, seeds: int, setting: tuple[float, str], hidden: bool, jobs: int,
         store: Path) -> list[dict]:
    sigma_a, gains = setting
    params = {} if sigma_a == DEFAULT[0] else {"sigma_a": sigma_a}
    settings = {} if gains == DEFAULT[1] else {"gains": gains}
    specs = [RunSpec(controller, scene, robot, seed=s, params=dict(params), settings=dict(settings), hide_obstacles=hidden)
             for s in range(seeds)]
    return run_many(specs, jobs=jobs, progress=False, store=store)


def row(controller: str, setting: tuple, seen: list[dict], hidden: list[dict]) -> dict:
    q = collision_ratio([r["unexpected_collisions"] for r in seen], [r["unexpected_collisions"] for r in hidden])
    return {"controller": controller, "sigma_a": setting[0], "gains": setting[1], **summary(seen),
            "success_hidden": summary(hidden)["success"], "collisions_hidden": summary(hidden)["collisions"], "ratio": q}


def line(r: dict) -> str:
    q = r["ratio"]
    name = r["controller"] + (" (exploratory)" if r.get("exploratory") else "")
    cs = "-" if r["collisions_successful"] is None else f"{r['collisions_successful']:.1f}"
    return (f"| {name} | {r['sigma_a']:g} | {r['gains']} | {r['success']:.0%} ({r['success_hidden']:.0%}) | "
            f"{r['collisions']:.1f} / {cs} ({r['collisions_hidden']:.1f}) | {q['ratio']:.2f} ({q['low']:.2f}-{q['high']:.2f}) | "
            f"{r['path']:.1f} | {spreads(r)} |")


HEADER = ["| controller | sigma_a (m) | gains | success (hidden) | collisions all / successful (hidden) | seen / hidden (95 % CI) "
          "| path (m) | obstacle / target spread (nats) |", "|---|---|---|---|---|---|---|---|"]


CONFIRM_SEEDS = range(40, 80)


def confirm(work: Path, jobs: int, out: Path) -> int:
    """Step 4: PFC at its defaults and at ``sigma_a = 1`` m on the held-out seeds."""
    lines = ["# PFC with a wider target attraction on held-out seeds (issue 12)", "",
             "Generated by `python bench/target_sharpness.py --confirm`; step 4 of the protocol in its docstring: seeds "
             f"{CONFIRM_SEEDS.start}-{CONFIRM_SEEDS.stop - 1}, which no other run has used.", "", *HEADER]
    rows, verdict = [], {}
    for scene, robot in SCENES:
        pair = []
        for setting in (DEFAULT, (1.0, "nominal")):
            got = {}
            for hidden in (False, True):
                params = {} if setting == DEFAULT else {"sigma_a": setting[0]}
                specs = [RunSpec("pfc", scene, robot, seed=s, params=dict(params), hide_obstacles=hidden) for s in CONFIRM_SEEDS]
                tag = f"confirm-pfc-{scene}-a{setting[0]:g}-{'hidden' if hidden else 'seen'}"
                got[hidden] = run_many(specs, jobs=jobs, progress=False, store=work / tag)
            pair.append(row("pfc", setting, got[False], got[True]))
            pair[-1]["scene"] = scene
            lines.append(line(pair[-1]).replace("| pfc |", f"| pfc, {scene} |"))
        verdict[scene] = pair[1]["ratio"]["ratio"] <= 0.5 and pair[1]["success"] >= pair[0]["success"]
        rows += pair
    ok = all(verdict.values())
    lines += ["", "Confirmed (ratio at most 0.5 and success kept on both scenes): " + ("yes" if ok else "no") + " ("
              + ", ".join(f"{k}: {'yes' if v else 'no'}" for k, v in verdict.items()) + ").", ""]
    write_report(out, "target-sharpness-confirm", {"rows": rows, "verdict": verdict}, lines)
    return 0


def main() -> int:
    ap = protocol_parser("runs/target-sharpness", jobs=2, training_seeds=True)
    ap.add_argument("--defaults-store", default="runs/oracle-bound", help="bench/oracle_bound.py's run store")
    ap.add_argument("--confirm", action="store_true", help="step 4: PFC at sigma_a = 1 m on the held-out seeds 40-79")
    a = ap.parse_args()
    if a.confirm:
        return confirm(Path(a.work), a.jobs, Path(a.out))
    work = Path(a.work)
    sweep = []
    for c in CONTROLLERS:
        for s in SIGMA_A:
            for g in GAINS:
                tag = f"{c}-train-pegs-a{s:g}-{g}"
                seen = runs(c, "train-pegs", "acm-r5", a.training_seeds, (s, g), False, a.jobs, work / f"{tag}-seen")
                hidden = runs(c, "train-pegs", "acm-r5", a.training_seeds, (s, g), True, a.jobs, work / f"{tag}-hidden")
                sweep.append(row(c, (s, g), seen, hidden))
                print(line(sweep[-1]), flush=True)
    chosen, _, scores = choose_shared(sweep, lambda r: (r["sigma_a"], r["gains"]), DEFAULT)
    lines = ["# The target attraction's width against the obstacle terms (issue 12)", "",
             "Generated by `python bench/target_sharpness.py`; the protocol is in its docstring, fixed before any result was "
             "seen. Every other setting is the controllers' default.", "",
             f"## Training scene `train-pegs` (ACM-R5, {a.training_seeds} seeds)", "", *HEADER, *map(line, sweep), "",
             "| sigma_a (m) | gains | qualifies | mean seen / hidden | mean collisions seeing |", "|---|---|---|---|---|"]
    for s, v in sorted(scores.items()):
        lines.append(f"| {s[0]:g} | {s[1]} | {'yes' if v['qualifies'] else 'no'} | {v['mean_ratio']:.2f} | {v['mean_collisions']:.1f} |")
    lines += ["", f"Chosen by the rule: sigma_a = {chosen[0]:g} m, {chosen[1]} gains"
              + (" (the defaults: no setting met the rule)." if chosen == DEFAULT else
                 ". Not adopted: the departure from the rule is stated in the bench's docstring."), ""]
    report = {"sweep": sweep, "scores": {f"{s[0]:g}-{s[1]}": v for s, v in scores.items()}, "chosen": list(chosen), "scenes": {}}
    reported = ([chosen] if chosen != DEFAULT else []) + [s for s in EXPLORATORY if s != chosen]
    if reported:
        for scene, robot in SCENES:
            rows = []
            for c in CONTROLLERS:
                for setting, store in ((DEFAULT, Path(a.defaults_store)), *((s, work) for s in reported)):
                    tag = f"{c}-{scene}" if setting == DEFAULT else f"{c}-{scene}-a{setting[0]:g}-{setting[1]}"
                    seen = runs(c, scene, robot, a.seeds, setting, False, a.jobs, store / f"{tag}-seen")
                    hidden = runs(c, scene, robot, a.seeds, setting, True, a.jobs, store / f"{tag}-hidden")
                    rows.append(row(c, setting, seen, hidden))
                    rows[-1]["exploratory"] = setting in EXPLORATORY and setting != chosen
                    print(scene, line(rows[-1]), flush=True)
            report["scenes"][scene] = rows
            lines += [f"## `{scene}` ({robot}, {a.seeds} seeds)", "", *HEADER, *map(line, rows), ""]
    out = Path(a.out)
    write_report(out, "target-sharpness", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
