"""Experiment (issue 12): the obstacle factors scored along the horizon, with the amplitudes moving as one.

Two settings were each measured alone and not adopted. ``sweep = S`` (``bench/sweep_closed_loop.py``)
scores the obstacle factors on the body predicted at ``S`` instants over the horizon, not only
at its end. That lowered CenBC's collisions on peg-array (4.8 against 5.8 at ``S = 2``) but
not the other controllers'. ``shared_amplitude`` (``bench/shared_amplitude.py``) keeps the
wave's shape. The question: scored along the horizon and held in shape, does the body find
its way between the pegs? CenBC and DecBC, the two filters that take both.

Exploratory looks came before the protocol, on seeds 20-25, which the protocol does not use.
The setting came from them: ``S = 4`` with the shared increment. On ``train-array`` CenBC's
ratio was 0.32 against 0.81 at the defaults, and 0.60 with ``S = 4`` alone. On ``train-pegs``
it was 0.29 against 0.57. DecBC's on ``train-array`` was 0.54. Those figures are not reported.

The protocol, fixed before its runs (2026-12-21):

1. Both training scenes, ``train-pegs`` and ``train-array``, seeds 0-9, the ACM-R5. CenBC and
   DecBC at four settings, each seeing the obstacles and with them hidden: the defaults;
   ``sweep = 4``; ``shared_amplitude``; both. The sweep acts on obstacles only, so the hidden
   runs are run without it.
2. Per controller, both settings together qualify if they pass
   :func:`setting_protocol.qualifies` on each training scene. That means success seeing at
   least the defaults' less 10 points, a ratio below every other setting's, and collisions
   seeing no higher than the defaults'.
3. For each qualifying controller: ``peg-array`` (ACM-R5) and ``random`` (JAW-I), seeds 0-39,
   seeing and hidden, at the defaults and with both settings. Reported beside the issue's
   acceptance. Where a row meets it, held-out seeds 40-79 confirm it or not.
4. For each qualifying controller: Fig. 8.2's corridor at its five sample sizes, 40 seeds. It
   keeps the corridor if every size's success is within 10 points of ``fig-8.2.json``'s.
5. Both settings become the controller's defaults only if steps 2 and 4 pass and its ratio on
   both reporting scenes is below the defaults'. The real-time factor is reported beside it:
   DecBC must keep at least 10x with 300 particles (issue 12).

After steps 1-2 (2026-12-21, MuJoCo 4.2.0, ``docs/results/swept-shared.md``): nothing
qualified. On ``train-pegs`` CenBC's ratio with both settings was 0.77, and with ``sweep = 4``
alone 0.68. On ``train-array`` the figures were 0.41 and 0.50. DecBC's were 1.11 and 0.94 on
``train-pegs``, and 0.77 and 0.51 on ``train-array``. The exploratory looks on seeds 20-25 (0.29,
0.32) were the luck of six seeds. So steps 3-5 did not run.

Step 6 (``--step6``), written after steps 1-2 were seen and before any run of it. A part alone
goes on if, on both training scenes, it keeps the success within 10 points of the defaults'
and lowers both the collisions seeing and the ratio. That is ``bench/training_scene_check.py``'s
rule, as ``bench/weight_both_scenes.py`` applies it. By the rows above, only ``sweep = 4`` for
CenBC passes. Every part that passes then runs steps 3 and 4: peg-array and random at 40
seeds, held-out seeds where a row meets the acceptance, and the corridor. This step is
exploratory. ``sweep`` is an interaction setting that every filter shares. At ``S = 2`` it made
PFC, DecBC and DisBC collide more on peg-array (``sweep-closed-loop.md``), and DecBC fails it
here on ``train-pegs``.

After step 6 (2026-12-21, ``docs/results/swept-alone.md``): ``sweep = 4`` for CenBC meets
the issue's acceptance on peg-array and random. On peg-array its ratio is 0.48 (0.37-0.62) with
100 % success; on the held-out seeds 0.47 (0.35-0.61), with 98 % success against the defaults'
100 % (one run). On random it is 0.28 (0.08-0.53), and 0.32 (0.15-0.52) held out. It fails in
the corridor: 85-92 % success against 98-100 %, and 12-15 collisions against 4-5.

Step 7 (``--step7``), written after step 6 was seen. One look came before it: CenBC with
``sweep = 4`` in the corridor, 300 samples, seeds 0-19, walls unsensed and sensed. Unsensed it
arrived in 90 % of the runs, with 3.3 wall contacts and 7.7 obstacle contacts per run. Sensed it
arrived in 100 %, with 1.65 and 3.6. The question: does the corridor keep its success when the
filter senses the walls (``SensorConfig(walls=True)``: each wall reported as its nearest point
to every link within the sensing radius)? The step runs the corridor at its five sample sizes,
40 seeds, CenBC with ``sweep = 4`` and the walls sensed. It compares that with
``fig-8.2.json``'s defaults (walls unsensed), and with the defaults with the walls sensed at 300
samples. Reported: success, collisions and wall contacts. The rule is step 4's. Exploratory:
sensing the walls would change every scene with walls, and the reporting scenes were not run
with it.

After step 7 (``docs/results/swept-corridor-walls.md``): with the walls sensed, CenBC with
``sweep = 4`` keeps the corridor. It arrives in 95-98 % of the runs at every sample size,
against 98-100 % at the defaults. It collides more: 5.8-8.0 times per run against 3.9-4.8,
with 2.2-3.5 wall contacts. The defaults with the walls sensed arrive in 98 %, with 4.3
collisions and 0.2 wall contacts. No default changes here. Adopting ``sweep = 4`` for CenBC
needs the walls sensed in every scene, and the reporting scenes and every table of
``docs/results/`` re-run with them.

Step 8 (``--step8``), written after step 7 was seen and before any run of it: step 6 for PFC
and DisBC, with ``sweep = 4`` the only part (the shared increment has no form for them). The
same rule, the same steps after it, into ``swept-alone-pfc-disbc.md``. If every filter then
passed, ``sweep = 4`` could be one setting shared by all of them; DecBC has already failed it.

After step 8 (``docs/results/swept-alone-pfc-disbc.md``): DisBC failed on ``train-array``
(ratio 1.12 against 1.05). PFC passed on both training scenes, but on peg-array it collides
more: 5.8 times against 4.5, ratio 1.23 against 0.95. On random it gets 0.44 (0.29-0.62), and
0.52 on the held-out seeds, so it is not confirmed. Fig. 8.2 has no PFC rows, so the corridor
step did not run for it. So ``sweep = 4`` is not one setting for every filter. CenBC alone gains
from it on the reporting scenes.

Step 9 (``--step9``), written after step 8 was seen and before any run of it. Would CenBC with
``sweep = 4`` keep its ratios on the reporting scenes with the walls sensed, as the corridor
needs (``RunSpec(sense_walls=True)``)? The step runs peg-array and random, seeds 0-39, seeing and
hidden, at the defaults and with ``sweep = 4``, all with the walls sensed. A hidden run hides the
sensed walls with the obstacles. Reported beside the issue's acceptance, exploratory, as the
first step of an adoption that would sense the walls everywhere.

After step 9 (``docs/results/swept-walls-sensed.md``): with the walls sensed, every one of
CenBC's figures on peg-array and random is the same to the digit. No wall came within the sensing radius of a link:
counted on seed 0 of each, no wall was sensed at all. So sensing the walls changes only scenes
whose walls the body comes near, such as the corridor. CenBC with ``sweep = 4`` and the walls
sensed meets the ratio on both reporting scenes and keeps the corridor (step 7). Adopting it
would take three things. CenBC needs a ``sweep`` default of its own. The closed-loop runs need
the walls sensed by default (the RL environment's state reads the same observation, so not in
the robot layer). And the tables with CenBC rows or the corridor must be re-run: Tables 4.2 and
5.1, Figs. 8.2 and 3.4, and the ablations. All three were done the same day. ``sweep = 4`` is
CenBC's default (``CONTROLLER_DEFAULTS``), the walls are sensed in every closed-loop run, and
the tables were re-run (``docs/interaction.md``).

    python bench/swept_shared.py [--jobs 2] [--work runs/swept-shared] [--out docs/results] [--step6 | --step7 | --step8 | --step9]
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import protocol_parser, seen_and_hidden, setting_header, setting_line, write_report  # noqa: E402
from setting_protocol import KEY, Table, corridor, corridor_lines, helps, qualifies, reporting, row, slug  # noqa: E402

from pgm_snake.experiments import RunSpec, run_many  # noqa: E402

CONTROLLERS = ("cenbc", "decbc")
SWEEP = 4
BOTH = f"shared, sweep={SWEEP}"
SETTINGS: Table = {"defaults": ({}, {}, "defaults"),
                   f"sweep={SWEEP}": ({}, {"sweep": SWEEP}, "defaults"),
                   "shared": ({}, {"shared_amplitude": True}, "shared"),
                   BOTH: ({}, {"shared_amplitude": True, "sweep": SWEEP}, "shared")}
TRAINING = ("train-pegs", "train-array")
SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))
HEADER = setting_header("setting")


def realtime(controller: str, scene: str, seeds: range, work: Path) -> float:
    """The mean real-time factor of the candidate's runs seeing the obstacles on ``scene`` (read from the store)."""
    _, settings, _ = SETTINGS[BOTH]
    got = run_many([RunSpec(controller, scene, "acm-r5", seed=s, settings=dict(settings)) for s in seeds], jobs=1, progress=False,
                   store=work / f"{controller}-{scene}-{slug(BOTH)}-seen")
    return statistics.mean(r["realtime_factor"] for r in got)


