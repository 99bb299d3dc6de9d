"""Experiment (issue 12, exploratory): DecBC's obstacle term with its stimulus on each particle's
nearest link, tempered.

``bench/obstacle_weight.py`` found DecBC's obstacle spread at 0.2-0.3 nats whatever the weight
``weight_r``: its MNSF's object-link stimulus acts on a group's first link (``stimulus_link =
"first"``), which lies far from the object, so the (3.14) kernel there is flat and ten times it
is flat too. The question: with the stimulus on the link of L(k) nearest the object (``"nearest"``,
Fig. 4.5), does the tempering move DecBC's weights and its seen / hidden collision ratio?

The protocol, fixed before any run (2026-12-21). Exploratory: neither setting can become a
default here (``weight_r = 10`` failed Fig. 8.2's corridor in ``bench/obstacle_weight.py``;
``stimulus_link`` was chosen on ``train-pegs`` in ``bench/interaction_params.py``).

1. DecBC, ``stimulus_link = "nearest"``, ``weight_r`` in (1, 10); every other setting the
   default. Seeing the obstacles on ``train-pegs`` (seeds 0-9), ``peg-array`` (ACM-R5, 0-39)
   and ``random`` (JAW-I, 0-39).
2. The hidden runs are the defaults' (``bench/target_sharpness.py``'s and
   ``bench/oracle_bound.py``'s run stores): with the obstacles hidden no obstacle term is
   evaluated, so neither setting changes them. The rows at the defaults (``"first"``, 1) and
   ``"first"`` at 10 are ``bench/obstacle_weight.py``'s, read from its run stores.
3. Reported: success, collisions, the ratio with its interval and the obstacle spread (the
   median over updates of the log-weight range), beside the issue's 0.5.
4. Added after steps 1-3 were seen, to test the explanation they suggested: how many objects the
   MNSF's groups hold, DecBC at its defaults on ``peg-array``, seeds 0-3.

After the run (2026-12-21, MuJoCo 4.2.0, ``docs/results/decbc-stimulus-weight.md``): the
obstacle spread is 0.19-0.32 nats in every setting and scene, and no ratio leaves the others'
intervals (0.79-1.15). So the stimulus link was not what kept the factor flat. The MNSF's sum
over a group's objects (4.13) is: 96 % of the groups hold two objects or more (median 5; step
4), and a particle whose links reach one of K objects while clear of the others lowers the
group's factor from about K to K - 1, log(K / (K - 1)) nats (0.22 at K = 5), at any weight.

    python bench/decbc_stimulus_weight.py [--jobs 2] [--work runs/decbc-stimulus-weight] [--out docs/results]
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import protocol_parser, setting_row, spreads, write_report  # noqa: E402

from pgm_snake.experiments import RunSpec, run_many  # noqa: E402

SCENES = (("train-pegs", "acm-r5"), ("peg-array", "acm-r5"), ("random", "jaw-i"))
SETTINGS = (("first", 1.0), ("first", 10.0), ("nearest", 1.0), ("nearest", 10.0))


def runs(scene: str, robot: str, seeds: int, link: str, weight: float, hidden: bool, jobs: int, store: Path) -> list[dict]:
    params = {} if weight == 1.0 else {"weight_r": weight}
    settings = {} if link == "first" else {"stimulus_link": link}
    specs = [RunSpec("decbc", scene, robot, seed=s, params=dict(params), settings=dict(settings), hide_obstacles=hidden)
             for s in range(seeds)]
    return run_many(specs, jobs=jobs, progress=False, store=store)


def stores(scene: str, link: str, weight: float, a) -> tuple[Path, Path]:
    """Where the seeing and the hidden runs of a setting live (step 2)."""
    train = scene == "train-pegs"
    hidden = (Path(a.defaults_train) / "decbc-train-pegs-a0.2-nominal-hidden" if train
              else Path(a.defaults_store) / f"decbc-{scene}-hidden")
    if link == "first" and weight == 1.0:
        seen = hidden.with_name(hidden.name.replace("-hidden", "-seen"))
    elif link == "first":
        seen = Path(a.weight_store) / f"decbc-{scene}-w{weight:g}-seen"
    else:
        seen = Path(a.work) / f"decbc-{scene}-{link}-w{weight:g}-seen"
    return seen, hidden


def row(link: str, weight: float, seen: list[dict], hidden: list[dict]) -> dict:
    return {**setting_row("decbc", "weight_r", weight, seen, hidden), "stimulus_link": link}


def line(r: dict) -> str:
    q = r["ratio"]
    return (f"| {r['stimulus_link']} | {r['weight_r']:g} | {r['success']:.0%} ({r['success_hidden']:.0%}) | "
            f"{r['collisions']:.1f} ({r['collisions_hidden']:.1f}) | {q['ratio']:.2f} ({q['low']:.2f}-{q['high']:.2f}) | "
            f"{spreads(r)} |")


HEADER = ["| stimulus link | weight_r | success (hidden) | collisions seen (hidden) | seen / hidden (95 % CI) | "
          "obstacle / target spread (nats) |", "|---|---|---|---|---|---|"]


def group_sizes(seeds: int = 4) -> Counter:
    """How many objects DecBC's MNSF groups hold: the groups of each new grouping (the MNSF keeps
    its grouping while the near set stays the same), DecBC at its defaults seeing the obstacles
    on ``peg-array``, seeds ``0..seeds-1`` (step 4)."""
    from pgm_snake.controllers.registry import make_controller
    from pgm_snake.experiments import run_in_simulation

    sizes: Counter = Counter()
    for seed in range(seeds):
        controller, last = make_controller("decbc", seed=seed), [None]

        def count(robot, k, obs, controller=controller, last=last) -> None:
            mnsf = next((t.fn.mnsf for t in getattr(controller.filter, "terms", ()) if getattr(t.fn, "mnsf", None)), None)
            if mnsf is not None and mnsf.last_groups is not last[0]:  # a new grouping
                last[0] = mnsf.last_groups
                sizes.update(len(g.objects) for g in mnsf.last_groups)

        run_in_simulation(RunSpec("decbc", "peg-array", seed=seed), controller=controller, on_step=count)
    return sizes


def main() -> int:
    ap = protocol_parser("runs/decbc-stimulus-weight", jobs=2, training_seeds=True)
    ap.add_argument("--defaults-train", default="runs/target-sharpness", help="bench/target_sharpness.py's run store")
    ap.add_argument("--defaults-store", default="runs/oracle-bound", help="bench/oracle_bound.py's run store")
    ap.add_argument("--weight-store", default="runs/obstacle-weight", help="bench/obstacle_weight.py's run store")
    a = ap.parse_args()
    lines = ["# DecBC's stimulus on the nearest link, tempered (issue 12, exploratory)", "",
             "Generated by `python bench/decbc_stimulus_weight.py`; the protocol is in its docstring, fixed before any run. "
             "DecBC with its MNSF's object-link stimulus on a group's first link (the default) or on each particle's "
             "nearest link of the group (`stimulus_link`), at `weight_r` 1 and 10; the hidden runs are the defaults' "
             "(no obstacle term is evaluated with the obstacles hidden).", ""]
    report = {}
    for scene, robot in SCENES:
        n = a.training_seeds if scene == "train-pegs" else a.seeds
        rows = []
        for link, weight in SETTINGS:
            seen_store, hidden_store = stores(scene, link, weight, a)
            seen = runs(scene, robot, n, link, weight, False, a.jobs, seen_store)
            hidden = runs(scene, robot, n, "first", 1.0, True, a.jobs, hidden_store)
            rows.append(row(link, weight, seen, hidden))
            print(scene, line(rows[-1]), flush=True)
        report[scene] = rows
        lines += [f"## `{scene}` ({robot}, seeds 0-{n - 1})", "", *HEADER, *map(line, rows), ""]
    sizes = group_sizes()
    total = sum(sizes.values())
    several = sum(v for k, v in sizes.items() if k > 1) / total
    median = sorted(sizes.elements())[total // 2]
    report["group_sizes"] = {str(k): v for k, v in sorted(sizes.items())}
    lines += ["## The MNSF's groups (step 4: DecBC at its defaults on `peg-array`, seeds 0-3, the groups of each new grouping)", "",
              "| objects in the group | " + " | ".join(str(k) for k in sorted(sizes)) + " |",
              "|---|" + "---|" * len(sizes), "| groups | " + " | ".join(str(sizes[k]) for k in sorted(sizes)) + " |", "",
              f"{several:.0%} of {total} groups hold two objects or more; the median group holds {median}. The MNSF sums "
              "over a group's objects (4.13): a particle whose links reach one of K objects while clear of the others "
              "lowers the group's factor from about K to K - 1, log(K / (K - 1)) nats (0.22 at K = 5), at any weight.", ""]
    write_report(Path(a.out), "decbc-stimulus-weight", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
