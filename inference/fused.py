"""One SIS step (Table 3.1) as a single tensor program, for :func:`torch.compile` (and the
model of its native form, :mod:`inference.native`).

The generic :class:`inference.sis.JointStateFilter` adds up the log-factors the compiler
assembled, one small tensor operation at a time; at the thesis's sizes (a few hundred
particles, 6-12 links) that costs more in per-operation overhead than in arithmetic. When every
factor is one of the analytic ones — random-walk dynamics as the proposal (3.11), the input
influence (3.12)-(3.14) without the MNSF, and the measurement (3.15) or (5.2.3) — the whole
step (proposal, factors, the ``J`` rounds of re-weighting and systematic or stratified
resampling, the estimate) is written here once as a pure function of tensors, which
``torch.compile`` turns into a few fused loops. The numbers are those of the generic filter
(tests check the log-factors and the resampling against it); only the order of floating-point
sums differs.

The kinematic prediction is that of :func:`models.kinematics.predict_links`; the centres of
the links near an obstacle come out of one matrix product of the link directions with the
columns of :func:`layout_matrix` (``centre_i = head - (l/2) (2 S_i - d_i - d_0)``, ``S_i`` the
cumulative sum of the directions) for those links.

Obstacle pairs are padded to a multiple of :data:`PAIR_BLOCK` with a pair far away, whose
factor is exactly 1, so that the compiled program sees no empty dimension (no recompilation
when the number of near pairs changes: that dimension is compiled as dynamic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from inference.base import Surroundings, guard_log_weights
from inference.resampling import inverse_cdf, normalise_log_weights, systematic_points
from models.densities import attraction_log_factor, default_density_params, gaussian_observation, repulsion_log_factor, shape_likelihood
from models.kinematics import SnakeGeometry, layout_matrix, link_centres, predicted_pose, travel_heading

__all__ = ["FusedPlan", "FusedStep", "NearPairs", "fusable", "layout_matrix", "PAIR_BLOCK"]

PAIR_BLOCK = 8  # near pairs are padded to a multiple of this (and to at least this many)
_FAR = 1.0e4  # m: a padding pair's obstacle distance; exp(-min(d^2/sigma^2, 60)) / alpha leaves 1.0 exactly
_D = default_density_params()


@dataclass(frozen=True)
class FusedPlan:
    """What the fused step computes: the static part of the model (sizes, constants, which factors)."""

    n: int
    links: int
    dim: int
    rounds: int
    ess_threshold: float
    stratified: bool
    sigma: tuple[float, ...]  # proposal = dynamics: random-walk scale per component
    geometry: SnakeGeometry | None  # None: no input factor
    # the densities' parameters; the defaults are the parameter sets' (models.densities), used
    # only where the plan has no such factor
    sigma_a: float = _D["sigma_a"]
    sigma_r: float = _D["sigma_r"]
    alpha_r: float = _D["alpha_r"]
    measurement: str | None = None  # "bhattacharyya" | "gaussian" | None
    sigma_m: float = _D["sigma_m"]
    sigma_o: float = _D["sigma_o"]
    particle_var: float = 0.01  # the Bhattacharyya variances of (3.15), equal (models.densities.shape_likelihood)
    mnsf: bool = False  # the obstacle factor is DecBC's MNSF (4.19): the native form only
    sigma_c: float = _D["sigma_c"]
    reach: float = _D["reach"]


def fusable(terms: list, proposal, resampler, dim: int) -> tuple[dict | None, str]:
    """``(parts, "")`` when every weight term has a fused form, else ``(None, reason)``.

    ``parts`` names the input influence and the measurement terms found (``"input"``,
    ``"measurement"``); the caller builds the :class:`FusedPlan` (an input influence with the MNSF
    has a native form only).
    """
    from inference.resampling import stratified, systematic
    from inference.terms import InputInfluence, Measurement

    parts: dict = {}
    if resampler not in (systematic, stratified):
        return None, f"resampler {getattr(resampler, '__name__', resampler)!r} (fused: systematic or stratified)"
    if hasattr(proposal, "fold"):
        return None, f"the proposal {type(proposal).__name__} reflects at bounds (no fused form yet)"
    sigma = proposal.sigma
    if not isinstance(sigma, (int, float)) and len(tuple(sigma)) not in (1, dim):
        return None, f"proposal sigma {sigma!r} does not match the state dimension {dim}"
    for t in terms:
        if not t.every_round:
            return None, f"term {t.name!r}: a proposal other than the dynamics"
        if isinstance(t.fn, InputInfluence) and getattr(t.fn.geometry, "anchor", "head") != "head":
            return None, "the fused step predicts the body from the head (geometry anchor 'head'), not from its centroid"
        if isinstance(t.fn, InputInfluence) and getattr(t.fn.geometry, "sweep", 1) != 1:
            return None, "the fused step scores the obstacles on the horizon's end only (geometry sweep 1)"
        if isinstance(t.fn, InputInfluence) and t.fn.attraction_point != "head":
            return None, "the fused step scores the target attraction on the predicted head only (attraction_point 'head')"
        if isinstance(t.fn, InputInfluence) and t.fn.reach_a > 0:
            return None, "the fused step's target attraction is (3.13) everywhere (reach_a 0), not the one linear beyond reach_a"
        if isinstance(t.fn, InputInfluence) and t.fn.weight_r != 1.0:
            return None, "the fused step's obstacle factor is (3.14) untempered (weight_r 1)"
        if isinstance(t.fn, InputInfluence) and t.fn.stimulus is not None:
            return None, "the fused step evaluates the analytic (3.14) kernel only, not a learned object-link stimulus"
        if isinstance(t.fn, InputInfluence) and t.fn.mnsf is not None and t.fn.mnsf.object_combine != "sum":
            return None, "the native MNSF sums over a group's objects (4.13) (object_combine 'sum')"
        if isinstance(t.fn, InputInfluence) and t.fn.mnsf is not None and t.fn.mnsf.stimulus_link != "first":
            return None, "the native MNSF evaluates the object-link stimulus on each group's first link only"
        if isinstance(t.fn, InputInfluence) and t.fn.mnsf is not None and t.fn.mnsf.propagation_ratio != "density":
            return None, "the native MNSF evaluates the propagation ratio (4.15) as two normalised Gaussians only (propagation_ratio 'density')"
        if isinstance(t.fn, InputInfluence) and t.fn.mnsf is not None and (t.fn.mnsf.constraint or t.fn.mnsf.propagation):
            return None, "the native MNSF evaluates the analytic link constraint and propagation only, not learned ones"
        if isinstance(t.fn, InputInfluence) and "input" not in parts and t.sign == 1.0:
            parts["input"] = t.fn
        elif isinstance(t.fn, Measurement) and t.fn.kind == "learned":
            return None, "the fused step evaluates the analytic measurements only, not a learned one"
        elif isinstance(t.fn, Measurement) and "measurement" not in parts and t.sign == 1.0:
            parts["measurement"] = t.fn
        else:
            return None, f"term {t.name!r} ({type(t.fn).__name__}) has no fused form"
    return parts, ""


def _log_factor(plan: FusedPlan, x_new: torch.Tensor, q: torch.Tensor, scalars: torch.Tensor,
                pair_cols: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
    """The log-factors of the new slice ``[N]``: input influence (3.13)-(3.14) and measurement, from
    the one definition of each (:mod:`models.densities`, :mod:`models.kinematics`)."""
    n = plan.n
    incr = torch.zeros(n, dtype=x_new.dtype, device=x_new.device)
    if plan.geometry is not None:
        geo = plan.geometry
        phases = torch.arange(1, plan.links + 1, dtype=x_new.dtype, device=x_new.device) * geo.phase_lag
        head_x, head_y, link_heading = predicted_pose(x_new, (scalars[0], scalars[1]), scalars[7], scalars[2], geo, phases)
        dtx, dty = head_x - scalars[3], head_y - scalars[4]
        incr = incr + scalars[6] * attraction_log_factor(dtx * dtx + dty * dty, plan.sigma_a)
        # the near links' centres: the layout's columns for the near (link, obstacle) pairs, one product
        centres = link_centres(head_x, head_y, link_heading, geo, pair_cols)  # [N, P, 2]
        px, py = centres[..., 0] - pairs[0], centres[..., 1] - pairs[1]
        incr = incr + repulsion_log_factor(torch.sqrt(px * px + py * py) - pairs[2], plan.sigma_r, plan.alpha_r).sum(dim=1)
    if plan.measurement == "bhattacharyya":
        incr = incr + scalars[5] * shape_likelihood(x_new, q, plan.sigma_m, plan.particle_var, plan.particle_var)
    elif plan.measurement == "gaussian":
        incr = incr + scalars[5] * gaussian_observation(x_new, q, plan.sigma_o)
    return incr


def _step(plan: FusedPlan, x: torch.Tensor, log_w: torch.Tensor, noise: torch.Tensor, offsets: torch.Tensor,
          q: torch.Tensor, scalars: torch.Tensor, pair_cols: torch.Tensor, pairs: torch.Tensor):
    """The step, as a function of tensors only, built from the generic step's pieces (the degeneracy
    rule of :mod:`inference.base`, the inverse-CDF rule of :mod:`inference.resampling`).

    ``noise`` ``[N, L, D]`` standard normals for the proposal, ``offsets`` ``[rounds, 1]``
    (systematic) or ``[rounds, N]`` (stratified) uniforms for the resampling; ``scalars``: head x,
    head y, gait time, target x, target y, observation on (0/1), target on (0/1), the direction of
    travel; ``pair_cols`` ``[L+1, P]`` the column of :func:`models.kinematics.layout_matrix` for each
    near (link, obstacle) pair's link and ``pairs`` ``[3, P]`` its obstacle's x, y and radius (padded).
    Returns (state, ess, particles, log-weights, next particles, next log-weights, dead rounds).
    """
    n, L, D = plan.n, plan.links, plan.dim
    sigma = torch.tensor(plan.sigma, dtype=x.dtype, device=x.device) if len(plan.sigma) > 1 else plan.sigma[0]
    x_new = noise * sigma + x  # (3.11): the proposal is the dynamics
    incr = _log_factor(plan, x_new, q, scalars, pair_cols, pairs)
    ancestors = torch.arange(n, device=x.device)
    base = log_w
    dead_rounds = torch.zeros((), dtype=torch.long, device=x.device)
    uniform = torch.full_like(log_w, -math.log(n))
    for j in range(plan.rounds):
        lw, dead = guard_log_weights(base, base + (incr[ancestors] if j else incr))
        dead_rounds = dead_rounds + dead.long()
        lw = normalise_log_weights(lw)
        w = torch.exp(lw)
        idx = inverse_cdf(w, systematic_points(n, offsets[j], w))
        if j < plan.rounds - 1:
            ancestors = ancestors[idx]
            base = uniform  # uniform after resampling
    particles = x_new[ancestors]
    state = (w[:, None] * particles.reshape(n, -1)).sum(dim=0).reshape(L, D)
    ess = 1.0 / (w * w).sum()
    resample = ess < plan.ess_threshold * n
    next_x = torch.where(resample, particles[idx], particles)
    next_lw = torch.where(resample, uniform, lw)
    return state, ess, particles, lw, next_x, next_lw, dead_rounds


class NearPairs:
    """The near (link, obstacle) pairs of :meth:`inference.terms.InputInfluence.near_pairs` for a
    step's surroundings, as (link, obstacle x, obstacle y, radius), put in the form a fused step
    takes by ``_format`` and cached per surroundings object."""

    input_term = None
    plan: FusedPlan
    _pairs_for: Surroundings | None = None
    _pairs_x: torch.Tensor | None = None

    def _format(self, found: tuple[torch.Tensor, ...] | None):
        raise NotImplementedError

    def _pairs(self, s: Surroundings, x_old: torch.Tensor | None = None):
        predicted = getattr(self.input_term, "near", "current") == "predicted"
        if s is self._pairs_for and (not predicted or x_old is self._pairs_x):
            return self._pairs_cache
        self._pairs_x = x_old
        found = None
        if s.obstacles.numel():
            li, ki = self.input_term.near_pairs(s, x_old)
            if li.numel():
                if s.link_xy.shape[0] != self.plan.links + 1:
                    raise ValueError(f"the surroundings have {s.link_xy.shape[0]} links; the filter's state has "
                                     f"{self.plan.links} joints ({self.plan.links + 1} links)")
                xy = s.obstacles.index_select(0, ki)
                found = (li, xy[:, 0].contiguous(), xy[:, 1].contiguous(), s.radii.index_select(0, ki))
        self._pairs_for, self._pairs_cache = s, self._format(found)
        return self._pairs_cache


class FusedStep(NearPairs):
    """Prepares a step's inputs (the near pairs, the random numbers, the scalars) and runs
    :func:`_step`, compiled (``compiled=True``: the first call compiles for some seconds, and torch
    caches the result on disk) or eagerly."""

    def __init__(self, plan: FusedPlan, input_term=None, dtype: torch.dtype = torch.float32,
                 device: torch.device | str = "cpu", compiled: bool = True):
        if plan.mnsf:
            raise ValueError("the MNSF (DecBC) has a native fused form only (fused=True or 'native', on the CPU)")
        self.plan, self.input_term = plan, input_term
        self.dtype, self.device = dtype, torch.device(device)
        self._M = layout_matrix(plan.links, dtype=dtype, device=self.device)
        self._offsets = (plan.rounds, plan.n if plan.stratified else 1)
        self._zeros_q = torch.zeros(plan.links, plan.dim, dtype=dtype, device=self.device)
        self._no_pairs = self._pad([], [], [], [])
        self.compiled = compiled
        self._fn = torch.compile(self._call, fullgraph=True, dynamic=False) if compiled else self._call

    def _call(self, *args):
        return _step(self.plan, *args)

    def _pad(self, links: list, xs: list, ys: list, rs: list) -> tuple[torch.Tensor, torch.Tensor]:
        """(layout columns ``[L+1, P]``, obstacles ``[3, P]``): the given pairs, then far-away pairs
        (factor 1 exactly) up to a multiple of :data:`PAIR_BLOCK` (at least one block of it)."""
        opts = dict(dtype=self.dtype, device=self.device)
        p = sum(t.numel() for t in links)
        pad = max(PAIR_BLOCK, -(-p // PAIR_BLOCK) * PAIR_BLOCK) - p
        cols = torch.cat([*(self._M.index_select(1, li) for li in links), torch.zeros(self._M.shape[0], pad, **opts)], dim=1)
        obstacles = torch.stack([torch.cat([*parts, torch.full((pad,), fill, **opts)])
                                 for parts, fill in ((xs, _FAR), (ys, _FAR), (rs, 0.0))])
        for t in (cols, obstacles):
            torch._dynamo.maybe_mark_dynamic(t, 1)  # the number of pairs: one compiled program for all
        return cols, obstacles

    def _format(self, found: tuple[torch.Tensor, ...] | None) -> tuple[torch.Tensor, torch.Tensor]:
        return self._no_pairs if found is None else self._pad(*([t] for t in found))

    def log_factor(self, x_new: torch.Tensor, observation: torch.Tensor | None, objects: Surroundings | None,
                   x_old: torch.Tensor | None = None) -> torch.Tensor:
        """The new slice's log-factors ``[N]`` for particles ``x_new`` (drawn from ``x_old``), uncompiled (for checks)."""
        return _log_factor(self.plan, x_new, *self._inputs(observation, objects, x_old))

    def _inputs(self, observation: torch.Tensor | None, objects: Surroundings | None,
                x_old: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        """(observation, scalars, pair columns, pairs) of :func:`_step`."""
        plan = self.plan
        q = self._zeros_q if observation is None else observation
        if plan.geometry is not None and objects is not None:
            s = objects
            hx, hy = s.link_xy[0].tolist()
            tx, ty = (0.0, 0.0) if s.target is None else s.target.tolist()
            scalars = torch.tensor([hx, hy, float(s.time), tx, ty, float(observation is not None),
                                    float(s.target is not None), travel_heading(s.link_yaw)], dtype=self.dtype, device=self.device)
            pairs = self._pairs(s, x_old)
        else:  # no objects: the input factor is flat (zero log-factor)
            scalars = torch.tensor([0.0] * 5 + [float(observation is not None), 0.0, 0.0], dtype=self.dtype, device=self.device)
            pairs = self._no_pairs
        return (q, scalars, *pairs)

    def __call__(self, x: torch.Tensor, log_w: torch.Tensor, generator: torch.Generator,
                 observation: torch.Tensor | None, objects: Surroundings | None):
        noise = torch.randn(x.shape, generator=generator, dtype=self.dtype, device=self.device)
        offsets = torch.rand(self._offsets, generator=generator, dtype=self.dtype, device=self.device)
        return self._fn(x, log_w, noise, offsets, *self._inputs(observation, objects, x))
