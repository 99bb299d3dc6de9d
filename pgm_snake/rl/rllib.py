"""The per-link shared policy (DCRL, DLDC; chapter 7) trained with Ray RLlib, for users with a
cluster: the optional extra ``pip install 'pgm-snake[rllib]'``, ``pgm-snake train --engine rllib``.

RLlib dropped A2C and A3C; this trains their distributed successor APPO (asynchronous PPO with
IMPALA's V-trace correction) on the same multi-agent environment as
:func:`pgm_snake.rl.training.train`: :class:`~pgm_snake.rl.links.CoachedLinksEnv` (with DCRL's
per-link coaches, alternating as in Section 7.3.3, or without a coach for DLDC), through RLlib's
PettingZoo parallel wrapper. Every link agent maps to one policy, ``"link"``: the policy shared
by the links. Its network is RLlib's default MLP with two hidden layers of ``hidden`` units and
ReLU (Section 6.3.1's actor; RLlib's value head sits on its own branch of the same size). The
learning rate, discount and entropy weight are the run's :class:`~pgm_snake.rl.training.TrainConfig`'s.

Sampling runs in ``env_runners`` Ray actors (one core each; 0 samples in the driver), on the
cluster that ``RAY_ADDRESS`` names or on a local Ray. Each environment builds its own coach with
one torch thread.

The run folder: ``config.json`` (``"engine": "rllib"``), ``curve.csv`` (per training iteration:
episodes, mean episode return over RLlib's window, environment steps, seconds),
``evaluations.csv`` (the convergence checks, after every iteration), ``learning_curve.png``,
``metrics.json``, and ``rllib-checkpoint/`` (RLlib's
``Algorithm.save_to_path``, written beside the old one and swapped in every ``checkpoint_every``
iterations, at the end and on Ctrl-C, with ``state.json``); the same command resumes from it.
The trained link policy runs as a controller (:class:`pgm_snake.controllers.policy.PolicyController`
reads the folder). The convergence protocol's checks run after every iteration, not every 10
episodes: an iteration holds tens of episodes, so a converged episode count is known to the
iteration only.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from pgm_snake.files import write_figure_atomic, write_text_atomic
from pgm_snake.rl.training import EVAL_FIELDS, PER_LINK, TrainConfig, _converged_at, _csv, _eval_env, coach_defaults, coach_settings, evaluate_policy
from pgm_snake.runs import open_run_folder

__all__ = ["ENV_NAME", "POLICY", "RllibResult", "rllib_available", "make_links_env", "rllib_config", "train_rllib"]

#: the name the environment is registered under in RLlib, and the policy every link maps to
ENV_NAME, POLICY = "pgm_snake_links", "link"
CHECKPOINT = "rllib-checkpoint"
CURVE_FIELDS = ["iteration", "episodes", "return_mean", "env_steps", "seconds"]


@dataclass
class RllibResult:
    folder: Path
    iterations: int
    episodes: int
    env_steps: int
    return_mean: float | None
    seconds: float
    interrupted: bool = False
    converged_at: int | None = None  # the training episode at which the convergence protocol was met (with checks)


def rllib_available() -> str | None:
    """None where RLlib can be imported, else why not (the message names the extra)."""
    try:
        import ray.rllib  # noqa: F401
    except ImportError as err:
        return f"Ray RLlib is not installed ({err}); install the extra: pip install 'pgm-snake[rllib]'"
    return None


def make_links_env(env_config: dict[str, Any]):
    """RLlib's environment creator: the per-link environment of a :class:`TrainConfig` given as a
    dict (its fields), with DCRL's per-link coaches where the method has one."""
    import torch
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from pgm_snake.controllers import CoachController
    from pgm_snake.rl.links import CoachedLinksEnv

    torch.set_num_threads(1)  # one torch thread per rollout process
    config = TrainConfig(**{k: v for k, v in env_config.items() if k in TrainConfig.__dataclass_fields__})
    coach = (CoachController(config.modulation, coach_settings(config), per_link=True)
             if config.coach_schedule != "never" else None)
    env = config.links_env()
    return ParallelPettingZooEnv(CoachedLinksEnv(env, coach, config.coach_schedule, config.observe_coach))


