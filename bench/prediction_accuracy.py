"""Diagnostic (issue 12): how well does the kinematic model predict the links the obstacle factor is scored on?

Every obstacle factor (the (3.14) kernel, the learned stimulus, the MNSF) weighs a particle by
where its predicted links will be ``horizon`` seconds ahead (``models.kinematics``). If those
predictions miss the real links by more than the factor's length (``sigma_r`` = 0.15 m) or the
room between the pegs, the factor cannot tell a shape that runs into a peg from one that clears
it. This measures the miss in closed loop. At each filter update of a controller on a scene,
the links are predicted from the shape the controller commands there (the filter's estimate)
and the links as they are, by the model anchored at the head (the default) and at the body's
centroid. They are then compared with where the links really are ``horizon`` seconds later.
Two baselines: the links not moving at all, and the links moved rigidly by the head's real
displacement (a perfect head, the body's layout kept).

    python bench/prediction_accuracy.py [--controller cenbc] [--scene peg-array] [--seeds 10] [--out docs/results]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from models.kinematics import centroid_offset, link_centres, predicted_pose, travel_heading  # noqa: E402
from pgm_snake.controllers import make_controller  # noqa: E402
from pgm_snake.experiments import RunSpec, run_in_simulation  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402


def one_run(controller: str, scene: str, seed: int, settings: dict) -> dict[str, np.ndarray]:
    ctl = make_controller(controller, seed=seed, **settings)
    log: dict[str, list] = {"time": [], "links": [], "predicted": [], "centroid": [], "updates": []}
    seen = {"updates": -1}

    def on_step(robot, step, obs):
        log["time"].append(float(obs.time))
        log["links"].append(np.asarray(obs.link_poses[:, :2], dtype=float))
        if ctl.updates != seen["updates"] and ctl.filter is not None:  # a filter update happened at this step
            seen["updates"] = ctl.updates
            poses = torch.as_tensor(obs.link_poses, dtype=torch.float32)
            x = torch.as_tensor(ctl.shape, dtype=torch.float32)[None]
            for key, anchor in (("predicted", "head"), ("centroid", "centroid")):
                geo = dataclasses.replace(ctl.filter_geometry, anchor=anchor)
                hx, hy, heading = predicted_pose(x, poses[0, :2], travel_heading(poses[:, 2]), float(obs.time), geo,
                                                 offset=centroid_offset(poses[:, :2]))
                log[key].append(link_centres(hx, hy, heading, geo)[0].numpy())
            log["updates"].append(len(log["time"]) - 1)

    run_in_simulation(RunSpec(controller, scene, seed=seed, settings=settings), controller=ctl, on_step=on_step)
    return {k: np.asarray(v) for k, v in log.items()} | {"horizon": ctl.filter_geometry.horizon}


def errors(run: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    t, links = run["time"], run["links"]
    out = {"model, head anchored": [], "model, centroid anchored": [], "still": [], "rigid head": []}
    for i, pred, cent in zip(run["updates"], run["predicted"], run["centroid"], strict=True):
        j = int(np.searchsorted(t, t[i] + run["horizon"] - 1e-9))
        if j >= len(t):
            break
        real = links[j]
        out["model, head anchored"].append(np.linalg.norm(pred - real, axis=-1))
        out["model, centroid anchored"].append(np.linalg.norm(cent - real, axis=-1))
        out["still"].append(np.linalg.norm(links[i] - real, axis=-1))
        out["rigid head"].append(np.linalg.norm(links[i] + (real[0] - links[i][0]) - real, axis=-1))
    return {k: np.asarray(v) for k, v in out.items()}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--controller", default="cenbc")
    ap.add_argument("--scene", default="peg-array")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", default="docs/results")
    a = ap.parse_args()
    torch.set_num_threads(1)
    settings = {"reflect": True, "near": "predicted", "anchor": "head"}  # as measured: the head anchor commands the shapes
    errs: dict[str, list[np.ndarray]] = {}
    for seed in range(a.seeds):
        for k, v in errors(one_run(a.controller, a.scene, seed, settings)).items():
            errs.setdefault(k, []).append(v)
    rows = {k: np.concatenate(v) for k, v in errs.items()}  # [updates, links]
    table = {k: {"head_median": float(np.median(v[:, 0])), "head_p90": float(np.percentile(v[:, 0], 90)),
                 "links_median": float(np.median(v)), "links_p90": float(np.percentile(v, 90)),
                 "per_link_median": [float(x) for x in np.median(v, axis=0)]} for k, v in rows.items()}
    n = len(rows["still"])
    lines = ["# How far the kinematic model's predicted links miss (issue 12)", "",
             f"Generated by `python bench/prediction_accuracy.py --controller {a.controller} --scene {a.scene} --seeds {a.seeds}`: "
             f"{n} filter updates, `reflect`, `near=\"predicted\"`. At each update the links are predicted "
             "`horizon` (1 s) ahead from the shape the controller commands and compared with the real links 1 s later (m).", "",
             "| prediction | head: median | head: 90th pct | all links: median | all links: 90th pct | per link, median (head first) |",
             "|---|---|---|---|---|---|"]
    for k, r in table.items():
        lines.append(f"| {k} | {r['head_median']:.3f} | {r['head_p90']:.3f} | {r['links_median']:.3f} | {r['links_p90']:.3f} | "
                     + ", ".join(f"{x:.2f}" for x in r["per_link_median"]) + " |")
    stem = f"prediction-accuracy-{a.controller}-{a.scene}"
    write_text_atomic(Path(a.out) / f"{stem}.md", "\n".join(lines) + "\n")
    write_text_atomic(Path(a.out) / f"{stem}.json", json.dumps({"settings": settings, "seeds": a.seeds, "table": table}, indent=1) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
