"""Experiment (issue 12): the joints' amplitudes moving as one in the filters' random walk.

``bench/oracle_bound.py`` found that on peg-array the issue's ratio needs a narrower wave near
the pegs, and ``bench/amplitude_preference.py`` that the obstacle terms prefer one (every joint
at 0.4 rad against 0.6: +1.3 nats, median) but that the per-joint walk rarely proposes it: each
joint's amplitude moves on its own by 0.02 rad per update, so the body's mean amplitude moves by
0.02 / sqrt(L). ``shared_amplitude`` (``BayesianSettings``; :class:`models.densities.ReflectedRandomWalk`'s
``shared``) draws one amplitude increment per particle for every joint, the offsets' staying per
joint. CenBC and DecBC only: DisBC filters each link apart, and BF and PFC have one shape.

The protocol, written on 2026-12-20 after ``bench/attraction_reach.py``'s training rows for PFC,
CenBC and DecBC had been seen, before any run with the shared increment:

1. ``train-pegs``, seeds 0-9, the ACM-R5: CenBC and DecBC with ``shared_amplitude`` at the
   default attraction (``reach_a = 0``) and at the reach ``bench/attraction_reach.py`` reports
   on the reporting scenes (its step 3, chosen by its rule; read from its JSON), each seeing the
   obstacles and with them hidden. The per-joint rows are that bench's, from its run stores.
2. Per controller (``shared_amplitude`` is a controller setting): at a reach, the shared
   increment qualifies if its success seeing is at least the per-joint walk's there less 10
   points and its seen / hidden ratio is lower. It becomes the controller's default only if it
   qualifies at ``reach_a = 0`` and its mean collisions seeing are no higher there.
3. For each controller, the qualifying setting with the lowest ratio (either reach; adopted or
   exploratory by step 2) on ``peg-array`` (ACM-R5) and ``random`` (JAW-I), seeds 0-39, seeing
   and hidden, beside the per-joint walk at the same reach (from the run stores of
   ``bench/oracle_bound.py`` and ``bench/attraction_reach.py``).

After the run: it qualified at ``reach_a = 0.5`` m only, so it is not adopted, and the commanded
amplitude rose (0.58-0.59 rad against 0.55-0.57): moving as one, it follows the target term,
which under the nominal gains rewards speed, towards the gait's cap.

Step 4 (``--step4``), written after steps 1-3 were seen, exploratory: whether the amplitude
narrows near the pegs once the target term neither rewards nor punishes it. With the measured
gains the speed hardly depends on the amplitude, but the head, which (3.13) scores, lies further
ahead for a straighter body (``amplitude-preference.md``: +2.3 nats for 0.4 rad against 0.6);
scored on the body's predicted centroid (``attraction_point="centroid"``) the attraction moves
with the speed and the turn only. CenBC and DecBC with the shared increment, the measured gains
and the centroid attraction, ``train-pegs`` seeds 0-9, seeing and hidden, beside the defaults:
the question is whether the commanded amplitude seeing falls below that with the obstacles hidden
(the mechanism the planner bound needs) and what that does to the ratio. Not adopted whatever
the result (three settings, two of them rejected alone); the reporting scenes only if the
amplitude seeing is at least 0.05 rad below the hidden one for a controller.

    python bench/shared_amplitude.py [--jobs 2] [--reach-report docs/results/attraction-reach.json]
        [--work runs/shared-amplitude] [--out docs/results] [--step4]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from attraction_reach import HEADER, SCENES, line, row  # noqa: E402
from interaction_params import protocol_parser, write_report  # noqa: E402

from pgm_snake.experiments import RunSpec, run_many  # noqa: E402

CONTROLLERS = ("cenbc", "decbc")


def runs(controller: str, scene: str, robot: str, seeds: int, reach: float, shared: bool, hidden: bool, jobs: int,
         store: Path) -> list[dict]:
    params = {"reach_a": reach} if reach else {}
    settings = {"shared_amplitude": True} if shared else {}
    specs = [RunSpec(controller, scene, robot, seed=s, params=dict(params), settings=dict(settings), hide_obstacles=hidden)
             for s in range(seeds)]
    return run_many(specs, jobs=jobs, progress=False, store=store)


def per_joint_store(a, controller: str, scene: str, reach: float) -> Path:
    """Where the per-joint walk's runs are kept (the other benches' stores)."""
    if scene == "train-pegs":
        return Path(a.defaults_train) / f"{controller}-train-pegs-a0.2-nominal" if not reach else \
            Path(a.reach_work) / f"{controller}-train-pegs-r{reach:g}"
    return Path(a.defaults_store) / f"{controller}-{scene}" if not reach else Path(a.reach_work) / f"{controller}-{scene}-r{reach:g}"


def pair(a, controller: str, scene: str, robot: str, seeds: int, reach: float) -> tuple[dict, dict]:
    """(per-joint row, shared row) at ``reach`` on ``scene``."""
    out = []
    for shared in (False, True):
        base = Path(a.work) / f"{controller}-{scene}-r{reach:g}-shared" if shared else per_joint_store(a, controller, scene, reach)
        got = {h: runs(controller, scene, robot, seeds, reach, shared, h, a.jobs, Path(f"{base}-{'hidden' if h else 'seen'}"))
               for h in (False, True)}
        r = row(controller, reach, got[False], got[True])
        r["shared_amplitude"] = shared
        out.append(r)
    return out[0], out[1]


def shared_line(r: dict) -> str:
    return line(r).replace(f"| {r['controller']} |", f"| {r['controller']}{', shared' if r['shared_amplitude'] else ''} |", 1)


#: step 4's settings: the shared increment, the measured gains, the attraction on the centroid
STEP4 = {"shared_amplitude": True, "gains": "measured", "attraction_point": "centroid"}


def step4(a) -> int:
    """Step 4 of the docstring (exploratory)."""
    lines = ["# The amplitude moving as one, with a target term that does not reward it (issue 12, exploratory)", "",
             "Generated by `python bench/shared_amplitude.py --step4`; step 4 of the protocol in its docstring: CenBC and DecBC "
             "with the shared amplitude increment, the measured gains and the target attraction on the predicted centroid "
             f"(`{STEP4}`), against the defaults.", "", *HEADER]
    report: dict = {"settings": STEP4, "train": [], "scenes": {}}
    go = []
    for c in CONTROLLERS:
        rows = []
        for tag, settings in (("defaults", {}), ("step4", STEP4)):
            base = per_joint_store(a, c, "train-pegs", 0.0) if tag == "defaults" else Path(a.work) / f"{c}-train-pegs-step4"
            got = {}
            for h in (False, True):
                specs = [RunSpec(c, "train-pegs", "acm-r5", seed=s, settings=dict(settings), hide_obstacles=h)
                         for s in range(a.training_seeds)]
                got[h] = run_many(specs, jobs=a.jobs, progress=False, store=Path(f"{base}-{'hidden' if h else 'seen'}"))
            r = row(c, 0.0, got[False], got[True])
            r["setting"] = tag
            r["amplitude_hidden"] = sum(x["mean_amplitude"] for x in got[True]) / len(got[True]) \
                if all(x.get("mean_amplitude") is not None for x in got[True]) else None
            rows.append(r)
            print(line(r), flush=True)
        s4 = rows[-1]
        s4["narrows_seeing"] = s4["amplitude"] is not None and s4["amplitude_hidden"] is not None \
            and s4["amplitude"] <= s4["amplitude_hidden"] - 0.05
        if s4["narrows_seeing"]:
            go.append(c)
        report["train"] += rows
        lines += [line(r).replace(f"| {c} |", f"| {c}{', step 4' if r['setting'] == 'step4' else ''} |", 1) for r in rows]
    lines += ["", "Commanded amplitude seeing / hidden (rad) with step 4's settings: " + ", ".join(
        f"{r['controller']} {r['amplitude']:.3f} / {r['amplitude_hidden']:.3f}" for r in report["train"] if r["setting"] == "step4")
        + ". The wave narrows seeing by at least 0.05 rad for: " + (", ".join(go) if go else "none") + ".", ""]
    for scene, robot in SCENES if go else ():
        rows = []
        for c in go:
            got = {h: run_many([RunSpec(c, scene, robot, seed=s, settings=dict(STEP4), hide_obstacles=h) for s in range(a.seeds)],
                               jobs=a.jobs, progress=False,
                               store=Path(a.work) / f"{c}-{scene}-step4-{'hidden' if h else 'seen'}") for h in (False, True)}
            rows.append(row(c, 0.0, got[False], got[True]))
        report["scenes"][scene] = rows
        lines += [f"## `{scene}` ({robot}, {a.seeds} seeds, step 4's settings)", "", *HEADER, *map(line, rows), ""]
    out = Path(a.out)
    write_report(out, "shared-amplitude-step4", report, lines)
    return 0


def main() -> int:
    ap = protocol_parser("runs/shared-amplitude", jobs=2, training_seeds=True)
    ap.add_argument("--step4", action="store_true", help="step 4 (exploratory): the shared increment, the measured gains "
                    "and the attraction on the centroid")
    ap.add_argument("--reach-report", default="docs/results/attraction-reach.json", help="bench/attraction_reach.py's JSON")
    ap.add_argument("--reach-work", default="runs/attraction-reach", help="bench/attraction_reach.py's run store")
    ap.add_argument("--defaults-train", default="runs/target-sharpness", help="bench/target_sharpness.py's run store")
    ap.add_argument("--defaults-store", default="runs/oracle-bound", help="bench/oracle_bound.py's run store")
    a = ap.parse_args()
    if a.step4:
        return step4(a)
    reported = json.loads(Path(a.reach_report).read_text())["reported"]
    reaches = (0.0,) + ((float(reported),) if reported else ())
    lines = ["# The joints' amplitudes moving as one (issue 12)", "",
             "Generated by `python bench/shared_amplitude.py`; the protocol is in its docstring. `shared`: one amplitude "
             "increment per particle for every joint (`shared_amplitude`); `reach_a`: the attraction of "
             "`bench/attraction_reach.py` (0: (3.13)).", "",
             f"## Training scene `train-pegs` (ACM-R5, {a.training_seeds} seeds)", "",
             *HEADER]
    report: dict = {"reaches": list(reaches), "train": [], "verdict": {}, "scenes": {}}
    chosen = {}
    for c in CONTROLLERS:
        best = None
        for reach in reaches:
            joint, shared = pair(a, c, "train-pegs", "acm-r5", a.training_seeds, reach)
            ok = shared["success"] >= joint["success"] - 0.1 and shared["ratio"]["ratio"] < joint["ratio"]["ratio"]
            shared["qualifies"] = ok
            report["train"] += [joint, shared]
            lines += [shared_line(joint), shared_line(shared)]
            print(shared_line(joint), flush=True)
            print(shared_line(shared), flush=True)
            if ok and (best is None or shared["ratio"]["ratio"] < best[1]["ratio"]["ratio"]):
                best = (reach, shared, joint)
        at_default = next(r for r in report["train"] if r["controller"] == c and r["shared_amplitude"] and r["reach_a"] == 0.0)
        joint_default = next(r for r in report["train"] if r["controller"] == c and not r["shared_amplitude"] and r["reach_a"] == 0.0)
        adopt = at_default["qualifies"] and at_default["collisions"] <= joint_default["collisions"]
        report["verdict"][c] = {"adopted": adopt, "reported_reach": None if best is None else best[0]}
        if best is not None:
            chosen[c] = (best[0], "adopted" if adopt and best[0] == 0.0 else "exploratory")
    lines += ["", "By the rule (step 2): " + "; ".join(
        f"{c}: shared increment {'adopted' if v['adopted'] else 'not adopted'}"
        + (f", reported at reach_a = {v['reported_reach']:g}" if v["reported_reach"] is not None else ", qualifies nowhere")
        for c, v in report["verdict"].items()) + ".", ""]
    for scene, robot in SCENES:
        rows = []
        for c, (reach, label) in chosen.items():
            joint, shared = pair(a, c, scene, robot, a.seeds, reach)
            shared["label"] = label
            shared["meets_acceptance"] = shared["ratio"]["ratio"] <= 0.5 and shared["success"] >= joint["success"]
            rows += [joint, shared]
            print(scene, shared_line(joint), flush=True)
            print(scene, shared_line(shared), flush=True)
        if rows:
            report["scenes"][scene] = rows
            lines += [f"## `{scene}` ({robot}, {a.seeds} seeds)", "", *HEADER, *map(shared_line, rows), "",
                      "Per shared row: " + ", ".join(f"{r['controller']} at reach_a = {r['reach_a']:g} ({r['label']}): "
                                                     f"ratio at most 0.5 with the success kept "
                                                     f"{'yes' if r['meets_acceptance'] else 'no'}"
                                                     for r in rows if r["shared_amplitude"]) + ".", ""]
    out = Path(a.out)
    write_report(out, "shared-amplitude", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
