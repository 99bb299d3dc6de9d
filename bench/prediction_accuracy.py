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

Where the centroid-anchored miss comes from (``--anchor``: the anchor the controller commands
its shapes with, ``head`` as first measured or ``centroid``, today's default): two more rows
take one source away each. *The shapes commanded over the horizon*: the model fed the mean of
the shapes the controller went on to command until ``t + h`` instead of its shape at ``t`` (what
is left is the model's own error, not the controller changing its mind). *The real pose*: the
model's predicted layout placed at the body's real centroid and direction of travel at ``t + h``
(what is left is the wave's layout). A second table gives the pose's miss: the centroid's (m)
and the direction of travel's (degrees).

    python bench/prediction_accuracy.py [--controller cenbc] [--scene peg-array] [--seeds 10] [--anchor head] [--out docs/results]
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


def one_run(controller: str, scene: str, seed: int, settings: dict, robot: str = "acm-r5") -> dict[str, np.ndarray]:
    ctl = make_controller(controller, seed=seed, **settings)
    log: dict[str, list] = {"time": [], "links": [], "yaws": [], "shapes": [], "updates": []}
    seen = {"updates": -1}

    def on_step(robot, step, obs):
        log["time"].append(float(obs.time))
        log["links"].append(np.asarray(obs.link_poses[:, :2], dtype=float))
        log["yaws"].append(np.asarray(obs.link_poses[:, 2], dtype=float))
        log["shapes"].append(np.asarray(ctl.shape, dtype=float).copy())
        if ctl.updates != seen["updates"] and ctl.filter is not None:  # a filter update happened at this step
            seen["updates"] = ctl.updates
            log["updates"].append(len(log["time"]) - 1)

    run_in_simulation(RunSpec(controller, scene, robot=robot, seed=seed, settings=settings), controller=ctl, on_step=on_step)
    return {k: np.asarray(v) for k, v in log.items()} | {"geometry": ctl.filter_geometry}


def predicted(run: dict, i: int, shape: np.ndarray, anchor: str,
              pose: tuple[np.ndarray, float] | None = None) -> tuple[np.ndarray, float]:
    """The links ``[L+1, 2]`` the model predicts at update ``i`` for ``shape`` ``[L, 2]``, anchored at
    ``anchor``, and the predicted direction of travel (rad); with ``pose`` (a centroid and a
    direction of travel), the predicted layout is placed there instead of where the model moves it."""
    geo = dataclasses.replace(run["geometry"], anchor=anchor)
    links, yaws = torch.as_tensor(run["links"][i]), torch.as_tensor(run["yaws"][i])
    x = torch.as_tensor(shape, dtype=torch.float64)[None]
    hx, hy, heading = predicted_pose(x, links[0], travel_heading(yaws), float(run["time"][i]), geo, offset=centroid_offset(links))
    travel = float(heading.mean())  # the layout's mean link heading is the predicted direction of travel
    if pose is not None:
        heading = heading - travel + pose[1]
    xy = link_centres(hx, hy, heading, geo)[0].numpy()
    return (xy if pose is None else xy - xy.mean(0) + pose[0]), travel


CENTROID = "model, centroid anchored"
COMMANDED = "model, centroid anchored, the shapes commanded over the horizon"
REAL_POSE = "model, centroid anchored, at the real pose"


def _heading(yaws: np.ndarray) -> float:
    return travel_heading(torch.as_tensor(yaws))


def _angle(a: float) -> float:
    return float(abs((a + np.pi) % (2 * np.pi) - np.pi))


def errors(run: dict) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The links' miss per prediction ``[updates, L+1]`` and the pose's miss (the centroid's, m, and
    the direction of travel's, degrees, for the current and the commanded shapes) ``[updates]``."""
    t, links, shapes = run["time"], run["links"], run["shapes"]
    out: dict[str, list] = {"model, head anchored": [], CENTROID: [], COMMANDED: [], REAL_POSE: [], "still": [], "rigid head": []}
    pose: dict[str, list] = {"centroid, shape at t": [], "centroid, shapes commanded": [], "heading, shape at t": [],
                             "heading, shapes commanded": []}
    for i in run["updates"]:
        j = int(np.searchsorted(t, t[i] + run["geometry"].horizon - 1e-9))
        if j >= len(t):
            break
        real = links[j]
        real_pose = (real.mean(0), _heading(run["yaws"][j]))
        now, commanded = predicted(run, i, shapes[i], "centroid"), predicted(run, i, shapes[i:j + 1].mean(0), "centroid")
        rows = {"model, head anchored": predicted(run, i, shapes[i], "head")[0], CENTROID: now[0], COMMANDED: commanded[0],
                REAL_POSE: predicted(run, i, shapes[i], "centroid", real_pose)[0],
                "still": links[i], "rigid head": links[i] + (real[0] - links[i][0])}
        for k, xy in rows.items():
            out[k].append(np.linalg.norm(xy - real, axis=-1))
        for label, (xy, travel) in (("shape at t", now), ("shapes commanded", commanded)):
            pose[f"centroid, {label}"].append(float(np.linalg.norm(xy.mean(0) - real_pose[0])))
            pose[f"heading, {label}"].append(np.degrees(_angle(travel - real_pose[1])))
    return {k: np.asarray(v) for k, v in out.items()}, {k: np.asarray(v) for k, v in pose.items()}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--controller", default="cenbc")
    ap.add_argument("--scene", default="peg-array")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--robot", default="acm-r5", help="the robot preset (the reports ran random with jaw-i)")
    ap.add_argument("--anchor", choices=("head", "centroid"), default="head",
                    help="the anchor the controller commands its shapes with (head: as first measured; centroid: today's default)")
    ap.add_argument("--out", default="docs/results")
    a = ap.parse_args()
    torch.set_num_threads(1)
    settings = {"reflect": True, "near": "predicted", "anchor": a.anchor}
    errs: dict[str, list[np.ndarray]] = {}
    poses: dict[str, list[np.ndarray]] = {}
    for seed in range(a.seeds):
        links, pose = errors(one_run(a.controller, a.scene, seed, settings, a.robot))
        for store, got in ((errs, links), (poses, pose)):
            for k, v in got.items():
                store.setdefault(k, []).append(v)
    rows = {k: np.concatenate(v) for k, v in errs.items()}  # [updates, links]
    pose_rows = {k: np.concatenate(v) for k, v in poses.items()}
    pose_table = {k: {"median": float(np.median(v)), "p90": float(np.percentile(v, 90))} for k, v in pose_rows.items()}
    table = {k: {"head_median": float(np.median(v[:, 0])), "head_p90": float(np.percentile(v[:, 0], 90)),
                 "links_median": float(np.median(v)), "links_p90": float(np.percentile(v, 90)),
                 "per_link_median": [float(x) for x in np.median(v, axis=0)]} for k, v in rows.items()}
    n = len(rows["still"])
    command = f"python bench/prediction_accuracy.py --controller {a.controller} --scene {a.scene} --seeds {a.seeds}" + (
        "" if a.anchor == "head" else f" --anchor {a.anchor}") + ("" if a.robot == "acm-r5" else f" --robot {a.robot}")
    lines = ["# How far the kinematic model's predicted links miss (issue 12)", "",
             f"Generated by `{command}`: {n} filter updates, the {a.robot}, `reflect`, `near=\"predicted\"`, the controller's shapes "
             f"commanded with the {a.anchor} anchor. At each update the links are predicted "
             "`horizon` (1 s) ahead from the shape the controller commands and compared with the real links 1 s later (m). "
             "The bench's docstring says what each row takes away.", "",
             "| prediction | head: median | head: 90th pct | all links: median | all links: 90th pct | per link, median (head first) |",
             "|---|---|---|---|---|---|"]
    for k, r in table.items():
        lines.append(f"| {k} | {r['head_median']:.3f} | {r['head_p90']:.3f} | {r['links_median']:.3f} | {r['links_p90']:.3f} | "
                     + ", ".join(f"{x:.2f}" for x in r["per_link_median"]) + " |")
    lines += ["", "The centroid-anchored model's pose 1 s ahead: the centroid's miss (m) and the direction of travel's (degrees).", "",
              "| miss | median | 90th pct |", "|---|---|---|"]
    lines += [f"| {k} | {r['median']:.3f} | {r['p90']:.3f} |" for k, r in pose_table.items()]
    stem = (f"prediction-accuracy-{a.controller}-{a.scene}" + ("" if a.anchor == "head" else f"-{a.anchor}")
            + ("" if a.robot == "acm-r5" else f"-{a.robot}"))
    write_text_atomic(Path(a.out) / f"{stem}.md", "\n".join(lines) + "\n")
    write_text_atomic(Path(a.out) / f"{stem}.json", json.dumps({"settings": settings, "robot": a.robot, "seeds": a.seeds, "table": table,
                                                                "pose": pose_table}, indent=1) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
