"""Measurement (issue 12): which link makes each collision, the head or the body behind it.

PFC's obstacle term acts on the head link alone (Section 4.3.1: "implemented for the head link",
and Section 8: its "collisions occurred mostly by the rest robot links because there is no
particular interaction handling scheme except the head link"). If most of its collisions are
the body's, a head-only filter cannot halve them, however well it steers the head. This bench
counts them. It chooses nothing; the protocol (fixed before its runs, 2026-12-21, session 25):

- PFC, CenBC, DecBC and DisBC at their defaults, on ``peg-array`` (ACM-R5) and ``random``
  (JAW-I), seeds 0-39, seeing the obstacles and with them hidden.
- Every control step records which link touches which obstacle or wall
  (:meth:`robots.sim.SnakeSim.touching_pairs`). A collision is a contact's onset with an object,
  contacts with it less than ``COLLISION_MERGE`` apart being one (the run metric's rule, at the
  control rate). It is the head's when the head link is among the links touching that object at
  the onset, the body's otherwise.
- Reported per controller and scene: the collisions per run seeing and hidden, the share that are
  the head's, and ``(seen - head's seen) / hidden``: the ratio the run would have if its head's
  collisions alone were gone and nothing else changed. That is an indication, not a bound: a head
  steered otherwise moves the body too.

With ``--policies`` (issue 13; written before its runs, 2026-12-21, session 25) the same count for
trained policies on ``peg-array``, uncoached, at Table 6.2's evaluation seeds 0-3, the walls
unsensed as in training: the CCRL policies of the best setting (direction labels, the coach at
CenBC's defaults, stopped at convergence: ``runs/coach-rl-session12/ccrl-...-coachcontroller-seed*``)
and MFRL's (``mfrl-k1-seed*``), ten each. The question: are CCRL's extra collisions against its
coach the body's? Its state (6.1) holds the obstacle nearest the head.

After PFC took its own parameters (``bench/pfc_balance.py``), the same count for PFC alone, the
protocol unchanged (``--controllers pfc --name head-collisions-pfc``), asks whether its collisions
fell on the head, on the body, or both.

With ``--policies --frame F`` (issue 13; written before its runs, 2026-12-22, session 28) the same
count for the policies trained with ``state_frame = F`` (``bench/coach_rl.py --state-frame F``,
``runs/coach-rl-bodyframe``), written to ``head-collisions-policies-Fframe.md``. The question for
``body-obstacle``: when the agent's state holds the obstacle nearest any link, do CCRL's body
collisions fall below the head frame's 3.9 per run? After the run: no. CCRL 1.3 head and 5.4 body
collisions per run (100 % success); MFRL 15.2 and 3.8 (50 %).

    python bench/head_collisions.py [--jobs 2] [--seeds 40] [--controllers pfc,cenbc,decbc,disbc] [--name head-collisions]
    python bench/head_collisions.py --policies [--runs runs/coach-rl-session12] [--frame body-obstacle --runs runs/coach-rl-bodyframe]
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pgm_snake.files import write_text_atomic  # noqa: E402
from robots.sim.env import STATE_FRAMES  # noqa: E402

CONTROLLERS = ("pfc", "cenbc", "decbc", "disbc")
SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))


def attributed_onsets(steps: list[frozenset[tuple[int, str]]], merge: int) -> tuple[int, int]:
    """(collisions, the head's) from each step's (link, object) contacts: per object, the onsets of
    contact after more than ``merge`` steps without it; an onset is the head's when link 0 touches
    the object at that step.

    >>> attributed_onsets([frozenset(), frozenset({(0, "a")}), frozenset({(3, "a")}), frozenset(), frozenset({(2, "a")})], 0)
    (2, 1)
    """
    last: dict[str, int] = {}
    total = head = 0
    for t, pairs in enumerate(steps):
        by_object: dict[str, set[int]] = {}
        for link, name in pairs:
            by_object.setdefault(name, set()).add(link)
        for name, links in by_object.items():
            if name not in last or t - last[name] > merge + 1:
                total += 1
                head += 0 in links
            last[name] = t
    return total, head


def one(job: tuple) -> dict:
    """One run (at the defaults, or a policy's), its contacts attributed to links."""
    controller, scene, robot, seed, hidden, *policy = job
    import torch

    torch.set_num_threads(1)
    from pgm_snake.experiments import RunSpec, run_in_simulation
    from robots.sim.metrics import COLLISION_MERGE

    steps: list[frozenset[tuple[int, str]]] = []
    period: list[float] = []

    def look(sim, step, obs):
        steps.append(sim.touching_pairs())
        if not period:
            period.append(sim.control_period)

    spec = (RunSpec(controller, scene, robot, seed=seed, hide_obstacles=hidden) if not policy else  # walls unsensed, as trained
            RunSpec("policy", scene, robot, seed=seed, settings={"policy": policy[0]}, sense_walls=False))
    m = run_in_simulation(spec, on_step=look)
    total, head = attributed_onsets(steps, round(COLLISION_MERGE / period[0]))
    return {"controller": controller, "scene": scene, "seed": seed, "hidden": hidden, "success": bool(m["success"]),
            "collisions": total, "head": head, "metric": int(m["unexpected_collisions"])}


def rows_of(runs: list[dict], controllers: tuple[str, ...] = CONTROLLERS) -> list[dict]:
    out = []
    for scene, _ in SCENES:
        for c in controllers:
            seen = [r for r in runs if r["controller"] == c and r["scene"] == scene and not r["hidden"]]
            hid = [r for r in runs if r["controller"] == c and r["scene"] == scene and r["hidden"]]
            if not seen or not hid:
                continue
            s, h = np.mean([r["collisions"] for r in seen]), np.mean([r["collisions"] for r in hid])
            head_s, head_h = np.mean([r["head"] for r in seen]), np.mean([r["head"] for r in hid])
            out.append({"scene": scene, "controller": c, "runs": len(seen), "seen": s, "hidden": h, "head_seen": head_s,
                        "head_hidden": head_h, "metric_seen": np.mean([r["metric"] for r in seen]),
                        "ratio": s / h if h else float("nan"), "without_head": (s - head_s) / h if h else float("nan")})
    return out


def policies(a: argparse.Namespace) -> int:
    """The ``--policies`` measurement (the docstring's second part)."""
    runs = Path(a.runs)
    tag = "" if a.frame == "head" else f"-{a.frame}frame"
    groups = {"ccrl": sorted(runs.glob(f"ccrl-k1-imitation1-dagger-aggregate64-direction0.0025-coachcontroller{tag}-seed*")),
              "mfrl": sorted(runs.glob(f"mfrl-k1{tag}-seed*"))}
    if not all(groups.values()):
        raise SystemExit(f"no trained policies under {runs} (pgm-snake reproduce table-6.1 / bench/coach_rl.py make them)")
    jobs = [(name, "peg-array", "acm-r5", e, False, str(f)) for name, folders in groups.items() for f in folders for e in range(4)]
    with ProcessPoolExecutor(a.jobs) as pool:
        got = list(pool.map(one, jobs, chunksize=2))
    lines = ["# Which link makes each collision: trained policies (issue 13)", "",
             f"Generated by `python bench/head_collisions.py --policies{'' if a.frame == 'head' else ' --frame ' + a.frame}`; "
             f"the agents' state frame {a.frame!r}; the protocol is in its docstring. Uncoached on "
             "peg-array (ACM-R5), evaluation seeds 0-3, the walls unsensed; collisions per run at the control rate (the run "
             "metric's in brackets).", "", "| policies | runs | success | collisions (metric) | of them the head's | the body's |",
             "|---|---|---|---|---|---|"]
    for name in groups:
        r = [g for g in got if g["controller"] == name]
        c, h = np.mean([g["collisions"] for g in r]), np.mean([g["head"] for g in r])
        lines.append(f"| {name} | {len(r)} | {np.mean([g['success'] for g in r]):.0%} | {c:.1f} ({np.mean([g['metric'] for g in r]):.1f}) "
                     f"| {h:.1f} ({h / c:.0%}) | {c - h:.1f} |")
    out = Path(a.out)
    write_text_atomic(out / f"head-collisions-policies{tag}.md", "\n".join(lines) + "\n")
    write_text_atomic(out / f"head-collisions-policies{tag}.json", json.dumps({"runs": got}, indent=1, default=float))
    print("\n".join(lines))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--out", default="docs/results")
    ap.add_argument("--policies", action="store_true", help="trained policies instead (issue 13; the docstring)")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS), help="comma-separated, at their defaults")
    ap.add_argument("--name", default="head-collisions", help="the report's file name (NAME.md, NAME.json)")
    ap.add_argument("--runs", default="runs/coach-rl-session12", help="with --policies: the folder of the trained runs")
    ap.add_argument("--frame", choices=STATE_FRAMES, default="head",
                    help="with --policies: the policies trained with this state frame (bench/coach_rl.py --state-frame)")
    a = ap.parse_args()
    if a.policies:
        return policies(a)
    controllers = tuple(a.controllers.split(","))
    jobs = [(c, scene, robot, s, hidden) for scene, robot in SCENES for c in controllers for hidden in (False, True)
            for s in range(a.seeds)]
    with ProcessPoolExecutor(a.jobs) as pool:
        runs = list(pool.map(one, jobs, chunksize=4))
    rows = rows_of(runs, controllers)
    lines = ["# Which link makes each collision: the head or the body (issue 12)", "",
             "Generated by `python bench/head_collisions.py`; the protocol is in its docstring. The controllers at their "
             f"defaults, seeds 0-{a.seeds - 1}, collisions per run counted at the control rate (the run metric's count in "
             "brackets). *Head's*: the head link touches the object at the collision's onset. *Without the head's*: "
             "(seen - head's seen) / hidden, the ratio if the head's collisions alone were gone (an indication, not a bound).",
             "", "| scene | controller | collisions seen (metric) | of them the head's | hidden | of them the head's | "
             "seen / hidden | without the head's |", "|---|---|---|---|---|---|---|---|"]
    def share(part: float, whole: float) -> str:
        return f"{part:.1f} ({part / whole:.0%})" if whole else f"{part:.1f}"

    for r in rows:
        lines.append(f"| {r['scene']} | {r['controller']} | {r['seen']:.1f} ({r['metric_seen']:.1f}) | {share(r['head_seen'], r['seen'])} "
                     f"| {r['hidden']:.1f} | {share(r['head_hidden'], r['hidden'])} | {r['ratio']:.2f} | {r['without_head']:.2f} |")
    out = Path(a.out)
    write_text_atomic(out / f"{a.name}.md", "\n".join(lines) + "\n")
    write_text_atomic(out / f"{a.name}.json", json.dumps({"rows": rows, "runs": runs}, indent=1, default=float))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
