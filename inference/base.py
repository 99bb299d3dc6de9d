"""What every backend shares: the prior, the objects a step sees, the estimate it returns, and
the documented rule for degenerate weights.

Degeneracy rule: after a weighting, log-weights that are NaN or +inf are set to -inf; if every
particle is then at -inf, that weighting carried no usable information, so it is dropped (the
weights before it are kept), the estimate is flagged ``recovered=True`` and
``filter.degenerate_steps`` counts it. A filter never returns NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

__all__ = ["Prior", "Surroundings", "Estimate", "guard_log_weights", "checked_objects", "checked_prior", "positive_int",
           "factor_spread", "factor_spreads", "named_spreads"]


@dataclass(frozen=True)
class Prior:
    """A Gaussian prior over the state, ``mean`` and ``std`` of the state's shape (``[L, D]`` for the
    snake models' shape state, in rad; a compiled filter's ``state_shape`` for any model)."""

    mean: torch.Tensor
    std: torch.Tensor

    def __post_init__(self) -> None:
        for name in ("mean", "std"):
            value = getattr(self, name)
            if not isinstance(value, torch.Tensor):
                try:
                    object.__setattr__(self, name, torch.as_tensor(value, dtype=torch.float32))
                except (TypeError, ValueError, RuntimeError) as err:
                    raise ValueError(f"prior {name} must be an array of numbers: {err}") from None
        if self.mean.shape != self.std.shape:
            raise ValueError(f"prior mean and std must have one shape, got {tuple(self.mean.shape)} and {tuple(self.std.shape)}")
        if not bool(torch.isfinite(self.mean).all()):
            raise ValueError("prior mean must be finite (no NaN or inf)")
        if not bool((torch.isfinite(self.std) & (self.std >= 0)).all()):
            raise ValueError(f"prior std must be finite and non-negative, got {self.std.tolist()}")


@dataclass(frozen=True)
class Surroundings:
    """The objects and the robot's current geometry at a step (SI units).

    ``link_xy`` ``[links, 2]`` and ``link_yaw`` ``[links]`` are the current link centres and
    headings, ``time`` the gait clock (s), ``target`` ``[2]`` or None, ``obstacles`` ``[K, 2]`` with
    ``radii`` ``[K]``; ``commanded`` ``[links - 1, 2]`` or None, the (A, gamma) each joint's gait
    command holds now (the head filters' follow-the-leader prediction, ``HeadInput.follow_lag``).
    """

    link_xy: torch.Tensor
    link_yaw: torch.Tensor
    time: float = 0.0
    target: torch.Tensor | None = None
    obstacles: torch.Tensor = field(default_factory=lambda: torch.zeros(0, 2))
    radii: torch.Tensor = field(default_factory=lambda: torch.zeros(0))
    commanded: torch.Tensor | None = None

    def __post_init__(self) -> None:
        def bad(name: str, want: str, got: object) -> ValueError:
            shape = tuple(got.shape) if isinstance(got, torch.Tensor) else type(got).__name__
            return ValueError(f"Surroundings.{name} must be {want}, got {shape}")

        for name in ("link_xy", "link_yaw", "obstacles", "radii", "target", "commanded"):
            value = getattr(self, name)
            if value is None and name in ("target", "commanded"):
                continue
            if not isinstance(value, torch.Tensor):
                raise bad(name, "a torch tensor", value)
            if not value.is_floating_point():
                raise ValueError(f"Surroundings.{name} must hold floating-point numbers, got {value.dtype}")
        links = self.link_xy.shape[0] if self.link_xy.dim() == 2 else -1
        if self.link_xy.dim() != 2 or self.link_xy.shape[1] != 2 or links < 1:
            raise bad("link_xy", "[links, 2] (x, y of each link centre, m)", self.link_xy)
        if self.link_yaw.shape != (links,):
            raise bad("link_yaw", f"[{links}] (one heading per link, rad)", self.link_yaw)
        if self.target is not None and self.target.shape != (2,):
            raise bad("target", "[2] (x, y in m) or None", self.target)
        if self.obstacles.dim() != 2 or self.obstacles.shape[1] != 2:
            raise bad("obstacles", "[K, 2] (x, y of each obstacle, m)", self.obstacles)
        if self.radii.shape != (self.obstacles.shape[0],):
            raise bad("radii", f"[{self.obstacles.shape[0]}] (one radius per obstacle, m)", self.radii)
        if self.commanded is not None and self.commanded.shape != (links - 1, 2):
            raise bad("commanded", f"[{links - 1}, 2] (each joint's commanded amplitude and offset, rad) or None", self.commanded)
        if not isinstance(self.time, (int, float)) or isinstance(self.time, bool) or not math.isfinite(self.time):
            raise ValueError(f"Surroundings.time must be a finite number of seconds, got {self.time!r}")
        for name in ("link_xy", "link_yaw", "target", "obstacles", "radii", "commanded"):
            value = getattr(self, name)
            if value is not None and value.numel() and not bool(torch.isfinite(value).all()):
                raise ValueError(f"Surroundings.{name} holds NaN or inf")
        if self.radii.numel() and bool((self.radii < 0).any()):
            raise ValueError("Surroundings.radii must be non-negative")

    def to(self, device: torch.device | str, dtype: torch.dtype) -> Surroundings:
        """These surroundings on ``device`` in ``dtype``: ``self`` when they are there already (so
        that what a step derives from them, e.g. the near obstacles, is computed once)."""
        device = torch.device(device)
        if self.link_xy.dtype == dtype and self.link_xy.device == device and self.obstacles.dtype == dtype:
            return self
        conv = lambda t: None if t is None else t.to(device=device, dtype=dtype)  # noqa: E731
        return Surroundings(conv(self.link_xy), conv(self.link_yaw), self.time, conv(self.target),
                            conv(self.obstacles), conv(self.radii), conv(self.commanded))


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


def checked_prior(prior: object, links: int, dim: int) -> Prior:
    """``prior`` as ``init`` takes it: a :class:`Prior` of shape ``[links, dim]``, still finite (its
    tensors may have been changed in place since it was made)."""
    if not isinstance(prior, Prior):
        raise TypeError(f"init needs an inference.base.Prior(mean, std), got {type(prior).__name__}")
    if prior.mean.shape != (links, dim):
        raise ValueError(f"prior must be [{links}, {dim}], got {tuple(prior.mean.shape)}")
    Prior(prior.mean, prior.std)  # the one validation (finite mean, finite non-negative std)
    return prior


def positive_int(name: str, value: object) -> int:
    """``value`` if it is an integer of at least 1 (not a bool, not 2.5); else a ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return value


def checked_objects(objects: object) -> Surroundings | None:
    """``objects`` as a step takes them: None or :class:`Surroundings` (whose shapes were checked
    when they were made); anything else is refused, naming what it is. (Whether they belong to
    the filter's robot is checked by the factors that use the link poses.)"""
    if objects is not None and not isinstance(objects, Surroundings):
        raise TypeError(f"objects must be inference.base.Surroundings or None, got {type(objects).__name__}")
    return objects


def guard_log_weights(before: torch.Tensor, after: torch.Tensor, dim: int = -1) -> tuple[torch.Tensor, torch.Tensor]:
    """Apply the degeneracy rule along ``dim``; returns (log-weights, mask of rows recovered)."""
    inf = float("-inf")
    after = torch.nan_to_num(after, nan=inf, posinf=inf, neginf=inf)  # one op: NaN and +inf become -inf
    dead = torch.isneginf(after).all(dim=dim)
    # without a data-dependent branch, so that the fused step (torch.compile, one graph) calls it too
    return torch.where(dead.unsqueeze(dim), before, after), dead


def factor_spread(log_factor: torch.Tensor) -> float:
    """How much a factor moves the weights: the spread over particles (the last axis) of its
    log-values, ``max - min`` over the finite ones, in nats; for per-link factors ``[L, N]`` the
    largest link's. A factor whose spread stays near 0 does not change the weights at all.

    >>> factor_spread(torch.tensor([0.0, -0.5, float("-inf"), -2.0]))
    2.0
    >>> factor_spread(torch.tensor([[0.0, -0.1], [1.0, 3.0]]))
    2.0
    """
    return factor_spreads(log_factor[None])[0]


def factor_spreads(log_factors: torch.Tensor) -> list[float]:
    """:func:`factor_spread` of each of several factors of one shape at once, stacked on the first
    axis (``[P, ..., N]``): the same numbers, in a few tensor operations for all.

    >>> factor_spreads(torch.tensor([[0.0, -0.5, -2.0], [1.0, 1.0, 1.0]]))
    [2.0, 0.0]
    """
    finite = torch.isfinite(log_factors)
    big = torch.finfo(log_factors.dtype).max
    hi = torch.where(finite, log_factors, -big).amax(-1)
    lo = torch.where(finite, log_factors, big).amin(-1)
    spread = torch.where(finite.sum(-1) > 1, hi - lo, torch.zeros_like(hi))
    return spread.reshape(spread.shape[0], -1).amax(-1).tolist()


def named_spreads(log_factors: dict[str, torch.Tensor]) -> dict[str, float]:
    """``{name: factor_spread(value)}``, the values of one shape taken in one batch
    (:func:`factor_spreads`), any others one by one.

    >>> named_spreads({"target": torch.tensor([0.0, -1.0]), "obstacles": torch.tensor([0.0, -0.25])})
    {'target': 1.0, 'obstacles': 0.25}
    """
    values = list(log_factors.values())
    if not values:
        return {}
    if all(v.shape == values[0].shape for v in values):
        return dict(zip(log_factors, factor_spreads(torch.stack(values)), strict=True))
    return {k: factor_spread(v) for k, v in log_factors.items()}
