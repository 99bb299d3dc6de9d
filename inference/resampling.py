"""Resampling schemes as pure functions ``indices = scheme(weights, generator)``.

``weights`` is a 1-D tensor of normalised, non-negative weights (the last axis of a batch);
``generator`` an explicit ``torch.Generator`` (never global random state). Each scheme returns
``N`` ancestor indices whose expected counts are ``N * weights`` (all four are unbiased);
they differ in variance: multinomial > stratified >= systematic, residual in between.

>>> import torch
>>> g = torch.Generator().manual_seed(0)
>>> systematic(torch.tensor([0.5, 0.25, 0.25, 0.0]), g).tolist()
[0, 0, 1, 2]
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import torch

__all__ = ["systematic", "stratified", "inverse_cdf", "systematic_points", "multinomial", "residual", "RESAMPLERS", "get_resampler",
           "effective_sample_size", "normalise_log_weights"]

Resampler = Callable[[torch.Tensor, torch.Generator], torch.Tensor]


def _check(weights: torch.Tensor) -> int:
    if weights.dim() != 1 or weights.numel() == 0:
        raise ValueError(f"weights must be a non-empty 1-D tensor, got shape {tuple(weights.shape)}")
    return weights.numel()


def inverse_cdf(weights: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """The ancestors of points ``u`` in [0, 1): the first index whose cumulative weight (normalised;
    ``weights`` need not sum to 1) exceeds each point. The one rule every scheme and the fused step use."""
    cdf = torch.cumsum(weights, 0)
    cdf = cdf / cdf[-1]
    return torch.searchsorted(cdf, u, right=True).clamp(max=weights.shape[0] - 1)


_inverse_cdf = inverse_cdf


def systematic_points(n: int, offset: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """``k / n + offset / n`` for ``k = 0..n-1``: systematic resampling's points from one uniform
    ``offset`` (stratified resampling's when ``offset`` holds ``n`` uniforms); the same numbers as
    :func:`systematic` draws (which keeps the grid made once per size).

    >>> systematic_points(4, torch.tensor(0.5), torch.zeros(1)).tolist()
    [0.125, 0.375, 0.625, 0.875]
    """
    return torch.arange(n, dtype=like.dtype, device=like.device) / n + offset / n


def systematic(weights: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """One uniform offset, ``N`` evenly spaced points on the CDF."""
    n = _check(weights)
    u0 = torch.rand((), generator=generator, dtype=weights.dtype, device=weights.device)
    u = _grid(n, weights.dtype, weights.device) + u0 / n
    return _inverse_cdf(weights, u)


@lru_cache(maxsize=16)
def _grid(n: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``[0, 1/n, ..., (n-1)/n]``, made once per size (read-only: callers add to it, never in place)."""
    return torch.arange(n, dtype=dtype, device=device) / n


def stratified(weights: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """One uniform draw in each of ``N`` equal strata of the CDF."""
    n = _check(weights)
    u = (torch.arange(n, dtype=weights.dtype, device=weights.device)
         + torch.rand(n, generator=generator, dtype=weights.dtype, device=weights.device)) / n
    return _inverse_cdf(weights, u)


def multinomial(weights: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """``N`` independent draws from the weights."""
    n = _check(weights)
    return torch.multinomial(weights, n, replacement=True, generator=generator)


def residual(weights: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """``floor(N w)`` copies of each particle, the rest drawn multinomially from the residuals."""
    n = _check(weights)
    scaled = weights * n
    copies = torch.floor(scaled).long()
    k = int(copies.sum())
    idx = torch.repeat_interleave(torch.arange(n, device=weights.device), copies)
    if k < n:
        rest = scaled - copies
        extra = torch.multinomial(rest / rest.sum(), n - k, replacement=True, generator=generator)
        idx = torch.cat([idx, extra])
    return idx


RESAMPLERS: dict[str, Resampler] = {
    "systematic": systematic,
    "stratified": stratified,
    "multinomial": multinomial,
    "residual": residual,
}


def get_resampler(name: str | Resampler) -> Resampler:
    """A scheme by name (or the callable itself)."""
    if callable(name):
        return name
    if name not in RESAMPLERS:
        raise ValueError(f"unknown resampling scheme {name!r}; known: {', '.join(RESAMPLERS)}")
    return RESAMPLERS[name]


def normalise_log_weights(log_w: torch.Tensor) -> torch.Tensor:
    """Log-weights shifted so that they log-sum-exp to zero (over the last axis)."""
    return log_w - torch.logsumexp(log_w, dim=-1, keepdim=True)


def effective_sample_size(log_w: torch.Tensor) -> torch.Tensor:
    """``1 / sum w^2`` of the normalised weights (over the last axis)."""
    w = torch.exp(normalise_log_weights(log_w))
    return 1.0 / (w * w).sum(dim=-1)
