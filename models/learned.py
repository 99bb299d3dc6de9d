"""Learned conditional densities: the thesis's Bayesian neural networks as filter densities.

The thesis learns densities from simulated data instead of writing them down (Sections 1.1.4,
4.2.4, 5.2.1: MC dropout as approximate Bayesian inference, (4.20)-(4.21), (5.18)). Here a
learned density is a heteroscedastic Gaussian ``p(y | x) = N(y; mu(x), diag s(x)^2)`` whose
predictive moments come from a trained network (:mod:`models.bnn`: MC dropout or a Pyro BNN).
The moments are computed once, on a grid over the box the training inputs span
(:class:`MomentTable`), and interpolated during filtering, so that a filter step costs one
interpolation per particle and link, not T stochastic passes. An input outside the box is
flagged (``stats``) and falls back to the analytic stand-in ``N(y; x, fallback_std^2)``.

Two kinds plug into the factor layer (:mod:`models.factors`):

- :class:`LearnedObservation`: ``p(q | x)`` per link (the thesis's observation likelihood; the
  analytic stand-in is :class:`models.densities.GaussianObservation`);
- :class:`LearnedCoupling`: the inter-link likelihood ``p(x^j | x^i)`` of (5.18) (stand-in
  :class:`models.densities.GaussianCoupling`); as a potential on a line it is the geometric mean
  of both directions, in DisBC's messages (5.17) the direction the thesis writes.

A third kind is not a Gaussian: the object-link stimulus (:class:`LearnedStimulus`, (4.15), Fig.
4.5), the probability that a link at a relative posture ``<phi_o, d_o>`` to an obstacle touches
it, tabulated over the posture; the snake input density (:class:`models.densities.SnakeInput`'s
``stimulus``) then weighs a particle by ``log P(no contact)`` of its predicted links in place of
the (3.14) kernel, in every backend.

>>> import torch
>>> table = MomentTable.from_function(lambda x: (0.9 * x, 0.05 + 0.0 * x), low=(0.0, -1.0), high=(1.0, 1.0), size=(5, 5))
>>> d = LearnedGaussian("observation", table, fallback_std=0.3)
>>> mean, std = d.moments(torch.tensor([[0.5, 0.0], [3.0, 0.0]]))
>>> mean
tensor([[0.4500, 0.0000],
        [3.0000, 0.0000]])
>>> std
tensor([[0.0500, 0.0500],
        [0.3000, 0.3000]])
>>> d.stats["out_of_range"], d.stats["evaluations"]
(1, 2)
"""

from __future__ import annotations

import json
import math
import pickle
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F

from models.densities import SIGMA_C, GaussianObservation, normal_log_prob, register_parameter_set
from models.parameters import ParameterSet, param

__all__ = ["MomentTable", "LearnedGaussian", "LearnedObservation", "LearnedCoupling", "LEARNED_KINDS", "DensityFileError",
           "save_density", "load_density", "as_factor_density", "LearnedStimulus", "STIMULUS_KIND", "MIN_FREE", "MNSF_KINDS"]

#: the kinds of learned density the toolkit attaches, with their analytic stand-in's std (rad)
LEARNED_KINDS: dict[str, dict[str, Any]] = {
    "observation": {"what": "observation likelihood p(q^l | x^l): the fitted shape given the commanded one (Section 5.2.3)",
                    "fallback_std": GaussianObservation().sigma_o, "stand_in": "GaussianObservation"},
    "inter-link": {"what": "inter-link likelihood p(x^j | x^i) of neighbouring links' shapes (5.9), (5.18)",
                   "fallback_std": SIGMA_C, "stand_in": "GaussianCoupling"},
    "link-constraint": {"what": "link constraint (the spring joint) p(v^{l+1} | v^l) of (4.15): a joint's shape increment "
                                "between updates given its head-side neighbour's, for DecBC's MNSF",
                        "fallback_std": SIGMA_C, "stand_in": "link_constraint (4.15), N(v^{l+1}; v^l, sigma_c^2)"},
    "stimulus-propagation": {"what": "stimulus propagation p(v^{l+1} | v^l, o) of (4.15): the same for joints whose link lies "
                                     "within reach (0.3 m) of an obstacle, for DecBC's MNSF",
                             "fallback_std": SIGMA_C * math.sqrt(0.75),
                             "stand_in": "stimulus_propagation (4.15) at half the reach, N(v^{l+1}; v^l, 0.75 sigma_c^2)"},
}
#: the learned kinds that replace a term of DecBC's MNSF (4.15), and the SnakeInput field each sets
MNSF_KINDS = {"link-constraint": "constraint", "stimulus-propagation": "propagation"}

