"""Experiment (issue 12): the target attraction's width kept at the scene's scale on the JAW-I.

The controllers scale their density parameters' lengths by the robot's link length over the
ACM-R5's (``pgm_snake.controllers.bayesian.LENGTH_PARAMS``): on the JAW-I (0.075 m links) the
attraction (3.13)'s ``sigma_a`` is 0.2 x 0.373 = 0.075 m. But the target is the scene's (0.25 m
in radius in every scene), not the robot's, and at 0.075 m the attraction is seven times as
steep: on ``random`` CenBC's target term spreads 15 nats over the particles against its obstacle
term's 0.6 (``docs/results/link-clearance.md``). The question: with ``sigma_a`` at 0.2 m on the
JAW-I too (``--param sigma_a=0.2``; the obstacle lengths keep their scaling), do the obstacle
terms change what the JAW-I does?

The protocol, fixed before any run (2026-12-21). One smoke run came first (CenBC, seed 0 of
``train-pegs`` with the JAW-I, both settings; not used).

1. ``train-pegs`` (a training scene) with the JAW-I, seeds 0-9: PFC, CenBC, DecBC and DisBC with
   ``sigma_a`` scaled (0.075 m, the default) and at 0.2 m, each seeing the obstacles and with
   them hidden (the target term acts in both).
2. One setting for all, by ``bench/target_sharpness.py``'s rule
   (:func:`interaction_params.choose_shared`): 0.2 m qualifies if every controller's success
   seeing is at least its success at the default less 10 points; it becomes the JAW-I's default
   (``sigma_a`` out of the scaled lengths) if the mean over the controllers of the seen / hidden
   ratio is below the default's and the mean collisions seeing are no higher. It changes no
   ACM-R5 run, so Fig. 8.2's corridor (the ACM-R5) has nothing to check.
3. Reported whatever step 2 decides, on ``random`` (the JAW-I), seeds 0-39, both settings, seeing
   and hidden, beside the issue's acceptance (ratio at most 0.5, success no lower than at the
   default); where a controller meets it, the same rows on held-out seeds 40-79 confirm it or not.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/target-scale.md``): on ``train-pegs``
with the JAW-I the mean ratio fell to 0.31 from 0.80 and the mean collisions seeing to 0.6 from
2.1, every run arriving (PFC 0.12, CenBC 0.07, DecBC 0.41, DisBC 0.62 against 0.56, 1.00, 1.07,
0.59), so **0.2 m is the default now** (``LENGTH_PARAMS`` holds the robot's lengths only). The
target term's spread over the particles fell from 16-21 nats to 3.6-5.1. On ``random``: PFC
0.63, CenBC 0.51 (0.30-0.80), DecBC 0.83, DisBC 0.49 (0.33-0.67) against 1.02, 0.88, 0.76,
0.78, every run arriving; on the held-out seeds 40-79 DisBC gets 0.52 (0.31-0.84), so it is not
confirmed, and CenBC 0.48 (0.27-0.73).

The defaults' rows on ``random`` were read from ``bench/link_clearance.py``'s run store. Since
the adoption both widths are passed by value (``--param sigma_a=...``), so a re-run measures the
same two settings; the stores written before it (keyed by the defaults, which now record the
scaled lengths) are not read back.

    python bench/target_scale.py [--jobs 2] [--work runs/target-scale] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import choose_shared, protocol_parser, score_lines, seen_and_hidden, setting_header, setting_line, write_report  # noqa: E402

from pgm_snake.experiments import RunSpec  # noqa: E402

CONTROLLERS = ("pfc", "cenbc", "decbc", "disbc")
DEFAULT, SCENE_SCALE = 0.075, 0.2  # m: sigma_a scaled to the JAW-I's links (0.2 x 0.075 / 0.201, rounded), and unscaled
SCALED = 0.2 * 0.075 / 0.201  # the scaled width exactly, as the controllers computed it before the change
KEY = "sigma_a"
HEADER = setting_header("sigma_a (m)")


def pair(controller: str, scene: str, seeds: range, sigma_a: float, jobs: int, stores: tuple[Path, Path]) -> dict:
    """One controller at one ``sigma_a``: its runs seeing the obstacles and with them hidden (kept in ``stores``)."""
    # both widths given explicitly: since this bench's adoption the default is 0.2 m, so a re-run
    # must ask for the scaled width (0.2 m x 0.075 / 0.201) by value
    params = {KEY: SCALED if sigma_a == DEFAULT else sigma_a}
    return seen_and_hidden(controller, KEY, sigma_a, lambda hidden: [
        RunSpec(controller, scene, "jaw-i", seed=s, params=dict(params), hide_obstacles=hidden) for s in seeds], stores, jobs)


def scene_rows(scene: str, seeds: range, a, work: Path) -> list[dict]:
    rows = []
    for c in CONTROLLERS:
        for value in (DEFAULT, SCENE_SCALE):
            tag = f"{c}-{scene}-a{value:g}" + ("" if seeds.start == 0 else f"-seeds{seeds.start}")
            stores = (work / f"{tag}-seen", work / f"{tag}-hidden")
            rows.append(pair(c, scene, seeds, value, a.jobs, stores))
            print(scene, seeds, setting_line(rows[-1], KEY), flush=True)
        d, r = rows[-2], rows[-1]
        r["meets_acceptance"] = r["ratio"]["ratio"] <= 0.5 and r["success"] >= d["success"]
    return rows


def acceptance(rows: list[dict]) -> str:
    return ("The issue's acceptance at sigma_a = 0.2 m (ratio at most 0.5, success no lower than at the default): "
            + ", ".join(f"{r['controller']} {'yes' if r['meets_acceptance'] else 'no'}" for r in rows if r[KEY] == SCENE_SCALE) + ".")


def main() -> int:
    ap = protocol_parser("runs/target-scale", jobs=2, training_seeds=True)
    a = ap.parse_args()
    work = Path(a.work)
    sweep = scene_rows("train-pegs", range(a.training_seeds), a, work)
    adopted, candidate, scores = choose_shared(sweep, lambda r: r[KEY], DEFAULT)
    c, f = scores[DEFAULT], scores[SCENE_SCALE]
    lines = ["# The target attraction's width at the scene's scale on the JAW-I (issue 12)", "",
             "Generated by `python bench/target_scale.py`; the protocol is in its docstring, fixed before any run. The JAW-I; "
             "`sigma_a` (3.13) scaled by its link length (0.075 m, the default) or at 0.2 m, the ACM-R5's; every other "
             "setting the controllers' default (MuJoCo 4.2.0).", "",
             f"## Training scene `train-pegs` (JAW-I, {a.training_seeds} seeds)", "", *HEADER,
             *(setting_line(r, KEY) for r in sweep), "", *score_lines("sigma_a (m)", scores), "",
             "By the rule (step 2): " + (f"sigma_a = 0.2 m becomes the JAW-I's default (mean ratio {f['mean_ratio']:.2f} against "
                                         f"{c['mean_ratio']:.2f}, mean collisions {f['mean_collisions']:.1f} against "
                                         f"{c['mean_collisions']:.1f})." if adopted == SCENE_SCALE else
                                         f"the default stays (mean ratio {f['mean_ratio']:.2f} against {c['mean_ratio']:.2f}, mean "
                                         f"collisions {f['mean_collisions']:.1f} against {c['mean_collisions']:.1f}"
                                         + ("" if f["qualifies"] else "; it does not qualify") + "); the reporting rows are "
                                         "exploratory."), ""]
    report = {"sweep": sweep, "scores": {f"{s:g}": v for s, v in scores.items()}, "adopted": adopted == SCENE_SCALE,
              "scenes": {}, "confirm": {}}
    rows = scene_rows("random", range(a.seeds), a, work)
    report["scenes"]["random"] = rows
    lines += [f"## `random` (JAW-I, seeds 0-{a.seeds - 1})", "", *HEADER, *(setting_line(r, KEY) for r in rows), "",
              acceptance(rows), ""]
    met = [r["controller"] for r in rows if r.get("meets_acceptance")]
    if met:
        held = range(a.seeds, 2 * a.seeds)
        rows = scene_rows("random", held, a, work)
        report["confirm"]["random"] = rows
        lines += [f"### `random`, held-out seeds {held.start}-{held.stop - 1} (met on seeds 0-{a.seeds - 1}: {', '.join(met)})", "",
                  *HEADER, *(setting_line(r, KEY) for r in rows), "", acceptance(rows), ""]
    write_report(Path(a.out), "target-scale", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
