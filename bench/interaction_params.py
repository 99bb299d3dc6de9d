"""Experiment (issue 12): the obstacle factor's parameters chosen on a training scene, reported on peg-array.

With the particles kept in the gait's range and the near set from the predicted links, CenBC's
(3.14) repulsion spreads about 6 nats over the particles per update, more than the target term's
4, and CenBC wanders (a path twice as long as with the obstacles hidden) and collides three times
as often (docs/results/learned-stimulus-closed-loop.md). The repulsion's strength is set by
``sigma_r`` (its length) and ``alpha_r`` (its depth: ``log(1 - 1/alpha_r)`` at contact), which
were chosen by a sweep on peg-array for the ACM-R5 at 3 seeds, before issue 12's fixes. The
protocol, fixed before any result was seen:

1. On the training scene ``train-pegs``, seeds 0-9, the ACM-R5, the thesis's particles, every
   run with ``reflect`` and ``near="predicted"``: PFC, CenBC, DecBC and DisBC at every
   ``sigma_r`` in (0.08, 0.15, 0.25) m and ``alpha_r`` in (1.001, 1.1, 2.0); DecBC also with the
   stimulus on the first and on each particle's nearest link.
2. Per controller, the setting with the highest success, ties broken by the fewest collisions.
3. That setting on ``peg-array``, seeds 0-39, beside the defaults, each with the obstacles also
   hidden (the seen / hidden collision ratio with its 95 % bootstrap interval).

    python bench/interaction_params.py [--jobs 2] [--work runs/interaction-params] [--out docs/results]
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pgm_snake.experiments import RunSpec, collision_ratio, run_many  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402

CONTROLLERS = ("pfc", "cenbc", "decbc", "disbc")
SIGMA_R, ALPHA_R = (0.08, 0.15, 0.25), (1.001, 1.1, 2.0)
COMMON = {"reflect": True, "near": "predicted", "anchor": "head"}  # as measured (the head anchor was then the default)
DEFAULT = {"sigma_r": 0.15, "alpha_r": 1.001}


def protocol_parser(work: str, jobs: int = 1, training_seeds: bool = True) -> argparse.ArgumentParser:
    """The command line every closed-loop protocol script here takes: ``--jobs``, ``--seeds``
    (reporting scenes, 40), ``--training-seeds`` (10; where the script chooses on training
    scenes), ``--work`` (the run store, default ``work``) and ``--out``."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=jobs)
    ap.add_argument("--seeds", type=int, default=40)
    if training_seeds:
        ap.add_argument("--training-seeds", type=int, default=10)
    ap.add_argument("--work", default=work)
    ap.add_argument("--out", default="docs/results")
    return ap


def settings_of(controller: str) -> list[tuple[dict, dict]]:
    """(params, extra settings) of the sweep for a controller."""
    links = [{"stimulus_link": "first"}, {"stimulus_link": "nearest"}] if controller == "decbc" else [{}]
    return [({"sigma_r": s, "alpha_r": a}, extra) for s, a in itertools.product(SIGMA_R, ALPHA_R) for extra in links]


def tag(params: dict, extra: dict) -> str:
    return "-".join([f"s{params['sigma_r']:g}", f"a{params['alpha_r']:g}", *(f"{v}" for v in extra.values())])


def runs(controller: str, scene: str, seeds: int, params: dict, extra: dict, jobs: int, store: Path, hidden: bool = False):
    specs = [RunSpec(controller, scene, seed=s, params=dict(params), settings={**COMMON, **extra}, hide_obstacles=hidden)
             for s in range(seeds)]
    name = f"{controller}-{scene}-" + ("hidden" if hidden else tag(params, extra))
    return run_many(specs, jobs=jobs, progress=False, store=store / name)


def choose_shared(sweep: list[dict], setting_of, default) -> tuple[object, object, dict]:
    """The rule for a setting every controller shares (``bench/target_sharpness.py``'s step 2):
    a setting qualifies if every controller's success seeing is at least its success at
    ``default`` less 10 points; the candidate is the qualifying non-default setting with the
    lowest mean seen / hidden ratio, adopted only if that mean is below the default's and the
    mean collisions seeing are no higher. Returns (the adopted setting, the candidate or None,
    the scores per setting). ``setting_of(row)`` gives a row's setting."""
    base = {r["controller"]: r for r in sweep if setting_of(r) == default}
    scores = {}
    for setting in sorted({setting_of(r) for r in sweep}):
        rows = [r for r in sweep if setting_of(r) == setting]
        scores[setting] = {"qualifies": all(r["success"] >= base[r["controller"]]["success"] - 0.1 for r in rows),
                           "mean_ratio": statistics.mean(r["ratio"]["ratio"] for r in rows),
                           "mean_collisions": statistics.mean(r["collisions"] for r in rows)}
    candidates = [s for s, v in scores.items() if v["qualifies"] and s != default]
    best = min(candidates, key=lambda s: scores[s]["mean_ratio"]) if candidates else None
    adopt = best is not None and (scores[best]["mean_ratio"] < scores[default]["mean_ratio"]
                                  and scores[best]["mean_collisions"] <= scores[default]["mean_collisions"])
    return (best if adopt else default), best, scores