def step6(a, work: Path, controllers: tuple[str, ...] = CONTROLLERS, parts: tuple[str, ...] = (f"sweep={SWEEP}", "shared"),
          step: int = 6, stem: str = "swept-alone") -> int:
    """Step 6 of the docstring (exploratory): each part alone that helps on both training scenes
    (step 8: the same for PFC and DisBC with the sweep)."""
    lines = [f"# The obstacle factors scored along the horizon, alone: {', '.join(controllers)} (issue 12, exploratory)", "",
             f"Generated by `python bench/swept_shared.py --step{step}`; step {step} of the protocol in its docstring, written after "
             "the steps before it were seen. A part alone goes on if on both training scenes it keeps the success within "
             "10 points and lowers both the collisions seeing and the seen / hidden ratio.", "",
             "| controller | part | " + " | ".join(f"{s}: collisions, ratio (defaults)" for s in TRAINING) + " | helps on both |",
             "|---|---|" + "---|" * len(TRAINING) + "---|"]
    report: dict = {"parts": [], "scenes": {}, "confirm": {}, "corridor": {}}
    passing = []
    for c in controllers:
        for part in parts:
            cells, ok = [], True
            for scene in TRAINING:
                base, mine = (row(c, scene, "acm-r5", range(a.training_seeds), s, SETTINGS, work, a.jobs) for s in ("defaults", part))
                ok &= helps(mine, base)
                cells.append(f"{mine['collisions']:.1f}, {mine['ratio']['ratio']:.2f} ({base['collisions']:.1f}, "
                             f"{base['ratio']['ratio']:.2f})")
            report["parts"].append({"controller": c, "part": part, "helps_on_both": ok})
            lines.append(f"| {c} | {part} | " + " | ".join(cells) + f" | {'yes' if ok else 'no'} |")
            if ok:
                passing.append((c, part))
    lines += ["", "Passing: " + (", ".join(f"{c} with {p}" for c, p in passing) if passing else "none") + ".", ""]
    lines += reporting(passing, SCENES, SETTINGS, a.seeds, work, a.jobs, HEADER, report)
    for c, p in passing:
        report["corridor"][f"{c} {p}"] = got = corridor(c, SETTINGS, p, a.seeds, Path(a.fig_8_2), work, a.jobs)
        lines += corridor_lines(c, got, p)
    write_report(Path(a.out), stem, report, lines)
    return 0


