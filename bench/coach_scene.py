"""Experiment (issue 13): a coach-RL training scene where exploring alone rarely reaches the target.

Table 6.1's runs train on ``train-coach``, where MFRL converges in 45-65 episodes (the thesis's
MFRL: 1.2k-2.4k). There the agent's first, nearly uniform policy already reaches the target in
about one episode in six, so a coach that reaches it has little to add. The thesis's claim is that
the coach speeds learning where exploring alone rarely finds the reward (its reward, (6.11)-(6.14),
pays at the target only). This bench picks a scene where that holds, by a criterion on policies
that do not learn, before any training:

- the candidates, in this order (each ``train-coach`` with one change):
  ``turn``, the start heading jittered with a standard deviation of 1.6 rad instead of 0.8;
  ``block``, the obstacle 0.4 m in radius instead of 0.2;
  ``turn-block``, both;
- each is scored on the 10 evaluation seeds of the convergence protocol
  (``pgm_snake.rl.training.EVAL_SEED_BASE``), with its episode length (150 decisions of 0.1 s), by
  three policies that do not learn: holding the start shape, uniformly random increments (one
  draw per evaluation seed), and the coach alone (CCRL's coach, k = 0, 100 particles, coaching
  every step);
- the criterion: holding and random increments each reach the target from 0 of the 10 seeds,
  the coach alone from at least 9; the first candidate that meets it is the scene.

After the first run (2026-12-21) ``turn`` met it and was shipped, and the training runs on it
failed: with the heading jittered that much, a start pointing back lays the body over the
obstacle, which the simulation refuses (``SceneError``), in 13 of the first 14 training runs to finish. The
evaluation seeds had happened to start clear. So a condition was added, a validity check rather
than a result: the robot must start clear of the obstacle for each of 200 seeds of the scene
(``starts_clear``); a candidate that fails it is not a training scene. Re-run with it, no
candidate meets the criterion and no scene is shipped. The one MFRL run that could start on
``turn`` (seed 2) converged at 20 episodes, as fast as on ``train-coach``: a policy gradient
turns the first lucky arrival (episode 13) into a habit within a few episodes, which uniform
increments, the criterion's stand-in for exploring, do not show.

    python bench/coach_scene.py [--out docs/results]

Writes ``coach-scene.md`` and ``.json``, and a chosen scene to
``robots/scenes/train-coach-hard.json``.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pgm_snake.controllers import BayesianSettings, CoachController  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402
from pgm_snake.rl.coach import CoachWrapper, make_nav_env  # noqa: E402
from pgm_snake.rl.training import EVAL_SEED_BASE, TrainConfig  # noqa: E402
from robots.errors import SceneError  # noqa: E402
from robots.sim import SnakeSim  # noqa: E402

SCENES = Path(__file__).resolve().parents[1] / "robots" / "scenes"
CANDIDATES = {"turn": {"heading": 1.6}, "block": {"radius": 0.4}, "turn-block": {"heading": 1.6, "radius": 0.4}}
POLICIES = ("hold", "random", "coach")
WORDS = {"heading": "the start heading jittered with a standard deviation of {:g} rad", "radius": "the obstacle {:g} m in radius"}


def candidate(change: dict[str, float], name: str) -> dict:
    """``train-coach`` with the start heading's jitter and the obstacle's radius of ``change``."""
    scene = copy.deepcopy(json.loads((SCENES / "train-coach.json").read_text()))
    scene["name"] = name
    if "heading" in change:
        scene["start_jitter"]["heading"] = change["heading"]
    if "radius" in change:
        scene["obstacles"][0]["radius"] = change["radius"]
    return scene


def reached(scene_file: str, policy: str, seeds: int = 10) -> int:
    """How many evaluation seeds ``policy`` brings to the target on the scene."""
    config = TrainConfig()
    env = make_nav_env(config.robot_spec, scene_file, config.max_steps, increment=config.increment)
    if policy == "coach":
        env = CoachWrapper(env, CoachController(0.0, BayesianSettings(particles=config.particles, seed=0)), schedule="always")
    count = 0
    try:
        for i in range(seeds):
            env.reset(seed=EVAL_SEED_BASE + i)
            rng = np.random.default_rng(i)
            done, info = False, {}
            while not done:
                action = rng.integers(0, 3, size=2) if policy == "random" else np.array([1, 1])
                _, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            count += bool(info.get("reached"))
    finally:
        env.close()
    return count


def overlapping_starts(scene_file: str, seeds: int = 200) -> int:
    """Of ``seeds`` seeds of the scene, how many put the robot's start pose over an obstacle
    (the simulation refuses those: ``SceneError``)."""
    sim, bad = SnakeSim(TrainConfig().robot_spec, scene_file, seed=0), 0
    for seed in range(seeds):
        try:
            sim.reset(seed=seed)
        except SceneError:
            bad += 1
    return bad


def meets(row: dict[str, int]) -> bool:
    """The criterion: exploring alone never arrives, the coach alone nearly always does, and
    every seed starts clear."""
    return row["hold"] == 0 and row["random"] == 0 and row["coach"] >= 9 and row["overlapping"] == 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="docs/results")
    args = ap.parse_args()
    rows, chosen = [], None
    with tempfile.TemporaryDirectory() as tmp:
        for name, change in {"train-coach": {}, **CANDIDATES}.items():
            scene = candidate(change, "train-coach" if not change else f"train-coach-{name}")
            path = Path(tmp) / f"{name}.json"
            path.write_text(json.dumps(scene))
            row = {"candidate": name, "change": change, **{p: reached(str(path), p) for p in POLICIES},
                   "overlapping": overlapping_starts(str(path))}
            row["meets"] = bool(change) and meets(row)
            rows.append(row)
            print(json.dumps(row), flush=True)
            if row["meets"] and chosen is None:
                chosen, chosen_row = scene, row
    lines = ["# A coach-RL training scene where exploring alone rarely arrives (issue 13)", "",
             "Generated by `python bench/coach_scene.py`; the candidates and the criterion are in its docstring, "
             "fixed before it ran, apart from the check that every seed starts clear, added after the first run "
             "(the docstring says why). Targets reached from the convergence protocol's 10 evaluation seeds.", "",
             "| candidate | change to train-coach | holding the start shape | random increments | the coach alone (k = 0) | "
             "starts over the obstacle (of 200 seeds) | meets the criterion |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        change = ", ".join(f"{k} {v:g}" for k, v in r["change"].items()) or "none (the protocol's scene)"
        lines.append(f"| {r['candidate']} | {change} | {r['hold']}/10 | {r['random']}/10 | {r['coach']}/10 | "
                     f"{r['overlapping']} | {'yes' if r['meets'] else '-'} |")
    if chosen is not None:
        chosen["name"] = "train-coach-hard"
        chosen["description"] = ("Training scene for the coach RL layer where exploring alone rarely arrives "
                                 "(bench/coach_scene.py, docs/results/coach-scene.md): train-coach with "
                                 + " and ".join(WORDS[k].format(v) for k, v in chosen_row["change"].items())
                                 + ".")
        write_text_atomic(SCENES / "train-coach-hard.json", json.dumps(chosen, indent=2) + "\n")
        lines += ["", f"Chosen: `{chosen_row['candidate']}`, shipped as `train-coach-hard`."]
    else:
        lines += ["", "No candidate meets the criterion: no scene is shipped, and the coach RL tables stay on `train-coach`."]
    out = Path(args.out)
    write_text_atomic(out / "coach-scene.md", "\n".join(lines) + "\n")
    write_text_atomic(out / "coach-scene.json", json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
