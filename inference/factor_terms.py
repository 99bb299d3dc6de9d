"""The factors a model carries (:mod:`models.factors`), evaluated on a filter's particles.

The filters keep particles as ``[N, L, D]`` (``L`` members of the state's plate, or the joint
state's rows; ``D`` numbers per member). A user's densities see the shapes the model declares
(``[N, L, *E]`` for a state on a plate with event shape ``E``, ``[N, *E]`` without one):
:class:`StateLayout` converts (views, no copies), :class:`FactorTerm` evaluates one attached
density or potential as a weight term, :class:`FactorProposal` draws from one.

Draws come from the filter's own ``torch.Generator`` (same seed, same run): Normal,
Independent-Normal and multivariate-Normal distributions are sampled from it directly, any
other distribution with the global generator forked and seeded from the filter's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch.distributions import Distribution, Independent, MultivariateNormal, Normal

from models.errors import FamilyError
from models.factors import Factor, _offset

__all__ = ["StateLayout", "FactorTerm", "FactorProposal", "sample_from"]


@dataclass(frozen=True)
class StateLayout:
    """How a state of user shape ``[*plate, *event]`` is held as ``[L, D]`` per particle."""

    plate_size: int | None  # None: the state has no plate
    event_shape: tuple[int, ...]
    links: int
    dim: int

    @classmethod
    def of(cls, plate_size: int | None, event_shape: tuple[int, ...]) -> StateLayout:
        size = math.prod(event_shape)
        if plate_size is not None:
            return cls(plate_size, event_shape, plate_size, size)
        if len(event_shape) == 2:  # a joint state of rows (e.g. [joints, 2]): its rows are the links
            return cls(None, event_shape, event_shape[0], event_shape[1])
        return cls(None, event_shape, 1, size)

    @property
    def user_shape(self) -> tuple[int, ...]:
        return ((self.plate_size,) if self.plate_size is not None else ()) + self.event_shape

    def to_user(self, x: torch.Tensor) -> torch.Tensor:
        """``[N, L, D]`` (or ``[L, D]``) -> the model's shape."""
        return x.reshape(tuple(x.shape[:-2]) + self.user_shape)

    def to_internal(self, x: torch.Tensor, what: str = "state") -> torch.Tensor:
        """The model's shape (with any leading axes) -> ``[..., L, D]``."""
        shape = self.user_shape
        if tuple(x.shape[x.dim() - len(shape):]) != shape:
            raise ValueError(f"{what} must end in shape {list(shape)}, got {list(x.shape)}")
        return x.reshape(tuple(x.shape[: x.dim() - len(shape)]) + (self.links, self.dim))


def sample_from(dist: Distribution, generator: torch.Generator, sample_shape: tuple[int, ...] = ()) -> torch.Tensor:
    """A draw of ``dist`` (with ``sample_shape`` in front) from ``generator``."""
    base, reinterpreted = dist, 0
    while isinstance(base, Independent):
        reinterpreted += base.reinterpreted_batch_ndims
        base = base.base_dist
    shape = tuple(sample_shape) + tuple(dist.batch_shape) + tuple(dist.event_shape)
    if isinstance(base, Normal):
        loc, scale = base.loc, base.scale
        eps = torch.randn(shape, generator=generator, dtype=loc.dtype, device=loc.device)
        return loc + scale * eps
    if isinstance(base, MultivariateNormal):
        eps = torch.randn(shape, generator=generator, dtype=base.loc.dtype, device=base.loc.device)
        return base.loc + (base.scale_tril @ eps.unsqueeze(-1)).squeeze(-1)
    seed = int(torch.randint(0, 2**62, (1,), generator=generator))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return dist.sample(sample_shape)


