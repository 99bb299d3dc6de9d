"""Training a coach-based agent (CCRL, chapter 6), the same agent alone (MFRL), or one policy
shared by per-link agents without a coach (DLDC, the baseline of chapters 6-7) with
Stable-Baselines3's A2C, one training seed per run.

The agent is A2C as Section 6.3.1 describes it: an actor with two hidden layers and a critic
with one (``net_arch=dict(pi=[h, h], vf=[h])``, ReLU), the loss (6.9) with the entropy weight
``kappa`` (A2C's ``ent_coef``), the reward (6.11)-(6.14) of ``PgmSnake/SnakeNav-v0``, and shape
actions (Section 6.1.2). CCRL alternates coached and uncoached episodes (Section 6.3.2); MFRL
never coaches. DCRL (chapter 7) trains one policy shared by the links with DCRL's per-link
coaches (DisBC with each link's action, alternating as CCRL does); DLDC trains that policy on every link of :class:`robots.sim.links_env.SnakeLinksEnv`
(the links as parallel sub-environments, :class:`pgm_snake.rl.links.LinksVecEnv`) with the
per-link reward (7.14), the route-planning reward the thesis gives DLDC for a fair comparison
(Section 6.4), or (``reward="progress"``) Sartoretti et al.'s own, forward progression.

Beyond the thesis, ``imitation > 0`` adds an imitation term to a coached method: after each
rollout, one gradient step raises the policy's log-probability of the coach's realised actions
at the rollout's coached steps (:func:`imitation_step`). The thesis's CCRL credits a coached
step's reward to the action the agent sampled, which the coach then mostly overrides; the
imitation term learns from what the coach did instead. With ``imitate="all"`` the coach also
watches the uncoached episodes and labels their steps with what it would have done (DAgger, Ross
et al., 2011: the learner's own states, labelled by the expert), and the term learns from those
too: imitating coached steps only teaches the states the coach leads to, not the recovery from
the agent's own mistakes. ``imitation_batch = N`` fits each imitation step to N steps drawn from
every step labelled so far, DAgger's aggregated dataset (:mod:`pgm_snake.rl.imitation`), instead
of the rollout's own.

**Convergence** (fixed before any result was looked at): every ``eval_every`` training episodes
(coached and uncoached alike count), the uncoached deterministic policy is run on ``eval_seeds``
fixed evaluation seeds. The run has converged at the first check that starts ``eval_streak``
checks in a row with at least ``eval_needed`` of them reaching the target.

**The run folder**: ``config.json``, ``curve.csv`` (per episode: coached, return, success,
decisions, timesteps, seconds), ``evaluations.csv``, ``learning_curve.png``, ``metrics.json``,
and the final ``policy.zip``. A checkpoint (``checkpoint.zip`` with ``state.json``) is written
atomically every ``checkpoint_every`` episodes and on Ctrl-C; the same command then resumes
from it.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pgm_snake.controllers import BayesianSettings
from pgm_snake.files import write_bytes_atomic, write_figure_atomic, write_text_atomic
from pgm_snake.rl.coach import SCHEDULES, CoachWrapper, make_nav_env
from pgm_snake.rl.imitation import LabelStore, imitate, imitation_step, rollout_labels
from pgm_snake.runs import OutputError, RunInterrupted, deferred_signals, interruptible, open_run_folder

__all__ = ["IMITATE", "METHODS", "UPDATES", "TrainConfig", "TrainResult", "train", "evaluate_policy", "imitation_step"]

#: method -> the coach schedule it trains with
METHODS = {"ccrl": "alternate", "mfrl": "never", "dcrl": "alternate", "dldc": "never"}

#: the methods whose agents are the links (one policy shared by them, chapter 7)
PER_LINK = ("dcrl", "dldc")

#: the evaluation seeds are these plus 0..eval_seeds-1: never the training episodes' seeds
EVAL_SEED_BASE = 100_000
#: what a coached step credits as the action taken (TrainConfig.credit)
CREDITS = ("agent", "realised")
#: which steps the imitation term learns from (TrainConfig.imitate)
IMITATE = ("coached", "all")
#: how long the imitation term trains (TrainConfig.imitation_until)
IMITATION_UNTIL = ("end", "convergence")
#: the coach's interaction settings (TrainConfig.coach_settings): "plain", PLAIN_SETTINGS (the coach RL
#: tables' protocol); "defaults", the controllers' INTERACTION_DEFAULTS (the reflected walk, the
#: centroid anchor, the near set from the predicted links); "controller", the interaction defaults
#: of the controller the coach is (interaction_defaults: CenBC's own, its obstacle factors scored
#: along the horizon, for CCRL; DisBC's, the same as "defaults", per link)
COACH_SETTINGS = ("plain", "defaults", "controller")

#: named A2C update settings (TrainConfig fields): "sb3" is SB3's A2C defaults (the protocol's
#: update); "stable" a lower-variance one: 16 steps per update, GAE lambda 0.95, advantages
#: normalised per update
UPDATES: dict[str, dict[str, Any]] = {"sb3": {}, "stable": {"n_steps": 16, "gae_lambda": 0.95, "normalize_advantage": True}}


@dataclass(frozen=True)
class TrainConfig:
    """One training run. ``modulation`` is the coach's ``k`` (6.8); ``particles`` the coach
    filter's; ``hidden`` the width ``h`` of the actor's and critic's layers; ``entropy`` the
    ``kappa`` of (6.9); ``max_steps`` decisions per episode (of ``decision_steps`` x 10 ms)."""

    method: str = "ccrl"
    robot: str = "acm-r5"
    scene: str = "train-1"
    episodes: int = 300
    seed: int = 0
    modulation: float = 1.0
    schedule: str | None = None  # None: the method's (METHODS)
    particles: int = 100
    hidden: int = 64
    learning_rate: float = 7e-4
    n_steps: int = 5
    #: A2C's advantage: GAE's lambda (1.0, SB3's A2C default: the n-step return) and whether each
    #: update's advantages are normalised (False, SB3's A2C default)
    gae_lambda: float = 1.0
    normalize_advantage: bool = False
    gamma: float = 0.99
    entropy: float = 0.01
    max_steps: int = 150
    increment: float = 0.05
    eval_every: int = 10
    eval_seeds: int = 10
    eval_needed: int = 8
    eval_streak: int = 3
    stop_at_convergence: bool = True
    checkpoint_every: int = 10
    #: which action a coached step credits: the one the agent sampled ("agent"), or the coach's
    #: realised whole-body increment, quantised to the action grid ("realised"; CCRL only)
    credit: str = "agent"
    #: the robot's joints (None: the preset's), e.g. Fig. 7.7's 5-12 links
    joints: int | None = None
    #: CCRL, DCRL: the agent's state says whether the episode is coached (pgm_snake.rl.coach.CoachWrapper)
    observe_coach: bool = False
    #: CCRL, DCRL, beyond the thesis: the weight of an imitation term. After each rollout, one gradient
    #: step on ``-imitation`` x the mean log-probability the policy gives the coach's realised
    #: action (:func:`pgm_snake.rl.coach.realised_action`) at the rollout's coached steps
    #: (:func:`imitation_step`); 0 is the thesis's CCRL
    imitation: float = 0.0
    #: the steps the imitation term learns from (IMITATE): "coached", the coach's realised actions
    #: at the coached steps; "all", also the uncoached steps, labelled by the coach watching the
    #: agent's own episodes (``suggested_action``, DAgger: Ross et al., 2011)
    imitate: str = "coached"
    #: with ``imitation``: None, each imitation step fits the rollout's labelled steps; N, a
    #: minibatch of N drawn from every step labelled so far (DAgger's aggregated dataset,
    #: :class:`pgm_snake.rl.imitation.LabelStore`; kept in the checkpoint as ``labels.npz``)
    imitation_batch: int | None = None
    #: with ``imitation``: "end", the imitation term trains to the run's end; "convergence", it stops
    #: once the run has converged (at the check that completes the streak), and A2C trains on alone
    #: (with the coach's schedule unchanged); with ``stop_at_convergence=False`` only
    imitation_until: str = "end"
    #: CCRL, DCRL: the labels' rule (:func:`pgm_snake.rl.coach.realised_action`): None, the action
    #: nearest to the coach's change of the shape; a number of radians, the change's direction, keep
    #: only where it is at most that small (the realised actions of ``credit="realised"`` too)
    label_deadband: float | None = None
    #: the per-link methods' reward (robots.sim.links_env.REWARDS): "route", (7.14) as the thesis
    #: gives it every method; "progress", DLDC's own (Sartoretti et al., 2019): forward progression
    reward: str = "route"
    #: CCRL, DCRL: the coach's interaction settings (COACH_SETTINGS; :func:`coach_settings`)
    coach_settings: str = "plain"
    #: CCRL, MFRL: what the agent's state (6.1) and its obstacle reward are measured from
    #: (robots.sim.env.STATE_FRAMES): "head", the head link; "body", the whole body (the obstacle
    #: nearest any link; Section 7.1.2's reading of CCRL's state); "body-obstacle", the head with the
    #: obstacle nearest any link. The per-link methods' (7.1) is per link.
    state_frame: str = "head"

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.schedule is not None and self.schedule not in SCHEDULES:
            raise ValueError(f"schedule must be one of {', '.join(SCHEDULES)}, got {self.schedule!r}")
        if METHODS[self.method] == "never" and self.schedule not in (None, "never"):
            raise ValueError(f"{self.method.upper()} trains without a coach: its schedule is 'never'")
        for name in ("episodes", "particles", "hidden", "n_steps", "max_steps", "eval_every", "eval_seeds", "eval_needed",
                     "eval_streak", "checkpoint_every"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if self.eval_needed > self.eval_seeds:
            raise ValueError(f"eval_needed ({self.eval_needed}) exceeds eval_seeds ({self.eval_seeds})")
        may_be_zero = ("modulation", "entropy", "imitation")
        for name in ("modulation", "learning_rate", "entropy", "increment", "imitation"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and (v >= 0 if name in may_be_zero else v > 0)):
                raise ValueError(f"{name} must be a finite number {'>=' if name in may_be_zero else '>'} 0, got {v!r}")
        if not (0.0 < self.gamma <= 1.0):
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma!r}")
        if isinstance(self.gae_lambda, bool) or not (isinstance(self.gae_lambda, (int, float)) and 0.0 <= self.gae_lambda <= 1.0):
            raise ValueError(f"gae_lambda must be a number in [0, 1], got {self.gae_lambda!r}")
        if not isinstance(self.normalize_advantage, bool):
            raise ValueError(f"normalize_advantage must be True or False, got {self.normalize_advantage!r}")
        if self.joints is not None:
            from robots.errors import PresetError
            from robots.sim.presets import make_robot

            if not (isinstance(self.joints, int) and not isinstance(self.joints, bool)):
                raise ValueError(f"joints must be a whole number, got {self.joints!r}")
            try:
                make_robot(self.robot, n_joints=self.joints)
            except PresetError as err:
                raise ValueError(str(err)) from None
        if self.credit not in CREDITS:
            raise ValueError(f"credit must be one of {', '.join(CREDITS)}, got {self.credit!r}")
        if self.credit == "realised" and (self.method != "ccrl" or self.coach_schedule == "never"):
            raise ValueError("credit='realised' relabels CCRL's coached steps; it is for method 'ccrl' with a coach")
        if self.observe_coach and self.coach_schedule == "never":
            raise ValueError(f"observe_coach adds the coach's presence to the agent's state; {self.method.upper()} has no coach")
        if self.imitation > 0 and self.coach_schedule == "never":
            raise ValueError(f"imitation trains the policy on the coach's realised actions; {self.method.upper()} has no coach")
        if self.imitate not in IMITATE:
            raise ValueError(f"imitate must be one of {', '.join(IMITATE)}, got {self.imitate!r}")
        if self.imitate != "coached" and not self.imitation > 0:
            raise ValueError(f"imitate={self.imitate!r} says which steps the imitation term learns from; set imitation > 0")
        if self.imitation_batch is not None:
            if not (isinstance(self.imitation_batch, int) and not isinstance(self.imitation_batch, bool) and self.imitation_batch >= 1):
                raise ValueError(f"imitation_batch must be a positive integer or None, got {self.imitation_batch!r}")
            if not self.imitation > 0:
                raise ValueError("imitation_batch sizes the imitation term's minibatch; set imitation > 0")
        if self.imitation_until not in IMITATION_UNTIL:
            raise ValueError(f"imitation_until must be one of {', '.join(IMITATION_UNTIL)}, got {self.imitation_until!r}")
        if self.imitation_until != "end" and not (self.imitation > 0 and not self.stop_at_convergence):
            raise ValueError("imitation_until='convergence' stops the imitation term when the run converges; "
                             "set imitation > 0 and stop_at_convergence=False (--keep-going)")
        from pgm_snake.rl.coach import check_deadband

        check_deadband(self.label_deadband)
        if self.label_deadband is not None and self.coach_schedule == "never":
            raise ValueError(f"label_deadband is the rule of the coach's labels; {self.method.upper()} has no coach")
        if self.coach_settings not in COACH_SETTINGS:
            raise ValueError(f"coach_settings must be one of {', '.join(COACH_SETTINGS)}, got {self.coach_settings!r}")
        if self.coach_settings != "plain" and self.coach_schedule == "never":
            raise ValueError(f"coach_settings are the coach's; {self.method.upper()} has no coach")
        from robots.sim.env import STATE_FRAMES

        if self.state_frame not in STATE_FRAMES:
            raise ValueError(f"state_frame must be one of {', '.join(STATE_FRAMES)}, got {self.state_frame!r}")
        if self.state_frame != "head" and self.method in PER_LINK:
            raise ValueError(f"state_frame is the whole-body agent's (CCRL, MFRL); {self.method.upper()}'s state (7.1) is each link's")
        from robots.sim.links_env import REWARDS

        if self.reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(REWARDS)}, got {self.reward!r}")
        if self.reward != "route" and self.method not in PER_LINK:
            raise ValueError(f"reward {self.reward!r} is the per-link methods' ({', '.join(PER_LINK)}); "
                             f"{self.method.upper()} is rewarded by (6.11)-(6.14)")

    @property
    def coach_schedule(self) -> str:
        return self.schedule or METHODS[self.method]

    @property
    def shadow(self) -> bool:
        """Whether the coach watches the uncoached episodes (to label them for the imitation term)."""
        return self.imitate == "all" and self.coach_schedule != "never"

    @property
    def robot_spec(self) -> Any:
        """The robot the environments simulate: the preset, with ``joints`` joints where given."""
        if self.joints is None:
            return self.robot
        from robots.sim.presets import make_robot

        return make_robot(self.robot, n_joints=self.joints)

    def links_env(self) -> Any:
        """The per-link world of DCRL and DLDC (:class:`robots.sim.links_env.SnakeLinksEnv`) this run trains in."""
        from robots.sim.links_env import SnakeLinksEnv

        return SnakeLinksEnv(self.robot_spec, self.scene, self.max_steps, increment=self.increment, reward=self.reward)


@dataclass
class TrainResult:
    folder: Path
    episodes: int
    converged_at: int | None
    seconds: float
    curve: list[dict[str, Any]] = field(default_factory=list)
    evaluations: list[dict[str, Any]] = field(default_factory=list)
    interrupted: bool = False


def _quiet(model: Any) -> Any:
    """``model`` with a logger that writes nothing: SB3's default one makes an empty
    ``SB3-<date>`` folder in the temporary directory at every ``learn``."""
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def _agent(config: TrainConfig, env):
    from stable_baselines3 import A2C

    h = config.hidden
    return A2C("MlpPolicy", env, learning_rate=config.learning_rate, n_steps=config.n_steps, gamma=config.gamma,
               gae_lambda=config.gae_lambda, normalize_advantage=config.normalize_advantage, ent_coef=config.entropy, seed=config.seed, device="cpu", verbose=0,
               policy_kwargs=dict(net_arch=dict(pi=[h, h], vf=[h]), activation_fn=torch.nn.ReLU))


def _eval_env(config: TrainConfig):
    if config.method in PER_LINK:
        return config.links_env()
    env = make_nav_env(config.robot_spec, config.scene, config.max_steps, increment=config.increment, state_frame=config.state_frame)
    return CoachWrapper(env, schedule="never", observe_coach=True) if config.observe_coach else env


def evaluate_policy(model: Any, config: TrainConfig, env=None) -> int:
    """How many of the evaluation seeds the uncoached deterministic policy brings to the target
    (DLDC: the shared policy acting for every link)."""
    own = env is None
    env = env or _eval_env(config)
    reached = 0
    try:
        for i in range(config.eval_seeds):
            obs, _ = env.reset(seed=EVAL_SEED_BASE + i)
            done = False
            while not done:
                if config.method in PER_LINK:
                    agents = env.possible_agents
                    states = np.stack([obs[a] for a in agents])
                    if config.observe_coach:  # uncoached: the coach flag 0
                        from pgm_snake.rl.links import with_coach_flag

                        states = with_coach_flag(states, False)
                    actions, _ = model.predict(states, deterministic=True)
                    obs, _, term, trunc, infos = env.step({a: actions[j] for j, a in enumerate(agents)})
                    done = not env.agents
                    info = infos[agents[0]]
                else:
                    action, _ = model.predict(obs, deterministic=True)
                    obs, _, terminated, truncated, info = env.step(action)
                    done = terminated or truncated
            reached += bool(info.get("reached"))
    finally:
        if own:
            env.close()
    return reached


def _converged_at(evaluations: list[dict[str, Any]], config: TrainConfig) -> int | None:
    """The episode of the first check that starts ``eval_streak`` passing checks in a row."""
    ok = [e["successes"] >= config.eval_needed for e in evaluations]
    for i in range(len(ok) - config.eval_streak + 1):
        if all(ok[i:i + config.eval_streak]):
            return int(evaluations[i]["episode"])
    return None


def _csv(rows: list[dict[str, Any]], fields: list[str]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


CURVE_FIELDS = ["episode", "coached", "return", "success", "decisions", "timesteps", "seconds"]
EVAL_FIELDS = ["episode", "successes", "of"]


def _plot(folder: Path, curve: list[dict[str, Any]], evaluations: list[dict[str, Any]], config: TrainConfig,
          converged_at: int | None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    ep = np.array([r["episode"] for r in curve])
    ret = np.array([r["return"] for r in curve], dtype=float)
    coached = np.array([bool(r["coached"]) for r in curve])
    if len(ep):
        ax1.plot(ep[~coached], ret[~coached], ".", ms=3, color="tab:blue", label="uncoached")
        if coached.any():
            ax1.plot(ep[coached], ret[coached], ".", ms=3, color="tab:orange", label="coached")
        k = min(10, len(ret))
        ax1.plot(ep[k - 1:], np.convolve(ret, np.ones(k) / k, mode="valid"), color="k", lw=1, label=f"mean of {k}")
        ax1.legend(fontsize=8)
    ax1.set_ylabel("episode return")
    ax1.set_title(f"{config.method.upper()} on {config.scene} (seed {config.seed})")
    if evaluations:
        ax2.step([e["episode"] for e in evaluations], [e["successes"] for e in evaluations], where="post")
    ax2.axhline(config.eval_needed, color="grey", ls="--", lw=0.8)
    if converged_at is not None:
        ax2.axvline(converged_at, color="tab:green", lw=1, label=f"converged at episode {converged_at}")
        ax2.legend(fontsize=8)
    ax2.set_ylim(-0.5, config.eval_seeds + 0.5)
    ax2.set_xlabel("training episode")
    ax2.set_ylabel(f"uncoached successes / {config.eval_seeds}")
    fig.tight_layout()
    write_figure_atomic(folder / "learning_curve.png", fig)


def _save_checkpoint(folder: Path, model: Any, state: dict[str, Any], labels: LabelStore | None = None) -> None:
    with deferred_signals():
        buf = io.BytesIO()
        model.save(buf)
        if labels is not None:  # the aggregated labels first: the state names the steps they hold
            write_bytes_atomic(folder / "labels.npz", labels.to_bytes())
        write_bytes_atomic(folder / "checkpoint.zip", buf.getvalue())
        write_text_atomic(folder / "state.json", json.dumps({**state, **({"labels": len(labels)} if labels is not None else {})},
                                                            indent=1))


def _complete(folder: Path, config: TrainConfig) -> bool:
    """Whether ``folder`` holds a finished run of ``config``."""
    try:
        saved = json.loads((folder / "config.json").read_text())
    except (OSError, ValueError):
        return False
    return bool(saved.get("complete")) and _same_config(saved, config)


def coach_settings(config: TrainConfig) -> BayesianSettings:
    """The coach's settings for ``config``: its particles and seed, and with ``coach_settings =
    "defaults"`` the controllers' interaction defaults, with ``"controller"`` those of the
    controller the coach is (CenBC, per link DisBC); the rest the coach's own, PLAIN_SETTINGS."""
    settings = BayesianSettings(particles=config.particles, seed=config.seed)
    if config.coach_settings == "defaults":
        from pgm_snake.controllers.bayesian import INTERACTION_DEFAULTS

        settings = settings.resolved(INTERACTION_DEFAULTS)
    elif config.coach_settings == "controller":
        from pgm_snake.controllers.bayesian import interaction_defaults

        settings = settings.resolved(interaction_defaults("disbc" if config.method in PER_LINK else "cenbc"))
    return settings