def rllib_config(config: TrainConfig, env_runners: int = 0):
    """The APPO configuration of ``config`` (a per-link method) with ``env_runners`` sampling actors."""
    from ray.rllib.algorithms.appo import APPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    if config.method not in PER_LINK:
        raise ValueError(f"RLlib trains the per-link methods ({', '.join(PER_LINK)}); {config.method!r} is not one")
    if not (isinstance(env_runners, int) and not isinstance(env_runners, bool) and env_runners >= 0):
        raise ValueError(f"env_runners must be a whole number of sampling actors (0: sample in the driver), got {env_runners!r}")
    register_env(ENV_NAME, make_links_env)
    h = config.hidden
    return (APPOConfig()
            .environment(ENV_NAME, env_config=asdict(config))
            .framework("torch")
            .env_runners(num_env_runners=env_runners, rollout_fragment_length=config.n_steps * 4)
            .learners(num_learners=0)
            .training(lr=config.learning_rate, gamma=config.gamma, entropy_coeff=config.entropy)
            .multi_agent(policies={POLICY}, policy_mapping_fn=lambda agent_id, *args, **kwargs: POLICY)
            .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={
                POLICY: RLModuleSpec(model_config={"fcnet_hiddens": [h, h], "fcnet_activation": "relu"})}))
            .debugging(seed=config.seed))


def _swap_in_checkpoint(algo: Any, folder: Path, state: dict[str, Any]) -> None:
    """Save RLlib's checkpoint beside the current one and swap it in; then ``state.json``."""
    final, fresh, old = folder / CHECKPOINT, folder / f".{CHECKPOINT}.new", folder / f".{CHECKPOINT}.old"
    shutil.rmtree(fresh, ignore_errors=True)
    algo.save_to_path(str(fresh.resolve()))
    if final.exists():
        shutil.rmtree(old, ignore_errors=True)
        final.rename(old)
    fresh.rename(final)
    shutil.rmtree(old, ignore_errors=True)
    write_text_atomic(folder / "state.json", json.dumps(state, indent=1))


def _plot(folder: Path, curve: list[dict[str, Any]], evaluations: list[dict[str, Any]], config: TrainConfig) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    pts = [(r["episodes"], r["return_mean"]) for r in curve if r["return_mean"] != ""]
    if pts:
        ax.plot(*zip(*pts, strict=True), "-o", ms=3)
    ax.set_ylabel("mean episode return (all links)")
    ax.set_title(f"{config.method.upper()} with RLlib APPO on {config.scene} (seed {config.seed})")
    if evaluations:
        ax2.step([e["episode"] for e in evaluations], [e["successes"] for e in evaluations], where="post")
    ax2.axhline(config.eval_needed, color="grey", ls="--", lw=0.8)
    ax2.set_ylim(-0.5, config.eval_seeds + 0.5)
    ax2.set_xlabel("training episodes")
    ax2.set_ylabel(f"uncoached successes / {config.eval_seeds}")
    fig.tight_layout()
    write_figure_atomic(folder / "learning_curve.png", fig)


def _saved_state(folder: Path, run_config: dict[str, Any]) -> dict[str, Any] | None:
    """An interrupted run of the same config in ``folder`` (its state), else None."""
    try:
        saved = json.loads((folder / "config.json").read_text())
        state = json.loads((folder / "state.json").read_text())
    except (OSError, ValueError):
        return None
    same = {k: saved.get(k) for k in run_config} == run_config
    if not (same and not saved.get("complete") and (folder / CHECKPOINT).is_dir()):
        return None
    state.setdefault("evaluations", [])
    return state


