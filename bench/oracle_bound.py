"""Experiment (issue 12): how far the gait's own commands can avoid the pegs, with the future known.

Issue 12 asks every Bayesian controller and PFC to collide at most half as often seeing the
obstacles as with them hidden. No filter setting tried has come near (the best ratio is about
0.72). This bench asks whether the ratio can be reached at all by a controller that commands
what ours command, the serpenoid gait's shape (one amplitude and one offset for all joints),
knowing everything:

- ``PhysicsLookahead`` plans on the simulation itself (``SnakeSim.fork``). Every ``period`` it
  rolls each candidate shape out for ``horizon`` seconds on a copy of the true physics state, and
  takes the one with the lowest cost: the head's distance to the target at the end of the rollout
  (0 once the head reaches it, with the rollout stopped there) plus ``contact_weight`` metres per
  second spent touching an obstacle or wall. With the obstacles hidden it scores the distance only:
  the same planner, blind to the pegs. It is a bound on what the gait's action space allows, not a
  controller of the toolkit: no robot can fork its own physics.
- The candidate sets: ``offsets``, the gait's amplitude (0.6 rad) with the offsets
  {-0.4, -0.2, -0.1, 0, 0.1, 0.2, 0.4} rad; ``shapes``, the same offsets with the amplitudes
  {0.2, 0.4, 0.6} rad (a narrower wave is as fast, ``docs/results/gait-calibration.md``).

The protocol, fixed before any result was seen:

- ``peg-array`` (the ACM-R5) and ``random`` (the JAW-I), seeds 0-39, each scene's duration;
- the planner with ``horizon = 1.5`` s, ``period = 0.5`` s, ``contact_weight = 2`` m/s (chosen a
  priori: a second of contact costs about the progress of three seconds of gait), for both
  candidate sets, seeing and blind;
- beside it, in the same run, PFC, CenBC, DecBC and DisBC at their defaults, seeing and with the
  obstacles hidden (``RunSpec(hide_obstacles=True)``);
- reported: success, collisions (all runs and successful runs), the seen / hidden ratio with its
  95 % bootstrap interval over paired seeds, and each controller's collisions against the
  seeing planner's.
- Reading, fixed first: if the seeing planner's ratio is at most 0.5 on a scene, the goal is
  within the gait's reach there and a controller's shortfall is its own; if the planner's
  collisions seeing the obstacles are more than half a controller's with them hidden, no
  controller with this action space and look-ahead reaches the ratio against that controller's
  hidden runs.

    python bench/oracle_bound.py [--jobs 2] [--seeds 40] [--work runs/oracle-bound] [--out docs/results] [--stored-only]

Re-run from scratch on 2026-12-21 (session 26) at that day's defaults: the planner's rows came out
the same to the digit; the controllers' rows are those of CenBC's and DecBC's own interaction
defaults and PFC's own parameters (peg-array 0.47-0.51, DisBC 1.25; random 0.25-0.49).

``--stored-only`` writes the report from the planner runs already stored (a row with fewer seeds
says how many): the blind planner with free amplitudes on ``random`` takes minutes a run.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from interaction_params import protocol_parser, write_report  # noqa: E402

from pgm_snake.controllers.base import GaitController, clamp_shape  # noqa: E402
from pgm_snake.experiments import RunSpec, collision_ratio, mean_amplitude, run_many  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402
from pgm_snake.loop import run_loop  # noqa: E402
from robots.gaits import serpenoid  # noqa: E402

SCENES = (("peg-array", "acm-r5"), ("random", "jaw-i"))
CONTROLLERS = ("pfc", "cenbc", "decbc", "disbc")
OFFSETS = (-0.4, -0.2, -0.1, 0.0, 0.1, 0.2, 0.4)
CANDIDATES = {"offsets": tuple((0.6, g) for g in OFFSETS),
              "shapes": tuple((a, g) for a in (0.2, 0.4, 0.6) for g in OFFSETS)}
HORIZON, PERIOD, CONTACT_WEIGHT = 1.5, 0.5, 2.0


class PhysicsLookahead(GaitController):
    """The gait's shape chosen by rolling candidates out on a fork of the true simulation (a bound,
    not a controller a robot can run: it reads the simulator's state)."""

    name = "physics-lookahead"

    def __init__(self, candidates: tuple[tuple[float, float], ...], avoid: bool = True, horizon: float = HORIZON,
                 period: float = PERIOD, contact_weight: float = CONTACT_WEIGHT):
        super().__init__()
        self.candidates, self.avoid = candidates, avoid
        self.horizon, self.period, self.contact_weight = horizon, period, contact_weight

    def reset(self, robot, observation) -> None:
        super().reset(robot, observation)
        if not hasattr(robot, "fork"):
            raise TypeError(f"{self.name} plans on the simulation itself; {type(robot).__name__} cannot be forked")
        self.sim = robot
        self._next = observation.time

    def update(self, observation) -> None:
        if observation.time + 1e-9 < self._next:
            return
        self._next += self.period
        costs = [self._cost(clamp_shape(np.tile(c, (self.n_joints, 1)), self.gait, self.limits)) for c in self.candidates]
        best = self.candidates[int(np.argmin(costs))]
        self.shape = clamp_shape(np.tile(best, (self.n_joints, 1)), self.gait, self.limits)

    def _cost(self, shape: np.ndarray) -> float:
        f = self.sim.fork()
        target = f.scene.target
        touching = 0
        dist = math.inf
        for _ in range(round(self.horizon / self.control_period)):
            q = serpenoid(f.time + self.control_period, shape[:, 0], shape[:, 1], self.n_joints,
                          omega=self.gait.omega, beta=self.gait.beta)
            f.command(np.clip(q, self.limits[:, 0], self.limits[:, 1]))
            f.advance()
            touching += bool(f.trajectory.contacts[-1])
            head = f.trajectory.link_xy[-1][0]
            dist = float(np.hypot(*(head - f.trajectory.target_xy[-1]))) - target.radius
            if dist <= 0:
                dist = 0.0
                break
        return dist + (self.contact_weight * touching * self.control_period if self.avoid else 0.0)