def coach_defaults(config: TrainConfig) -> dict[str, Any] | None:
    """What a coached run's coach takes from the toolkit's defaults (the density parameters, the
    interaction settings, the kinematic model's measured gains: ``pgm_snake.experiments``'s run
    defaults); None for a method with no coach."""
    if config.coach_schedule == "never":
        return None
    from pgm_snake.experiments import run_defaults

    return run_defaults()


def _same_config(saved: dict[str, Any], config: TrainConfig) -> bool:
    """Whether a saved run's config is ``config``; a field the run predates counts as its default.
    A coached run counts only while the coach's defaults are those it was trained with."""
    want = asdict(config)
    fields = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    return {k: saved.get(k, fields[k]) for k in want} == want and saved.get("coach_defaults") == coach_defaults(config)


def _resume_state(folder: Path, config: TrainConfig) -> dict[str, Any] | None:
    """The saved state of an interrupted run of the same config in ``folder``, else None."""
    try:
        saved = json.loads((folder / "config.json").read_text())
        state = json.loads((folder / "state.json").read_text())
    except (OSError, ValueError):
        return None
    if not (folder / "checkpoint.zip").is_file() or saved.get("complete"):
        return None
    if not _same_config(saved, config):
        return None
    if config.imitation_batch is not None:  # the aggregated labels must be the checkpoint's
        try:
            labels = LabelStore.from_bytes((folder / "labels.npz").read_bytes())
        except (OSError, ValueError, KeyError):
            return None
        if len(labels) < state.get("labels", 0):
            return None
        # labels only grow: a store written after the last state (a kill between the two) starts with its labels
        state["_labels"] = labels.first(state.get("labels", 0))
    return state


