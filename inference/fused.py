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

from inference.base import Surroundings
from models.densities import default_density_params
from models.kinematics import SnakeGeometry

__all__ = ["FusedPlan", "FusedStep", "NearPairs", "fusable", "layout_matrix", "PAIR_BLOCK"]

PAIR_BLOCK = 8  # near pairs are padded to a multiple of this (and to at least this many)
_FAR = 1.0e4  # m: a padding pair's obstacle distance; exp(-min(d^2/sigma^2, 60)) / alpha leaves 1.0 exactly
_MAX_EXP = 60.0  # the clamp of models.densities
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
    sigma = proposal.sigma
    if not isinstance(sigma, (int, float)) and len(tuple(sigma)) not in (1, dim):
        return None, f"proposal sigma {sigma!r} does not match the state dimension {dim}"
    for t in terms:
        if not t.every_round:
            return None, f"term {t.name!r}: a proposal other than the dynamics"
        if isinstance(t.fn, InputInfluence) and "input" not in parts and t.sign == 1.0:
            parts["input"] = t.fn
        elif isinstance(t.fn, Measurement) and "measurement" not in parts and t.sign == 1.0:
            parts["measurement"] = t.fn
        else:
            return None, f"term {t.name!r} ({type(t.fn).__name__}) has no fused form"
    return parts, ""