def corridor_run(job: tuple) -> dict:
    """One corridor run with the walls sensed or not: success, collisions, and contacts with walls (onsets)."""
    settings, particles, walls, seed = job
    from corridor_walls import contact_counts

    from pgm_snake.experiments import run_in_simulation

    touching: list[frozenset[str]] = []
    m = run_in_simulation(RunSpec("cenbc", "corridor", seed=seed, particles=particles, settings=dict(settings), sense_walls=walls),
                          on_step=lambda robot, step, obs: touching.append(robot._touching()))
    return {"success": bool(m["success"]), "collisions": m["unexpected_collisions"], "wall_contacts": contact_counts(touching)["wall"]}


def step7(a) -> int:
    """Step 7 of the docstring (exploratory): the corridor with the walls sensed."""
    import json

    from pgm_snake.processes import in_processes

    defaults = {r["setting"]: r for r in json.loads(Path(a.fig_8_2).read_text())["summary"]}
    _, swept, _ = SETTINGS[f"sweep={SWEEP}"]
    cases = [(f"sweep={SWEEP}, walls sensed", swept, n, True) for n in (200, 300, 400, 500, 600)]
    cases.append(("defaults, walls sensed", {}, 300, True))
    rows = []
    for name, settings, n, walls in cases:
        got = [r for _, r in sorted(in_processes(corridor_run, [(settings, n, walls, s) for s in range(a.seeds)], a.jobs))]
        base = defaults[f"cenbc-{n}"]
        rows.append({"setting": name, "particles": n, "success": statistics.mean(r["success"] for r in got),
                     "collisions": statistics.mean(r["collisions"] for r in got),
                     "wall_contacts": statistics.mean(r["wall_contacts"] for r in got),
                     "success_defaults": base["success"]["mean"], "collisions_defaults": base["unexpected_collisions"]["mean"]})
        print(json.dumps(rows[-1]), flush=True)
    keeps = all(r["success"] >= r["success_defaults"] - 0.1 for r in rows if r["setting"].startswith("sweep"))
    lines = ["# Fig. 8.2's corridor, CenBC with the obstacle factors scored along the horizon and the walls sensed "
             "(issue 12, exploratory)", "",
             "Generated by `python bench/swept_shared.py --step7`; step 7 of the protocol in its docstring. The corridor, "
             f"the ACM-R5, seeds 0-{a.seeds - 1}. *walls sensed*: `SensorConfig(walls=True)`. The defaults' figures (walls "
             "unsensed) are `fig-8.2.json`'s.", "",
             "| setting | samples | success (defaults) | collisions (defaults) | wall contacts per run |", "|---|---|---|---|---|",
             *(f"| {r['setting']} | {r['particles']} | {r['success']:.0%} ({r['success_defaults']:.0%}) | {r['collisions']:.1f} "
               f"({r['collisions_defaults']:.1f}) | {r['wall_contacts']:.1f} |" for r in rows), "",
             f"With the walls sensed, every sample size's success within 10 points of the defaults': {'yes' if keeps else 'no'}.", ""]
    write_report(Path(a.out), "swept-corridor-walls", {"rows": rows, "keeps": keeps}, lines)
    return 0