def train(config: TrainConfig, out: str | Path, progress: bool = False, resume: bool = True) -> TrainResult:
    """Train one run of ``config`` into ``out`` (see the module docstring); resumes an interrupted
    run of the same config found there unless ``resume`` is False."""
    from stable_baselines3 import A2C
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    folder = Path(out)
    if resume and _complete(folder, config):
        raise OutputError(f"{str(folder)!r} holds a finished training run of this config; train again with --fresh "
                          f"(resume=False) or into another folder")
    state = _resume_state(folder, config) if resume and folder.is_dir() else None
    if state is None:
        folder = open_run_folder(out, {"kind": "train", **asdict(config), "coach_defaults": coach_defaults(config)})
        state = {"episodes": 0, "curve": [], "evaluations": [], "seconds": 0.0, "timesteps": 0}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a small MLP: one thread is faster, and the run is reproducible
    settings = coach_settings(config)
    if config.method in PER_LINK:
        from pgm_snake.controllers import CoachController
        from pgm_snake.rl.links import LinksVecEnv

        coach = CoachController(config.modulation, settings, per_link=True) if config.coach_schedule != "never" else None
        env = LinksVecEnv(config.links_env(), coach=coach, schedule=config.coach_schedule, observe_coach=config.observe_coach,
                          shadow=config.shadow, label_deadband=config.label_deadband)
        env.episodes = state["episodes"]
        env.seed(config.seed)
    else:
        env = CoachWrapper(make_nav_env(config.robot_spec, config.scene, config.max_steps, increment=config.increment,
                                        state_frame=config.state_frame),
                           schedule=config.coach_schedule, modulation=config.modulation, settings=settings,
                           observe_coach=config.observe_coach, shadow=config.shadow, label_deadband=config.label_deadband)
        env.episodes = state["episodes"]  # the schedule goes on where it stopped
    eval_env = _eval_env(config)
    if (folder / "checkpoint.zip").is_file() and state["episodes"]:
        model = A2C.load(folder / "checkpoint.zip", env=env, device="cpu")
    else:
        model = _agent(config, env)
    _quiet(model)
    curve, evaluations = state["curve"], state["evaluations"]
    labels = state.pop("_labels", None)
    if labels is None and config.imitation_batch is not None:
        labels = LabelStore()
    started = time.perf_counter() - state["seconds"]

    def snapshot() -> dict[str, Any]:
        return {"episodes": len(curve), "curve": curve, "evaluations": evaluations,
                "seconds": time.perf_counter() - started, "timesteps": int(model.num_timesteps)}

    bar = tqdm(total=config.episodes, initial=len(curve), disable=not progress, desc=config.method, unit="episode")

    class Episodes(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.ret, self.steps = 0.0, 0
            self.stop = False
            self.relabelled = 0  # coached steps whose credited action differs from the sampled one
            self.demo: dict[int, np.ndarray] = {}  # this rollout's labelled steps: buffer position -> the coach's action
            self.imitated, self.imitated_uncoached = 0, 0
            self.demo_uncoached = 0  # of this rollout's labelled steps, those the watching coach labelled
            # the imitation term trains until the run's end or, with imitation_until="convergence", until it converges
            self.imitating = config.imitation > 0 and not (config.imitation_until == "convergence"
                                                           and _converged_at(evaluations, config) is not None)

        def _on_rollout_end(self) -> None:
            if self.demo:
                if labels is None:
                    imitation_step(self.model, self.demo, config.imitation)
                else:  # DAgger's aggregated dataset: a minibatch of every step labelled so far
                    labels.add(*rollout_labels(self.model, self.demo))
                    rng = np.random.default_rng([config.seed, len(labels)])
                    imitate(self.model, *labels.sample(config.imitation_batch, rng), config.imitation)
                self.imitated += len(self.demo)
                self.imitated_uncoached += self.demo_uncoached
                self.demo, self.demo_uncoached = {}, 0

        def _on_step(self) -> bool:
            info = self.locals["infos"][0]
            label = "realised_action" if info.get("coached") else "suggested_action"
            if self.imitating and label in info:
                # the buffer adds this step (every sub-environment's) at its current position after the callback
                self.demo[int(self.model.rollout_buffer.pos)] = np.stack([np.asarray(i[label]) for i in self.locals["infos"]])
                self.demo_uncoached += label == "suggested_action"
            if config.credit == "realised" and info.get("coached") and "realised_action" in info:
                # SB3 adds this very array to the rollout buffer after the callback; A2C's loss
                # evaluates the buffer's actions, so the coached step credits what was executed
                taken = self.locals["actions"]
                self.relabelled += int(np.any(taken[0] != info["realised_action"]))
                taken[0] = info["realised_action"]
            self.ret += float(self.locals["rewards"][0])
            self.steps += 1
            if not self.locals["dones"][0]:
                return True
            curve.append({"episode": len(curve) + 1, "coached": int(bool(info.get("coached"))), "return": round(self.ret, 4),
                          "success": int(bool(info.get("reached"))), "decisions": self.steps,
                          "timesteps": int(self.model.num_timesteps), "seconds": round(time.perf_counter() - started, 2)})
            self.ret, self.steps = 0.0, 0
            n = len(curve)
            bar.update(1)
            last = curve[-10:]
            bar.set_postfix(success=f"{sum(r['success'] for r in last)}/{len(last)}",
                            reward=f"{np.mean([r['return'] for r in last]):.2f}", refresh=False)
            if n % config.eval_every == 0:
                evaluations.append({"episode": n, "successes": evaluate_policy(self.model, config, eval_env), "of": config.eval_seeds})
                if _converged_at(evaluations, config) is not None:
                    self.stop = config.stop_at_convergence
                    if config.imitation_until == "convergence":
                        self.imitating, self.demo, self.demo_uncoached = False, {}, 0
            if n % config.checkpoint_every == 0:
                _save_checkpoint(folder, self.model, snapshot(), labels)
            return not (self.stop or n >= config.episodes)

    interrupted = False
    counter = Episodes()
    try:
        with interruptible():
            if len(curve) < config.episodes and not (config.stop_at_convergence and _converged_at(evaluations, config)):
                model.learn(total_timesteps=10**12, callback=counter, reset_num_timesteps=False)
    except RunInterrupted:
        interrupted = True
        _save_checkpoint(folder, model, snapshot(), labels)
    finally:
        bar.close()
        torch.set_num_threads(threads)
        env.close()
        eval_env.close()
    converged = _converged_at(evaluations, config)
    seconds = time.perf_counter() - started
    with deferred_signals():
        write_text_atomic(folder / "curve.csv", _csv(curve, CURVE_FIELDS))
        write_text_atomic(folder / "evaluations.csv", _csv(evaluations, EVAL_FIELDS))
        _plot(folder, curve, evaluations, config, converged)
        metrics = {"method": config.method, "seed": config.seed, "episodes": len(curve), "converged_at": converged,
                   "converged": converged is not None, "minutes": round(seconds / 60, 3), "timesteps": int(model.num_timesteps),
                   "coached_episodes": sum(r["coached"] for r in curve),
                   "relabelled_steps": counter.relabelled,  # credit="realised": coached steps credited otherwise (this session)
                   "imitated_steps": counter.imitated,  # imitation > 0: steps imitated (this session)
                   "imitated_uncoached_steps": counter.imitated_uncoached,  # imitate="all": of them, uncoached (this session)
                   "success_rate_last_20": float(np.mean([r["success"] for r in curve[-20:]])) if curve else 0.0}
        write_text_atomic(folder / "metrics.json", json.dumps(metrics, indent=1))
        if not interrupted:
            buf = io.BytesIO()
            model.save(buf)
            write_bytes_atomic(folder / "policy.zip", buf.getvalue())
            write_text_atomic(folder / "config.json", json.dumps({"kind": "train", **asdict(config), "complete": True,
                                                                  "status": "complete", "coach_defaults": coach_defaults(config)},
                                                                 indent=1))
        else:
            write_text_atomic(folder / "config.json", json.dumps({"kind": "train", **asdict(config), "complete": False,
                                                                  "status": "interrupted", "stopped_by": "signal",
                                                                  "coach_defaults": coach_defaults(config)}, indent=1))
    return TrainResult(folder, len(curve), converged, seconds, curve, evaluations, interrupted)
