"""The ``pgm-snake`` command line.

``pgm-snake verify`` prints the table of the thesis's Markov properties (and writes it as
Markdown with ``--markdown``); ``pgm-snake check MODEL CLAIM`` checks one claim on a thesis
model; ``pgm-snake models`` lists the models; ``pgm-snake simulate`` runs the open-loop
serpenoid gait in the MuJoCo simulation and writes a run folder with metrics and plots;
``pgm-snake run`` runs a controller (CenBC, DecBC, DisBC or a baseline) in closed loop;
``pgm-snake compare`` compares controllers over seeds; ``pgm-snake reproduce NAME`` reproduces
one of the thesis's comparisons into ``docs/results/``; ``pgm-snake train`` trains a coach-based
RL agent (CCRL) or the agent alone (MFRL).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pgm_snake.files import write_text_atomic
from pgm_snake.runs import (
    check_output_file,
    check_output_folder,
    deferred_signals,
    interruptible,
    open_run_folder,
    safe_name,
    scene_label,
)

__all__ = ["main", "entry", "build_parser", "MAX_SEED", "WITNESS_SHOWN"]

#: seeds are unsigned 32-bit integers (what numpy, torch and MuJoCo all accept)
MAX_SEED = 2**32 - 1
#: steps of a witness path printed by ``check`` (the whole path is in ``--json``)
WITNESS_SHOWN = 12


def _times(text: str) -> range:
    try:
        if ":" in text:
            a, b = (int(v) for v in text.split(":"))
        else:
            a = b = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a slice such as 1:6 or 3, got {text!r}") from None
    if a < 0 or b < a:
        raise argparse.ArgumentTypeError(f"expected 0 <= first <= last, got {text!r}")
    return range(a, b + 1)


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed, got {text!r}") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed is an integer in 0..{MAX_SEED}, got {text}")
    return value


def _positive(kind):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {kind.__name__}, got {text!r}") from None
        if not (value > 0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
        return value

    return parse


def build_parser() -> argparse.ArgumentParser:
    from models.zoo import READINGS, THESIS_MODELS

    parser = argparse.ArgumentParser(
        prog="pgm-snake", description="Probabilistic graphical models for snake-robot control: check the Markov "
        "properties of the thesis's models, run compiled Bayesian controllers in the MuJoCo simulation or on JAW-I, "
        "and reproduce the thesis's comparisons.",
        epilog="exit status: 0 done, 1 a claim that fails, 2 bad input, 3 the servo bus lost, 130 interrupted (SIGINT, SIGTERM)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("verify", help="check every Markov property the thesis's derivations use")
    p.add_argument("--model", action="append", choices=sorted(THESIS_MODELS), metavar="KEY",
                   help="only this thesis model (repeatable); see `pgm-snake models`")
    p.add_argument("--reading", choices=READINGS, action="append", help="only this reading (repeatable)")
    p.add_argument("--failing", action="store_true", help="print only the claims that fail")
    p.add_argument("--markdown", metavar="PATH", help="also write the table as Markdown to PATH")
    p.add_argument("--json", metavar="PATH", help="also write the rows as JSON to PATH")

    p = sub.add_parser("derive", help="check a derivation step by step on a thesis model (numerically, with counterexamples)")
    p.add_argument("model", choices=sorted(THESIS_MODELS), metavar="MODEL", help="a thesis model key (pgm-snake models lists them)")
    p.add_argument("file", help="the derivation: one step per line, '=' or '∝' (or ∝_{vars}) between them, '#' notes")
    p.add_argument("--reading", choices=["figure", "derivation"], default="derivation")
    p.add_argument("--t", type=int, default=None, help="the slice t stands for (default 1)")
    p.add_argument("--draws", type=_positive(int), default=3, help="random distributions per step (default 3)")

    p = sub.add_parser("check", help="check one claim on a thesis model")
    p.add_argument("model", choices=sorted(THESIS_MODELS), metavar="MODEL", help="a thesis model key")
    p.add_argument("claim", help="e.g. 'p(X[t+1] | X[0:t]) = p(X[t+1] | X[t])'")
    p.add_argument("--reading", choices=READINGS, default="derivation")
    p.add_argument("--times", type=_times, default=range(1, 7), help="values of t, e.g. 1:6 (default)")
    p.add_argument("--json", metavar="PATH", help="also write the result as JSON to PATH (with the whole witness path)")

    sub.add_parser("models", help="list the thesis's models")

    from robots.sim import PRESETS, scene_names
    from robots.sim.env import STATE_FRAMES

    p = sub.add_parser("simulate", help="run the open-loop serpenoid gait in the MuJoCo simulation")
    p.add_argument("--robot", choices=sorted(PRESETS), default="acm-r5")
    p.add_argument("--scene", default="peg-array", help=f"a shipped scene ({', '.join(scene_names())}) or a JSON file")
    p.add_argument("--seconds", type=_positive(float), default=20.0, help="simulated time (s)")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--amplitude", type=float, default=0.6, help="serpenoid amplitude (rad)")
    p.add_argument("--offset", type=float, default=0.0, help="serpenoid offset (rad); positive turns clockwise")
    p.add_argument("--omega", type=_positive(float), default=math.pi, help="temporal frequency (rad/s)")
    p.add_argument("--out", default=None, help="run folder (default runs/<scene>-<robot>-seed<seed>)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--video", action="store_true", help="also write video.gif from the overhead camera (needs OpenGL)")

    from pgm_snake.controllers import CONTROLLERS, DEFAULT_PARTICLES

    names = ", ".join(CONTROLLERS)
    p = sub.add_parser("run", help="run a controller in closed loop and write a run folder",
                       description="Run a controller (" + "; ".join(f"{k}: {v}" for k, v in CONTROLLERS.items()) + ").")
    p.add_argument("--controller", type=_controller, default="decbc", help=f"one of {names} (default decbc)")
    p.add_argument("--robot", choices=sorted(PRESETS), default="acm-r5")
    p.add_argument("--scene", default="peg-array", help=f"a shipped scene ({', '.join(scene_names())}) or a JSON file")
    p.add_argument("--particles", type=_positive(int), default=None,
                   help="samples (default: the thesis's, " + ", ".join(f"{k} {v}" for k, v in DEFAULT_PARTICLES.items()) + ")")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--seconds", type=_positive(float), default=None, help="simulated time limit (default: the scene's)")
    p.add_argument("--param", action="append", type=_param, default=[], metavar="NAME=VALUE",
                   help="override a density parameter, e.g. sigma_a=0.3 (repeatable)")
    p.add_argument("--out", default=None, help="run folder (default runs/<controller>-<scene>-<robot>-seed<seed>)")
    p.add_argument("--fused", action="store_true",
                   help="cenbc, decbc: run the filter's fused step (native C built at install; cenbc falls back to torch.compile)")
    p.add_argument("--near", choices=["current", "predicted"], default=None,
                   help="filters: look for the obstacles near the current or the predicted links (default: predicted)")
    p.add_argument("--reflect", action=argparse.BooleanOptionalAction, default=None,
                   help="filters: keep the particles inside the gait's range (default: on; off with --fused)")
    p.add_argument("--anchor", choices=["head", "centroid"], default=None,
                   help="BF, PFC, CenBC, DecBC: the kinematic model moves the head or the body's centroid (default: centroid)")
    p.add_argument("--gains", choices=["nominal", "measured"], default=None,
                   help="filters: the kinematic model's speed and turn gains, nominal (default) or measured on the "
                        "simulation (docs/results/gait-calibration.md)")
    p.add_argument("--shared-amplitude", action="store_true", default=None,
                   help="CenBC, DecBC: one amplitude increment per particle for every joint (default: one per joint)")
    p.add_argument("--follow", action="store_true", default=None,
                   help="BF, PFC: predict the body as the followers will move, each joint taking the head's new shape "
                        "its lag later (default: every joint at once, the thesis's; docs/results/pfc-follow.md)")
    p.add_argument("--attraction-point", choices=["head", "centroid"], default=None,
                   help="CenBC, DecBC: the target attraction (3.13) on the predicted head (default) or the body's centroid")
    p.add_argument("--target-prediction", choices=["body", "anchored", "local"], default=None,
                   help="DisBC: the head a link's target term attracts: the body's if every joint took the link's state, "
                        "head-anchored (default), that body's as the kinematic model's anchor places it (anchored), or the "
                        "link's own local prediction")
    p.add_argument("--sweep", type=int, default=None, metavar="S",
                   help="filters: score the obstacles on the body predicted at S instants over the horizon "
                        "(docs/results/sweep-closed-loop.md; 1 with --fused)")
    p.add_argument("--clearance", choices=["centre", "surface"], default=None,
                   help="filters: the obstacle factors' gaps from the links' centres (default) or their surface, every "
                        "obstacle grown by the robot's capsule radius (docs/results/link-clearance.md)")
    p.add_argument("--sense-walls", action=argparse.BooleanOptionalAction, default=None,
                   help="the simulation senses the scene's walls as obstacles too, each as its nearest point to every link "
                        "(default: on; docs/results/swept-corridor-walls.md)")
    p.add_argument("--policy", default=None, metavar="RUN_FOLDER", help="--controller policy: the run folder of pgm-snake train")
    p.add_argument("--densities", default=None, metavar="NAME",
                   help="cenbc, decbc, disbc: learned densities, 'thesis', 'thesis-image' or 'thesis-stimulus' (shipped) or a folder of pgm-snake fit-density")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    hw = p.add_argument_group("the JAW-I robot (with --robot jaw-i)")
    hw.add_argument("--port", default=None, help="serial port of the servo bus, e.g. /dev/ttyUSB0: run on the robot")
    hw.add_argument("--emulate", action="store_true", help="run on the bus emulator (hardware in the loop, no robot needed)")
    hw.add_argument("--baud", type=_positive(int), default=57600, help="bus baud rate (default 57600)")
    hw.add_argument("--calibration", default=None, help="joint calibration JSON (offsets_deg, signs)")
    hw.add_argument("--camera", default=None, help="overhead camera: a device index or a video file")
    hw.add_argument("--homography", default=None, help="3x3 pixel-to-floor homography (text file, numpy.loadtxt) for --camera")

    p = sub.add_parser("emulate", help="start the JAW-I bus emulator on a pseudo-terminal and print its port")
    p.add_argument("robot", choices=["jaw-i"], help="the robot to emulate")
    p.add_argument("--scene", default="desk", help="the simulated scene that drives the servos (default desk)")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--seconds", type=_positive(float), default=None, help="stop after this long (default: until Ctrl-C)")
    for fault in ("drop", "corrupt", "late"):
        p.add_argument(f"--{fault}", type=_probability, default=0.0, help=f"probability of a {fault} fault per instruction")
    p.add_argument("--dead", type=int, action="append", default=[], metavar="ID", help="a servo that never answers (repeatable)")

    p = sub.add_parser("calibrate", help="JAW-I: record the joint offsets while the robot lies straight")
    p.add_argument("robot", choices=["jaw-i"], help="the robot to calibrate")
    p.add_argument("--port", required=True, help="serial port of the servo bus, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=_positive(int), default=57600)
    p.add_argument("--out", default="jaw_i_calibration.json", help="where to write the calibration (default jaw_i_calibration.json)")

    p = sub.add_parser("compare", help="compare controllers over seeds: a table with 95 %% confidence intervals")
    p.add_argument("--controllers", type=_controllers, default=["bf", "pfc", "scc", "cenbc", "decbc", "disbc"],
                   help=f"comma-separated, from {names} (default bf,pfc,scc,cenbc,decbc,disbc)")
    p.add_argument("--robot", choices=sorted(PRESETS), default="acm-r5")
    p.add_argument("--scene", default="peg-array", help=f"a shipped scene ({', '.join(scene_names())}) or a JSON file")
    p.add_argument("--seeds", type=_positive(int), default=10, help="seeds 0..N-1 (default 10)")
    p.add_argument("--particles", type=_positive(int), default=None, help="samples for every filter (default: the thesis's)")
    p.add_argument("--seconds", type=_positive(float), default=None, help="simulated time limit (default: the scene's)")
    p.add_argument("--jobs", type=_positive(int), default=1, help="runs in parallel processes (default 1)")
    p.add_argument("--engine", choices=["local", "ray"], default="local",
                   help="local processes (default) or Ray tasks on RAY_ADDRESS's cluster or a local Ray ([cluster] extra)")
    p.add_argument("--out", default=None, help="folder for runs.json, summary.json, table.md (default runs/compare-<scene>)")
    p.add_argument("--param", action="append", type=_param, default=[], metavar="NAME=VALUE",
                   help="every filter controller with this density parameter, e.g. weight_r=10 (repeatable)")
    p.add_argument("--ablate", action="store_true",
                   help="also run every controller with the obstacles hidden from it, and report collisions seen / hidden")
    p.add_argument("--near", choices=["current", "predicted"], default=None,
                   help="where the filters look for the obstacles near a link: around the current links or the predicted ones "
                        "(the default; current with --fused)")
    p.add_argument("--reflect", action=argparse.BooleanOptionalAction, default=None,
                   help="keep the filters' particles inside the gait's range, a reflected random walk (default: on; "
                        "off with --fused and for the coach)")
    p.add_argument("--stimulus-link", choices=["first", "nearest"], default=None,
                   help="DecBC: the MNSF's object-link stimulus on each group's first link or on each particle's link "
                        "nearest the object (Fig. 4.5; DecBC's default)")
    p.add_argument("--object-combine", choices=["sum", "product"], default=None,
                   help="DecBC: the MNSF sums over a group's objects, (4.13), or multiplies their factors (the default, "
                        "docs/results/object-combine.md; sum with --fused)")
    p.add_argument("--propagation-ratio", choices=["density", "kernel"], default=None,
                   help="DecBC: the MNSF's propagation ratio (4.15) as two normalised Gaussians or their exponents only, "
                        "which cannot reward nearness (the default, docs/results/mnsf-propagation.md; density with --fused)")
    p.add_argument("--obstacle-prediction", choices=["local", "body", "conditional", "conditional-share", "conditional-amplitude"], default=None,
                   help="DisBC: score a link's obstacles on its own straight prediction (default), on its place in the "
                        "body predicted from its state (docs/results/disbc-obstacle-prediction.md), or on the whole body "
                        "predicted with the other joints at their estimates (conditional; conditional-share: a 1/J share of it per link; "
                        "conditional-amplitude: the link's amplitude alone; "
                        "docs/results/disbc-conditional.md)")
    p.add_argument("--anchor", choices=["head", "centroid"], default=None,
                   help="BF, PFC, CenBC, DecBC: the kinematic model moves the head or the body's centroid (the default; "
                        "head with --fused) along the direction of travel (docs/results/anchor-closed-loop.md)")
    p.add_argument("--gains", choices=["nominal", "measured"], default=None,
                   help="the filters' kinematic model: nominal speed and turn gains (default) or those measured on the "
                        "simulation (docs/results/gait-calibration.md, speed-model-closed-loop.md)")
    p.add_argument("--shared-amplitude", action="store_true", default=None,
                   help="CenBC, DecBC: one amplitude increment per particle for every joint (default: one per joint; "
                        "BF, PFC and DisBC run without it)")
    p.add_argument("--follow", action="store_true", default=None,
                   help="BF, PFC: predict the body as the followers will move (default: every joint at once; "
                        "the other controllers run without it; docs/results/pfc-follow.md)")
    p.add_argument("--attraction-point", choices=["head", "centroid"], default=None,
                   help="CenBC, DecBC: the target attraction (3.13) on the predicted head (default) or the body's centroid "
                        "(BF, PFC and DisBC run without it)")
    p.add_argument("--target-prediction", choices=["body", "anchored", "local"], default=None,
                   help="DisBC: the head a link's target term attracts: the body's if every joint took the link's state, "
                        "head-anchored (default), that body's as the kinematic model's anchor places it (anchored), or the "
                        "link's own local prediction")
    p.add_argument("--sweep", type=int, default=None, metavar="S",
                   help="the filters score the obstacles on the body predicted at S instants over the horizon "
                        "(default: 4 for CenBC and DecBC, 1 for the others and with --fused; docs/results/sweep-closed-loop.md)")
    p.add_argument("--clearance", choices=["centre", "surface"], default=None,
                   help="the filters' obstacle gaps from the links' centres (default) or their surface, every obstacle "
                        "grown by the robot's capsule radius (docs/results/link-clearance.md)")
    p.add_argument("--sense-walls", action=argparse.BooleanOptionalAction, default=None,
                   help="sense the scene's walls as obstacles too, for every controller (default: on; "
                        "docs/results/swept-corridor-walls.md)")
    p.add_argument("--policy", default=None, metavar="RUN_FOLDER", help="the policy controller's run folder (pgm-snake train)")
    p.add_argument("--densities", default=None, metavar="NAME",
                   help="the Bayesian controllers with learned densities: 'thesis', 'thesis-image' or 'thesis-stimulus' (shipped) "
                        "or a folder of pgm-snake fit-density")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser("train", help="train coach-based RL agents (CCRL, DCRL) or their baselines (MFRL, DLDC) with A2C",
                       description="One training seed per run. The run folder holds config.json, curve.csv, evaluations.csv, "
                                   "learning_curve.png, metrics.json and policy.zip; a checkpoint is kept, and the same command "
                                   "resumes an interrupted run.")
    p.add_argument("--method", choices=["ccrl", "mfrl", "dcrl", "dldc"], default="ccrl",
                   help="ccrl: A2C with the coach; mfrl: A2C alone; dcrl: one A2C policy shared by the links with the "
                        "per-link coaches; dldc: that policy without a coach")
    p.add_argument("--robot", choices=sorted(PRESETS), default="acm-r5")
    p.add_argument("--scene", default="train-1", help=f"a training scene ({', '.join(n for n in scene_names() if n.startswith('train'))}) or a JSON file")
    p.add_argument("--episodes", type=_positive(int), default=300, help="training episodes at most (default 300)")
    p.add_argument("--seed", type=_seed, default=0, help="the training seed (default 0)")
    p.add_argument("--modulation", type=_non_negative, default=1.0, help="the coach's k of (6.8) (default 1; 0: the coach alone)")
    p.add_argument("--schedule", choices=["always", "alternate"], default=None,
                   help="CCRL, DCRL: coach every episode, or every other one (default alternate, Sections 6.3.2, 7.3.3)")
    p.add_argument("--particles", type=_positive(int), default=100, help="the coach filter's particles (default 100)")
    p.add_argument("--credit", choices=["agent", "realised"], default="agent",
                   help="CCRL: credit a coached step with the agent's sampled action (default) or the coach's realised increment")
    p.add_argument("--observe-coach", action="store_true",
                   help="CCRL, DCRL: the agent's state says whether the episode is coached (docs/results/coach-rl-convergence-observed.md)")
    p.add_argument("--imitation", type=_non_negative, default=0.0,
                   help="CCRL, DCRL, beyond the thesis: the weight of an imitation term on the coach's realised actions at the "
                        "coached steps (default 0: the thesis's CCRL; docs/results/coach-rl-convergence-imitation1.md)")
    p.add_argument("--imitate", choices=["coached", "all"], default="coached",
                   help="with --imitation: learn from the coached steps only (default), or from all: the coach also watches "
                        "the uncoached episodes and labels their steps with what it would have done (DAgger)")
    p.add_argument("--imitation-batch", type=_positive(int), default=None, metavar="N",
                   help="with --imitation: each imitation step fits N steps drawn from every step labelled so far (DAgger's "
                        "aggregated dataset) instead of the rollout's own (default)")
    p.add_argument("--label-deadband", type=_non_negative, default=None, metavar="RAD",
                   help="CCRL, DCRL: label a coach's step with the direction of its change of the shape, keep only within RAD "
                        "(default: the action nearest to the change)")
    p.add_argument("--coach-settings", choices=["plain", "defaults", "controller"], default="plain",
                   help="CCRL, DCRL: the coach's interaction settings, the coach RL tables' plain ones (default), the "
                        "controllers' defaults (the reflected walk, the centroid anchor, the near set from the predicted links), "
                        "or the defaults of the controller the coach is (CenBC's own: its obstacle factors scored along the "
                        "horizon; per link DisBC's)")
    p.add_argument("--reward", choices=["route", "progress"], default="route",
                   help="DCRL, DLDC: the per-link reward, (7.14) with its route planning (default) or DLDC's own forward "
                        "progression (Sartoretti et al., 2019)")
    p.add_argument("--state-frame", choices=STATE_FRAMES, default="head",
                   help="CCRL, MFRL: measure the agent's state (6.1) and its obstacle reward from the head link (default) or "
                        "from the whole body (the obstacle nearest any link; Section 7.1.2's reading of CCRL's state), or from the head "
                        "with the obstacle nearest any link (body-obstacle)")
    p.add_argument("--hidden", type=_positive(int), default=64, help="units per hidden layer of actor and critic (default 64)")
    p.add_argument("--update", choices=["sb3", "stable"], default="sb3",
                   help="the A2C update: SB3's defaults (5 steps, no GAE; default) or 'stable' (16 steps, GAE lambda 0.95, "
                        "normalised advantages)")
    p.add_argument("--max-steps", type=_positive(int), default=150, help="decisions per episode (0.1 s each; default 150)")
    p.add_argument("--joints", type=_positive(int), default=None, help="the robot's joints (default: the preset's; e.g. 5-12 for Fig. 7.7)")
    p.add_argument("--engine", choices=["sb3", "rllib"], default="sb3",
                   help="sb3: Stable-Baselines3's A2C (default); rllib: Ray RLlib's APPO for DCRL and DLDC, on the cluster "
                        "RAY_ADDRESS names or a local Ray (pip install 'pgm-snake[rllib]')")
    p.add_argument("--iterations", type=_positive(int), default=20, help="--engine rllib: training iterations (default 20)")
    p.add_argument("--env-runners", type=int, default=0,
                   help="--engine rllib: sampling actors, one core each (default 0: sample in the driver)")
    p.add_argument("--keep-going", action="store_true", help="train the whole budget, not only until convergence")
    p.add_argument("--imitation-until", choices=["end", "convergence"], default="end",
                   help="with --imitation and --keep-going: the imitation term trains to the end (default) or stops at convergence")
    p.add_argument("--fresh", action="store_true", help="start over even if --out holds an interrupted run of this config")
    p.add_argument("--out", default=None, help="the run folder (default runs/train-METHOD-SCENE-seedSEED)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    from pgm_snake.reproduce import EXPERIMENTS

    training = {"table-6.1": "episodes to convergence, CCRL against MFRL (issue 13; pgm_snake/rl/experiment.py)",
                "table-7.1": "episodes to convergence, DCRL and DLDC beside CCRL and MFRL (the per-link methods of chapter 7)",
                "table-6.2": "routing time and collisions of the trained CCRL and MFRL policies on peg-array (trains them first where "
                             "--runs lacks them)",
                "table-7.2": "routing time and collisions of the trained DCRL, DLDC, CCRL and MFRL policies on peg-array",
                "fig-7.7": "training compute per episode of DCRL and CCRL on snakes of 5-12 joints (--seconds: not used; "
                           "--seeds: the training episodes per setting, default 20)"}
    p = sub.add_parser("reproduce", help="reproduce one of the thesis's comparisons into docs/results/",
                       description="Experiments: " + "; ".join([*(f"{k}: {e.title}" for k, e in EXPERIMENTS.items()),
                                                                 *(f"{k}: {v}" for k, v in training.items())]))
    experiment_names = sorted([*EXPERIMENTS, *training])
    p.add_argument("name", choices=experiment_names, metavar="NAME", help=", ".join(experiment_names))
    p.add_argument("--seeds", type=_positive(int), default=None, help="seeds per setting (default: the experiment's)")
    p.add_argument("--seconds", type=_positive(float), default=None, help="simulated time limit per run")
    p.add_argument("--jobs", type=_positive(int), default=1, help="runs in parallel processes (default 1)")
    p.add_argument("--engine", choices=["local", "ray"], default="local",
                   help="local processes (default) or Ray tasks on RAY_ADDRESS's cluster or a local Ray ([cluster] extra)")
    p.add_argument("--out", default="docs/results", help="folder for NAME.md, NAME.json, NAME.png (default docs/results)")
    p.add_argument("--runs", default=None, metavar="DIR",
                   help="folder that keeps each finished run, to resume from (default runs/reproduce-NAME)")
    p.add_argument("--densities", default=None, metavar="NAME",
                   help="the Bayesian controllers with learned densities ('thesis', 'thesis-image', 'thesis-stimulus' or a folder); "
                        "writes NAME-densities-SET.*")
    p.add_argument("--param", action="append", type=_param, default=[], metavar="NAME=VALUE",
                   help="every controller with this density parameter, e.g. weight_r=10 (repeatable); writes NAME-PARAMVALUE.*")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser("collect", help="collect training data for the learned densities (closed-loop rollouts on a training scene)",
                       description="Each trial is one seed's rollout, written as trial-NNN.npz with a manifest.json; "
                                   "an interrupted collection resumes with the same command.")
    p.add_argument("--scene", default="train-2", help=f"a training scene ({', '.join(n for n in scene_names() if n.startswith('train'))}; default train-2)")
    p.add_argument("--trials", type=_positive(int), default=25, help="rollouts, seeds FIRST.. (default 25, as Fig. 4.4)")
    p.add_argument("--first-seed", type=_seed, default=0, help="the first trial's seed (default 0)")
    p.add_argument("--controller", type=_controller, default="cenbc", help="the controller that drives the rollouts (default cenbc)")
    p.add_argument("--robot", choices=sorted(PRESETS), default="acm-r5")
    p.add_argument("--seconds", type=_positive(float), default=None, help="simulated time per trial (default: the scene's)")
    p.add_argument("--explore", type=_non_negative, default=0.15,
                   help="std (rad) of the perturbation of the executed shapes, so the data cover the state space (default 0.15; 0: none)")
    p.add_argument("--images", nargs="+", choices=["lidar", "camera"], default=[],
                   help="also record these sensor images at every update (the image observation model's data; "
                        "the camera needs an OpenGL backend)")
    p.add_argument("--out", required=True, help="the data folder, e.g. data/train-2")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    from models.learned import LEARNED_KINDS
    from pgm_snake.learned_densities import FIT_KINDS

    p = sub.add_parser("fit-density", help="train a learned density (MC dropout or a Pyro BNN) on collected data",
                       description="Kinds: " + "; ".join(f"{k}: {v['what']}" for k, v in LEARNED_KINDS.items())
                                   + "; object-link: the object-link stimulus (4.15), the probability that a link at a posture "
                                     "(bearing, gap) to an obstacle touches it (a Bernoulli BNN on the collected contacts)"
                                   + "; image-observation: the shape read off a sensor image by a convolutional BNN (4.2.4; "
                                     "data collected with --images)"
                                   + ". Writes moments.pt, network.pt, curve.csv, learning_curve.png, calibration.png and "
                                     "manifest.json (with held-out scores beside the analytic stand-in's).")
    p.add_argument("kind", choices=sorted(FIT_KINDS), metavar="KIND", help=", ".join(sorted(FIT_KINDS)))
    p.add_argument("--data", required=True, nargs="+",
                   help="a folder pgm-snake collect wrote, or several (of one robot, e.g. several training scenes) to pool")
    p.add_argument("--out", required=True, help="the density's folder, e.g. densities/mine/observation")
    p.add_argument("--variant", choices=["dropout", "pyro"], default="dropout", help="MC dropout (default) or a Pyro BNN (SVI)")
    p.add_argument("--hidden", type=_positive(int), default=256, help="units in each of the two hidden layers (default 256, as the thesis)")
    p.add_argument("--epochs", type=_positive(int), default=None,
                   help="training epochs per candidate (default 40; image-observation 15)")
    p.add_argument("--image", choices=["lidar", "camera"], default="lidar", help="image-observation: which sensor image (default lidar)")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _controller(text: str) -> str:
    from pgm_snake.controllers import CONTROLLERS

    if text not in CONTROLLERS:
        import difflib

        close = difflib.get_close_matches(text, CONTROLLERS, n=1)
        raise argparse.ArgumentTypeError(f"unknown controller {text!r}; choose one of {', '.join(CONTROLLERS)}"
                                         + (f" (did you mean {close[0]!r}?)" if close else ""))
    return text


def _non_negative(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


def _probability(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a probability, got {text!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability in [0, 1], got {text!r}")
    return v


def _controllers(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected a comma-separated list of controllers")
    return [_controller(n) for n in names]


def _param(text: str) -> tuple[str, float]:
    from models.densities import check_density_params

    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        v = float(value)
    except ValueError:
        v = value  # type: ignore[assignment]  # named in the error below
    try:
        return name, check_density_params({name: v})[name]
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _cmd_verify(args: argparse.Namespace) -> int:
    from models.zoo import READINGS, decompositions, verify
    from models.zoo.derivations import to_markdown, to_text

    for option, path in (("--markdown", args.markdown), ("--json", args.json)):
        if path:
            check_output_file(path, option)  # before the table is computed and printed
    rows = verify(keys=args.model, readings=tuple(args.reading or READINGS))
    shown = [r for r in rows if not r.holds] if args.failing else rows
    print(to_text(shown, of=rows))
    if args.markdown:
        from models.zoo.chains import check_chains

        path = write_text_atomic(args.markdown, to_markdown(rows, decompositions() if not args.model else (),
                                                            check_chains() if not args.model else ()))
        print(f"wrote {path}")
    if args.json:
        payload = [
            {"equation": r.equation, "claim": r.claim, "model": r.model, "figure": r.figure,
             "reading": r.reading, "holds": r.holds, "fails_at": r.fails_at, "witness": r.witness}
            for r in rows
        ]
        print(f"wrote {write_text_atomic(args.json, json.dumps(payload, indent=1))}")
    return 0


def _short_witness(text: str, shown: int = WITNESS_SHOWN) -> str:
    """A witness path of more than ``shown`` steps, as its first and last steps around a count."""
    path, sep, notes = text.partition("  (")
    parts = path.split(" ")  # node, edge, node, edge, ..., node
    steps = (len(parts) - 1) // 2
    if steps <= shown:
        return text
    half = shown // 2
    head, tail = parts[: 2 * half + 1], parts[-(2 * half + 1):]
    notes_text = f"  ({notes}" if sep else ""
    if len(notes_text) > 300:
        notes_text = notes_text[:300] + " ...)"
    return f"{' '.join(head)} ... [{steps - 2 * half} more steps] ... {' '.join(tail)}{notes_text}"


def _cmd_check(args: argparse.Namespace) -> int:
    from models.zoo import thesis_model

    if args.json:
        check_output_file(args.json, "--json")
    model = thesis_model(args.model, args.reading)
    result = model.check(args.claim, times=args.times)
    print(f"{model.name} ({args.reading} reading): {args.claim}")
    lines = str(result).split("\n")
    print("\n".join(_short_witness(line) if "witness" in line or " -> " in line or " -- " in line else line
                    for line in lines))
    if args.json:
        w = result.witness
        payload = {"model": model.name, "reading": args.reading, "claim": args.claim, "holds": result.holds,
                   "times": [args.times.start, args.times.stop - 1],
                   "fails_at": [dict(b) for b in result.failing],
                   "witness": None if w is None else {"path": list(w.path), "text": str(w)}}
        print(f"wrote {write_text_atomic(args.json, json.dumps(payload, indent=1))}")
    return 0 if result.holds else 1


def _cmd_derive(args: argparse.Namespace) -> int:
    from models.derivation import check_derivation
    from models.zoo import thesis_model

    path = Path(args.file)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise SystemExit(f"pgm-snake derive: cannot read {path}: {err.strerror or err}") from None
    model = thesis_model(args.model, args.reading)
    result = check_derivation(model, text, draws=args.draws, **({"t": args.t} if args.t is not None else {}))
    print(f"{model.name} ({args.reading} reading): {path}")
    print(result)
    return 0 if result.holds else 1


def _cmd_models(args: argparse.Namespace) -> int:
    from models.zoo import THESIS_MODELS

    for key, spec in THESIS_MODELS.items():
        print(f"{key:<16} {spec.figure:<15} {spec.description}")
    return 0


def _interrupted(command: str, stop: KeyboardInterrupt, folder: Path, what: str = "") -> int:
    signal_name = getattr(stop, "signal", "SIGINT")
    print(f"\npgm-snake {command}: {signal_name}: stopped{what}; partial run in {folder} (config.json says complete: false)",
          file=sys.stderr)
    return 130


def _cmd_simulate(args: argparse.Namespace) -> int:
    from pgm_snake.loop import control_steps
    from pgm_snake.simulate import GaitParams, GifRecorder, run_open_loop, write_run
    from robots.sim import SnakeSim
    from robots.sim.rendering import rendering_available

    sim = SnakeSim(args.robot, args.scene, seed=args.seed)
    try:
        control_steps(args.seconds, sim.control_period)
        folder = Path(args.out) if args.out else Path("runs") / safe_name(sim.scene.name, args.robot, f"seed{args.seed}")
        gait = GaitParams(args.amplitude, args.offset, args.omega)
        config = {"controller": "serpenoid (open loop)", "robot": args.robot, "scene": sim.scene.name, "seed": args.seed,
                  "seconds": args.seconds, "gait": {"amplitude": gait.amplitude, "offset": gait.offset, "omega": gait.omega}}
        open_run_folder(folder, config)
        recorder = None
        if args.video:
            ok, why = rendering_available()
            if ok:
                recorder = GifRecorder()
            else:
                print(f"no video: {why}", file=sys.stderr)
                config["video"] = f"not recorded: {why}"
        t0 = time.perf_counter()
        try:
            metrics = run_open_loop(sim, args.seconds, gait, progress=not args.no_progress, on_step=recorder)
            wall = time.perf_counter() - t0
            write_run(folder, sim, metrics, {**config, "wall_seconds": wall}, complete=True)
        except KeyboardInterrupt as stop:  # in the run or while its results are written
            with deferred_signals():
                from robots.sim.metrics import compute_metrics

                partial = (compute_metrics(sim.trajectory, sim.scene, omega=gait.omega, reference=False)
                           if sim.trajectory.steps() else None)
                write_run(folder, sim, partial, {**config, "interrupted_at": sim.time,
                                                 "stopped_by": getattr(stop, "signal", "SIGINT")}, complete=False, plots=False)
            return _interrupted("simulate", stop, folder, f" at t = {sim.time:.2f} s")
        if recorder is not None and recorder.frames:
            print(f"wrote {recorder.save(folder / 'video.gif', sim.control_period)}")
    finally:
        sim.close()
    m = metrics
    tt = "-" if m.time_to_target is None else f"{m.time_to_target:.2f} s"
    print(f"{sim.robot.name} on {sim.scene.name} (seed {args.seed}), serpenoid open loop, {m.duration:.1f} s simulated "
          f"in {wall:.2f} s ({m.duration / max(wall, 1e-9):.0f}x real time)")
    print(f"  success {m.success}; time to target {tt}; gait cycles {m.gait_cycles:.1f}; unexpected collisions {m.unexpected_collisions}")
    print(f"  path {m.path_length:.2f} m, head speed {m.mean_head_speed:.2f} m/s, RMSE to reference "
          f"{m.rmse_to_reference:.3f} m, energy {m.energy:.1f} J, peak torque {m.peak_abs_torque:.2f} N m")
    print(f"wrote {folder}/: {' '.join(sorted(p.name for p in Path(folder).iterdir() if p.is_file()))}")
    return 0


def _check_scene(scene: str) -> None:
    from robots.sim import load_scene

    load_scene(scene)  # raises SceneError naming the problem


def _cmd_run(args: argparse.Namespace) -> int:
    from pgm_snake.controllers import make_controller
    from pgm_snake.experiments import RunSpec, run_in_simulation

    if args.port or args.emulate:
        return _run_jaw_i(args)
    _check_scene(args.scene)
    particles = args.particles
    settings = {"fused": True} if args.fused else {}
    settings.update({k: v for k, v in (("near", args.near), ("reflect", args.reflect), ("anchor", args.anchor),
                                       ("gains", args.gains), ("sweep", args.sweep), ("clearance", args.clearance),
                                       ("shared_amplitude", args.shared_amplitude), ("follow", args.follow),
                                       ("attraction_point", args.attraction_point),
                                       ("target_prediction", args.target_prediction)) if v is not None})
    if args.densities is not None:
        settings["densities"] = args.densities
    if args.policy is not None or args.controller == "policy":
        settings["policy"] = args.policy
    spec = RunSpec(args.controller, args.scene, args.robot, args.seed, args.seconds, particles, dict(args.param), settings,
                   sense_walls=args.sense_walls is not False)
    folder = Path(args.out) if args.out else Path("runs") / spec.label()
    check_output_folder(folder)  # before the controller is compiled
    controller = make_controller(spec.controller, particles=particles, seed=args.seed, params=spec.params or None, **settings)
    try:
        m = run_in_simulation(spec, out=folder, progress=not args.no_progress, controller=controller)
    except KeyboardInterrupt as stop:
        return _interrupted("run", stop, folder)
    tt = "-" if m["time_to_target"] is None else f"{m['time_to_target']:.2f} s"
    print(f"{args.controller} on {args.scene} with {args.robot} (seed {args.seed}): {m['duration']:.1f} s simulated in "
          f"{m['wall_seconds']:.1f} s ({m['realtime_factor']:.1f}x real time)")
    print(f"  success {m['success']}; time to target {tt}; gait cycles {m['gait_cycles']:.1f}; "
          f"unexpected collisions {m['unexpected_collisions']}; path {m['path_length']:.2f} m")
    print(f"  compute {m['compute_ms_mean']:.3f} ms/step mean, {m['compute_ms_max']:.2f} ms max; late steps {m['late']}; "
          f"rejected commands {m['rejected']}; clamped {m['clamped']}")
    if "spread_input_obstacles_median" in m:  # how much the obstacle term moved the weights (issue 12)
        print(f"  factor spreads (nats, median over updates): target {m.get('spread_input_target_median', 0.0):.3g}, "
              f"obstacles {m['spread_input_obstacles_median']:.3g}")
    print(f"wrote {folder}/: {' '.join(sorted(p.name for p in Path(folder).iterdir() if p.is_file()))}")
    return 0


def _run_jaw_i(args: argparse.Namespace) -> int:
    from pgm_snake.controllers import make_controller
    from pgm_snake.hardware import run_on_robot
    from robots.jaw_i.robot import BusLost, JawI

    if args.robot != "jaw-i":
        print(f"pgm-snake run: --port and --emulate drive the JAW-I robot; use --robot jaw-i (got {args.robot})", file=sys.stderr)
        return 2
    if args.port and args.emulate:
        print("pgm-snake run: give either --port (the robot) or --emulate (the emulator), not both", file=sys.stderr)
        return 2
    if args.sense_walls is not None:
        print("pgm-snake run: --sense-walls is the simulation's sensing; the JAW-I's camera reports the obstacles it sees",
              file=sys.stderr)
        return 2
    folder = Path(args.out) if args.out else Path("runs") / safe_name(args.controller, "jaw-i",
                                                                      "emulated" if args.emulate else "robot", f"seed{args.seed}")
    check_output_folder(folder)
    controller = make_controller(args.controller, particles=args.particles, seed=args.seed, params=dict(args.param) or None,
                                 **({"fused": True} if args.fused else {}),
                                 **({"policy": args.policy} if args.policy is not None or args.controller == "policy" else {}))
    emulator, camera = None, None
    if args.emulate:
        from robots.jaw_i.emulator import BusEmulator

        scene = args.scene if args.scene != "peg-array" else "desk"
        emulator = BusEmulator(scene, seed=args.seed)
        camera = emulator.tracker()
        port = emulator.port
    else:
        port = args.port
        if args.camera is not None:
            import numpy as np

            from robots.jaw_i.camera import TagCamera, TagDetector

            if args.homography is None:
                print("pgm-snake run: --camera needs --homography (the pixel-to-floor calibration)", file=sys.stderr)
                return 2
            source = int(args.camera) if args.camera.isdigit() else args.camera
            camera = TagCamera(source, TagDetector(np.loadtxt(args.homography), n_links=7, link_length=0.075))
    config = {"controller": args.controller, "robot": "jaw-i", "port": port, "emulated": bool(emulator), "seed": args.seed,
              "calibration": args.calibration, "camera": args.camera}
    try:
        robot = JawI(port, baud=args.baud, camera=camera, calibration=args.calibration, pace=emulator is None)
        m = run_on_robot(robot, controller, args.seconds or 30.0, out=folder, progress=not args.no_progress, config=config)
    except KeyboardInterrupt as stop:
        return _interrupted("run", stop, folder, "; torque disabled")
    except BusLost as err:
        print(f"\npgm-snake run: the servo bus was lost: {err}\n  partial run in {folder} "
              "(config.json: complete false, stopped_by; metrics.json: safe_stops)", file=sys.stderr)
        return 3
    finally:
        if emulator is not None:
            emulator.close()
    print(f"{args.controller} on JAW-I ({'emulator' if emulator else port}): {m['steps']} steps, reached target "
          f"{m['reached_target']}; late {m['late']}, held {m['held']}, rejected {m['rejected']}, clamped {m['clamped']}")
    print(f"  bus: {m['bus_counts'] or 'no errors'}; safe stops {m['safe_stops']}")
    print(f"wrote {folder}/: config.json metrics.json log.npz joints.png")
    return 0


def _cmd_emulate(args: argparse.Namespace) -> int:
    from robots.jaw_i.emulator import BusEmulator, Faults

    faults = Faults(drop=args.drop, corrupt=args.corrupt, late=args.late, dead=set(args.dead))
    with BusEmulator(args.scene, seed=args.seed, clock="realtime", faults=faults) as emu:
        print(f"JAW-I bus emulator: six XL430-W250 servos (IDs 1-6, 57600 baud) on {emu.port}", flush=True)
        print(f"  try: pgm-snake run --robot jaw-i --port {emu.port} --controller serpenoid   (Ctrl-C stops)", flush=True)
        t0 = time.monotonic()
        try:
            while args.seconds is None or time.monotonic() - t0 < args.seconds:
                time.sleep(0.1)
        except KeyboardInterrupt:
            pass
        print(f"stopped after {emu.steps} control periods; instructions {dict(emu.instructions)}; injected {dict(emu.injected)}")
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    import math

    from robots.jaw_i.robot import calibrate_straight

    check_output_file(args.out, "--out")
    cal = calibrate_straight(args.port, args.baud)
    path = cal.save(args.out)
    print("joint offsets (deg): " + ", ".join(f"{math.degrees(o):+.2f}" for o in cal.offsets))
    print(f"wrote {path}; use it with pgm-snake run --robot jaw-i --port {args.port} --calibration {path}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from pgm_snake.experiments import compare, format_table

    _check_scene(args.scene)
    folder = Path(args.out) if args.out else Path("runs") / safe_name("compare", scene_label(args.scene))
    check_output_folder(folder)
    try:
        _, rows = compare(args.controllers, args.scene, args.seeds, args.robot, args.particles, args.seconds, args.jobs, folder,
                          progress=not args.no_progress, engine=args.engine, ablate=args.ablate,
                          settings={**({"near": args.near} if args.near else {}),
                                    **({"reflect": args.reflect} if args.reflect is not None else {}),
                                    **({"stimulus_link": args.stimulus_link} if args.stimulus_link else {}),
                                    **({"object_combine": args.object_combine} if args.object_combine else {}),
                                    **({"propagation_ratio": args.propagation_ratio} if args.propagation_ratio else {}),
                                    **({"obstacle_prediction": args.obstacle_prediction} if args.obstacle_prediction else {}),
                                    **({"anchor": args.anchor} if args.anchor else {}),
                                    **({"gains": args.gains} if args.gains else {}),
                                    **({"shared_amplitude": True} if args.shared_amplitude else {}),
                                    **({"follow": True} if args.follow else {}),
                                    **({"attraction_point": args.attraction_point} if args.attraction_point else {}),
                                    **({"target_prediction": args.target_prediction} if args.target_prediction else {}),
                                    **({"sweep": args.sweep} if args.sweep is not None else {}),
                                    **({"clearance": args.clearance} if args.clearance else {})} or None,
                          policy=args.policy, densities=args.densities, params=dict(args.param), sense_walls=args.sense_walls is not False)
    except KeyboardInterrupt as stop:
        print(f"\npgm-snake compare: {stop}", file=sys.stderr)
        return 130
    print(f"{', '.join(args.controllers)} on {args.scene} with {args.robot}, {args.seeds} seeds (mean ± 95 % CI)")
    print(format_table(rows, markdown=False))
    if args.ablate:
        from pgm_snake.experiments import format_ablation

        print("\nobstacle ablation (the controllers with the obstacles hidden from them):")
        print(format_ablation(rows))
    print(f"wrote {folder}/: table.md summary.json runs.json, and each run in runs/")
    return 0


def _training_experiments() -> dict[str, tuple[str, Any]]:
    """The experiments that train agents: name -> (the options they take, the run)."""
    from pgm_snake.rl import experiment as rx

    def runs(a: argparse.Namespace, default: str = "runs/coach-rl") -> str:
        return a.runs or default

    return {
        "table-6.1": ("trains agents: it takes --seeds, --jobs, --out and --runs", lambda a: rx.convergence_experiment(
            ("mfrl", "ccrl"), seeds=a.seeds or 10, jobs=a.jobs, runs=runs(a), out=a.out, echo=not a.no_progress)),
        "table-7.1": ("trains agents: it takes --seeds, --jobs, --out and --runs", lambda a: rx.convergence_experiment(
            ("ccrl", "mfrl", "dcrl", "dldc"), seeds=a.seeds or 10, jobs=a.jobs, runs=runs(a), out=a.out, echo=not a.no_progress)),
        "table-6.2": ("runs trained policies: it takes --seeds (training seeds), --jobs, --out and --runs",
                      lambda a: rx.routing_experiment(training_seeds=a.seeds or 10, jobs=a.jobs, runs=runs(a), out=a.out,
                                                      echo=not a.no_progress)),
        "table-7.2": ("runs trained policies: it takes --seeds (training seeds), --jobs, --out and --runs",
                      lambda a: rx.routing_experiment(rx.TABLE_7_2, training_seeds=a.seeds or 10, jobs=a.jobs, runs=runs(a),
                                                      out=a.out, echo=not a.no_progress, name="table-7.2")),
        "fig-7.7": ("trains agents: it takes --seeds (episodes per setting), --jobs, --out and --runs",
                    lambda a: rx.link_scaling_experiment(episodes=a.seeds or 20, jobs=a.jobs, runs=runs(a, "runs/coach-rl-links"),
                                                         out=a.out)),
    }


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from pgm_snake.reproduce import reproduce

    training = _training_experiments().get(args.name)
    if training is not None:
        takes, run = training
        if args.seconds is not None or args.engine != "local" or args.densities is not None or args.param:
            raise ValueError(f"{args.name} {takes}")
        paths = run(args)
        print(Path(paths[0]).read_text())
        print("wrote " + ", ".join(str(p) for p in paths))
        return 0
    try:
        paths = reproduce(args.name, out=args.out, seeds=args.seeds, seconds=args.seconds, jobs=args.jobs,
                          progress=not args.no_progress, store=args.runs, engine=args.engine, densities=args.densities,
                          params=dict(args.param))
    except KeyboardInterrupt as stop:
        print(f"\npgm-snake reproduce: {stop}", file=sys.stderr)
        return 130
    print(Path(paths[0]).read_text())
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def _cmd_collect(args: argparse.Namespace) -> int:
    from pgm_snake.density_data import collect

    _check_scene(args.scene)
    m = collect(args.scene, args.trials, args.out, controller=args.controller, robot=args.robot, seconds=args.seconds,
                first_seed=args.first_seed, progress=not args.no_progress, explore=args.explore, images=tuple(args.images))
    print(f"{len(m['trials'])} trials of {args.controller} on {args.scene} ({m['samples']} updates) in {args.out}/")
    return 0


def _cmd_fit_density(args: argparse.Namespace) -> int:
    from pgm_snake.learned_densities import fit_density

    extra = {"image": args.image} if args.kind == "image-observation" else {}
    m = fit_density(args.kind, args.data if len(args.data) > 1 else args.data[0], args.out, args.variant, hidden=(args.hidden, args.hidden), epochs=args.epochs,
                    seed=args.seed, progress=not args.no_progress, **extra)
    s = m["scores"]
    print(f"{args.kind} ({args.variant}): held-out log-likelihood {s['learned']['log_lik']:.3f} per sample against the "
          f"analytic stand-in's {s['analytic']['log_lik']:.3f}; 95 % intervals cover {100 * s['learned']['coverage_95']:.1f} %")
    files = "image-model.pt" if args.kind == "image-observation" else "moments.pt network.pt"
    print(f"wrote {args.out}/: manifest.json {files} curve.csv learning_curve.png calibration.png")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from pgm_snake.rl import TrainConfig, train
    from pgm_snake.rl.training import UPDATES

    if args.method not in ("ccrl", "dcrl") and args.schedule is not None:
        raise ValueError(f"--schedule is CCRL's and DCRL's: {args.method.upper()} never coaches")
    config = TrainConfig(method=args.method, robot=args.robot, scene=args.scene, episodes=args.episodes, seed=args.seed,
                         modulation=args.modulation, schedule=args.schedule, credit=args.credit, observe_coach=args.observe_coach,
                         particles=args.particles, imitation=args.imitation, imitate=args.imitate, reward=args.reward,
                         imitation_batch=args.imitation_batch, label_deadband=args.label_deadband, hidden=args.hidden,
                         joints=args.joints, coach_settings=args.coach_settings, state_frame=args.state_frame,
                         max_steps=args.max_steps, stop_at_convergence=not args.keep_going,
                         imitation_until=args.imitation_until, **UPDATES[args.update])
    out = args.out or str(Path("runs") / safe_name("train", args.method, scene_label(args.scene), f"seed{args.seed}",
                                                   "rllib" if args.engine == "rllib" else ""))
    if args.engine == "rllib":
        from pgm_snake.rl.rllib import rllib_available, train_rllib

        if args.method not in ("dcrl", "dldc"):
            raise ValueError(f"--engine rllib trains the per-link methods (dcrl, dldc), not {args.method}")
        why = rllib_available()
        if why:
            raise ValueError(why)
        r = train_rllib(config, out, iterations=args.iterations, env_runners=args.env_runners, progress=not args.no_progress,
                        resume=not args.fresh)
        ret = "-" if r.return_mean is None else f"{r.return_mean:.2f}"
        conv = f"converged at episode {r.converged_at}" if r.converged_at is not None else "not converged"
        print(f"{args.method} on {args.scene} with RLlib APPO, seed {args.seed}: {r.iterations} iterations, {r.episodes} episodes, "
              f"mean return {ret}, {conv}, {r.seconds / 60:.1f} min")
        print(f"run folder: {r.folder} (curve.csv, evaluations.csv, learning_curve.png, metrics.json, rllib-checkpoint/)")
        if r.interrupted:
            print("interrupted: the checkpoint is saved; run the same command to resume", file=sys.stderr)
            return 130
        return 0
    result = train(config, out, progress=not args.no_progress, resume=not args.fresh)
    conv = f"converged at episode {result.converged_at}" if result.converged_at is not None else "not converged"
    print(f"{args.method} on {args.scene}, seed {args.seed}: {result.episodes} episodes, {conv}, {result.seconds / 60:.1f} min")
    print(f"run folder: {result.folder} (curve.csv, evaluations.csv, learning_curve.png, metrics.json"
          f"{', policy.zip' if not result.interrupted else ''})")
    if result.interrupted:
        print("interrupted: the checkpoint is saved; run the same command to resume", file=sys.stderr)
        return 130
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """The ``pgm-snake`` command; returns its exit status (0 done, 1 a claim that fails, 2 bad
    input, 3 the servo bus lost, 4 a worker process of a parallel job died, 130 interrupted by
    SIGINT or SIGTERM)."""
    command = "?"
    try:
        with interruptible():
            args = build_parser().parse_args(argv)
            command = args.command
            return _dispatch(args)
    except KeyboardInterrupt as stop:
        print(f"\npgm-snake {command}: {getattr(stop, 'signal', 'SIGINT')}: interrupted", file=sys.stderr)
        return 130


def _dispatch(args: argparse.Namespace) -> int:
    from models.errors import GraphError
    from pgm_snake.controllers import ControllerError
    from pgm_snake.processes import WorkerDied
    from robots.errors import RobotError

    commands = {"verify": _cmd_verify, "check": _cmd_check, "derive": _cmd_derive, "models": _cmd_models, "simulate": _cmd_simulate,
                "run": _cmd_run, "compare": _cmd_compare, "reproduce": _cmd_reproduce, "emulate": _cmd_emulate,
                "calibrate": _cmd_calibrate, "train": _cmd_train, "collect": _cmd_collect, "fit-density": _cmd_fit_density}
    try:
        return commands[args.command](args)
    except (RobotError, GraphError, ControllerError, ValueError) as err:
        print(f"pgm-snake {args.command}: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a file that cannot be written or read, named by the error
        print(f"pgm-snake {args.command}: {err.strerror or err}: {err.filename or ''}".rstrip(": "), file=sys.stderr)
        return 2
    except WorkerDied as err:  # a parallel job's worker process killed (out of memory, say)
        print(f"pgm-snake {args.command}: {err}", file=sys.stderr)
        return 4


def entry() -> None:
    """The console script: :func:`main`, and after an interrupt (status 130, the partial run already
    written and the robot closed) an exit that skips the interpreter's teardown of torch and
    MuJoCo, which takes most of a second."""
    code = main()
    if code == 130:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    entry()
