"""Sequential importance sampling over the joint shape state (CenBC, Table 3.1).

One step: draw ``X_{t+1}`` from the proposal ``f`` and weight once by the dynamics over the
proposal (the initial weighting; the two cancel when the proposal is the dynamics); then
``rounds`` times add the other log-factors that the model attaches to the new slice (input
influence and measurement, (3.11)), normalise, and resample between rounds (and after the last
when the ESS falls under ``ess_threshold * N``); predict with the weighted mean. The estimate
(state, ESS, particles, log-weights) is taken after the last weighting, before its resampling.
The decoupled backend (DecBC) is this filter with the MNSF as its input term.

When every factor is an analytic one, the same step also exists fused into one program
(:mod:`inference.fused`): ``fused="native"`` runs it as C built when pgm-snake is installed
(CPU, float32, :mod:`inference.native`), ``fused="compiled"`` through ``torch.compile``, ``fused="eager"`` as
plain torch; ``fused=True`` takes the native form where it can be built, else the compiled one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from inference.base import Estimate, Prior, Surroundings, checked_objects, checked_prior, guard_log_weights, named_spreads, positive_int
from inference.resampling import get_resampler, normalise_log_weights
from models.densities import RandomWalk

__all__ = ["WeightTerm", "JointStateFilter"]

# term(x_new [N, L, D], x_old [N, L, D], observation [L, D] | None, objects | None) -> [N]
TermFn = Callable[[torch.Tensor, torch.Tensor, "torch.Tensor | None", "Surroundings | None"], torch.Tensor]


@dataclass(frozen=True)
class WeightTerm:
    """One log-factor of the weight update, named after the factor of the graph it stands for."""

    name: str
    fn: TermFn
    sign: float = 1.0  # -1 for the proposal, which divides
    every_round: bool = True  # False: applied once per step (dynamics, proposal: the initial weighting)
    uses_action: bool = False  # the term reads the step's action (a modulated transition): fn(..., action=a)


class JointStateFilter:
    """A particle filter over ``[N, L, D]`` shape particles with an assembled weight update."""

    def __init__(
        self,
        n_particles: int,
        n_links: int,
        terms: list[WeightTerm],
        proposal: RandomWalk,
        rounds: int = 3,
        resampler: str = "systematic",
        ess_threshold: float = 0.5,
        seed: int = 0,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
        state_dim: int = 2,
        name: str = "sis",
        fused: bool | str = False,
        observation_shape: tuple[int, ...] | None = None,
        action_shape: tuple[int, ...] | None = None,
    ) -> None:
        for what, value in (("particles", n_particles), ("links", n_links), ("rounds", rounds), ("state_dim", state_dim)):
            positive_int(what, value)
        if not 0.0 <= ess_threshold <= 1.0:
            raise ValueError(f"ess_threshold must be in [0, 1], got {ess_threshold}")
        self.n, self.L, self.D = n_particles, n_links, state_dim
        self.observation_shape = (n_links, state_dim) if observation_shape is None else tuple(observation_shape)
        #: the shape of the action a step takes (None: the model has no action; see :meth:`step`)
        self.action_shape = None if action_shape is None else tuple(action_shape)
        self.terms, self.proposal = list(terms), proposal
        self.rounds, self.ess_threshold = rounds, ess_threshold
        self.resample = get_resampler(resampler)
        self.device, self.dtype = torch.device(device), dtype
        self.seed = seed
        self.name = name
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.particles: torch.Tensor | None = None
        self.log_weights: torch.Tensor | None = None
        self.degenerate_steps = 0
        self._uniform: torch.Tensor | None = None
        self.fused_fallback: str | None = None
        #: with True, each estimate's ``info["factor_spread"]`` holds every factor's spread over the
        #: particles (:func:`inference.base.factor_spread`, nats per weighting; generic step only)
        self.record_factors = False
        self.fused = self._fused_step(fused)

    def _fused_step(self, fused: bool | str):
        """The :class:`inference.fused.FusedStep` for ``fused`` (None when False); refuses a model it cannot fuse."""
        if fused is False:
            return None
        if fused not in (True, "native", "compiled", "eager"):
            raise ValueError(f"fused must be False, True, 'native', 'compiled' or 'eager', got {fused!r}")
        if self.action_shape is not None:
            raise ValueError(f"{self.name}: cannot fuse this filter's step: its transition is modulated by an action (use fused=False)")
        from inference.fused import FusedPlan, FusedStep, fusable

        parts, why = fusable(self.terms, self.proposal, self.resample, self.D)
        if parts is None:
            raise ValueError(f"{self.name}: cannot fuse this filter's step: {why}")
        from inference.resampling import stratified

        sigma = self.proposal.sigma
        sigma = (float(sigma),) if isinstance(sigma, (int, float)) else tuple(float(v) for v in sigma)
        inp, meas = parts.get("input"), parts.get("measurement")
        plan = FusedPlan(
            n=self.n, links=self.L, dim=self.D, rounds=self.rounds, ess_threshold=self.ess_threshold,
            stratified=self.resample is stratified, sigma=sigma,
            geometry=None if inp is None else inp.geometry,
            **({} if inp is None else dict(sigma_a=inp.sigma_a, sigma_r=inp.sigma_r, alpha_r=inp.alpha_r)),
            **({} if inp is None or inp.mnsf is None else dict(mnsf=True, sigma_c=inp.mnsf.sigma_c, reach=inp.mnsf.reach)),
            **({} if meas is None else dict(measurement=meas.kind, **({"sigma_m": meas.sigma_m} if meas.kind == "bhattacharyya"
                                                                     else {"sigma_o": meas.sigma_o}))),
        )
        if plan.geometry is not None and plan.geometry.n_joints != self.L:
            raise ValueError(f"{self.name}: cannot fuse: the geometry has {plan.geometry.n_joints} joints, the state {self.L} links")
        if fused in (True, "native"):
            from inference.native import NativeKernelUnavailable, NativeStep

            try:
                return NativeStep(plan, inp, dtype=self.dtype, device=self.device)
            except NativeKernelUnavailable as e:
                if fused == "native" or plan.mnsf:
                    raise ValueError(f"{self.name}: fused={fused!r} is not available: {e}") from None
                self.fused_fallback = str(e)  # fused=True: the compiled torch program instead
        try:
            return FusedStep(plan, inp, dtype=self.dtype, device=self.device, compiled=fused != "eager")
        except ValueError as e:
            raise ValueError(f"{self.name}: {e}") from None

    def init(self, prior: Prior) -> Estimate:
        """Draw the initial particles from the prior; weights uniform."""
        prior = checked_prior(prior, self.L, self.D)
        self.generator.manual_seed(self.seed)
        mean = prior.mean.to(self.device, self.dtype)
        std = prior.std.to(self.device, self.dtype)
        noise = torch.randn((self.n, self.L, self.D), generator=self.generator, device=self.device, dtype=self.dtype)
        self.particles = mean + std * noise
        self.log_weights = torch.full((self.n,), -torch.log(torch.tensor(float(self.n))).item(), device=self.device, dtype=self.dtype)
        self.degenerate_steps = 0
        return self._estimate(self.particles, self.log_weights, False, False)

    def start(self, particles: torch.Tensor) -> Estimate:
        """Start from given particles ``[N, L, D]`` (e.g. drawn from a first-slice density with this
        filter's generator, seeded by the caller); weights uniform."""
        if tuple(particles.shape) != (self.n, self.L, self.D):
            raise ValueError(f"particles must be [{self.n}, {self.L}, {self.D}], got {list(particles.shape)}")
        if not bool(torch.isfinite(particles).all()):
            raise ValueError("the initial particles hold NaN or inf")
        self.particles = particles.to(self.device, self.dtype)
        self.log_weights = torch.full((self.n,), -math.log(self.n), device=self.device, dtype=self.dtype)
        self.degenerate_steps = 0
        return self._estimate(self.particles, self.log_weights, False, False)

    def _estimate(self, x: torch.Tensor, log_w: torch.Tensor, resampled: bool, recovered: bool,
                  w: torch.Tensor | None = None, ess: float | None = None, **info) -> Estimate:
        """``log_w`` normalised; ``w = exp(log_w)`` and the ESS when the caller has them already."""
        w = torch.exp(log_w) if w is None else w
        state = (w[:, None] * x.reshape(self.n, -1)).sum(0).reshape(x.shape[1:])
        ess = float(1.0 / (w * w).sum()) if ess is None else ess
        return Estimate(state, ess, x, log_w, resampled, recovered, info)

    def _resample(self, w: torch.Tensor, *arrays: torch.Tensor) -> tuple[torch.Tensor, ...]:
        idx = self.resample(w, self.generator)
        if self._uniform is None or self._uniform.dtype != w.dtype:
            self._uniform = torch.full_like(w, -math.log(self.n))
        return (self._uniform, *(a.index_select(0, idx) for a in arrays))  # index_select: faster than a[idx] on CPU

    def checked_action(self, action: object) -> torch.Tensor | None:
        """The step's action as a tensor of :attr:`action_shape` (zeros when None: the transition
        unmodulated); an action given to a filter whose model has none, a wrong shape or a
        non-finite value raise ``ValueError`` naming the problem."""
        if self.action_shape is None:
            if action is not None:
                raise ValueError(f"{self.name}: this filter's model has no action (add a variable with role 'action' "
                                 f"and an edge a[t] -> x[t+1])")
            return None
        if action is None:
            return torch.zeros(self.action_shape, device=self.device, dtype=self.dtype)
        try:
            a = torch.as_tensor(action, device=self.device, dtype=self.dtype)
        except (TypeError, ValueError, RuntimeError):
            raise ValueError(f"{self.name}: the action must be numbers of shape {list(self.action_shape)}, got {action!r}") from None
        if tuple(a.shape) != self.action_shape:
            raise ValueError(f"{self.name}: the action must have shape {list(self.action_shape)}, got {list(a.shape)}")
        if not bool(torch.isfinite(a).all()):
            raise ValueError(f"{self.name}: the action holds NaN or inf: {a.tolist()}")
        return a

    def step(self, observation: torch.Tensor | None, objects: Surroundings | None = None, action: object = None) -> Estimate:
        """Predict ``X_{t+1}`` given the observation ``Q_t`` (``[L, D]`` or None), the objects and,
        for a model with an action (the coach models, (6.7)), the agent's action ``a_t``."""
        if self.particles is None:
            raise RuntimeError(f"{self.name}: call init(prior) before step()")
        action = self.checked_action(action)
        if observation is not None:
            observation = torch.as_tensor(observation, device=self.device, dtype=self.dtype)
            if tuple(observation.shape) != self.observation_shape:
                raise ValueError(f"observation must be {list(self.observation_shape)}, got {list(observation.shape)}")
            if not math.isfinite(float(observation.sum())):  # one reduction: any NaN or inf makes the sum so
                observation = None  # a lost reading: weight by the other factors only
        objects = checked_objects(objects)
        if objects is not None:
            objects = objects.to(self.device, self.dtype)
        if self.fused is not None:
            return self._step_fused(observation, objects)
        x_old = self.particles
        x_new = self.proposal.sample(x_old, self.generator) if action is None else self.proposal.sample(x_old, self.generator, action)
        log_w = self.log_weights
        resampled = recovered = False
        once = [t for t in self.terms if not t.every_round]
        if once:
            incr = sum(t.sign * (t.fn(x_new, x_old, observation, objects, action=action) if t.uses_action
                                 else t.fn(x_new, x_old, observation, objects)) for t in once)
            log_w, dead = guard_log_weights(log_w, log_w + incr)
            log_w = normalise_log_weights(log_w)
        repeated = [t for t in self.terms if t.every_round]
        # The factors depend on the particles only, and resampling only re-indexes them, so they
        # are evaluated once and re-indexed in later rounds (the same numbers Table 3.1 recomputes).
        incr = None
        recorded: dict[str, torch.Tensor] = {}
        for term in repeated:
            value = term.fn(x_new, x_old, observation, objects)
            value = value if term.sign == 1.0 else term.sign * value
            incr = value if incr is None else incr + value
            if self.record_factors:
                kind = term.name.split(" ", 1)[0]
                recorded[kind] = value
                for part, v in getattr(term.fn, "last_parts", {}).items():  # e.g. the input's target and obstacles
                    recorded[f"{kind}_{part}"] = v
        spreads = named_spreads(recorded)
        if incr is None:
            incr = torch.zeros_like(log_w)
        # the degeneracy rule (inference.base.guard_log_weights), with NaN and +inf turned to -inf once
        # for all rounds: log_w is never NaN or +inf, so log_w + incr then needs no cleaning, and
        # resampling only re-indexes incr (the same numbers as guarding every round)
        neg_inf = float("-inf")
        incr = torch.nan_to_num(incr, nan=neg_inf, posinf=neg_inf, neginf=neg_inf)
        for j in range(self.rounds):
            new_w = log_w + incr
            if bool(torch.isneginf(new_w).all()):  # no particle left: this weighting is dropped
                new_w = log_w
                recovered = True
                self.degenerate_steps += 1
            log_w = normalise_log_weights(new_w)
            w = torch.exp(log_w)
            last = j == self.rounds - 1
            ess = float(1.0 / (w * w).sum()) if last else 0.0
            if last:
                estimate = self._estimate(x_new, log_w, resampled, recovered, w=w, ess=ess,
                                          **({"factor_spread": spreads} if self.record_factors else {}))
            if not last or ess < self.ess_threshold * self.n:
                # every factor is evaluated already: only the new particles and their factors move
                log_w, x_new, incr = self._resample(w, x_new, incr)
                resampled = True
        self.particles, self.log_weights = x_new, log_w
        return estimate

    def _step_fused(self, observation: torch.Tensor | None, objects: Surroundings | None) -> Estimate:
        state, ess, particles, log_w, next_x, next_lw, dead = self.fused(
            self.particles, self.log_weights, self.generator, observation, objects)
        dead = int(dead)  # the torch forms return tensors, the native one numbers
        self.degenerate_steps += dead
        self.particles, self.log_weights = next_x, next_lw
        return Estimate(state, float(ess), particles, log_w, self.rounds > 1, dead > 0, {})