def step9(a, work: Path) -> int:
    """Step 9 of the docstring (exploratory): the reporting scenes with the walls sensed."""
    lines = ["# CenBC with the obstacle factors scored along the horizon, the walls sensed (issue 12, exploratory)", "",
             "Generated by `python bench/swept_shared.py --step9`; step 9 of the protocol in its docstring. Every run senses the "
             "scene's walls as obstacles (`RunSpec(sense_walls=True)`); a hidden run hides them with the obstacles.", ""]
    report: dict = {"scenes": {}}
    for scene, robot in SCENES:
        rows = []
        for name in ("defaults", f"sweep={SWEEP}"):
            params, settings, hidden = SETTINGS[name]

            def specs(hide: bool, settings: dict = settings, hidden: str = hidden) -> list[RunSpec]:
                s = SETTINGS[hidden][1] if hide else settings
                return [RunSpec("cenbc", scene, robot, seed=i, settings=dict(s), hide_obstacles=hide, sense_walls=True)
                        for i in range(a.seeds)]

            stem = work / f"cenbc-{scene}-walls"
            r = seen_and_hidden("cenbc", KEY, name, specs, (Path(f"{stem}-{slug(name)}-seen"), Path(f"{stem}-{slug(hidden)}-hidden")),
                                a.jobs)
            print(scene, setting_line(r, KEY), flush=True)
            rows.append(r)
        rows[1]["meets_acceptance"] = rows[1]["ratio"]["ratio"] <= 0.5 and rows[1]["success"] >= rows[0]["success"]
        report["scenes"][scene] = rows
        lines += [f"## `{scene}` ({robot}, seeds 0-{a.seeds - 1}, the walls sensed)", "", *HEADER, *(setting_line(r, KEY) for r in rows),
                  "", f"The issue's acceptance with sweep={SWEEP}: {'yes' if rows[1]['meets_acceptance'] else 'no'}.", ""]
    write_report(Path(a.out), "swept-walls-sensed", report, lines)
    return 0