def train_rllib(config: TrainConfig, out: str | Path, iterations: int = 20, env_runners: int = 0, checkpoint_every: int = 5,
                progress: bool = False, resume: bool = True, checks: bool = True) -> RllibResult:
    """Train ``config`` (DCRL or DLDC) with RLlib's APPO for ``iterations`` training iterations into
    ``out`` (see the module docstring); resumes an interrupted run of the same config there.

    With ``checks``, the convergence protocol of :mod:`pgm_snake.rl.training` runs after every
    iteration instead of every ``eval_every`` episodes (an iteration holds many episodes): the
    uncoached deterministic shared policy on the ``eval_seeds`` evaluation seeds, written to
    ``evaluations.csv`` at the training episode reached; the run has converged at the first check
    that starts ``eval_streak`` passing ones (with ``stop_at_convergence``, training stops there)."""
    why = rllib_available()
    if why:
        raise RuntimeError(why)
    for name, v in (("iterations", iterations), ("checkpoint_every", checkpoint_every)):
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    import ray
    from tqdm import tqdm

    algo_config = rllib_config(config, env_runners)
    run_config = {"kind": "train", "engine": "rllib", "algorithm": "APPO", **asdict(config), "iterations": iterations,
                  "env_runners": env_runners, "checks": checks, "coach_defaults": coach_defaults(config)}
    folder = Path(out)
    state = _saved_state(folder, run_config) if resume and folder.is_dir() else None
    if state is None:
        for name in (CHECKPOINT, f".{CHECKPOINT}.new", f".{CHECKPOINT}.old"):  # an earlier RLlib run's
            shutil.rmtree(folder / name, ignore_errors=True)
        folder = open_run_folder(out, run_config)
        state = {"iterations": 0, "curve": [], "evaluations": [], "seconds": 0.0}
    started_ray = not ray.is_initialized()
    if started_ray:
        ray.init(address=os.environ.get("RAY_ADDRESS"), include_dashboard=False, log_to_driver=False,
                 **({} if os.environ.get("RAY_ADDRESS") else {"num_cpus": max(1, env_runners + 1)}))
    algo = algo_config.build_algo()
    interrupted = False
    eval_env = _eval_env(config) if checks else None
    try:
        if state["iterations"]:
            algo.restore_from_path(str((folder / CHECKPOINT).resolve()))
        t0 = time.perf_counter() - state["seconds"]
        bar = tqdm(total=iterations, initial=state["iterations"], disable=not progress, desc=f"{config.method} (rllib)",
                   unit="iter")
        try:
            while state["iterations"] < iterations:
                result = algo.train()
                runners = result.get("env_runners", {})
                ret = runners.get("episode_return_mean")
                state["iterations"] += 1
                state["seconds"] = time.perf_counter() - t0
                episodes = (state["curve"][-1]["episodes"] if state["curve"] else 0) + int(runners.get("num_episodes", 0))
                state["curve"].append({"iteration": state["iterations"], "episodes": episodes,
                                       "return_mean": "" if ret is None else round(float(ret), 4),
                                       "env_steps": int(runners.get("num_env_steps_sampled_lifetime", 0)),
                                       "seconds": round(state["seconds"], 2)})
                write_text_atomic(folder / "curve.csv", _csv(state["curve"], CURVE_FIELDS))
                converged = None
                if checks:
                    from pgm_snake.controllers.policy import RllibLinkPolicy

                    reached = evaluate_policy(RllibLinkPolicy(module=algo.get_module(POLICY)), config, eval_env)
                    state["evaluations"].append({"episode": episodes, "successes": reached, "of": config.eval_seeds})
                    write_text_atomic(folder / "evaluations.csv", _csv(state["evaluations"], EVAL_FIELDS))
                    converged = _converged_at(state["evaluations"], config)
                bar.update(1)
                bar.set_postfix(episodes=episodes, ret="-" if ret is None else f"{float(ret):.2f}",
                                **({"check": f"{state['evaluations'][-1]['successes']}/{config.eval_seeds}"} if checks else {}))
                if state["iterations"] % checkpoint_every == 0:
                    _swap_in_checkpoint(algo, folder, state)
                if converged is not None and config.stop_at_convergence:
                    break
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
        _swap_in_checkpoint(algo, folder, state)
    finally:
        algo.stop()
        if eval_env is not None:
            eval_env.close()
        if started_ray:
            ray.shutdown()
    curve = state["curve"]
    last = next((r["return_mean"] for r in reversed(curve) if r["return_mean"] != ""), None)
    converged_at = _converged_at(state.get("evaluations", []), config) if checks else None
    result = RllibResult(folder, state["iterations"], curve[-1]["episodes"] if curve else 0, curve[-1]["env_steps"] if curve else 0,
                         last, state["seconds"], interrupted, converged_at)
    _plot(folder, curve, state.get("evaluations", []), config)
    write_text_atomic(folder / "metrics.json", json.dumps({"engine": "rllib", "iterations": result.iterations,
                                                           "episodes": result.episodes, "env_steps": result.env_steps,
                                                           "return_mean": last, "minutes": round(result.seconds / 60, 2),
                                                           "converged_at": converged_at, "interrupted": interrupted}, indent=1))
    if not interrupted:
        saved = json.loads((folder / "config.json").read_text())
        write_text_atomic(folder / "config.json", json.dumps({**saved, "complete": True, "status": "done"}, indent=1))
    return result