def score_lines(label: str, scores: dict) -> list[str]:
    """:func:`choose_shared`'s scores as a markdown table, one row per setting; ``label`` names the
    setting's column."""
    lines = [f"| {label} | qualifies | mean seen / hidden | mean collisions seeing |", "|---|---|---|---|"]
    for s, v in sorted(scores.items()):
        value = s if isinstance(s, str) else f"{s:g}"
        lines.append(f"| {value} | {'yes' if v['qualifies'] else 'no'} | {v['mean_ratio']:.2f} | {v['mean_collisions']:.1f} |")
    return lines


def write_report(out: Path, stem: str, report: object, lines: list[str]) -> None:
    """``stem.json`` and ``stem.md`` under ``out``, atomically, and the markdown printed."""
    write_text_atomic(out / f"{stem}.json", json.dumps(report, indent=1))
    write_text_atomic(out / f"{stem}.md", "\n".join(lines))
    print("\n".join(lines))


def summary(got: list[dict]) -> dict:
    ok = [r for r in got if r["success"]]
    return {"success": sum(r["success"] for r in got) / len(got),
            "collisions": statistics.mean(r["unexpected_collisions"] for r in got),
            "collisions_successful": statistics.mean(r["unexpected_collisions"] for r in ok) if ok else None,
            "path": statistics.mean(r["path_length"] for r in got),
            "obstacle_spread": _spread(got, "spread_input_obstacles_median"),
            "target_spread": _spread(got, "spread_input_target_median")}


def _spread(got: list[dict], key: str) -> float | None:
    """The mean over runs of a factor spread; None where the controller records none (BF, PFC)."""
    values = [r[key] for r in got if key in r]
    return statistics.mean(values) if values else None


def spreads(r: dict) -> str:
    """``obstacle / target`` spread for a table cell (``-`` where none was recorded)."""
    return " / ".join("-" if v is None else f"{v:.2f}" for v in (r["obstacle_spread"], r["target_spread"]))


def setting_row(controller: str, key: str, value: float | str, seen: list[dict], hidden: list[dict]) -> dict:
    """One controller at one value of a shared setting ``key``: :func:`summary` of the runs seeing
    the obstacles, the hidden runs' success and collisions, the seen / hidden ratio with its
    interval, the mean commanded amplitude and the mean time to target of the successful runs."""
    q = collision_ratio([r["unexpected_collisions"] for r in seen], [r["unexpected_collisions"] for r in hidden])
    amps = [r["mean_amplitude"] for r in seen if r.get("mean_amplitude") is not None]
    times = [r["time_to_target"] for r in seen if r["success"]]
    return {"controller": controller, key: value, **summary(seen), "success_hidden": summary(hidden)["success"],
            "collisions_hidden": summary(hidden)["collisions"], "ratio": q,
            "amplitude": statistics.mean(amps) if amps else None, "time_to_target": statistics.mean(times) if times else None}


def seen_and_hidden(controller: str, key: str, value: float | str, specs, stores: tuple[Path, Path], jobs: int) -> dict:
    """:func:`setting_row` of one controller at one value of ``key``: the runs ``specs(hidden)``
    (a list of ``RunSpec``) seeing the obstacles and with them hidden, kept in ``stores`` (seen,
    hidden): a finished run is read back, a missing one run."""
    got = [run_many(specs(hidden), jobs=jobs, progress=False, store=store) for hidden, store in zip((False, True), stores, strict=True)]
    return setting_row(controller, key, value, *got)


def setting_header(label: str) -> list[str]:
    """The table header of :func:`setting_line`'s rows; ``label`` names the setting's column."""
    return [f"| controller | {label} | success (hidden) | collisions all / successful (hidden) | "
            "seen / hidden (95 % CI) | path (m) | commanded amplitude (rad) | obstacle / target spread (nats) |",
            "|---|---|---|---|---|---|---|---|"]