def main() -> int:
    ap = protocol_parser("runs/swept-shared", jobs=2, training_seeds=True)
    ap.add_argument("--fig-8-2", default="docs/results/fig-8.2.json", help="Fig. 8.2's figures at the defaults")
    ap.add_argument("--step6", action="store_true", help="step 6 (exploratory): each part alone that helps on both training scenes")
    ap.add_argument("--step7", action="store_true", help="step 7 (exploratory): CenBC with the sweep in the corridor, the walls sensed")
    ap.add_argument("--step8", action="store_true", help="step 8 (exploratory): step 6 for PFC and DisBC with the sweep")
    ap.add_argument("--step9", action="store_true", help="step 9 (exploratory): CenBC with the sweep on the reporting scenes, the walls sensed")
    a = ap.parse_args()
    work = Path(a.work)
    if a.step6:
        return step6(a, work)
    if a.step7:
        return step7(a)
    if a.step9:
        return step9(a, work)
    if a.step8:
        return step6(a, work, ("pfc", "disbc"), (f"sweep={SWEEP}",), 8, "swept-alone-pfc-disbc")
    report: dict = {"train": {}, "qualifies": {}, "scenes": {}, "confirm": {}, "corridor": {}, "adopt": {}, "realtime": {}}
    lines = ["# The obstacle factors scored along the horizon, with the amplitudes moving as one (issue 12)", "",
             "Generated by `python bench/swept_shared.py`; the protocol is in its docstring, fixed before its runs. "
             f"`sweep={SWEEP}`: the obstacle factors scored on the body predicted at {SWEEP} instants over the horizon; `shared`: "
             "one amplitude increment per particle for every joint. The hidden runs are run without the sweep. Every other "
             "setting is the controllers' default.", ""]
    chosen = []
    for scene in TRAINING:
        lines += [f"## Training scene `{scene}` (ACM-R5, seeds 0-{a.training_seeds - 1})", "", *HEADER]
        for c in CONTROLLERS:
            rows = {s: row(c, scene, "acm-r5", range(a.training_seeds), s, SETTINGS, work, a.jobs) for s in SETTINGS}
            report["train"].setdefault(c, {})[scene] = list(rows.values())
            report["qualifies"].setdefault(c, {})[scene] = qualifies(rows, BOTH)
            lines += [setting_line(r, KEY) for r in rows.values()]
        lines.append("")
    chosen = [c for c in CONTROLLERS if all(report["qualifies"][c].values())]
    lines += ["By step 2 (on both training scenes), both settings together qualify for: "
              + (", ".join(chosen) if chosen else "none") + ".", ""]
    lines += reporting([(c, BOTH) for c in chosen], SCENES, SETTINGS, a.seeds, work, a.jobs, HEADER, report)
    for c in chosen:
        report["corridor"][c] = got = corridor(c, SETTINGS, BOTH, a.seeds, Path(a.fig_8_2), work, a.jobs)
        lines += corridor_lines(c, got, "both settings (step 4)")
        lower = all(next(r for r in report["scenes"][s] if r["controller"] == c and r[KEY] == BOTH)["ratio"]["ratio"]
                    < next(r for r in report["scenes"][s] if r["controller"] == c and r[KEY] == "defaults")["ratio"]["ratio"]
                    for s, _ in SCENES)
        report["adopt"][c] = got["keeps"] and lower
        report["realtime"][c] = realtime(c, "peg-array", range(a.seeds), work)
        lines += [f"Step 5, {c}: ratio below the defaults' on both reporting scenes: {'yes' if lower else 'no'}; "
                  f"the corridor kept: {'yes' if got['keeps'] else 'no'}; so both settings "
                  f"{'become' if report['adopt'][c] else 'do not become'} {c}'s defaults. Real time on peg-array with both "
                  f"settings: {report['realtime'][c]:.1f}x (mean over the runs seeing the obstacles).", ""]
    write_report(Path(a.out), "swept-shared", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