class _Inputs:
    """Where each of a factor's references reads its value in a step: the new or the old slice
    of the state (gathered to the child's members), the observation, the inputs, or the action."""

    def __init__(self, factor: Factor, state: str, observation: str | None, inputs: tuple[str, ...], layout: StateLayout,
                 action: str | None = None):
        self.factor, self.layout = factor, layout
        state_offsets = [_offset(r) for r in factor.refs if r.name == state]
        if not state_offsets:
            raise FamilyError(f"{factor.family}: names no {state}; a filter's factors involve its state")
        newest = max(o or 0 for o in state_offsets)
        self.sources: list[tuple[str, torch.Tensor | None]] = []
        for ref, members in zip(factor.refs, factor.members or (None,) * len(factor.refs), strict=True):
            if ref.name == state:
                k = (_offset(ref) or 0)
                if k not in (newest, newest - 1):
                    raise FamilyError(f"{factor.family}: {ref} is neither the new slice nor the one before; "
                                      f"the filters are first-order in {state}")
                where = "new" if k == newest else "old"
            elif ref.name == observation:
                where = "obs"
            elif ref.name in inputs:
                where = "objects"
            elif action is not None and ref.name == action:
                where = "action"
            else:
                raise FamilyError(f"{factor.family}: {ref.name} is not the state, its observation, an input or the action")
            gather = None
            if members is not None and where in ("new", "old", "obs") and tuple(members) != tuple(range(layout.links)):
                gather = torch.as_tensor(members, dtype=torch.long)
            self.sources.append((where, gather))
        self.uses_objects = any(w == "objects" for w, _ in self.sources)
        self.uses_action = any(w == "action" for w, _ in self.sources)

    def values(self, xn: torch.Tensor, xo: torch.Tensor, q, s, a=None) -> list:
        out = []
        for where, gather in self.sources:
            if where in ("new", "old"):
                v = xn if where == "new" else xo
                if gather is not None:
                    v = v.index_select(1, gather.to(v.device))
                v = self.layout.to_user(v) if gather is None else v.reshape(v.shape[0], v.shape[1], *self.layout.event_shape)
            elif where == "obs":
                v = q if gather is None else q.index_select(0, gather.to(q.device))
            elif where == "action":
                v = a
            else:
                v = s
            out.append(v)
        return out


def _summed(lp: torch.Tensor, n: int, family: str) -> torch.Tensor:
    """A density's log-values with every axis after the particles' summed: ``[N]``."""
    if not isinstance(lp, torch.Tensor):
        raise FamilyError(f"{family}: the density returned {type(lp).__name__}, not a tensor of log-values")
    if lp.dim() == 0 or lp.shape[0] != n:
        raise FamilyError(f"{family}: the density returned shape {list(lp.shape)}; expected the {n} particles first "
                          f"(a builder must use its parents' values, [N, ...])")
    return lp.reshape(n, -1).sum(1) if lp.dim() > 1 else lp


