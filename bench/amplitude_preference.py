"""Diagnostic (issue 12): how much each factor of CenBC's update prefers a narrower wave near the pegs.

``bench/oracle_bound.py`` found that narrowing the wave is what lets a planner on the true
physics avoid the pegs (seen / hidden 0.44 on peg-array, 0.60 with the amplitude held at
0.6 rad), while our controllers keep the amplitude at about 0.57 rad seeing the obstacles and
with them hidden. This asks why, on the kinematic model the factors are scored on.

The protocol (a measurement of the factors, no closed-loop choice):

- CenBC at its defaults with the obstacles hidden on ``peg-array`` (the ACM-R5), seeds 0-9: it
  follows its straight path through the array, the path every seeing controller starts from;
- every 0.5 s at which a peg's edge lies within 0.3 m of a link, the controller's own kinematic
  model (``geometry_for``: its horizon, anchor and gains) predicts the body for the shape with
  every joint at the amplitude ``A`` and the filter's mean offset, at A = 0.4 and 0.6 rad;
- on those two predictions, the target attraction (3.13) and the obstacle repulsion (3.14) (every
  peg within ``radius`` of a predicted link, as ``near="predicted"`` takes them) at the defaults,
  and with ``sigma_a = 1`` m, and with the measured gains;
- and the Gaussian observation (Section 5.2.3) of the shape the controller executes at the
  snapshot (the observed shape follows the commanded one), which holds the particles near it;
- reported: the median and quartiles over the snapshots of each factor's log-value at 0.4 rad
  less that at 0.6 rad (positive: the factor prefers the narrower wave), and the share of
  snapshots in which the target and obstacle factors together prefer it, and all three.
  Each is one weighting; the filter weighs J = 3 times per update.

Then, in closed loop on the training scene ``train-pegs`` (seeds 0-5; exploratory: these
settings were tried one after another while looking at the results, none is adopted), whether
the filters narrow the wave when the factors favour it: CenBC and DecBC, seeing the obstacles
and with them hidden, at the defaults and with a wider target attraction (``sigma_a = 1`` m), a
looser observation (``sigma_o = 0.9`` rad) and a faster amplitude walk (``dynamics_sigma``'s
amplitude 0.06 or 0.1 rad per update against 0.02): the mean commanded amplitude
(``mean_amplitude``), collisions, path and success.

    python bench/amplitude_preference.py [--seeds 10] [--work runs/diag-amplitude] [--out docs/results]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from models.densities import gaussian_observation, near_predicted_obstacles, obstacle_repulsion, target_attraction  # noqa: E402
from models.kinematics import centroid_offset, predict_links, travel_heading  # noqa: E402
from pgm_snake.controllers import make_controller  # noqa: E402
from pgm_snake.controllers.bayesian import DEFAULT_PARAMS, INTERACTION_DEFAULTS, geometry_for  # noqa: E402
from pgm_snake.experiments import RunSpec, run_in_simulation, run_many  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402

SNAPSHOT, NEAR_GAP, NARROW, WIDE = 0.5, 0.3, 0.4, 0.6
#: the closed-loop settings tried on train-pegs: (sigma_a, sigma_o, the amplitude's walk per update)
CLOSED_LOOP = ((0.2, 0.3, 0.02), (0.2, 0.9, 0.02), (1.0, 0.3, 0.02), (1.0, 0.9, 0.02), (0.2, 0.3, 0.06), (1.0, 0.9, 0.06),
               (1.0, 0.9, 0.1))
VARIANTS = (("defaults", DEFAULT_PARAMS["sigma_a"], "nominal"), ("sigma_a = 1 m", 1.0, "nominal"),
            ("measured gains", DEFAULT_PARAMS["sigma_a"], "measured"))


def snapshots(seed: int) -> list[dict]:
    """The states of a hidden CenBC run on peg-array at which a peg is near the body."""
    ctl = make_controller("cenbc", seed=seed)
    got: list[dict] = []

    def look(sim, k: int, _obs) -> None:
        if k % round(SNAPSHOT / sim.control_period) or ctl.shape is None:
            return
        poses = sim.observe().link_poses
        pegs = np.array([o.position for o in sim.scene.obstacles])
        radii = np.array([o.size[0] for o in sim.scene.obstacles])
        gap = np.linalg.norm(poses[:, None, :2] - pegs[None], axis=-1) - radii[None]
        if gap.min() <= NEAR_GAP:
            got.append({"sim": sim, "poses": poses.copy(), "time": sim.time, "offset": float(ctl.shape[:, 1].mean()),
                        "shape": ctl.shape.copy(),
                        "pegs": pegs, "radii": radii, "target": np.array(sim.scene.target.position)})

    run_in_simulation(RunSpec("cenbc", "peg-array", seed=seed, hide_obstacles=True), controller=ctl,
                      on_step=look)
    return got


def preference(snap: dict, sigma_a: float, gains: str) -> tuple[float, float, float]:
    """(target, obstacle, observation) log-factor at the narrow amplitude less that at the wide one."""
    ctl = make_controller("cenbc", gains=gains)
    sim = snap["sim"]
    geo = geometry_for(sim, ctl.gait, ctl.settings.horizon, INTERACTION_DEFAULTS["anchor"], gains)
    poses = torch.as_tensor(snap["poses"], dtype=torch.float64)
    head, heading = poses[0, :2], travel_heading(poses[:, 2])
    offset = centroid_offset(poses[:, :2])
    x = torch.tensor([[[a, snap["offset"]]] * sim.n_joints for a in (NARROW, WIDE)], dtype=torch.float64)
    links = predict_links(x, head, heading, snap["time"], geo, offset=offset)
    pegs = torch.as_tensor(snap["pegs"], dtype=torch.float64)
    radii = torch.as_tensor(snap["radii"], dtype=torch.float64)
    mask = near_predicted_obstacles(links, pegs, radii, DEFAULT_PARAMS["radius"])  # as near="predicted" takes them
    target = target_attraction(links, torch.as_tensor(snap["target"], dtype=torch.float64), sigma_a)
    obstacle = obstacle_repulsion(links, pegs, radii, mask, DEFAULT_PARAMS["sigma_r"], DEFAULT_PARAMS["alpha_r"])
    observed = gaussian_observation(x, torch.as_tensor(snap["shape"], dtype=torch.float64), DEFAULT_PARAMS["sigma_o"])
    return float(target[0] - target[1]), float(obstacle[0] - obstacle[1]), float(observed[0] - observed[1])


def closed_loop(controller: str, sigma_a: float, sigma_o: float, walk: float, hidden: bool, work: Path) -> dict:
    """Means over train-pegs seeds 0-5 of the amplitude, collisions, path and success."""
    params = {k: v for k, v, d in (("sigma_a", sigma_a, DEFAULT_PARAMS["sigma_a"]), ("sigma_o", sigma_o, DEFAULT_PARAMS["sigma_o"]))
              if v != d}
    settings = {} if walk == 0.02 else {"dynamics_sigma": (walk, 0.04)}
    specs = [RunSpec(controller, "train-pegs", seed=s, params=params, settings=settings, hide_obstacles=hidden) for s in range(6)]
    tag = f"{controller}-a{sigma_a:g}-o{sigma_o:g}-d{walk:g}-{'hidden' if hidden else 'seen'}"
    got = run_many(specs, jobs=1, progress=False, store=work / tag)
    return {k: float(np.mean([r[k] for r in got])) for k in ("mean_amplitude", "unexpected_collisions", "path_length", "success")}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--work", default="runs/diag-amplitude")
    ap.add_argument("--out", default="docs/results")
    a = ap.parse_args()
    snaps = [s for seed in range(a.seeds) for s in snapshots(seed)]
    report, lines = {"snapshots": len(snaps), "variants": {}}, [
        "# How much each factor prefers a narrower wave near the pegs (issue 12)", "",
        "Generated by `python bench/amplitude_preference.py`; the protocol is in its docstring. CenBC with the obstacles "
        f"hidden on peg-array, seeds 0-{a.seeds - 1}: {len(snaps)} snapshots with a peg within {NEAR_GAP} m of a link. "
        f"Each factor's log-value with every joint at A = {NARROW} rad less that at {WIDE} rad (positive: it prefers the "
        "narrower wave), median [quartiles] over the snapshots.", "",
        "| kinematic model / target width | target (3.13), nats | obstacles (3.14), nats | target and obstacles prefer "
        "the narrower wave | observation (5.2.3), nats | all three prefer it |",
        "|---|---|---|---|---|---|"]
    for name, sigma_a, gains in VARIANTS:
        pref = np.array([preference(s, sigma_a, gains) for s in snaps])
        both = float(np.mean(pref[:, :2].sum(1) > 0))
        every = float(np.mean(pref.sum(1) > 0))
        q = np.percentile(pref, [25, 50, 75], axis=0)
        report["variants"][name] = {"target": q[:, 0].tolist(), "obstacle": q[:, 1].tolist(), "observation": q[:, 2].tolist(),
                                    "share_narrower": both, "share_narrower_with_observation": every}
        cells = [f"{q[1, i]:+.2f} [{q[0, i]:+.2f}, {q[2, i]:+.2f}]" for i in range(3)]
        lines.append(f"| {name} | {cells[0]} | {cells[1]} | {both:.0%} | {cells[2]} | {every:.0%} |")
    lines += ["", "## In closed loop on `train-pegs` (seeds 0-5, exploratory)", "",
              "| controller | sigma_a (m) | sigma_o (rad) | amplitude walk (rad) | amplitude seen / hidden (rad) | collisions seen "
              "/ hidden | path seen / hidden (m) | success seen / hidden |", "|---|---|---|---|---|---|---|---|"]
    report["closed_loop"] = []
    for controller in ("cenbc", "decbc"):
        for sigma_a, sigma_o, walk in CLOSED_LOOP:
            both = [closed_loop(controller, sigma_a, sigma_o, walk, hidden, Path(a.work)) for hidden in (False, True)]
            report["closed_loop"].append({"controller": controller, "sigma_a": sigma_a, "sigma_o": sigma_o, "walk": walk,
                                          "seen": both[0], "hidden": both[1]})
            cell = {k: " / ".join(f"{r[k]:.{d}f}" for r in both) for k, d in
                    (("mean_amplitude", 3), ("unexpected_collisions", 1), ("path_length", 1), ("success", 2))}
            lines.append(f"| {controller} | {sigma_a:g} | {sigma_o:g} | {walk:g} | {cell['mean_amplitude']} | "
                         f"{cell['unexpected_collisions']} | {cell['path_length']} | {cell['success']} |")
    out = Path(a.out)
    write_text_atomic(out / "amplitude-preference.json", json.dumps(report, indent=1))
    write_text_atomic(out / "amplitude-preference.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