def setting_line(r: dict, key: str) -> str:
    """A :func:`setting_row` as a markdown table row."""
    q = r["ratio"]
    cs = "-" if r["collisions_successful"] is None else f"{r['collisions_successful']:.1f}"
    amp = "-" if r["amplitude"] is None else f"{r['amplitude']:.2f}"
    value = r[key] if isinstance(r[key], str) else f"{r[key]:g}"
    return (f"| {r['controller']} | {value} | {r['success']:.0%} ({r['success_hidden']:.0%}) | "
            f"{r['collisions']:.1f} / {cs} ({r['collisions_hidden']:.1f}) | {q['ratio']:.2f} ({q['low']:.2f}-{q['high']:.2f}) | "
            f"{r['path']:.1f} | {amp} | {spreads(r)} |")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", default="runs/interaction-params")
    ap.add_argument("--out", default="docs/results")
    a = ap.parse_args()
    work = Path(a.work)
    sweep, chosen, report = [], {}, []
    for c in CONTROLLERS:
        rows = []
        for params, extra in settings_of(c):
            rows.append({"controller": c, "params": params, "settings": extra,
                         **summary(runs(c, "train-pegs", 10, params, extra, a.jobs, work))})
            print(f"train-pegs {c} {tag(params, extra)}: {rows[-1]['success']:.2f} {rows[-1]['collisions']:.1f}", flush=True)
        sweep += rows
        best = max(rows, key=lambda r: (r["success"], -r["collisions"]))
        chosen[c] = {"params": best["params"], "settings": best["settings"]}
        hidden = runs(c, "peg-array", 40, DEFAULT, {}, a.jobs, work, hidden=True)
        default_extra = {"stimulus_link": "first"} if c == "decbc" else {}
        for label, params, extra in (("defaults", DEFAULT, default_extra), ("chosen on train-pegs", best["params"], best["settings"])):
            got = runs(c, "peg-array", 40, params, extra, a.jobs, work)
            ratio = collision_ratio([r["unexpected_collisions"] for r in got], [r["unexpected_collisions"] for r in hidden])
            report.append({"controller": c, "label": label, "params": params, "settings": extra, **summary(got),
                           "seen_over_hidden": ratio, "success_hidden": summary(hidden)["success"],
                           "collisions_hidden": summary(hidden)["collisions"]})
            r = report[-1]
            print(f"peg-array {c} {label}: {r['success']:.2f} {r['collisions']:.1f} ratio {ratio['ratio']:.2f}", flush=True)
    lines = ["# The obstacle factor's parameters chosen on a training scene (issue 12)", "",
             "Generated by `python bench/interaction_params.py`; the protocol is in its docstring, fixed before any result was "
             "seen. Every run: the ACM-R5, the thesis's particles, `reflect`, `near=\"predicted\"`.", "",
             "## Chosen on `train-pegs` (10 seeds per setting)", "",
             "| controller | sigma_r (m) | alpha_r | stimulus link | success | collisions | path (m) | obstacle / target spread (nats) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in sweep:
        mark = " **(chosen)**" if chosen[r["controller"]] == {"params": r["params"], "settings": r["settings"]} else ""
        lines.append(f"| {r['controller']}{mark} | {r['params']['sigma_r']:g} | {r['params']['alpha_r']:g} | "
                     f"{r['settings'].get('stimulus_link', '-')} | {100 * r['success']:.0f} % | {r['collisions']:.1f} | "
                     f"{r['path']:.1f} | {spreads(r)} |")
    lines += ["", "## Reported on `peg-array` (40 seeds; each controller also with the obstacles hidden)", "",
              "| controller | setting | sigma_r | alpha_r | stimulus link | success (hidden) | collisions all / successful (hidden) | "
              "seen / hidden (95 % CI) | path (m) | obstacle / target spread |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in report:
        q = r["seen_over_hidden"]
        cs = "-" if r["collisions_successful"] is None else f"{r['collisions_successful']:.1f}"
        lines.append(f"| {r['controller']} | {r['label']} | {r['params']['sigma_r']:g} | {r['params']['alpha_r']:g} | "
                     f"{r['settings'].get('stimulus_link', '-')} | {100 * r['success']:.0f} % ({100 * r['success_hidden']:.0f} %) | "
                     f"{r['collisions']:.1f} / {cs} ({r['collisions_hidden']:.1f}) | {q['ratio']:.2f} ({q['low']:.2f}-{q['high']:.2f}) | "
                     f"{r['path']:.1f} | {spreads(r)} |")
    out = Path(a.out)
    write_text_atomic(out / "interaction-params.md", "\n".join(lines) + "\n")
    write_text_atomic(out / "interaction-params.json", json.dumps({"common": COMMON, "chosen": chosen, "sweep": sweep,
                                                                   "report": report}, indent=1, default=float) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