#: the learned object-link stimulus's kind (:class:`LearnedStimulus`)
STIMULUS_KIND = "object-link"
STIMULUS_WHAT = ("object-link stimulus p(o^k | v^0) (4.15): the probability that a link at bearing phi_o and gap d_o "
                 "(Fig. 4.5) from its nearest obstacle touches it before the next update")
#: the least probability of no contact a learned stimulus gives (``log`` of it is its lowest log-factor;
#: the (3.14) kernel's at its default ``alpha_r`` = 1.001 is about the same)
MIN_FREE = 1e-3

_TABLE_FILE, _MANIFEST_FILE = "moments.pt", "manifest.json"


class DensityFileError(ValueError):
    """A learned density's folder is missing, incomplete or not one the toolkit wrote."""


@dataclass(frozen=True, eq=False)
class MomentTable:
    """Predictive moments on a regular grid over the box ``[low, high]`` of a 1- or 2-dimensional
    input: ``mean`` and ``log_std`` are ``[out_dim, *size]``. :meth:`lookup` interpolates them
    (bilinear, ``torch.nn.functional.grid_sample``) and says which inputs lie inside the box."""

    low: tuple[float, ...]
    high: tuple[float, ...]
    mean: torch.Tensor
    log_std: torch.Tensor

    def __post_init__(self) -> None:
        k = len(self.low)
        if k not in (1, 2) or len(self.high) != k:
            raise ValueError(f"a moment table spans a 1- or 2-dimensional box, got low {self.low} and high {self.high}")
        if not all(math.isfinite(a) and math.isfinite(b) and b > a for a, b in zip(self.low, self.high, strict=False)):
            raise ValueError(f"the box must have finite bounds with high > low, got low {self.low}, high {self.high}")
        if self.mean.shape != self.log_std.shape or self.mean.dim() != 1 + k or min(self.mean.shape[1:]) < 2:
            raise ValueError(f"mean and log_std must both be [out_dim, *size] with every size >= 2, "
                             f"got {tuple(self.mean.shape)} and {tuple(self.log_std.shape)}")
        if not (torch.isfinite(self.mean).all() and torch.isfinite(self.log_std).all()):
            raise ValueError("the moment table holds non-finite values")
        stacked = torch.cat([self.mean, self.log_std])  # what grid_sample reads, made once
        object.__setattr__(self, "_stacked", stacked.unsqueeze(1) if len(self.low) == 1 else stacked)

    @property
    def in_dim(self) -> int:
        return len(self.low)

    @property
    def out_dim(self) -> int:
        return int(self.mean.shape[0])

    @property
    def size(self) -> tuple[int, ...]:
        return tuple(int(s) for s in self.mean.shape[1:])

    @classmethod
    def from_function(cls, moments: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]], low: tuple[float, ...],
                      high: tuple[float, ...], size: tuple[int, ...]) -> MomentTable:
        """Tabulate ``moments(x [P, in_dim]) -> (mean [P, out], std [P, out])`` on the grid."""
        axes = [torch.linspace(a, b, n) for a, b, n in zip(low, high, size, strict=False)]
        grid = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(low))
        mean, std = moments(grid)
        out = mean.shape[-1]
        shape = (out, *size)
        return cls(tuple(map(float, low)), tuple(map(float, high)), mean.T.reshape(shape).float().contiguous(),
                   torch.log(std).T.reshape(shape).float().contiguous())

    def inside(self, x: torch.Tensor) -> torch.Tensor:
        lo = torch.as_tensor(self.low, dtype=x.dtype, device=x.device)
        hi = torch.as_tensor(self.high, dtype=x.dtype, device=x.device)
        return ((x >= lo) & (x <= hi)).all(-1)

    def lookup(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``x`` ``[..., in_dim]`` -> mean and std ``[..., out_dim]`` (clamped to the box) and
        whether each input lies inside it ``[...]``."""
        if x.shape[-1] != self.in_dim:
            raise ValueError(f"the learned density takes inputs of {self.in_dim} numbers, got shape {list(x.shape)}")
        lead = x.shape[:-1]
        flat = x.reshape(-1, self.in_dim)
        lo = torch.as_tensor(self.low, dtype=flat.dtype, device=flat.device)
        hi = torch.as_tensor(self.high, dtype=flat.dtype, device=flat.device)
        u = 2.0 * (flat - lo) / (hi - lo) - 1.0  # the box as [-1, 1] (align_corners: the end nodes)
        table = self._stacked.to(device=flat.device, dtype=flat.dtype)  # a no-op on the table's own device and dtype
        if self.in_dim == 1:  # [C, 1, G]: the one input along the width
            where = torch.stack([u[:, 0], torch.zeros_like(u[:, 0])], -1)
        else:
            where = u.flip(-1)  # grid_sample reads (width, height): input 1 along the width, input 0 down
        got = F.grid_sample(table[None], where[None, None], mode="bilinear", padding_mode="border", align_corners=True)
        got = got[0, :, 0].T  # [P, 2 * out]
        mean, log_std = got[:, : self.out_dim], got[:, self.out_dim :]
        return (mean.reshape(*lead, self.out_dim), torch.exp(log_std).reshape(*lead, self.out_dim),
                self.inside(flat).reshape(lead))


@dataclass(frozen=True, eq=False)
class LearnedGaussian:
    """A learned ``p(y | x) = N(y; mu(x), diag s(x)^2)`` with ``y`` and ``x`` in the same space
    (a link's amplitude and offset, rad): the moments from ``table`` inside its box, the analytic
    stand-in ``N(y; x, fallback_std^2)`` outside it. ``stats`` counts evaluations and the ones
    that fell back (``out_of_range``); ``manifest`` records where the density came from."""

    kind: str
    table: MomentTable
    fallback_std: float
    manifest: Mapping[str, Any] = field(default_factory=dict)
    stats: dict[str, int] = field(default_factory=lambda: {"evaluations": 0, "out_of_range": 0})

    def __post_init__(self) -> None:
        if self.kind not in LEARNED_KINDS:
            raise ValueError(f"unknown learned density kind {self.kind!r}; known: {', '.join(LEARNED_KINDS)}")
        if self.table.out_dim != self.table.in_dim:
            raise ValueError(f"a {self.kind} density maps a shape to a shape; its table maps {self.table.in_dim} numbers "
                             f"to {self.table.out_dim}")
        if not (self.fallback_std > 0 and math.isfinite(self.fallback_std)):
            raise ValueError(f"fallback_std must be a positive number, got {self.fallback_std!r}")

    @property
    def name(self) -> str:
        return str(self.manifest.get("name", self.kind))

    def moments(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Predictive mean and std of ``y`` given ``x`` ``[..., D]`` (both ``[..., D]``)."""
        mean, std, inside = self.table.lookup(x)
        self.stats["evaluations"] += int(inside.numel())
        outside = ~inside
        n_out = int(outside.sum())
        if n_out:
            self.stats["out_of_range"] += n_out
            mean = torch.where(outside[..., None], x, mean)
            std = torch.where(outside[..., None], torch.full_like(std, self.fallback_std), std)
        return mean, std

    def log_prob(self, y: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """``log p(y | x)`` summed over the last axis (broadcasting ``y`` against ``x``)."""
        mean, std = self.moments(x)
        return normal_log_prob(y, mean, std).sum(-1)

    def out_of_range_fraction(self) -> float:
        n = self.stats["evaluations"]
        return self.stats["out_of_range"] / n if n else 0.0


@dataclass(frozen=True, eq=False)
class LearnedStimulus:
    """The learned object-link stimulus (4.15): ``P(contact | phi_o, d_o)`` of a link at bearing
    ``phi_o`` (rad) and gap ``d_o`` (m) from an obstacle (Fig. 4.5,
    :func:`models.densities.relative_posture`), tabulated over the box ``table.low``-``table.high``
    of (bearing, gap) (``table.mean`` the predictive probability, ``table.log_std`` the log of its
    std over the MC passes). :meth:`log_free` is the factor a filter weighs by; ``stats`` counts the
    evaluations and those outside the box (which fall back to the analytic kernel).

    >>> import torch
    >>> near = lambda x: (torch.exp(-(x[:, 1:] / 0.1) ** 2), torch.zeros_like(x[:, 1:]) + 0.01)
    >>> table = MomentTable.from_function(near, (-3.1416, 0.0), (3.1416, 0.5), (9, 51))
    >>> d = LearnedStimulus(table)
    >>> d.log_free(torch.tensor([0.0, 0.3, 2.0]), torch.zeros(3), lambda g: torch.full_like(g, -9.0)).round(decimals=3)
    tensor([-6.9080, -0.0000, -9.0000])
    >>> d.stats
    {'evaluations': 3, 'out_of_range': 1}
    """

    table: MomentTable
    manifest: Mapping[str, Any] = field(default_factory=dict)
    stats: dict[str, int] = field(default_factory=lambda: {"evaluations": 0, "out_of_range": 0})
    kind = STIMULUS_KIND

    def __post_init__(self) -> None:
        if self.table.in_dim != 2 or self.table.out_dim != 1:
            raise ValueError(f"an object-link stimulus maps (bearing, gap) to a probability; its table maps "
                             f"{self.table.in_dim} numbers to {self.table.out_dim}")
        if not ((self.table.mean >= 0).all() and (self.table.mean <= 1).all()):
            raise ValueError("an object-link stimulus's table must hold probabilities in [0, 1]")

    @property
    def name(self) -> str:
        return str(self.manifest.get("name", self.kind))

    def contact_probability(self, gap: torch.Tensor, bearing: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``P(contact)`` and whether each posture lies inside the table's box (both ``gap``'s shape)."""
        p, _, inside = self.table.lookup(torch.stack([bearing, gap], -1))
        return p[..., 0], inside

    def log_free(self, gap: torch.Tensor, bearing: torch.Tensor, fallback: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
        """``log max(1 - P(contact), MIN_FREE)`` per posture; ``fallback(gap)`` (the (3.14) kernel)
        outside the box."""
        p, inside = self.contact_probability(gap, bearing)
        out = torch.log(torch.clamp(1.0 - p, min=MIN_FREE))
        self.stats["evaluations"] += int(inside.numel())
        n_out = int((~inside).sum())
        if n_out:
            self.stats["out_of_range"] += n_out
            out = torch.where(inside, out, fallback(gap))
        return out

    def out_of_range_fraction(self) -> float:
        n = self.stats["evaluations"]
        return self.stats["out_of_range"] / n if n else 0.0


def _learned_field() -> Any:
    return field(default=None, metadata={"numeric": False})


def _check_kind(owner: str, density: Any, kind: str) -> None:
    if not isinstance(density, LearnedGaussian) or density.kind != kind:
        raise ValueError(f"{owner} takes a learned {kind} density, got {density!r}")


@dataclass(frozen=True)
class LearnedObservation(ParameterSet):
    """The observation ``p(q^l | x^l)`` from a learned density (to the power ``observation_weight``), link by link: a drop-in for
    :class:`models.densities.GaussianObservation` in every backend (``q`` ``[L, D]``, particles
    ``[N, L, D]`` -> ``[N]``; DisBC's per-link form ``q`` ``[L, 1, D]``, ``[L, N, D]`` -> ``[L, N]``)."""

    density: Any = _learned_field()
    observation_weight: float = param(1.0, "1", "exponent on the likelihood, a tempering (1: the density as fitted)", low=0.0,
                                      inclusive=True)
    label = "(5.2.3), learned"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_kind("LearnedObservation", self.density, "observation")

    def log_prob(self, q: torch.Tensor, x: torch.Tensor, event_dims: int = 2) -> torch.Tensor:
        lp = self.observation_weight * self.density.log_prob(q, x)  # summed over the components
        return lp.sum(-1) if event_dims == 2 else lp


@dataclass(frozen=True)
class LearnedCoupling(ParameterSet):
    """The inter-link likelihood (5.18) from a learned density. As a potential on a line
    ``x^a -- x^b`` it is ``(log p(x^b | x^a) + log p(x^a | x^b)) / 2``; DisBC's messages use
    :meth:`moments` of the receiving link, ``p(x^j | x^i)`` with ``j`` the sender (5.17)."""

    density: Any = _learned_field()
    label = "(5.18), learned"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_kind("LearnedCoupling", self.density, "inter-link")

    def moments(self, x_i: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.density.moments(x_i)

    def log_prob(self, x_a: torch.Tensor, x_b: torch.Tensor) -> torch.Tensor:
        return 0.5 * (self.density.log_prob(x_b, x_a) + self.density.log_prob(x_a, x_b))


register_parameter_set(LearnedObservation)


def as_factor_density(d: LearnedGaussian) -> LearnedObservation | LearnedCoupling:
    """The factor-layer density for a learned density of either kind."""
    return LearnedObservation(d) if d.kind == "observation" else LearnedCoupling(d)


def save_density(folder: str | Path, density: LearnedGaussian | LearnedStimulus, write: Callable[[Path, bytes], Any] | None = None,
                 extra: Mapping[str, bytes] | None = None) -> Path:
    """Write ``density`` to ``folder``: ``moments.pt`` (tensors only, read back with
    ``torch.load(weights_only=True)``) and ``manifest.json`` (written last). ``write(path, bytes)``
    is the writer (an atomic one from the caller; a plain write by default); ``extra`` are more
    files (e.g. the network's weights) written before the manifest."""
    import io

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write = write or (lambda p, b: Path(p).write_bytes(b))
    buf = io.BytesIO()
    torch.save({"low": torch.tensor(density.table.low), "high": torch.tensor(density.table.high),
                "mean": density.table.mean, "log_std": density.table.log_std}, buf)
    write(folder / _TABLE_FILE, buf.getvalue())
    for name, data in (extra or {}).items():
        write(folder / name, data)
    fallback = {"fallback_std": density.fallback_std} if isinstance(density, LearnedGaussian) else {}
    manifest = {**dict(density.manifest), "kind": density.kind, **fallback,
                "table": {"low": list(density.table.low), "high": list(density.table.high), "size": list(density.table.size)}}
    write(folder / _MANIFEST_FILE, (json.dumps(manifest, indent=2, default=float) + "\n").encode())
    return folder


def load_density(folder: str | Path) -> LearnedGaussian | LearnedStimulus:
    """Read a density :func:`save_density` wrote (tensors only: nothing is unpickled)."""
    folder = Path(folder)
    man, tab = folder / _MANIFEST_FILE, folder / _TABLE_FILE
    if not folder.is_dir():
        raise DensityFileError(f"no learned density at {folder} (not a folder)")
    if not man.is_file() or not tab.is_file():
        missing = [p.name for p in (man, tab) if not p.is_file()]
        raise DensityFileError(f"{folder} is not a complete learned density: missing {', '.join(missing)}")
    try:
        manifest = json.loads(man.read_text())
        raw = torch.load(tab, map_location="cpu", weights_only=True)  # tensors only: never unpickles code
        table = MomentTable(tuple(raw["low"].tolist()), tuple(raw["high"].tolist()), raw["mean"].float(), raw["log_std"].float())
        if manifest.get("kind") == STIMULUS_KIND:
            return LearnedStimulus(table, manifest)
        return LearnedGaussian(manifest["kind"], table, float(manifest["fallback_std"]), manifest)
    except (ValueError, KeyError, TypeError, RuntimeError, pickle.UnpicklingError, EOFError) as err:
        raise DensityFileError(f"{folder}: not a learned density the toolkit can read ({type(err).__name__}: {err})") from None