def layout_matrix(n_joints: int, dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu") -> torch.Tensor:
    """``M`` ``[L+1, L+1]``: link centres relative to the head from the link directions ``d``,
    ``centre_i = head - (l/2) sum_k d_k M[k, i]`` (``= head - (l/2)(2 S_i - d_i - d_0)``).

    >>> layout_matrix(2).tolist()
    [[0.0, 1.0, 1.0], [0.0, 1.0, 2.0], [0.0, 0.0, 1.0]]
    """
    L = n_joints
    M = 2.0 * torch.triu(torch.ones(L + 1, L + 1, dtype=torch.float64))  # 2 S_i
    M -= torch.eye(L + 1, dtype=torch.float64)  # - d_i
    M[0, :] -= 1.0  # - d_0
    return M.to(device=device, dtype=dtype)


def _log_factor(plan: FusedPlan, x_new: torch.Tensor, q: torch.Tensor, scalars: torch.Tensor,
                pair_cols: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
    """The log-factors of the new slice ``[N]``: input influence (3.13)-(3.14) and measurement."""
    n, L, D = plan.n, plan.links, plan.dim
    incr = torch.zeros(n, dtype=x_new.dtype, device=x_new.device)
    if plan.geometry is not None:
        geo = plan.geometry
        h = geo.horizon
        yaw = scalars[7:]
        # predicted geometry, as models.kinematics.predict_links
        heading = torch.atan2(torch.sin(yaw).mean(), torch.cos(yaw).mean())
        amp, off = x_new[..., 0], x_new[..., 1]  # [N, L]
        mean_amp, mean_off = amp.mean(dim=1), off.mean(dim=1)
        phases = torch.arange(1, L + 1, dtype=x_new.dtype, device=x_new.device) * geo.phase_lag
        theta = amp * torch.sin(phases + geo.omega * (scalars[2] + h)) + off  # joint angles [N, L]
        rel = torch.cat([torch.zeros_like(theta[:, :1]), torch.cumsum(theta, dim=1)], dim=1)  # [N, L+1]
        new_heading = heading - (geo.turn_gain * h) * mean_off
        link_heading = rel + (new_heading - rel.mean(dim=1))[:, None]
        mid = heading - (0.5 * geo.turn_gain * h) * mean_off
        step = (geo.speed_gain * h) * mean_amp
        head_x, head_y = scalars[0] + step * torch.cos(mid), scalars[1] + step * torch.sin(mid)  # [N]
        # (3.13) target attraction on the predicted head
        dtx, dty = head_x - scalars[3], head_y - scalars[4]
        incr = incr + scalars[6] * (dtx * dtx + dty * dty) * (-1.0 / plan.sigma_a**2)
        # the near links' centres, head - (l/2) d M[:, i]: one product with the pairs' columns of M
        trig = torch.cat([torch.cos(link_heading), torch.sin(link_heading)])  # [2N, L+1]
        rel_xy = torch.mm(trig, pair_cols)  # [2N, P]
        half = 0.5 * geo.link_length
        px = (head_x[:, None] - pairs[0]) - half * rel_xy[:n]
        py = (head_y[:, None] - pairs[1]) - half * rel_xy[n:]
        # (3.14) obstacle repulsion over the near (link, obstacle) pairs
        gap = torch.clamp(torch.sqrt(px * px + py * py) - pairs[2], min=0.0)
        arg = torch.clamp(gap * gap * (1.0 / plan.sigma_r**2), max=_MAX_EXP)
        incr = incr + torch.log(1.0 - torch.exp(-arg) * (1.0 / plan.alpha_r)).sum(dim=1)
    if plan.measurement is not None:
        diff = (x_new - q).reshape(n, -1)
        ss = (diff * diff).sum(dim=1)
        if plan.measurement == "bhattacharyya":  # (3.15), equal variances: d = |x - q|^2 / (8 v)
            dm = ss * (1.0 / (8.0 * plan.particle_var))
            incr = incr - scalars[5] * (dm * dm) * (1.0 / plan.sigma_m**2)
        else:  # (5.2.3)
            const = L * D * (math.log(plan.sigma_o) + 0.5 * math.log(2 * math.pi))
            incr = incr - scalars[5] * (ss * (0.5 / plan.sigma_o**2) + const)
    return incr


def _step(plan: FusedPlan, x: torch.Tensor, log_w: torch.Tensor, noise: torch.Tensor, offsets: torch.Tensor,
          q: torch.Tensor, scalars: torch.Tensor, pair_cols: torch.Tensor, pairs: torch.Tensor):
    """The step, as a function of tensors only.

    ``noise`` ``[N, L, D]`` standard normals for the proposal, ``offsets`` ``[rounds, 1]``
    (systematic) or ``[rounds, N]`` (stratified) uniforms for the resampling; ``scalars``: head x,
    head y, gait time, target x, target y, observation on (0/1), target on (0/1), then the link
    yaws; ``pair_cols`` ``[L+1, P]`` the column of :func:`layout_matrix` for each near (link,
    obstacle) pair's link and ``pairs`` ``[3, P]`` its obstacle's x, y and radius (padded).
    Returns (state, ess, particles, log-weights, next particles, next log-weights, dead rounds).
    """
    n, L, D = plan.n, plan.links, plan.dim
    sigma = torch.tensor(plan.sigma, dtype=x.dtype, device=x.device) if len(plan.sigma) > 1 else plan.sigma[0]
    x_new = noise * sigma + x  # (3.11): the proposal is the dynamics
    incr = _log_factor(plan, x_new, q, scalars, pair_cols, pairs)
    # the degeneracy rule of inference.base: NaN and +inf count as -inf
    incr = torch.nan_to_num(incr, nan=-math.inf, posinf=-math.inf, neginf=-math.inf)
    grid = torch.arange(n, dtype=x.dtype, device=x.device) * (1.0 / n)
    ancestors = torch.arange(n, device=x.device)
    base = log_w
    dead_rounds = torch.zeros((), dtype=torch.long, device=x.device)
    for j in range(plan.rounds):
        new = base + (incr[ancestors] if j else incr)
        dead = torch.isneginf(new).all()
        dead_rounds = dead_rounds + dead.long()
        lw = torch.where(dead, base, new)
        top = lw.max()
        w = torch.exp(lw - top)
        cdf = torch.cumsum(w, dim=0)
        total = cdf[-1]
        u = (grid + offsets[j] * (1.0 / n)) * total
        idx = torch.searchsorted(cdf, u, right=True).clamp(max=n - 1)
        if j < plan.rounds - 1:
            ancestors = ancestors[idx]
            base = torch.zeros_like(log_w)  # uniform after resampling (normalised below)
    w_norm = w / total
    log_norm = (lw - top) - torch.log(total)
    particles = x_new[ancestors]
    state = (w_norm[:, None] * particles.reshape(n, -1)).sum(dim=0).reshape(L, D)
    ess = 1.0 / (w_norm * w_norm).sum()
    resample = ess < plan.ess_threshold * n
    next_x = torch.where(resample, particles[idx], particles)
    next_lw = torch.where(resample, torch.full_like(log_norm, -math.log(n)), log_norm)
    return state, ess, particles, log_norm, next_x, next_lw, dead_rounds


class NearPairs:
    """The near (link, obstacle) pairs of :meth:`inference.terms.InputInfluence.near_pairs` for a
    step's surroundings, as (link, obstacle x, obstacle y, radius), put in the form a fused step
    takes by ``_format`` and cached per surroundings object."""

    input_term = None
    plan: FusedPlan
    _pairs_for: Surroundings | None = None

    def _format(self, found: tuple[torch.Tensor, ...] | None):
        raise NotImplementedError

    def _pairs(self, s: Surroundings):
        if s is self._pairs_for:
            return self._pairs_cache
        found = None
        if s.obstacles.numel():
            li, ki = self.input_term.near_pairs(s)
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

    def log_factor(self, x_new: torch.Tensor, observation: torch.Tensor | None, objects: Surroundings | None) -> torch.Tensor:
        """The new slice's log-factors ``[N]`` for particles ``x_new``, uncompiled (for checks)."""
        return _log_factor(self.plan, x_new, *self._inputs(observation, objects))

    def _inputs(self, observation: torch.Tensor | None, objects: Surroundings | None) -> tuple[torch.Tensor, ...]:
        """(observation, scalars, pair columns, pairs) of :func:`_step`."""
        plan = self.plan
        q = self._zeros_q if observation is None else observation
        if plan.geometry is not None and objects is not None:
            s = objects
            hx, hy = s.link_xy[0].tolist()
            tx, ty = (0.0, 0.0) if s.target is None else s.target.tolist()
            scalars = torch.tensor([hx, hy, float(s.time), tx, ty, float(observation is not None),
                                    float(s.target is not None), *s.link_yaw.tolist()], dtype=self.dtype, device=self.device)
            pairs = self._pairs(s)
        else:  # no objects: the input factor is flat (zero log-factor)
            scalars = torch.tensor([0.0] * 5 + [float(observation is not None), 0.0] + [0.0] * (plan.links + 1),
                                   dtype=self.dtype, device=self.device)
            pairs = self._no_pairs
        return (q, scalars, *pairs)

    def __call__(self, x: torch.Tensor, log_w: torch.Tensor, generator: torch.Generator,
                 observation: torch.Tensor | None, objects: Surroundings | None):
        noise = torch.randn(x.shape, generator=generator, dtype=self.dtype, device=self.device)
        offsets = torch.rand(self._offsets, generator=generator, dtype=self.dtype, device=self.device)
        return self._fn(x, log_w, noise, offsets, *self._inputs(observation, objects))
