"""Experiment (issue 12): DecBC's MNSF with a group's objects multiplied instead of summed.

``bench/decbc_stimulus_weight.py`` found DecBC's obstacle spread at 0.19-0.32 nats in every
setting: the MNSF sums over a group's objects (4.13), 96 % of its groups on peg-array hold two
objects or more (median 5), and a particle whose links reach one of K objects while clear of the
others loses only log(K / (K - 1)) nats. ``object_combine = "product"`` (beyond the thesis;
:class:`inference.decoupled.MNSF`) multiplies every object's factor, as (3.12)-(3.14) do for
CenBC and DisBC's default ``combine="product"`` does per link. The question: does DecBC's
obstacle term then change what the robot does?

The protocol, fixed before any run (2026-12-21):

1. DecBC with ``object_combine`` in (``"sum"``, the default; ``"product"``), every other setting
   the default, seeing the obstacles on ``train-pegs`` (seeds 0-9). The hidden runs are the
   defaults' (no obstacle term is evaluated with the obstacles hidden), read from
   ``bench/target_sharpness.py``'s and ``bench/oracle_bound.py``'s run stores, as the default's
   seeing rows.
2. A setting of DecBC alone, so DecBC's rule: ``"product"`` becomes the default if on
   ``train-pegs`` its seen / hidden ratio is below the default's, its collisions seeing no higher
   and its success no more than 10 points lower, and if in Fig. 8.2's ``corridor`` (seeds 0-39,
   300 particles) its success is no more than 10 points below the default's.
3. Reported whatever step 2 decides, on ``peg-array`` (ACM-R5) and ``random`` (JAW-I), seeds
   0-39: both settings, and ``"product"`` with ``weight_r = 10`` as an exploratory row (with the
   cap gone the weight can act; it cannot be a default, ``bench/obstacle_weight.py``).

    python bench/object_combine.py [--jobs 2] [--work runs/object-combine] [--out docs/results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import protocol_parser, setting_row, spreads, write_report  # noqa: E402

from pgm_snake.experiments import RunSpec, run_many  # noqa: E402

DEFAULT, CANDIDATE = ("sum", 1.0), ("product", 1.0)
EXPLORATORY = ("product", 10.0)
SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))
HEADER = ["| objects combined | weight_r | success (hidden) | collisions all / successful (hidden) | seen / hidden (95 % CI) | "
          "obstacle / target spread (nats) |", "|---|---|---|---|---|---|"]


def runs(scene: str, robot: str, seeds: int, setting: tuple[str, float], hidden: bool, jobs: int, store: Path,
         particles: int | None = None) -> list[dict]:
    combine, weight = setting
    params = {} if weight == 1.0 else {"weight_r": weight}
    settings = {} if combine == "sum" else {"object_combine": combine}
    specs = [RunSpec("decbc", scene, robot, seed=s, particles=particles, params=dict(params), settings=dict(settings),
                     hide_obstacles=hidden) for s in range(seeds)]
    return run_many(specs, jobs=jobs, progress=False, store=store)


def scene_row(scene: str, robot: str, seeds: int, setting: tuple[str, float], a) -> dict:
    train = scene == "train-pegs"
    hidden_store = (Path(a.defaults_train) / "decbc-train-pegs-a0.2-nominal-hidden" if train
                    else Path(a.defaults_store) / f"decbc-{scene}-hidden")
    seen_store = (hidden_store.with_name(hidden_store.name.replace("-hidden", "-seen")) if setting == DEFAULT
                  else Path(a.work) / f"decbc-{scene}-{setting[0]}-w{setting[1]:g}-seen")
    seen = runs(scene, robot, seeds, setting, False, a.jobs, seen_store)
    hidden = runs(scene, robot, seeds, DEFAULT, True, a.jobs, hidden_store)
    return {**setting_row("decbc", "weight_r", setting[1], seen, hidden), "object_combine": setting[0]}


def line(r: dict) -> str:
    q = r["ratio"]
    cs = "-" if r["collisions_successful"] is None else f"{r['collisions_successful']:.1f}"
    return (f"| {r['object_combine']} | {r['weight_r']:g} | {r['success']:.0%} ({r['success_hidden']:.0%}) | "
            f"{r['collisions']:.1f} / {cs} ({r['collisions_hidden']:.1f}) | {q['ratio']:.2f} ({q['low']:.2f}-{q['high']:.2f}) | "
            f"{spreads(r)} |")


def main() -> int:
    ap = protocol_parser("runs/object-combine", jobs=2, training_seeds=True)
    ap.add_argument("--defaults-train", default="runs/target-sharpness", help="bench/target_sharpness.py's run store")
    ap.add_argument("--defaults-store", default="runs/oracle-bound", help="bench/oracle_bound.py's run store")
    a = ap.parse_args()
    train = [scene_row("train-pegs", "acm-r5", a.training_seeds, s, a) for s in (DEFAULT, CANDIDATE)]
    for r in train:
        print("train-pegs", line(r), flush=True)
    d, c = train
    passes_train = (c["ratio"]["ratio"] < d["ratio"]["ratio"] and c["collisions"] <= d["collisions"]
                    and c["success"] >= d["success"] - 0.1)
    corridor = {}
    if passes_train:
        for s in (DEFAULT, CANDIDATE):
            got = runs("corridor", "acm-r5", a.seeds, s, False, a.jobs, Path(a.work) / f"decbc-corridor-{s[0]}", particles=300)
            corridor[s[0]] = {"success": sum(r["success"] for r in got) / len(got),
                              "collisions": sum(r["unexpected_collisions"] for r in got) / len(got)}
    adopted = passes_train and corridor["product"]["success"] >= corridor["sum"]["success"] - 0.1
    lines = ["# DecBC's MNSF with a group's objects multiplied (issue 12)", "",
             "Generated by `python bench/object_combine.py`; the protocol is in its docstring, fixed before any run. "
             "`object_combine`: the MNSF sums over a group's objects, (4.13) (`sum`, the default), or multiplies their "
             "factors (`product`); the hidden runs are the defaults' (no obstacle term is evaluated with the obstacles "
             "hidden).", "", f"## Training scene `train-pegs` (ACM-R5, {a.training_seeds} seeds)", "", *HEADER, *map(line, train), ""]
    if corridor:
        lines += [f"Fig. 8.2's corridor (300 particles, {a.seeds} seeds): success "
                  + ", ".join(f"{k} {v['success']:.0%} ({v['collisions']:.1f} collisions)" for k, v in corridor.items()) + ".", ""]
    lines += ["By DecBC's rule: " + ("`product` becomes the default." if adopted else "the default stays `sum`, (4.13)."), ""]
    report = {"train": train, "corridor": corridor, "adopted": adopted, "scenes": {}}
    for scene, robot in SCENES:
        rows = [scene_row(scene, robot, a.seeds, s, a) for s in (DEFAULT, CANDIDATE, EXPLORATORY)]
        for r in rows:
            print(scene, line(r), flush=True)
        report["scenes"][scene] = rows
        lines += [f"## `{scene}` ({robot}, seeds 0-{a.seeds - 1}; product with weight_r = 10 exploratory)", "", *HEADER,
                  *map(line, rows), ""]
    write_report(Path(a.out), "object-combine", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