def planner_run(scene: str, robot: str, seed: int, candidates: str, avoid: bool) -> dict:
    from robots.sim import SnakeSim
    from robots.sim.metrics import compute_metrics

    sim = SnakeSim(robot, scene, seed=seed)
    ctl = PhysicsLookahead(CANDIDATES[candidates], avoid=avoid)
    try:
        stats = run_loop(sim, ctl, float(sim.scene.duration), reset_seed=seed)
        m = compute_metrics(sim.trajectory, sim.scene, omega=ctl.gait.omega, reference=False).as_dict()
        m.update(stats.summary())
        m["mean_amplitude"] = mean_amplitude(ctl)
        return m
    finally:
        sim.close()


def planner_runs(scene: str, robot: str, seeds: int | list[int], candidates: str, avoid: bool, jobs: int, store: Path,
                 run: bool = True) -> list[dict]:
    """The planner's runs, each kept in ``store`` as it finishes (an interrupted bench resumes);
    with ``run=False`` only those already there, of the seeds given (a list, or ``range(seeds)``)."""
    folder = store / f"planner-{candidates}-{scene}-{'seen' if avoid else 'blind'}"
    folder.mkdir(parents=True, exist_ok=True)
    seeds = list(range(seeds)) if isinstance(seeds, int) else seeds
    if not run:
        return [json.loads((folder / f"seed{s}.json").read_text()) for s in seeds if (folder / f"seed{s}.json").exists()]
    todo = [s for s in seeds if not (folder / f"seed{s}.json").exists()]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {s: pool.submit(planner_run, scene, robot, s, candidates, avoid) for s in todo}
        for s, fut in futures.items():
            write_text_atomic(folder / f"seed{s}.json", json.dumps(fut.result()))
    return [json.loads((folder / f"seed{s}.json").read_text()) for s in seeds]


def stored_seeds(scene: str, candidates: str, seeds: int, store: Path) -> list[int]:
    """The seeds whose planner runs are stored both seeing and blind."""
    have = [{int(f.stem[4:]) for f in (store / f"planner-{candidates}-{scene}-{kind}").glob("seed*.json")} for kind in ("seen", "blind")]
    return sorted(set(range(seeds)) & have[0] & have[1])


def summary(got: list[dict]) -> dict:
    ok = [r for r in got if r["success"]]
    times = [r["time_to_target"] for r in ok if r.get("time_to_target") is not None]
    return {"success": sum(r["success"] for r in got) / len(got),
            "collisions": statistics.mean(r["unexpected_collisions"] for r in got),
            "collisions_successful": statistics.mean(r["unexpected_collisions"] for r in ok) if ok else None,
            "time_to_target": statistics.median(times) if times else None}


