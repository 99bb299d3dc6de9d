"""A policy trained by ``pgm-snake train`` run as a controller (in ``run``, ``compare``, and on
JAW-I through the emulator or the bus).

Every decision period (0.1 s of the robot's clock, as in training: ``decision_steps`` of the
simulation's 10 ms control periods; JAW-I's 50 ms periods are then two per decision) the agent's
state (6.1) and the executed whole-body shape go to the policy (deterministic, as the
convergence protocol evaluates it, uncoached). Its increments ``(d_alpha, d_gamma)`` then change
the serpenoid's amplitude and offset, kept in the training environment's ranges. A per-link
policy (DCRL, DLDC) decides for every joint from its link's state (7.1) and its own shape, as
:class:`robots.sim.links_env.SnakeLinksEnv` presents them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pgm_snake.controllers.base import ControllerError, GaitController, GaitSettings
from robots.protocol import Observation, Robot
from robots.sim.env import CONTROL_PERIOD, DECISION_STEPS, MAX_AMPLITUDE, MAX_OFFSET, MAX_RANGE, MIN_AMPLITUDE, START_AMPLITUDE, STATE_FRAMES, shape_observation
from robots.sim.links_env import link_state

__all__ = ["PolicyController"]


#: where an RLlib run (pgm-snake train --engine rllib) keeps the shared link policy in its checkpoint
RLLIB_MODULE = Path("rllib-checkpoint") / "learner_group" / "learner" / "rl_module" / "link"


class RllibLinkPolicy:
    """The shared link policy of an RLlib run folder with SB3's ``predict`` (deterministic: each
    action component's most probable of its three choices)."""

    def __init__(self, module_path: Path | None = None, module=None):
        if module is None:
            try:
                from ray.rllib.core.rl_module.rl_module import RLModule
            except ImportError as err:
                raise ControllerError(f"{str(module_path)!r} is an RLlib policy; install the extra: pip install "
                                      f"'pgm-snake[rllib]' ({err})") from None
            try:
                module = RLModule.from_checkpoint(str(module_path))
            except Exception as err:  # a folder RLlib cannot read: say which
                raise ControllerError(f"{str(module_path)!r} is not an RLlib policy saved by pgm-snake train: {err}") from None
        self.module = module  # or a live one: the training algorithm's (pgm_snake.rl.rllib's convergence checks)
        self.observation_space, self.action_space = self.module.observation_space, self.module.action_space

    def predict(self, states: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        import torch

        with torch.no_grad():
            logits = self.module.forward_inference({"obs": torch.as_tensor(np.atleast_2d(states), dtype=torch.float32)})
        nvec = list(self.action_space.nvec)
        chunks = torch.split(logits["action_dist_inputs"], nvec, dim=-1)
        return np.stack([c.argmax(-1).numpy() for c in chunks], axis=-1).reshape(*np.shape(states)[:-1], len(nvec)), None


class PolicyController(GaitController):
    """The agent of a training run folder (or its ``policy.zip``) steering the whole body's serpenoid;
    a run of ``--engine rllib`` gives its shared link policy (the ``rllib`` extra)."""

    name = "policy"

    def __init__(self, path: str | Path):
        path = Path(path)
        rllib = path.is_dir() and (path / RLLIB_MODULE).is_dir()
        zip_path = path / RLLIB_MODULE if rllib else path / "policy.zip" if path.is_dir() else path
        if not rllib and not zip_path.is_file():
            raise ControllerError(f"no trained policy at {str(zip_path)!r} (a run folder of pgm-snake train, or its policy.zip)")
        config_path = path / "config.json" if rllib else zip_path.parent / "config.json"
        config = json.loads(config_path.read_text()) if config_path.is_file() else {}
        self.increment = float(config.get("increment", 0.05))
        #: what the agent's state (6.1) is measured from, as in training (robots.sim.env.agent_state)
        self.state_frame = str(config.get("state_frame", "head"))
        if self.state_frame not in STATE_FRAMES:
            raise ControllerError(f"{str(config_path)!r} names an unknown state frame {self.state_frame!r}; "
                                  f"they are {', '.join(STATE_FRAMES)}")
        self.source = str(zip_path)
        if rllib:
            self.model = RllibLinkPolicy(zip_path)
        else:
            from stable_baselines3 import A2C

            try:
                self.model = A2C.load(zip_path, device="cpu")
            except Exception as err:  # a file that is not an SB3 archive: say which
                raise ControllerError(f"{str(zip_path)!r} is not a policy saved by pgm-snake train: {err}") from None
        space = self.model.action_space
        shape = self.model.observation_space.shape
        self.per_link = shape in ((8,), (9,))
        if self.per_link and self.state_frame != "head":
            raise ControllerError(f"{str(zip_path)!r} is a per-link policy; its state (7.1) has no {self.state_frame!r} frame")
        # a policy trained with observe_coach=True takes one more state component, 0 here (uncoached)
        self.coach_flag = shape in ((7,), (9,))
        if tuple(getattr(space, "nvec", ())) != (3, 3) or shape not in ((6,), (7,), (8,), (9,)):
            raise ControllerError(f"{str(zip_path)!r} is not a shape-action policy (its action space is {space})")
        super().__init__(GaitSettings(amplitude=START_AMPLITUDE, min_amplitude=MIN_AMPLITUDE, max_amplitude=MAX_AMPLITUDE,
                                      max_offset=MAX_OFFSET))

    def reset(self, robot: Robot, observation: Observation) -> None:
        super().reset(robot, observation)
        self._next_decision = observation.time
        self.decisions = 0

    def update(self, observation: Observation) -> None:
        if observation.time + 1e-9 < self._next_decision:
            return
        self._next_decision += DECISION_STEPS * CONTROL_PERIOD
        g = self.gait
        if self.per_link:  # every joint's agent, one shared policy
            states = np.array([[*self._link(observation, i), np.clip(self.shape[i, 0] / MAX_AMPLITUDE, 0, 1),
                                np.clip(self.shape[i, 1] / MAX_OFFSET, -1, 1), *([0.0] if self.coach_flag else [])]
                               for i in range(self.n_joints)], dtype=np.float32)
            actions, _ = self.model.predict(states, deterministic=True)
            inc = (np.asarray(actions, dtype=float) - 1.0) * self.increment
            shape = self.shape + inc
            shape[:, 0] = np.clip(shape[:, 0], g.min_amplitude, g.max_amplitude)
            shape[:, 1] = np.clip(shape[:, 1], -g.max_offset, g.max_offset)
            self.shape = shape
            self.decisions += 1
            return
        amp, off = float(self.shape[:, 0].mean()), float(self.shape[:, 1].mean())
        state = shape_observation(observation, (amp, off), MAX_RANGE, MAX_AMPLITUDE, MAX_OFFSET, self.state_frame)
        if self.coach_flag:
            state = np.append(state, np.float32(0.0)).astype(np.float32)
        action, _ = self.model.predict(state, deterministic=True)
        da, dg = ((int(action[0]) - 1) * self.increment, (int(action[1]) - 1) * self.increment)
        amp = float(np.clip(amp + da, g.min_amplitude, g.max_amplitude))
        off = float(np.clip(off + dg, -g.max_offset, g.max_offset))
        self.shape = np.tile([amp, off], (self.n_joints, 1))
        self.decisions += 1

    @staticmethod
    def _link(observation: Observation, i: int) -> list[float]:
        phi1, d1, phi2, d2, before, after = link_state(observation, i, MAX_RANGE)
        return [phi1, min(d1, 50.0), phi2, d2, before, after]
