"""What every backend shares: the prior, the objects a step sees, the estimate it returns, and
the documented rule for degenerate weights.

Degeneracy rule: after a weighting, log-weights that are NaN or +inf are set to -inf; if every
particle is then at -inf, that weighting carried no usable information, so it is dropped (the
weights before it are kept), the estimate is flagged ``recovered=True`` and
``filter.degenerate_steps`` counts it. A filter never returns NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

__all__ = ["Prior", "Surroundings", "Estimate", "guard_log_weights"]


@dataclass(frozen=True)
class Prior:
    """A Gaussian prior over the shape state, ``mean`` and ``std`` of shape ``[L, D]`` (rad)."""

    mean: torch.Tensor
    std: torch.Tensor

    def __post_init__(self) -> None:
        if self.mean.shape != self.std.shape or self.mean.dim() != 2:
            raise ValueError(f"prior mean and std must both be [L, D], got {tuple(self.mean.shape)} and {tuple(self.std.shape)}")
        if not (torch.all(torch.isfinite(self.mean)) and torch.all(self.std >= 0)):
            raise ValueError("prior mean must be finite and std non-negative")


@dataclass(frozen=True)
class Surroundings:
    """The objects and the robot's current geometry at a step (SI units).

    ``link_xy`` ``[links, 2]`` and ``link_yaw`` ``[links]`` are the current link centres and
    headings, ``time`` the gait clock (s), ``target`` ``[2]`` or None, ``obstacles`` ``[K, 2]`` with
    ``radii`` ``[K]``.
    """

    link_xy: torch.Tensor
    link_yaw: torch.Tensor
    time: float = 0.0
    target: torch.Tensor | None = None
    obstacles: torch.Tensor = field(default_factory=lambda: torch.zeros(0, 2))
    radii: torch.Tensor = field(default_factory=lambda: torch.zeros(0))

    def to(self, device: torch.device | str, dtype: torch.dtype) -> Surroundings:
        """These surroundings on ``device`` in ``dtype``: ``self`` when they are there already (so
        that what a step derives from them, e.g. the near obstacles, is computed once)."""
        device = torch.device(device)
        if self.link_xy.dtype == dtype and self.link_xy.device == device and self.obstacles.dtype == dtype:
            return self
        conv = lambda t: None if t is None else t.to(device=device, dtype=dtype)  # noqa: E731
        return Surroundings(conv(self.link_xy), conv(self.link_yaw), self.time, conv(self.target),
                            conv(self.obstacles), conv(self.radii))


@dataclass(frozen=True)
class Estimate:
    """A step's output: the predicted next shape state ``[L, D]`` (weighted mean), the effective
    sample size, the particles and their normalised log-weights."""

    state: torch.Tensor
    ess: float | torch.Tensor
    particles: torch.Tensor
    log_weights: torch.Tensor
    resampled: bool = False
    recovered: bool = False
    info: dict = field(default_factory=dict)


def guard_log_weights(before: torch.Tensor, after: torch.Tensor, dim: int = -1) -> tuple[torch.Tensor, torch.Tensor]:
    """Apply the degeneracy rule along ``dim``; returns (log-weights, mask of rows recovered)."""
    inf = float("-inf")
    after = torch.nan_to_num(after, nan=inf, posinf=inf, neginf=inf)  # one op: NaN and +inf become -inf
    dead = torch.isneginf(after).all(dim=dim)
    if bool(dead.any()):
        after = torch.where(dead.unsqueeze(dim), before, after)
    return after, dead
