"""CCRL's coach (Section 6.2): the CenBC controller whose transition the agent's action modulates.

The coach is a compiled filter over the shape state (:func:`models.zoo.coach_model`). Its
transition is the modulated dynamics (6.7)-(6.8), ``X_{t+1} ~ N(X_t + k a_t, Sigma_d)``: the agent's
increments ``a_t = (d_alpha, d_gamma)`` shift every joint's amplitude and offset by ``k`` times
themselves, and the filter's input and observation factors then weigh the shifted particles as
CenBC's do. ``k = 0`` is the coach alone, i.e. the CenBC controller, shape for shape under the
same seed. An action counts once: it enters the first filter update after
:meth:`CoachController.set_action`, and the updates after it run unmodulated until the next action.

With ``per_link=True`` it is DCRL's coaches (Section 7.2): DisBC's per-link filters
(:func:`models.zoo.link_coach_model`), each link's transition modulated by its own agent's
increments (an action ``[joints, 2]``); ``k = 0`` is the DisBC controller.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from inference import compile_filter
from models.kinematics import SnakeGeometry
from models.zoo import coach_model, link_coach_model
from pgm_snake.controllers.base import ControllerError, GaitSettings, clamp_shape
from pgm_snake.controllers.bayesian import PLAIN_SETTINGS, BayesianController, BayesianSettings, gait_box
from robots.protocol import Robot

__all__ = ["CoachController"]


class CoachController(BayesianController):
    """CenBC with the agent's action in its transition: ``modulation`` is ``k`` of (6.8), one
    number or ``(k_alpha, k_gamma)``; ``set_action((d_alpha, d_gamma))`` (rad) before a decision."""

    def __init__(self, modulation: float | tuple[float, float] = 1.0, settings: BayesianSettings | None = None,
                 gait: GaitSettings | None = None, geometry: SnakeGeometry | None = None, device: str = "cpu",
                 per_link: bool = False):
        # the coach's settings default to PLAIN_SETTINGS, those the coach RL experiments were measured
        # with; reflect=True reflects its modulated dynamics into the gait's range
        settings = (settings or BayesianSettings()).resolved(PLAIN_SETTINGS)
        super().__init__("disbc" if per_link else "cenbc", settings, gait, geometry, device)
        self.per_link = per_link
        ks = modulation if isinstance(modulation, tuple) else (modulation,)
        if len(ks) not in (1, 2) or not all(isinstance(k, (int, float)) and math.isfinite(k) and k >= 0 for k in ks):
            raise ControllerError(f"modulation k must be a non-negative number or two of them (k_alpha, k_gamma), got {modulation!r}")
        if self.settings.fused is not False:
            raise ControllerError("the coach's step takes an action, which the fused step has no input for: use fused=False")
        if self.settings.shared_amplitude:
            raise ControllerError("the coach's modulated dynamics moves each joint apart: use shared_amplitude=False")
        self.name = "dcrl-coach" if per_link else "ccrl-coach"
        self.modulation = modulation
        self._action: torch.Tensor | None = None
        self.actions_taken = 0

    def set_action(self, increments: Any) -> None:
        """The agent's increments ``(d_alpha, d_gamma)`` (rad) for the next filter update; per link,
        one pair per joint (``[joints, 2]``)."""
        try:
            a = torch.as_tensor(np.asarray(increments, dtype=float), dtype=torch.float32)
        except (TypeError, ValueError):
            a = torch.full((1,), float("nan"))
        want = (2,) if not self.per_link else (getattr(self, "n_joints", a.shape[0] if a.dim() == 2 else -1), 2)
        if tuple(a.shape) != want or not bool(torch.isfinite(a).all()):
            what = "two finite increments (d_alpha, d_gamma)" if not self.per_link else "finite increments (d_alpha, d_gamma) per joint"
            raise ControllerError(f"an action is {what} in rad, got {increments!r}")
        self._action = a

    def recentre(self, shape: Any) -> None:
        """Translate the coach's particles so that its estimate becomes ``shape`` (``(A, gamma)``
        for the whole body, or ``[joints, 2]``), keeping their spread and weights: the coach's
        belief moved to where someone else put the robot (a coach watching an agent's episode).
        The shape it commands is that estimate kept in the gait's range, as after an update."""
        if self.filter is None or getattr(self.filter, "particles", None) is None:
            raise ControllerError("recentre needs a started coach: call reset(robot, observation) first")
        n = self.n_joints
        target = np.asarray(shape, dtype=float)
        target = np.tile(target, (n, 1)) if target.shape == (2,) else target
        if target.shape != (n, 2) or not np.all(np.isfinite(target)):
            raise ControllerError(f"a shape is (A, gamma) or [{n}, 2] finite values in rad, got {shape!r}")
        x, w = self.filter.particles, torch.exp(self.filter.log_weights)
        # the particles' layout: [N, joints, 2] (CenBC's joint state) or [joints, N, 2] (DisBC's per-link filters)
        mean = torch.einsum("ln,lnd->ld", w, x) if self.per_link else torch.einsum("n,nld->ld", w, x)
        delta = torch.as_tensor(target, dtype=x.dtype, device=x.device) - mean  # from the filter's estimate, not the clamped shape
        self.filter.particles = x + (delta[:, None, :] if self.per_link else delta[None])
        self.shape = clamp_shape(target, self.gait, self.limits)

    def _compile(self, robot: Robot, geometry: SnakeGeometry):
        s = self.settings
        bounds = gait_box(self.gait) if s.reflect else None
        if self.per_link:
            model, backend = link_coach_model(robot.n_joints, self.modulation, tuple(s.dynamics_sigma), bounds), "distributed"
        else:
            model, backend = coach_model(self.modulation, tuple(s.dynamics_sigma), bounds), "sis"
        model, measurement = self._model_and_measurement(model)
        # the model carries the modulated dynamics with this k and sigma: no dynamics= override
        return compile_filter(model, backend=backend, particles=s.particles, rounds=s.rounds, seed=s.seed, geometry=geometry,
                              measurement=measurement, params=self.density_params(geometry), device=self.device, near=s.near)

    def reset(self, robot: Robot, observation: Any) -> None:
        self._action = None
        self.actions_taken = 0
        super().reset(robot, observation)

    def _filter_step(self, q: torch.Tensor | None, objects: Any):
        action, self._action = self._action, None
        if action is not None:
            self.actions_taken += 1
        return self.filter.step(q, objects, action=action)