class FactorTerm:
    """``term(x_new, x_old, observation, objects) -> [N]``: one attached density (of the observation,
    an input, or the dynamics) or potential, evaluated on the particles in the model's shapes."""

    def __init__(self, factor: Factor, state: str, observation: str | None, inputs: tuple[str, ...], layout: StateLayout,
                 event_shape: tuple[int, ...] | None = None, action: str | None = None):
        self.factor, self.layout = factor, layout
        self.event_shape = event_shape  # what the child's distribution must have (None: unchecked)
        self._checked = False
        if factor.kind == "potential":
            a, b = factor.parents
            if a.name != state or b.name != state:
                raise FamilyError(f"{factor.family}: the filters take potentials on lines of the state {state}")
            self.index_a = torch.as_tensor([i for i, _ in factor.pairs], dtype=torch.long)
            self.index_b = torch.as_tensor([j for _, j in factor.pairs], dtype=torch.long)
            self.inputs = None
        else:
            self.inputs = _Inputs(factor, state, observation, inputs, layout, action)
        self.uses_action = self.inputs is not None and self.inputs.uses_action
        #: the last call's parts (a toolkit density with ``log_parts``, e.g. PFC's target and obstacles), for the factor spreads
        self.last_parts: dict[str, torch.Tensor] = {}

    def __call__(self, xn: torch.Tensor, xo: torch.Tensor, q: torch.Tensor | None, s, action: torch.Tensor | None = None) -> torch.Tensor:
        n = xn.shape[0]
        f = self.factor
        if f.kind == "potential":
            ev = self.layout.event_shape
            a = xn.index_select(1, self.index_a.to(xn.device)).reshape(n, -1, *ev)
            b = xn.index_select(1, self.index_b.to(xn.device)).reshape(n, -1, *ev)
            return _summed(f.log_prob(a, b), n, f.family)
        assert self.inputs is not None
        values = self.inputs.values(xn, xo, q, s, action)
        if values[0] is None:  # a missing observation or no inputs: the factor contributes nothing
            return torch.zeros(n, dtype=xn.dtype, device=xn.device)
        if f.form == "distribution":
            dist = f.distribution(*values[1:])
            if not isinstance(dist, Distribution):
                raise FamilyError(f"{f.family}: the builder returned {type(dist).__name__}, not a torch distribution")
            if not self._checked:
                self._check_event(dist)
            return _summed(dist.log_prob(values[0]), n, f.family)
        if f.form == "toolkit" and hasattr(f.density, "log_parts"):
            total, parts = f.density.log_parts(*values)
            self.last_parts = {k: _summed(v, n, f.family) for k, v in parts.items()}
            return _summed(total, n, f.family)
        return _summed(f.log_prob(*values), n, f.family)

    def _check_event(self, dist: Distribution) -> None:
        want = self.event_shape if self.event_shape is not None else self.factor.event_shape
        if want is not None and tuple(dist.event_shape) != tuple(want):
            raise FamilyError(f"{self.factor.family}: the density has event shape {tuple(dist.event_shape)}, "
                              f"the model declares {tuple(want)} for {self.factor.child.name}")  # type: ignore[union-attr]
        self._checked = True


class FactorProposal:
    """Draws the new slice from an attached density (the dynamics, or a proposal) given the old one;
    ``log_prob`` for the weights when the proposal is not the dynamics."""

    def __init__(self, factor: Factor, state: str, layout: StateLayout, event_shape: tuple[int, ...], action: str | None = None):
        if factor.form != "distribution":
            raise FamilyError(f"{factor.family}: the filters draw the new slice from a distribution; a {factor.form} "
                              f"density cannot be sampled (attach a proposal with dbn.proposal(...))")
        self.factor, self.layout, self.event_shape = factor, layout, event_shape
        self.term = FactorTerm(factor, state, None, (), layout, event_shape, action)
        self.inputs = self.term.inputs
        assert self.inputs is not None
        if any(where not in ("new", "old", "action") for where, _ in self.inputs.sources):
            raise FamilyError(f"{factor.family}: a transition conditioned on anything but the state's last slice and the action")
        self.uses_action = self.inputs.uses_action

    def sample(self, x_old: torch.Tensor, generator: torch.Generator, action: torch.Tensor | None = None) -> torch.Tensor:
        assert self.inputs is not None
        parents = self.inputs.values(x_old, x_old, None, None, action)[1:]
        dist = self.factor.distribution(*parents)
        if not isinstance(dist, Distribution):
            raise FamilyError(f"{self.factor.family}: the builder returned {type(dist).__name__}, not a torch distribution")
        self.term._check_event(dist)
        x = sample_from(dist, generator)
        want = (x_old.shape[0], *self.layout.user_shape)
        if tuple(x.shape) != want:
            raise FamilyError(f"{self.factor.family}: a draw has shape {list(x.shape)}, the particles {list(want)} "
                              f"(does the builder use its parents' values?)")
        return self.layout.to_internal(x.to(x_old.dtype))

    def log_prob(self, x_new: torch.Tensor, x_old: torch.Tensor, action: torch.Tensor | None = None) -> torch.Tensor:
        return self.term(x_new, x_old, None, None, action)