def row(name: str, seen: list[dict], hidden: list[dict]) -> dict:
    return {"name": name, "seen": summary(seen), "hidden": summary(hidden),
            "ratio": collision_ratio([r["unexpected_collisions"] for r in seen], [r["unexpected_collisions"] for r in hidden])}


def table(rows: list[dict], best: dict) -> list[str]:
    out = ["| controller | success seen (hidden) | collisions all / successful, seen | hidden | seen / hidden (95 % CI) "
           "| time to target (s) | seeing planner / its hidden |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        s, h, q = r["seen"], r["hidden"], r["ratio"]
        cs = "-" if s["collisions_successful"] is None else f"{s['collisions_successful']:.1f}"
        t = "-" if s["time_to_target"] is None else f"{s['time_to_target']:.1f}"
        vs = best["seen"]["collisions"] / h["collisions"] if h["collisions"] else math.nan
        out.append(f"| {r['name']} | {s['success']:.0%} ({h['success']:.0%}) | {s['collisions']:.1f} / {cs} | "
                   f"{h['collisions']:.1f} | {q['ratio']:.2f} ({q['low']:.2f}-{q['high']:.2f}) | {t} | {vs:.2f} |")
    return out


def main() -> int:
    ap = protocol_parser("runs/oracle-bound", jobs=2, training_seeds=False)
    ap.add_argument("--stored-only", action="store_true",
                    help="report the planner's rows from the seeds stored both seeing and blind (a row short of --seeds says so)")
    a = ap.parse_args()
    work = Path(a.work)
    report = {"protocol": {"horizon": HORIZON, "period": PERIOD, "contact_weight": CONTACT_WEIGHT,
                           "candidates": {k: [list(c) for c in v] for k, v in CANDIDATES.items()}, "seeds": a.seeds},
              "scenes": {}}
    lines = ["# How far the gait's commands can avoid the obstacles, with the future known (issue 12)", "",
             "Generated by `python bench/oracle_bound.py`; the protocol is in its docstring. *planner*: the gait's "
             "shape chosen every 0.5 s by rolling each candidate out 1.5 s on a fork of the true simulation "
             "(distance to the target plus 2 m per second of contact; blind: the distance only). *offsets*: "
             "amplitude 0.6 rad, 7 offsets; *shapes*: amplitudes 0.2, 0.4 and 0.6 rad with the same offsets. "
             f"{a.seeds} seeds per row; the controllers at their defaults, with the obstacles hidden for *hidden*. "
             "Last column: the seeing planner's (*shapes*) collisions over the row's hidden collisions.", ""]
    for scene, robot in SCENES:
        rows = []
        for cand in CANDIDATES:
            seeds = stored_seeds(scene, cand, a.seeds, work) if a.stored_only else list(range(a.seeds))
            seen = planner_runs(scene, robot, seeds, cand, True, a.jobs, work, run=not a.stored_only)
            blind = planner_runs(scene, robot, seeds, cand, False, a.jobs, work, run=not a.stored_only)
            label = f"planner, {cand}" + (f" ({len(seeds)} of {a.seeds} seeds)" if len(seeds) < a.seeds else "")
            rows.append(row(label, seen, blind))
            rows[-1]["mean_amplitude"] = statistics.mean(r["mean_amplitude"] for r in seen)
        for ctl in CONTROLLERS:
            specs = [RunSpec(ctl, scene, robot, seed=s) for s in range(a.seeds)]
            seen = run_many(specs, jobs=a.jobs, progress=False, store=work / f"{ctl}-{scene}-seen")
            hidden = run_many([RunSpec(ctl, scene, robot, seed=s, hide_obstacles=True) for s in range(a.seeds)], jobs=a.jobs,
                              progress=False, store=work / f"{ctl}-{scene}-hidden")
            rows.append(row(ctl, seen, hidden))
        report["scenes"][scene] = {"robot": robot, "rows": rows}
        lines += [f"## `{scene}` ({robot})", "", *table(rows, rows[1]), ""]
        amp = ", ".join(f"{r['name']} {r['mean_amplitude']:.2f} rad" for r in rows if "mean_amplitude" in r)
        lines += [f"The seeing planner's mean commanded amplitude: {amp}.", ""]
    out = Path(a.out)
    write_report(out, "oracle-bound", report, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
