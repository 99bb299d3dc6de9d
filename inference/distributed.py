"""Distributed per-link message passing (DisBC, (5.14)-(5.17)).

Every link ``i`` runs its own filter over its own ``(A, gamma)``: particles ``[L, N, D]``,
log-weights ``[L, N]``, one random generator per link (the randomness a per-link worker
would own). A step, batched over all links:

    w^{i,n} ∝ w^{i,n}_prev  p(q^i | x^{i,n})  prod_{j in A(i)} m_{j->i}(x^{i,n})  sum_k p(o^{i,k} | x^{i,n})    (5.17)
    m_{j->i}(x^{i,n}) = sum_{n'} w^{j,n'} p(q^j | x^{j,n'}) p(x^{j,n'} | x^{i,n})

The neighbour sets ``A(i)`` come from the graph's lines between links. A neighbour listed in
``failed`` sends no message: link ``i`` carries on with its own terms, and the estimate's
``info["missing_messages"]`` reports it.

Message schemes (``messages=``), each computed for all ordered neighbour pairs at once:

- ``"exact"``: (5.17) as written, every receiving particle against every sending one,
  ``O(L N^2)``, in chunks (of pairs, or of receiving particles when one pair is larger) so that the
  temporary tensor stays under ``chunk_bytes``.
- ``"subsample"``: ``message_samples`` (M) sending particles drawn by their weight (systematic
  resampling, the receiving link's own message generator), the ``N'_s`` of (5.17): ``O(L N M)``,
  an unbiased estimate of the sum; works with any inter-link density.
- ``"gaussian"``: the sending cloud moment-matched, ``m(x) = mass N(x; mu_j, sigma_c^2 I +
  Sigma_j)``: ``O(L N)``; exact when the sender's cloud is Gaussian, and close when the coupling
  ``sigma_c`` is wider than the cloud.
- ``"auto"`` (the default): ``exact`` while the exact messages' work, links x particles^2, stays
  within ``AUTO_EXACT_BUDGET`` (8 links x 500 particles, 64 x 176), ``gaussian`` above.

Measured errors (the largest total-variation distance of a link's weights from the exact ones,
``tests/inference/test_messages.py`` and ``bench/messages.py``) are in ``MESSAGE_ERRORS``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable

import torch

from inference.base import Estimate, Prior, Surroundings, checked_objects, checked_prior, guard_log_weights, named_spreads, positive_int
from inference.resampling import effective_sample_size, get_resampler, normalise_log_weights
from inference.terms import body_obstacle_log_factor
from models.densities import (
    RandomWalk,
    attraction_log_factor,
    check_near,
    default_density_params,
    gaussian_observation,
    inter_link_log_kernel,
    near_obstacles,
    near_predicted_obstacles,
    relative_posture,
    repulsion_log_factor,
    stimulus_log_factor,
)
from models.image_density import ImageObservation
from models.kinematics import (
    SnakeGeometry,
    centroid_offset,
    link_centres,
    predict_head,
    predict_link_local,
    predicted_pose,
    swept_horizons,
    travel_heading,
)
from models.learned import LearnedCoupling, LearnedObservation, LearnedStimulus

__all__ = ["DistributedFilter", "message", "pair_log_likelihood", "subsampled_message", "gaussian_message", "MESSAGE_SCHEMES", "AUTO_EXACT_BUDGET",
           "MESSAGE_ERRORS", "message_scheme_for"]

MESSAGE_SCHEMES = ("exact", "subsample", "gaussian")
_D = default_density_params()  # the engine's defaults are the densities' (models.densities), written there once
_CACHE_ELEMENTS = 2**19  # floats per temporary block of the subsampled messages (2 MiB)
#: ``messages="auto"`` takes the exact messages while links x particles^2 stays within this
AUTO_EXACT_BUDGET = 2_000_000
#: the total-variation bound each scheme is tested to (L = 8 links, N <= 1000, sigma_c = sigma_o = 0.1,
#: clouds of std 0.05-0.2 rad, subsample with M = 128); exact is the reference
MESSAGE_ERRORS = {"subsample": 0.06, "gaussian": 0.04}


def message_scheme_for(messages: str, n_particles: int, n_links: int) -> str:
    """The scheme ``messages`` names for ``n_particles`` per link on ``n_links`` links (``"auto"`` resolved).

    >>> message_scheme_for("auto", 500, 8), message_scheme_for("auto", 500, 64), message_scheme_for("auto", 90, 64)
    ('exact', 'gaussian', 'exact')
    """
    if messages == "auto":
        return "exact" if n_links * n_particles**2 <= AUTO_EXACT_BUDGET else "gaussian"
    if messages not in MESSAGE_SCHEMES:
        raise ValueError(f"messages must be 'auto' or one of {', '.join(MESSAGE_SCHEMES)}, got {messages!r}")
    return messages


def pair_log_likelihood(x_recv: torch.Tensor, x_send: torch.Tensor, coupling: float | LearnedCoupling) -> torch.Tensor:
    """``log p(x^{j,n'} | x^{i,n})`` for every receiving against every sending particle of a batch of
    pairs, ``[P, N, D]`` and ``[P, N', D]`` -> ``[P, N, N']``: the Gaussian (5.9) of std ``coupling``
    (the one kernel, :func:`models.densities.inter_link_log_kernel`), or a learned inter-link
    likelihood (5.18), ``N(x^j; mu(x^i), diag s(x^i)^2)`` with the receiver's moments."""
    D = x_recv.shape[-1]
    if not isinstance(coupling, LearnedCoupling):
        return inter_link_log_kernel(torch.cdist(x_recv, x_send) ** 2, D, float(coupling))
    mu, std = coupling.moments(x_recv)  # [P, N, D]
    a = 1.0 / (std * std)
    xt = x_send.transpose(1, 2)
    quad = torch.bmm(a, xt * xt) - 2.0 * torch.bmm(a * mu, xt) + (a * mu * mu).sum(-1, keepdim=True)
    return -0.5 * quad.clamp_min_(0.0) - torch.log(std).sum(-1, keepdim=True) - 0.5 * D * math.log(2 * math.pi)


def message(x_recv: torch.Tensor, x_send: torch.Tensor, send_log_w: torch.Tensor, sigma_c: float | LearnedCoupling) -> torch.Tensor:
    """``log m_{j->i}(x^{i,n}) = log sum_{n'} w^{j,n'} p(q^j | x^{j,n'}) p(x^{j,n'} | x^{i,n})`` (5.17) with the
    inter-link likelihood of :func:`pair_log_likelihood`, for a batch of pairs: ``x_recv`` ``[P, N, D]``, ``x_send``
    ``[P, N', D]``, ``send_log_w`` ``[P, N']`` (the sender's log-weight plus its observation term)."""
    lp = pair_log_likelihood(x_recv, x_send, sigma_c)  # [P, N, N']
    return torch.logsumexp(lp + send_log_w[:, None, :], dim=-1)


def subsampled_message(x_recv: torch.Tensor, x_send: torch.Tensor, send_log_w: torch.Tensor, sigma_c: float | LearnedCoupling,
                       offsets: torch.Tensor, samples: int) -> torch.Tensor:
    """(5.17) with ``samples`` sending particles per pair drawn by weight (systematic: one uniform
    ``offsets[p]`` in [0, 1) per pair): ``log mass + log mean_m p(x^{j,m} | x^{i,n})``. Shapes as
    :func:`message`; ``[P, N]``."""
    mass = torch.logsumexp(send_log_w, dim=-1, keepdim=True)  # [P, 1]
    cdf = torch.cumsum(torch.exp(send_log_w - mass), dim=-1)
    cdf[:, -1] = 1.0
    u = (offsets[:, None] + torch.arange(samples, dtype=cdf.dtype, device=cdf.device)) / samples  # [P, M]
    idx = torch.searchsorted(cdf, u).clamp_(max=x_send.shape[1] - 1)
    picked = torch.gather(x_send, 1, idx[..., None].expand(-1, -1, x_send.shape[-1]))  # [P, M, D]
    # receiving particles in blocks, so that the [P, block, M] temporaries stay in cache: linear in N
    block = max(1, _CACHE_ELEMENTS // max(1, x_recv.shape[0] * samples))
    out = torch.empty(x_recv.shape[:2], dtype=x_recv.dtype, device=x_recv.device)
    for s in range(0, x_recv.shape[1], block):
        lp = pair_log_likelihood(x_recv[:, s : s + block], picked, sigma_c)
        out[:, s : s + block] = torch.logsumexp(lp, dim=-1)
    return out + mass - math.log(samples)


def gaussian_message(x_recv: torch.Tensor, x_send: torch.Tensor, send_log_w: torch.Tensor, sigma_c: float | LearnedCoupling) -> torch.Tensor:
    """(5.17) with the sending cloud moment-matched: ``log mass + log N(x^{i,n}; mu_j, sigma_c^2 I + Sigma_j)``
    (the Gaussian (5.9) integrated against a Gaussian cloud); with a learned inter-link likelihood
    ``log mass + log N(mu(x^{i,n}); mu_j, diag s(x^{i,n})^2 + Sigma_j)``. Shapes as :func:`message`; ``[P, N]``."""
    mass = torch.logsumexp(send_log_w, dim=-1)  # [P]
    w = torch.exp(send_log_w - mass[:, None])  # [P, N']
    mu = torch.bmm(w[:, None, :], x_send)[:, 0]  # [P, D]
    centred = x_send - mu[:, None, :]
    D = x_send.shape[-1]
    cov = torch.bmm((centred * w[..., None]).transpose(1, 2), centred)  # [P, D, D]
    if isinstance(sigma_c, LearnedCoupling):  # a covariance per receiving particle: [P, N, D, D]
        m_r, s_r = sigma_c.moments(x_recv)
        chol = torch.linalg.cholesky(cov[:, None] + torch.diag_embed(s_r * s_r))
        z = torch.linalg.solve_triangular(chol, (m_r - mu[:, None, :]).unsqueeze(-1), upper=False)[..., 0]
        log_det = 2.0 * torch.log(torch.diagonal(chol, dim1=-2, dim2=-1)).sum(-1)
        return -0.5 * (z * z).sum(-1) - 0.5 * log_det - 0.5 * D * math.log(2 * math.pi) + mass[:, None]
    s = cov + sigma_c**2 * torch.eye(D, dtype=x_send.dtype, device=x_send.device)
    # N(x; mu, S) with the small [P, D, D] matrices inverted once, the [P, N, D] work as one bmm
    diff = x_recv - mu[:, None, :]
    quad = (torch.bmm(diff, torch.linalg.inv(s)) * diff).sum(-1)  # [P, N]
    log_norm = -0.5 * torch.logdet(s) - 0.5 * D * math.log(2 * math.pi)  # [P]
    return -0.5 * quad + (log_norm + mass)[:, None]


#: where the distributed backend scores a link's obstacles (DistributedFilter.obstacle_prediction): the
#: link's own straight local prediction, its place in the body predicted from the link's state, or
#: the whole body predicted with the link's joint at its state and every other joint at its estimate
#: (with "conditional-share" each of the J links takes a 1/J share of that body's factor; with
#: "conditional-amplitude" only the link's amplitude varies, its offset held at its estimate)
OBSTACLE_PREDICTIONS = ("local", "body", "conditional", "conditional-share", "conditional-amplitude")
#: which head the distributed backend's target term (3.13) attracts (DistributedFilter.predictor):
#: "body", the head if every joint took the link's state, head-anchored (predict_head, O(1) per
#: particle); "anchored", that body's head as the geometry's anchor places it (predicted_pose; with
#: the centroid anchor the head swings with the wave, as CenBC's does; O(joints) per particle);
#: "local", the link's own straight local prediction
PREDICTORS = ("body", "anchored", "local")


def check_link_action(action: object, takes_action: bool, links: int, dim: int, dtype: torch.dtype = torch.float32,
                      device: str | torch.device = "cpu") -> torch.Tensor | None:
    """Each link's action ``[links, dim]`` (zeros when None) for a filter whose model takes one
    (``takes_action``), None for one whose model does not; ``ValueError`` naming the problem. The
    one check of the batched filter and its worker modes."""
    if not takes_action:
        if action is not None:
            raise ValueError("distributed: this filter's model has no action (add a variable with role 'action' "
                             "and an edge a[t,l] -> x[t+1,l])")
        return None
    if action is None:
        return torch.zeros(links, dim, device=device, dtype=dtype)
    try:
        a = torch.as_tensor(action, device=device, dtype=dtype)
    except (TypeError, ValueError, RuntimeError):
        raise ValueError(f"distributed: the action must be numbers of shape [{links}, {dim}], got {action!r}") from None
    if tuple(a.shape) != (links, dim):
        raise ValueError(f"distributed: the action must have shape [{links}, {dim}] (one per link), got {list(a.shape)}")
    if not bool(torch.isfinite(a).all()):
        raise ValueError(f"distributed: the action holds NaN or inf: {a.tolist()}")
    return a


class DistributedFilter:
    def __init__(
        self,
        n_particles: int,
        neighbours: dict[int, tuple[int, ...]],
        proposal: RandomWalk,
        sigma_o: float = _D["sigma_o"],
        sigma_c: float = _D["sigma_c"],
        coupling: bool = True,
        geometry: SnakeGeometry | None = None,
        sigma_a: float = _D["sigma_a"],
        reach_a: float = _D["reach_a"],
        sigma_r: float = _D["sigma_r"],
        alpha_r: float = _D["alpha_r"],
        weight_r: float = _D["weight_r"],
        radius: float = _D["radius"],
        resampler: str = "systematic",
        ess_threshold: float = 0.5,
        seed: int = 0,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
        state_dim: int = 2,
        chunk_bytes: int = 128 * 2**20,
        link_seeds: list[int] | None = None,
        combine: str = "product",
        predictor: str = "body",
        obstacle_prediction: str = "local",
        link_index: list[int] | None = None,
        messages: str = "auto",
        message_samples: int = 128,
        near: str = "current",
        takes_action: bool = False,
        observation_density: LearnedObservation | None = None,
        coupling_density: LearnedCoupling | None = None,
        stimulus_density: LearnedStimulus | None = None,
    ) -> None:
        positive_int("particles", n_particles)
        positive_int("state_dim", state_dim)
        self.message_scheme = message_scheme_for(messages, n_particles, len(neighbours))
        self.message_samples = positive_int("message_samples", message_samples)
        if predictor not in PREDICTORS:
            raise ValueError(f"predictor must be one of {', '.join(PREDICTORS)}, got {predictor!r}")
        self.predictor = predictor
        if obstacle_prediction not in OBSTACLE_PREDICTIONS:
            raise ValueError(f"obstacle_prediction must be one of {', '.join(OBSTACLE_PREDICTIONS)}, got {obstacle_prediction!r}")
        self.obstacle_prediction = obstacle_prediction
        check_near("DistributedFilter", near)
        self.near = near
        # which of the robot's joints these links are (a worker process hosts one): joint i drives link i+1
        self.link_index = torch.tensor(link_index if link_index is not None else range(len(neighbours)), dtype=torch.long)
        if combine not in ("product", "sum"):
            raise ValueError(f"combine must be 'product' or 'sum', got {combine!r}")
        self.combine = combine
        if obstacle_prediction.startswith("conditional") and combine != "product":
            raise ValueError("obstacle_prediction='conditional' scores the predicted body's near (link, obstacle) pairs as (3.14)'s "
                             "product; combine='sum' has no form for it")
        self.L = len(neighbours)
        if sorted(neighbours) != list(range(self.L)):
            raise ValueError(f"neighbours must map every link 0..L-1, got keys {sorted(neighbours)}")
        for i, js in neighbours.items():
            bad = [j for j in js if j == i or not 0 <= j < self.L]
            if bad:
                raise ValueError(f"link {i} has impossible neighbours {bad}")
        self.n, self.D = n_particles, state_dim
        self.neighbours = {i: tuple(js) for i, js in neighbours.items()}
        pairs = [(i, j) for i in range(self.L) for j in self.neighbours[i]]  # j sends to i
        self._recv = torch.tensor([i for i, _ in pairs], dtype=torch.long, device=device)
        self._send = torch.tensor([j for _, j in pairs], dtype=torch.long, device=device)
        self.proposal, self.sigma_o, self.sigma_c, self.coupling = proposal, sigma_o, sigma_c, coupling
        # learned densities (models.learned) in place of the Gaussian observation / inter-link likelihood
        if observation_density is not None and not isinstance(observation_density, (LearnedObservation, ImageObservation)):
            raise ValueError(f"observation_density must be a models.learned.LearnedObservation or a models.image_density."
                             f"ImageObservation, got {type(observation_density).__name__}")
        if coupling_density is not None and not isinstance(coupling_density, LearnedCoupling):
            raise ValueError(f"coupling_density must be a models.learned.LearnedCoupling, got {type(coupling_density).__name__}")
        if stimulus_density is not None and not isinstance(stimulus_density, LearnedStimulus):
            raise ValueError(f"stimulus_density must be a models.learned.LearnedStimulus, got {type(stimulus_density).__name__}")
        self.observation_density, self.coupling_density = observation_density, coupling_density
        self.stimulus_density = stimulus_density
        if stimulus_density is not None and combine != "product":
            raise ValueError("a learned object-link stimulus multiplies the target factor (combine='product'), not combine='sum'")
        self.message_kernel = coupling_density if coupling_density is not None else sigma_c
        self.geometry = geometry
        self.sigma_a, self.sigma_r, self.alpha_r, self.radius = sigma_a, sigma_r, alpha_r, radius
        self.reach_a, self.weight_r = reach_a, weight_r
        self.resample = get_resampler(resampler)
        self.ess_threshold = ess_threshold
        self.device, self.dtype = torch.device(device), dtype
        self.seed = seed
        self.link_seeds = list(link_seeds) if link_seeds is not None else [seed * 1009 + i for i in range(self.L)]
        if len(self.link_seeds) != self.L:
            raise ValueError(f"link_seeds needs {self.L} seeds, got {len(self.link_seeds)}")
        self.generators = [torch.Generator(device=self.device) for _ in range(self.L)]
        # the subsampled messages' draws: one stream per receiving link, apart from the proposal's
        self.message_generators = [torch.Generator(device=self.device) for _ in range(self.L)]
        self.chunk_bytes = chunk_bytes
        self.particles: torch.Tensor | None = None
        self.log_weights: torch.Tensor | None = None
        self.state: torch.Tensor | None = None  # the last estimate [L, D]: what the other joints hold in "conditional"
        self.degenerate_steps = 0
        self.peak_message_bytes = 0
        self.record_factors = False  # True: estimates carry info["factor_spread"] (inference.base.factor_spread)
        #: whether a step takes each link's action (DCRL's per-link coach: the modulated dynamics (6.7) per link)
        self.takes_action = takes_action

    def _randn(self, shape: tuple[int, ...]) -> torch.Tensor:
        return torch.stack([torch.randn(shape, generator=g, device=self.device, dtype=self.dtype) for g in self.generators])

    def init(self, prior: Prior) -> Estimate:
        prior = checked_prior(prior, self.L, self.D)
        for g, mg, s in zip(self.generators, self.message_generators, self.link_seeds, strict=True):
            g.manual_seed(s)
            mg.manual_seed(s + 7919)
        mean = prior.mean.to(self.device, self.dtype)[:, None, :]
        std = prior.std.to(self.device, self.dtype)[:, None, :]
        self.particles = mean + std * self._randn((self.n, self.D))
        self.log_weights = torch.full((self.L, self.n), -math.log(self.n), device=self.device, dtype=self.dtype)
        self.degenerate_steps = 0
        est = self._estimate(self.particles, self.log_weights, False, torch.zeros(self.L, dtype=torch.bool), [])
        self.state = est.state
        return est

    def _estimate(self, x, log_w, resampled, recovered, missing) -> Estimate:
        w = torch.exp(log_w)
        state = torch.einsum("ln,lnd->ld", w, x)
        return Estimate(state, effective_sample_size(log_w), x, log_w, resampled, bool(recovered.any()),
                        {"missing_messages": missing, "recovered_links": recovered.nonzero().flatten().tolist()})

    def messages(self, x: torch.Tensor, log_w: torch.Tensor, obs_lp: torch.Tensor, failed: set[int]) -> torch.Tensor:
        """``[L, N]``: the sum over neighbours of log m_{j->i} (5.16)-(5.17), skipping failed senders."""
        out = torch.zeros(self.L, self.n, dtype=self.dtype, device=self.device)
        if not self.coupling or self._recv.numel() == 0:
            return out
        recv, send = self._recv, self._send
        if failed:  # the usual step has none: no per-pair Python work then
            keep = torch.tensor([int(j) not in failed for j in send.tolist()], dtype=torch.bool, device=self.device)
            recv, send = recv[keep], send[keep]
        if recv.numel() == 0:
            return out
        if self.message_scheme == "gaussian":
            return out.index_add_(0, recv, gaussian_message(x[recv], x[send], log_w[send] + obs_lp[send], self.message_kernel))
        if self.message_scheme == "subsample":
            offsets = self.message_offsets(recv.tolist())
            return out.index_add_(0, recv, subsampled_message(x[recv], x[send], log_w[send] + obs_lp[send], self.message_kernel,
                                                              offsets, self.message_samples))
        per_row = self.n * x.element_size() * 3  # one receiving particle: its N' distances, log-terms, logsumexp
        per_pair = self.n * per_row
        if per_pair <= self.chunk_bytes:  # whole pairs per chunk
            chunk = self.chunk_bytes // per_pair
            self.peak_message_bytes = max(self.peak_message_bytes, min(chunk, recv.numel()) * per_pair)
            for s in range(0, recv.numel(), chunk):
                r, j = recv[s : s + chunk], send[s : s + chunk]
                out.index_add_(0, r, message(x[r], x[j], log_w[j] + obs_lp[j], self.message_kernel))
            return out
        rows = max(1, self.chunk_bytes // per_row)  # one pair is too big: blocks of its receiving particles
        self.peak_message_bytes = max(self.peak_message_bytes, rows * per_row)
        for r, j in zip(recv.tolist(), send.tolist(), strict=True):
            sender = log_w[j] + obs_lp[j]
            for s in range(0, self.n, rows):
                out[r, s : s + rows] += message(x[r, s : s + rows][None], x[j][None], sender[None], self.message_kernel)[0]
        return out

    def message_offsets(self, receivers: list[int]) -> torch.Tensor:
        """One systematic-resampling offset per (receiver, sender) pair, from each receiving link's
        own message generator, in pair order (a worker hosting link ``i`` draws the same ones)."""
        return torch.cat([torch.rand(1, generator=self.message_generators[r], device=self.device, dtype=self.dtype)
                          for r in receivers])

    def _uniform_bodies(self, x_new: torch.Tensor, objects: Surroundings) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Each link's hypothesis of the whole body, every joint at the link's state ``[L N, joints, 2]``,
        and the centroid offset the geometry's anchor needs (None for the head anchor)."""
        every = x_new[..., :2].reshape(self.L * self.n, 1, 2).expand(-1, self.geometry.n_joints, 2)
        return every, (centroid_offset(objects.link_xy) if self.geometry.anchor == "centroid" else None)

    def _body_paths(self, x_new: torch.Tensor, objects: Surroundings, heading: float) -> list[torch.Tensor]:
        """Each link's centre ``[L, N, 2]`` in the body predicted if every joint took that link's
        state, at each of the sweep's instants (:func:`models.kinematics.swept`)."""
        joints = self.link_index.to(x_new.device)
        every, offset = self._uniform_bodies(x_new, objects)
        rows = torch.arange(self.L * self.n, device=x_new.device)
        cols = (joints + 1).repeat_interleave(self.n)  # link i+1 is joint i's
        geo = self.geometry
        centres = link_centres(*predicted_pose(every, objects.link_xy[0], heading, objects.time, geo, offset=offset,
                                               horizons=swept_horizons(geo)), geo)  # [S, L N, J+1, 2]: the sweep in one batch
        return list(centres[:, rows, cols].reshape(geo.sweep, self.L, self.n, 2))

    def _anchored_heads(self, x_new: torch.Tensor, objects: Surroundings, heading: float) -> torch.Tensor:
        """``[L, N, 2]``: the head of the body predicted if every joint took the link's state, placed
        by the geometry's anchor (:func:`models.kinematics.predicted_pose`, the horizon's end)."""
        every, offset = self._uniform_bodies(x_new, objects)
        hx, hy, _ = predicted_pose(every, objects.link_xy[0], heading, objects.time, self.geometry, offset=offset)
        return torch.stack([hx, hy], dim=-1).reshape(self.L, self.n, 2)

    def _conditional_obstacles(self, x_new: torch.Tensor, objects: Surroundings, heading: float,
                               others: torch.Tensor | None) -> torch.Tensor:
        """``[L, N]``: each link's obstacle factor with ``obstacle_prediction="conditional"``: CenBC's
        repulsion (3.14) over the near (link, obstacle) pairs of the whole body, predicted (anchor
        and sweep as CenBC's, :func:`inference.terms.body_obstacle_log_factor`) with the link's joint
        at the particle's state and every other joint at its current estimate ``others``
        ``[joints, D]`` (joint order; default: this filter's last estimate, when it hosts every joint).
        The coordinate-wise (mean-field) form of CenBC's joint factor: within a link's filter only
        its own joint varies, so the rest of the body enters as a constant. O(N L) per link. With
        ``"conditional-share"`` the factor is divided by the number of joints J: all J links update
        at once, each as if it alone moved, and the J shares multiply to the body's factor once
        (a damped, Jacobi-style coordinate update). With ``"conditional-amplitude"`` the link's joint
        takes only the particle's amplitude and keeps its estimated offset: the obstacles then set
        how wide each link swings, and the offsets steer by the target alone."""
        geo = self.geometry
        n_all = geo.n_joints
        joints = self.link_index.to(x_new.device)
        if others is None:
            if self.L != n_all or self.state is None:
                raise ValueError("distributed: obstacle_prediction='conditional' needs every joint's estimate (others=[joints, "
                                 f"{self.D}]); this filter hosts {self.L} of the robot's {n_all} joints")
            others = torch.empty(n_all, self.D, dtype=self.dtype, device=self.device)
            others[joints] = self.state
        others = torch.as_tensor(others, dtype=self.dtype, device=self.device)
        if tuple(others.shape) != (n_all, self.D):
            raise ValueError(f"distributed: others must be every joint's estimate [{n_all}, {self.D}], got {list(others.shape)}")
        L, n = self.L, self.n
        body = others[:, :2].expand(L, n, n_all, 2).clone()
        mine = slice(0, 1) if self.obstacle_prediction == "conditional-amplitude" else slice(0, 2)
        body[torch.arange(L, device=x_new.device)[:, None], torch.arange(n, device=x_new.device)[None, :], joints[:, None], mine] = \
            x_new[..., mine]
        body = body.reshape(L * n, n_all, 2)
        offset = centroid_offset(objects.link_xy) if geo.anchor == "centroid" else None
        poses = predicted_pose(body, objects.link_xy[0], heading, objects.time, geo, offset=offset,
                               horizons=swept_horizons(geo))  # the sweep's instants in one batch: [S, L N], [S, L N], [S, L N, J+1]
        if self.near == "predicted":  # around the bodies the particles predict, at any of the sweep's instants
            centres = link_centres(*poses, geo)
            mask = near_predicted_obstacles(centres.reshape(-1, *centres.shape[2:]), objects.obstacles, objects.radii, self.radius)
        else:
            mask = near_obstacles(objects.link_xy, objects.obstacles, objects.radii, self.radius)
        rep = body_obstacle_log_factor(poses, geo, objects, mask.nonzero(as_tuple=True), self.sigma_r, self.alpha_r, self.weight_r,
                                       self.stimulus_density)
        share = 1.0 / n_all if self.obstacle_prediction == "conditional-share" else 1.0
        return rep.reshape(L, n) * share

    def _inputs(self, x_new: torch.Tensor, objects: Surroundings | None, others: torch.Tensor | None = None) -> torch.Tensor:
        """``[L, N]``: the log environmental input of each link, (5.17) with (5.19)-(5.20).

        Obstacles repel each link's own predicted centre (3.14). With ``obstacle_prediction="local"``
        (the default) that is :func:`predict_link_local`, the link moved straight along the body's
        heading from its own state, and, with ``geometry.sweep = S > 1``, its centre at the ``S - 1``
        earlier instants of that straight path (the factors multiply). With ``"body"`` it is the
        link's place in the body the kinematic model predicts if every joint took the link's own
        state (:func:`predict_links`, the anchor and the sweep's instants as CenBC's): the link's
        hypothesis scored on the same body prediction as its target term, O(N L) per link. With
        ``"conditional"`` it is every near pair of the whole body predicted with the link's joint at
        its state and the other joints at their estimates ``others`` (:meth:`_conditional_obstacles`;
        ``"conditional-share"``: a 1/J share of it).
        With ``predictor="body"`` (the default) the target attracts the head that the body model
        predicts if every joint took the link's own state (:func:`predict_head`, (3.13)): only
        the link's own particles and the current poses (which every link receives with the
        observation) enter, so the update stays per link and O(N) per link. ``predictor="anchored"``
        attracts that body's head as the geometry's anchor places it (with the centroid anchor the
        head swings with the wave, as CenBC's does), O(N L) per link. ``predictor="local"``
        lets the target attract the link's own local prediction instead: a link then cannot see
        that an offset turns the whole body, and in peg-array DisBC reached the target in about
        half the seeds. With
        ``combine="product"`` (the default) the target factor multiplies the repulsion of each
        near obstacle, as (3.12)-(3.14) do; ``combine="sum"`` is (5.17) read literally, a sum over
        the link's objects, in which an obstacle's repulsion (close to 1 away from it) swamps the
        far smaller target attraction whenever an obstacle is near.
        """
        if objects is None or self.geometry is None:
            return torch.zeros(self.L, self.n, dtype=self.dtype, device=self.device)
        joints = self.link_index.to(x_new.device)
        link_xy = objects.link_xy[joints + 1]  # joint i drives link i+1
        heading = travel_heading(objects.link_yaw)
        link_yaw = torch.full((self.L,), heading, dtype=self.dtype, device=self.device)
        xy = predict_link_local(x_new, link_xy, link_yaw, self.geometry)  # [L, N, 2]: what obstacles repel
        if self.predictor == "body":
            # link i's hypothesis for the whole body: where would the head go if every joint took its state?
            aim = predict_head(x_new, objects.link_xy[0], heading, self.geometry)  # [L, N, 2]
        elif self.predictor == "anchored":
            aim = self._anchored_heads(x_new, objects, heading)
        else:
            aim = xy
        terms = []
        self.last_input_parts = {}
        if objects.target is not None:
            terms.append(attraction_log_factor(((aim - objects.target) ** 2).sum(-1), self.sigma_a, self.reach_a))
            self.last_input_parts["target"] = terms[-1]
        if objects.obstacles.numel() and self.obstacle_prediction.startswith("conditional"):
            terms.append(self._conditional_obstacles(x_new, objects, heading, others))
            self.last_input_parts["obstacles"] = terms[-1]
        elif objects.obstacles.numel():
            if self.obstacle_prediction == "body":
                path = self._body_paths(x_new, objects, heading)
                xy = path[-1]
            else:  # the sweep's instants (models.kinematics.swept): the link's straight path, at h k / S for k = 1..S
                S = self.geometry.sweep
                path = [link_xy[:, None, :] + (k / S) * (xy - link_xy[:, None, :]) for k in range(1, S)] + [xy]
            if self.near == "predicted":  # around the links the particles predict (the neighbours of X_{t+1})
                near = functools.reduce(torch.logical_or, [near_predicted_obstacles(p.transpose(0, 1), objects.obstacles,
                                                                                    objects.radii, self.radius) for p in path])
            else:
                near = near_obstacles(link_xy, objects.obstacles, objects.radii, self.radius)  # [L, K] now
            if bool(near.any()) and self.combine == "product":
                li, ki = near.nonzero(as_tuple=True)  # only the near (link, obstacle) pairs: [P, N]
                rep = 0.0
                for p in path:
                    if self.stimulus_density is None:
                        gap = torch.linalg.vector_norm(p[li] - objects.obstacles[ki][:, None, :], dim=-1) - objects.radii[ki][:, None]
                        rep = rep + repulsion_log_factor(gap, self.sigma_r, self.alpha_r, self.weight_r)
                    else:  # the learned stimulus at the link's predicted posture, its heading the body's travel direction
                        gap, bearing = relative_posture(p[li], link_yaw[li][:, None], objects.obstacles[ki][:, None, :],
                                                        objects.radii[ki][:, None])
                        rep = rep + stimulus_log_factor(gap, bearing, self.sigma_r, self.alpha_r, self.stimulus_density,
                                                        self.weight_r)
                terms.append(torch.zeros(self.L, self.n, dtype=self.dtype, device=self.device).index_add_(0, li, rep))
                self.last_input_parts["obstacles"] = terms[-1]
            elif bool(near.any()):  # combine="sum": a sum over the link's near objects
                rep = sum(repulsion_log_factor(torch.cdist(p, objects.obstacles) - objects.radii, self.sigma_r, self.alpha_r, self.weight_r)
                          for p in path)  # [L, N, K]
                rep = torch.where(near[:, None, :], rep, torch.full_like(rep, float("-inf")))
                terms.append(torch.logsumexp(rep, dim=-1))
        if not terms:
            return torch.zeros(self.L, self.n, dtype=self.dtype, device=self.device)
        stacked = torch.stack(terms)  # [terms, L, N]
        if self.combine == "product":
            return stacked.sum(0)
        finite = torch.isfinite(stacked).any(dim=0)
        summed = torch.logsumexp(stacked, dim=0)
        return torch.where(finite, summed, torch.zeros_like(summed))

    def checked_action(self, action: object) -> torch.Tensor | None:
        """Each link's action ``[L, D]`` (zeros when None), or ``ValueError`` naming the problem."""
        return check_link_action(action, self.takes_action, self.L, self.D, self.dtype, self.device)

    def step(self, observation: torch.Tensor | None, objects: Surroundings | None = None,
             failed: Iterable[int] = (), action: object = None) -> Estimate:
        """One step for every link at once; ``failed`` links send no message this step; ``action``
        (``[L, D]``, a model with an action only) shifts each link's proposal ((6.7) per link)."""
        failed = {int(j) for j in failed}
        objects = checked_objects(objects)
        x_new, prev, obs_lp = self.propagate(observation, self.checked_action(action))
        missing = sorted({(i, j) for i, j in zip(self._recv.tolist(), self._send.tolist(), strict=True) if j in failed}) if failed else []
        return self.weigh(self.messages(x_new, prev, obs_lp, failed), objects, missing)

    def propagate(self, observation: torch.Tensor | None, action: torch.Tensor | None = None
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Phase 1 of a step: draw every link's new particles and weigh them by its own observation.
        Returns (new particles [L, N, D], previous normalised log-weights [L, N], log p(q | x) [L, N]);
        the first and the sum of the other two are what a link sends its neighbours."""
        if self.particles is None:
            raise RuntimeError("distributed: call init(prior) before step()")
        x_old = self.particles
        if action is not None:  # the modulated dynamics (6.7), link by link: the mean shifted by k a^l
            x_old = self.proposal.mean(x_old, action[:, None, :])
        x_new = x_old + self._randn((self.n, self.D)) * torch.as_tensor(self.proposal.sigma, dtype=self.dtype, device=self.device)
        if hasattr(self.proposal, "fold"):  # a reflected random walk: kept inside its box
            x_new = self.proposal.fold(x_new)
        if observation is not None and isinstance(self.observation_density, ImageObservation):
            q = torch.as_tensor(observation, device=self.device, dtype=self.dtype)
            if tuple(q.shape) != self.observation_density.observation_shape:
                raise ValueError(f"observation must be an image {list(self.observation_density.observation_shape)}, got {list(q.shape)}")
            if bool(torch.isfinite(q).all()):
                # [L, N]; zeros for a frame the model flags; a worker's filter reads its own links' rows
                links = self.link_index if self.L != self.observation_density.density.joints else None
                obs_lp = self.observation_density.link_log_prob(q, x_new, links)
            else:  # a corrupt frame: a lost reading
                obs_lp = torch.zeros(self.L, self.n, dtype=self.dtype, device=self.device)
        elif observation is not None:
            q = torch.as_tensor(observation, device=self.device, dtype=self.dtype)
            if q.shape != (self.L, self.D):
                raise ValueError(f"observation must be [{self.L}, {self.D}], got {tuple(q.shape)}")
            seen = torch.isfinite(q).all(-1)  # a lost reading: that link weighs by its other terms only
            q = torch.where(seen[:, None], q, torch.zeros_like(q))
            if self.observation_density is not None:
                obs_lp = self.observation_density.log_prob(q[:, None, :], x_new, event_dims=1)  # [L, N]
            else:
                obs_lp = gaussian_observation(x_new, q[:, None, :], self.sigma_o, event_dims=1)  # [L, N]
            obs_lp = torch.where(seen[:, None], obs_lp, torch.zeros_like(obs_lp))
        else:
            obs_lp = torch.zeros(self.L, self.n, dtype=self.dtype, device=self.device)
        prev = normalise_log_weights(self.log_weights)
        self._pending = (x_new, prev, obs_lp)
        return x_new, prev, obs_lp

    def weigh(self, messages: torch.Tensor, objects: Surroundings | None, missing: list[tuple[int, int]],
              others: torch.Tensor | None = None) -> Estimate:
        """Phase 2: add the neighbours' messages ``[L, N]`` and the inputs, normalise, resample.
        ``others``: every joint's last estimate ``[joints, D]``, for ``obstacle_prediction="conditional"``
        in a filter hosting some of the joints (a worker's)."""
        x_new, prev, obs_lp = self._pending
        if objects is not None:
            objects = objects.to(self.device, self.dtype)
        inputs = self._inputs(x_new, objects, others)
        incr = obs_lp + messages + inputs
        log_w, dead = guard_log_weights(prev, prev + incr, dim=-1)
        self.degenerate_steps += int(dead.sum())
        log_w = normalise_log_weights(log_w)
        estimate = self._estimate(x_new, log_w, False, dead, missing)
        self.state = estimate.state
        ess = effective_sample_size(log_w)
        low = (ess < self.ess_threshold * self.n).nonzero().flatten().tolist()
        if low:
            x_new, log_w = x_new.clone(), log_w.clone()
            for i in low:  # per-link resampling with the link's own generator
                idx = self.resample(torch.exp(log_w[i]), self.generators[i])
                x_new[i] = x_new[i, idx]
                log_w[i] = -math.log(self.n)
        self.particles, self.log_weights = x_new, log_w
        info = estimate.info
        if self.record_factors:  # per factor, the largest link's spread over its particles (nats)
            spreads = named_spreads({"observation": obs_lp, "messages": messages, "input": inputs,
                                     **{f"input_{part}": v for part, v in getattr(self, "last_input_parts", {}).items()}})
            info = {**info, "factor_spread": spreads}
        return Estimate(estimate.state, estimate.ess, estimate.particles, estimate.log_weights, bool(low),
                        estimate.recovered, info)
