"""The thesis's densities as small, named, batched functions in log space (particles first).

Shape particles are ``[N, L, D]`` (``D = 2``: amplitude ``A``, offset ``gamma`` in rad); every
function returns log-densities ``[N]`` (or ``[L, N]`` for the per-link ones). Distributions
come from ``torch.distributions``; the unnormalised potentials of (3.13)-(3.14) are
log-factors. Input densities are evaluated on predicted workspace geometry
(:mod:`models.kinematics`), not on shape increments (``docs/design.md``, which also holds the
catalogue of these densities with their parameters, units and defaults).

Learned versions (the thesis's BNNs) plug in by having the same signature.

>>> import torch
>>> g = torch.Generator().manual_seed(0)
>>> rw = RandomWalk(sigma=0.1)
>>> x = torch.zeros(4, 3, 2)
>>> rw.log_prob(rw.sample(x, g), x).shape
torch.Size([4])
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import torch
from torch.distributions import Normal

from models.kinematics import centroid_offset, predict_links, swept, travel_heading
from models.parameters import ParameterSet, param

__all__ = [
    "RandomWalk",
    "ReflectedRandomWalk",
    "ModulatedRandomWalk",
    "bhattacharyya_gaussian",
    "shape_likelihood",
    "gaussian_observation",
    "target_attraction",
    "obstacle_repulsion",
    "obstacle_repulsion_xy",
    "attraction_log_factor",
    "repulsion_log_factor",
    "near_obstacles",
    "near_predicted_obstacles",
    "NEAR_MODES",
    "STIMULUS_LINKS",
    "PROPAGATION_RATIOS",
    "link_constraint",
    "stimulus_propagation",
    "propagation_scale",
    "propagation_kernel_ratio",
    "object_link_stimulus",
    "relative_posture",
    "stimulus_log_factor",
    "inter_link_likelihood",
    "inter_link_log_kernel",
    "modulated_dynamics",
    "normal_log_prob",
    "DENSITY_PARAMETERS",
    "register_parameter_set",
    "check_density_params",
    "default_density_params",
    "SnakeInput",
    "HeadInput",
    "ATTRACTION_POINTS",
    "GaussianObservation",
    "BhattacharyyaMeasurement",
    "GaussianCoupling",
    "THESIS_DENSITIES",
    "SIGMA_C",
]

#: where the obstacles that count as near a link are looked for (Section 3.2.1, "we only consider
#: neighbouring obstacles"): around the links' current centres, or around the links the particles
#: predict (the neighbours of the sample X_{t+1})
NEAR_MODES = ("current", "predicted")
#: which link of an interaction group L(k) the MNSF's object-link stimulus (4.15) acts on: the
#: head-most one (the thesis's v^0), or, per particle, the one nearest the object (Fig. 4.5)
STIMULUS_LINKS = ("first", "nearest")
#: how the MNSF combines a group's objects: "sum", (4.13) (an OR: a particle clear of one object
#: keeps that object's factor near 1), or "product" (beyond the thesis: every object's factor
#: multiplies, as (3.12)-(3.14) do for CenBC)
OBJECT_COMBINES = ("sum", "product")
#: the MNSF's propagation ratio p(v^{l+1} | v^l, o) / p(v^{l+1} | v^l) (4.15), SnakeInput.propagation_ratio:
#: "density", the two normalised Gaussians (whose narrower one rewards nearness at small
#: increments), or "kernel", their exponents only, the propagation's variance capped at the
#: constraint's (:func:`propagation_kernel_ratio`: at most 1, and never larger nearer the object)
PROPAGATION_RATIOS = ("density", "kernel")
#: the point of the predicted body the target attraction (3.13) scores, SnakeInput.attraction_point:
#: the head (the thesis's ``d_a``) or the body's centroid (beyond the thesis, issue 12: with a
#: centroid-anchored kinematic model its predicted place moves with the speed and the turn only,
#: not with where the wave puts the head)
ATTRACTION_POINTS = ("head", "centroid")


def check_near(owner: str, near: object) -> None:
    if near not in NEAR_MODES:
        raise ValueError(f"{owner} parameter near must be one of {', '.join(NEAR_MODES)}, got {near!r}")


#: the coupling std (rad) of neighbouring links' states: the MNSF's link constraint (4.15) and
#: DisBC's inter-link likelihood (5.9) are the same Gaussian, so they share this one default
SIGMA_C = 0.1


@dataclass(frozen=True)
class SnakeInput(ParameterSet):
    """The environmental input density of the snake models, on links predicted from the state:
    target attraction (3.13)/(5.19) and obstacle repulsion (3.14)/(5.20) over the obstacles within
    ``radius`` of a link; the decoupled backend replaces the repulsion by the MNSF (4.15)-(4.19),
    whose link constraint has std ``sigma_c`` and whose stimulus propagation acts within ``reach``. ``geometry`` is the kinematic model
    (:class:`models.kinematics.SnakeGeometry`; ``compile(geometry=...)`` supplies it). ``stimulus``
    (a learned object-link stimulus, :class:`models.learned.LearnedStimulus`) replaces the (3.14)
    kernel, in the repulsion and in the MNSF's object-link stimulus, by ``log P(no contact)`` at
    each predicted link's posture (:func:`stimulus_log_factor`). ``stimulus_link`` is the link of a
    group the MNSF's object-link stimulus acts on (:data:`STIMULUS_LINKS`). ``constraint`` and
    ``propagation`` (learned ``link-constraint`` and ``stimulus-propagation`` densities,
    :class:`models.learned.LearnedGaussian`) replace the MNSF's :func:`link_constraint` and
    :func:`stimulus_propagation` (the decoupled backend's only)."""

    sigma_a: float = param(0.2, "m", "target attraction length (3.13)", low=0.0)
    reach_a: float = param(0.0, "m", "distance from the target beyond which the attraction's pull stops growing "
                           "(linear beyond it, :func:`attraction_log_factor`); 0: (3.13) everywhere", low=0.0, inclusive=True)
    sigma_r: float = param(0.15, "m", "obstacle repulsion length (3.14)", low=0.0)
    alpha_r: float = param(1.001, "1", "obstacle repulsion scale (3.14); 1 allows weight 0 at contact",
                           low=1.0, inclusive=True)
    weight_r: float = param(1.0, "1", "exponent on the obstacle factor (3.14), a tempering beyond the thesis; "
                            "1: the thesis, 0: no obstacle factor", low=0.0,
                            inclusive=True)
    radius: float = param(0.5, "m", "distance within which an obstacle counts as near a link (Section 3.2.1)", low=0.0)
    sigma_c: float = param(SIGMA_C, "rad", "std of the MNSF's link constraint (4.15)", low=0.0)
    reach: float = param(0.3, "m", "gap over which the MNSF's stimulus propagation tightens the coupling (4.15)", low=0.0)
    near_margin: float = param(0.1, "m", "with near='predicted': how far beyond radius the previous particles' predicted "
                               "links may lie (the proposal moves them)", low=0.0, inclusive=True)
    near: str = field(default="current", metadata={"numeric": False})
    geometry: Any = field(default=None, metadata={"numeric": False})
    stimulus: Any = field(default=None, metadata={"numeric": False})
    stimulus_link: str = field(default="first", metadata={"numeric": False})
    constraint: Any = field(default=None, metadata={"numeric": False})
    propagation: Any = field(default=None, metadata={"numeric": False})
    propagation_ratio: str = field(default="density", metadata={"numeric": False})
    attraction_point: str = field(default="head", metadata={"numeric": False})
    object_combine: str = field(default="sum", metadata={"numeric": False})
    label = "(3.12)-(3.14)"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_near(type(self).__name__, self.near)
        for name, kind in (("constraint", "link-constraint"), ("propagation", "stimulus-propagation")):
            d = getattr(self, name)
            if d is not None and getattr(d, "kind", None) != kind:
                raise ValueError(f"SnakeInput's {name} must be a learned {kind} density (models.learned.LearnedGaussian), "
                                 f"got {getattr(d, 'kind', type(d).__name__)!r}")
        if self.stimulus_link not in STIMULUS_LINKS:
            raise ValueError(f"SnakeInput parameter stimulus_link must be one of {', '.join(STIMULUS_LINKS)}, "
                             f"got {self.stimulus_link!r}")
        if self.object_combine not in OBJECT_COMBINES:
            raise ValueError(f"SnakeInput parameter object_combine must be one of {', '.join(OBJECT_COMBINES)}, "
                             f"got {self.object_combine!r}")
        if self.attraction_point not in ATTRACTION_POINTS:
            raise ValueError(f"SnakeInput parameter attraction_point must be one of {', '.join(ATTRACTION_POINTS)}, "
                             f"got {self.attraction_point!r}")
        if self.propagation_ratio not in PROPAGATION_RATIOS:
            raise ValueError(f"SnakeInput parameter propagation_ratio must be one of {', '.join(PROPAGATION_RATIOS)}, "
                             f"got {self.propagation_ratio!r}")
        if self.propagation_ratio == "kernel" and (self.constraint is not None or self.propagation is not None):
            raise ValueError("SnakeInput's propagation_ratio 'kernel' is the analytic (4.15) pair's; learned link-constraint "
                             "and stimulus-propagation densities give their own ratio")
        if self.stimulus is not None and not callable(getattr(self.stimulus, "log_free", None)):
            raise ValueError(f"SnakeInput's stimulus must be a learned object-link stimulus (models.learned.LearnedStimulus), "
                             f"got {type(self.stimulus).__name__}")


@dataclass(frozen=True)
class GaussianObservation(ParameterSet):
    """Section 5.2.3: ``q ~ N(x, sigma_o^2)`` per component (the measurement every controller runs)."""

    sigma_o: float = param(0.3, "rad", "std of the Gaussian observation (Section 5.2.3)", low=0.0)
    label = "(5.2.3)"

    def log_prob(self, q: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """``q`` ``[L, D]``, ``x`` ``[N, L, D]`` -> ``[N]``."""
        return gaussian_observation(x, q, self.sigma_o)


@dataclass(frozen=True)
class BhattacharyyaMeasurement(ParameterSet):
    """(3.15): ``log p(Q | X) = -d_m^2 / sigma_m^2`` with the Bhattacharyya distance ``d_m`` of the
    predicted and observed shapes (:func:`shape_likelihood`)."""

    sigma_m: float = param(0.5, "1", "scale of the Bhattacharyya measurement (3.15)", low=0.0)
    label = "(3.15)"

    def log_prob(self, q: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        return shape_likelihood(x, q, self.sigma_m)


@dataclass(frozen=True)
class GaussianCoupling(ParameterSet):
    """(5.9) as a potential on the lines between links: ``log N(x^j; x^i, sigma_c^2)`` summed over
    the components (:func:`inter_link_likelihood`); DisBC's messages (5.17) integrate it."""

    sigma_c: float = param(SIGMA_C, "rad", "std of the inter-link likelihood (5.9)", low=0.0)
    label = "(5.9)"

    def log_prob(self, x_i: torch.Tensor, x_j: torch.Tensor) -> torch.Tensor:
        return inter_link_likelihood(x_j, x_i, self.sigma_c)


@dataclass(frozen=True)
class HeadInput(ParameterSet):
    """The baselines' input density on the head joint's shape (BF, PFC: Section 4.3.1): the body
    predicted with every joint taking the head's shape, its head attracted to the target (3.13);
    with ``avoid_obstacles`` (PFC) also the (3.14) repulsion of the head link from the obstacles
    within ``radius`` of it, at each of the geometry's sweep instants (:func:`models.kinematics.swept`).
    ``objects`` are the step's surroundings, the state ``[N, 1, 2]``. With ``follow_lag = d > 0`` the
    prediction follows the controllers' follow-the-leader law: joint ``l`` takes the head's new shape
    ``l d`` seconds on, so over a horizon ``h`` it holds its commanded shape (``objects.commanded``)
    for ``min(l d, h)`` and the new one for the rest, and is predicted at that time-weighted mean."""

    sigma_a: float = param(SnakeInput().sigma_a, "m", "target attraction length (3.13)", low=0.0)
    reach_a: float = param(SnakeInput().reach_a, "m", "distance beyond which the attraction's pull stops growing; 0: none",
                           low=0.0, inclusive=True)
    sigma_r: float = param(SnakeInput().sigma_r, "m", "obstacle repulsion length (3.14)", low=0.0)
    alpha_r: float = param(SnakeInput().alpha_r, "1", "obstacle repulsion scale (3.14)", low=1.0, inclusive=True)
    weight_r: float = param(SnakeInput().weight_r, "1", "exponent on the obstacle factor (3.14); 1: the thesis", low=0.0,
                            inclusive=True)
    radius: float = param(SnakeInput().radius, "m", "distance within which an obstacle counts as near the head", low=0.0)
    near_margin: float = param(SnakeInput().near_margin, "m", "with near='predicted': the margin beyond radius", low=0.0,
                               inclusive=True)
    follow_lag: float = param(0.0, "s", "delay per joint with which the followers take the head's shape, in the prediction; "
                              "0: every joint at once (the thesis's prediction)", low=0.0, inclusive=True)
    avoid_obstacles: bool = field(default=False, metadata={"numeric": False})
    near: str = field(default="current", metadata={"numeric": False})
    geometry: Any = field(default=None, metadata={"numeric": False})
    label = "(3.13)-(3.14) on the head"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_near(type(self).__name__, self.near)

    def log_prob(self, objects: Any, x_new: torch.Tensor, x_old: torch.Tensor) -> torch.Tensor:
        return self.log_parts(objects, x_new, x_old)[0]

    def _followers(self, x_new: torch.Tensor, objects: Any, geo: Any) -> torch.Tensor:
        """``[N, joints, 2]``: every joint's shape over ``geo.horizon`` for head shapes ``x_new``
        ``[N, 1, 2]``: the head's (``follow_lag = 0``), or the time-weighted mean of the joint's
        commanded shape and the head's."""
        if self.follow_lag <= 0:
            return x_new.expand(-1, geo.n_joints, -1)
        held = getattr(objects, "commanded", None)
        if held is None:
            raise ValueError("HeadInput with follow_lag > 0 needs each joint's commanded shape (Surroundings.commanded)")
        delay = self.follow_lag * torch.arange(geo.n_joints, dtype=x_new.dtype, device=x_new.device)
        new = ((geo.horizon - delay) / geo.horizon).clamp(0.0, 1.0)[None, :, None]  # the share of the horizon at the new shape
        return new * x_new + (1.0 - new) * held.to(x_new)[None]

    def log_parts(self, objects: Any, x_new: torch.Tensor, x_old: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """:meth:`log_prob` ``[N]`` and its parts, the target's (3.13) and (PFC) the obstacles' (3.14),
        for the factor spreads (a compiled filter records each part's spread over the particles)."""
        if objects is None:
            return torch.zeros(x_new.shape[0], dtype=x_new.dtype, device=x_new.device), {}
        full = self._followers(x_new, objects, self.geometry)
        xy = predict_links(full, objects.link_xy[0], travel_heading(objects.link_yaw), objects.time, self.geometry,
                           offset=centroid_offset(objects.link_xy))
        out = target_attraction(xy, objects.target, self.sigma_a, self.reach_a)
        parts = {"target": out}
        if self.avoid_obstacles and objects.obstacles.numel():
            heads = [xy[:, :1]]  # the head at the horizon's end, and at the sweep's earlier instants (kinematics.swept)
            heads += [predict_links(self._followers(x_new, objects, g), objects.link_xy[0], travel_heading(objects.link_yaw),
                                    objects.time, g, offset=centroid_offset(objects.link_xy))[:, :1] for g in swept(self.geometry)[:-1]]
            if self.near == "predicted":  # the obstacles near any particle's predicted head, at any instant
                mask = functools.reduce(torch.logical_or, [near_predicted_obstacles(h, objects.obstacles, objects.radii,
                                                                                    self.radius + self.near_margin) for h in heads])
            else:
                mask = near_obstacles(objects.link_xy[:1], objects.obstacles, objects.radii, self.radius)
            reps = [obstacle_repulsion(h, objects.obstacles, objects.radii, mask, self.sigma_r, self.alpha_r, weight_r=self.weight_r)
                    for h in heads]
            for r in reps:  # added one by one, as the weights always were
                out = out + r
            parts["obstacles"] = functools.reduce(torch.add, reps)
        return out, parts


#: the toolkit's density classes whose parameters a filter can be given by name
THESIS_DENSITIES: tuple[type[ParameterSet], ...] = (SnakeInput, GaussianObservation, BhattacharyyaMeasurement, GaussianCoupling)


def _catalogue() -> dict[str, tuple[str, str, float, bool, type]]:
    out: dict[str, tuple[str, str, float, bool, type]] = {}
    for cls in THESIS_DENSITIES:
        for f in dataclasses.fields(cls):
            if f.metadata.get("numeric", True) and f.name not in out:
                m = f.metadata
                out[f.name] = (m["unit"], m["doc"], m["low"], m["inclusive"], cls)
    return out


#: every density parameter a thesis filter can be given by name: name -> (unit, what it is, its lower
#: bound, whether the bound itself is allowed, the density class it belongs to); derived from the
#: parameter sets above, which hold the defaults and the one validation
DENSITY_PARAMETERS: dict[str, tuple[str, str, float, bool, type]] = _catalogue()


def register_parameter_set(cls: type[ParameterSet]) -> None:
    """Add the numeric parameters of a density class defined elsewhere (the learned densities of
    :mod:`models.learned` and :mod:`models.image_density`) to :data:`DENSITY_PARAMETERS`, so a
    filter can be given them by name; a name already there keeps its first class."""
    for f in dataclasses.fields(cls):
        if f.metadata.get("numeric", True) and f.name not in DENSITY_PARAMETERS:
            m = f.metadata
            DENSITY_PARAMETERS[f.name] = (m["unit"], m["doc"], m["low"], m["inclusive"], cls)


def default_density_params() -> dict[str, float]:
    """Every parameter of :data:`DENSITY_PARAMETERS` at its default (from its parameter set).

    >>> default_density_params()["sigma_a"], default_density_params()["sigma_c"]
    (0.2, 0.1)
    """
    return {name: cls.default(name) for name, (*_, cls) in DENSITY_PARAMETERS.items()}


def check_density_params(params: Mapping[str, Any] | None) -> dict[str, float]:
    """Check density parameters by name (from :data:`DENSITY_PARAMETERS`) with the validation of the
    parameter set each belongs to; returns them as floats, or raises ``ValueError`` naming the parameter.

    >>> check_density_params({"sigma_a": 0.3})
    {'sigma_a': 0.3}
    >>> check_density_params({"alpha_r": 0.5})
    Traceback (most recent call last):
    ...
    ValueError: SnakeInput parameter alpha_r must be a finite number, at least 1; got 0.5 (obstacle repulsion scale (3.14); 1 allows weight 0 at contact)
    """
    if params is None:
        return {}
    if not isinstance(params, Mapping):
        raise ValueError(f"density parameters must be a mapping of name to number, got {type(params).__name__}")
    out: dict[str, float] = {}
    for name, value in params.items():
        if name not in DENSITY_PARAMETERS:
            raise ValueError(f"unknown density parameter {name!r}; known: {', '.join(DENSITY_PARAMETERS)}")
        if isinstance(value, (tuple, list)):  # one number per parameter here, not one per component
            raise ValueError(f"parameter {name} must be a finite number, got {value!r}")
        out[name] = DENSITY_PARAMETERS[name][-1].checked(name, value)
    return out


_MAX_EXP = 60.0  # clamp for exp(-arg): beyond it the term is 0 to double precision anyway
_LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def normal_log_prob(value: torch.Tensor, loc: torch.Tensor, scale: float | torch.Tensor) -> torch.Tensor:
    """``torch.distributions.Normal(loc, scale).log_prob(value)`` written out for the hot paths
    (no argument validation, no distribution object); a test checks they agree."""
    z = (value - loc) / scale
    log_scale = math.log(scale) if isinstance(scale, float) else torch.log(torch.as_tensor(scale, dtype=value.dtype))
    return -0.5 * z * z - log_scale - _LOG_SQRT_2PI


@dataclass(frozen=True)
class RandomWalk(ParameterSet):
    """Gaussian random-walk dynamics and proposal, (3.11) and Section 5.2.4:
    ``x_{t+1} = x_t + N(0, sigma^2)`` per component (rad); ``sigma`` one number or one per component."""

    sigma: float | tuple[float, ...] = param(0.05, "rad", "random-walk std per step", low=0.0)
    label = "(3.11)"

    def _scale(self, like: torch.Tensor) -> torch.Tensor:
        return torch.as_tensor(self.sigma, dtype=like.dtype, device=like.device)

    def sample(self, x: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        noise = torch.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
        if isinstance(self.sigma, (int, float)):
            return torch.add(x, noise, alpha=float(self.sigma))  # one fused op
        return x + noise * self._scale(x)

    def log_prob(self, x_new: torch.Tensor, x_old: torch.Tensor, event_dims: int = 2) -> torch.Tensor:
        """Summed over the last ``event_dims`` axes (2 for ``[N, L, D]``, 1 for per-link ``[L, N, D]``)."""
        lp = Normal(x_old, self._scale(x_old)).log_prob(x_new)
        return lp.sum(dim=tuple(range(lp.dim() - event_dims, lp.dim())))


def fold_into(y: torch.Tensor, low: torch.Tensor, width: torch.Tensor) -> torch.Tensor:
    """``y`` reflected into the box ``[low, low + width]``, per component (any number of reflections)."""
    z = torch.remainder(y - low, 2 * width)
    return low + torch.where(z > width, 2 * width - z, z)


def reflected_normal_log_prob(value: torch.Tensor, mean: torch.Tensor, sigma: torch.Tensor, low: torch.Tensor,
                              width: torch.Tensor, images: int = 3) -> torch.Tensor:
    """Per component, the log-density of ``fold_into(mean + N(0, sigma^2))`` at ``value``: the sum
    of the Gaussian's reflected images centred at ``low + 2 k width +- (mean - low)``, ``|k| <= images``
    (``mean`` may lie outside the box)."""
    terms = []
    for k in range(-images, images + 1):
        for sign in (1.0, -1.0):
            terms.append(normal_log_prob(value, low + 2 * k * width + sign * (mean - low), sigma))
    return torch.logsumexp(torch.stack(terms), dim=0)


def _box_tensors(low: tuple[float, ...], high: tuple[float, ...], like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The box's ``(low, width)`` as tensors of ``like``'s dtype and device."""
    lo = torch.as_tensor(low, dtype=like.dtype, device=like.device)
    return lo, torch.as_tensor(high, dtype=like.dtype, device=like.device) - lo


def _checked_box(name: str, sigma: tuple[float, ...], low: Any, high: Any) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``low`` and ``high`` as tuples of floats, one per component of ``sigma`` and ``low < high``,
    or ``ValueError`` naming ``name``."""
    try:
        lo, hi = tuple(float(v) for v in low), tuple(float(v) for v in high)
    except (TypeError, ValueError):
        lo, hi = (), ()
    if not (len(sigma) == len(lo) == len(hi)) or not all(math.isfinite(v) for v in lo + hi) \
            or any(h <= a for a, h in zip(lo, hi, strict=True)):
        raise ValueError(f"{name} needs one sigma, low and high per component with low < high; got {sigma}, {low}, {high}")
    return lo, hi


@dataclass(frozen=True)
class ReflectedRandomWalk(ParameterSet):
    """The random walk (3.11) kept inside a box: each component ``x + N(0, sigma^2)`` reflected at
    its bounds ``[low, high]`` (rad), so that the particles stay in the range the gait can command
    (issue 12: the amplitude otherwise drifts past the gait's cap). Its density is the sum of the
    Gaussian's reflected images; as both dynamics and proposal it cancels from the weights.

    ``shared`` lists components whose increment is one draw per particle, common to every link
    (the link axis is the second last, ``[N, L, D]``; beyond the thesis, issue 12): with
    ``shared=(0,)`` a particle's amplitudes move as one, so that a whole-body narrowing of the
    wave is proposed as often as a single joint's. Its density then counts the first link's
    increment of a shared component once (exact while the links' values of it fold alike).

    >>> rw = ReflectedRandomWalk((0.1, 0.1), (0.2, -0.5), (0.6, 0.5))
    >>> [round(v, 4) for v in rw.fold(torch.tensor([0.7, -0.6])).tolist()]
    [0.5, -0.4]
    >>> x = ReflectedRandomWalk((0.05, 0.05), (0.0, -1.0), (1.0, 1.0), shared=(0,)).sample(torch.full((2, 4, 2), 0.5),
    ...                                                                                   torch.Generator().manual_seed(0))
    >>> bool((x[:, :, 0] == x[:, :1, 0]).all()), bool((x[:, :, 1] == x[:, :1, 1]).all())
    (True, False)
    """

    sigma: tuple[float, ...] = param((0.02, 0.04), "rad", "random-walk std per step, per component", low=0.0)
    low: tuple[float, ...] = param((0.2, -0.5), "rad", "lower bound per component")
    high: tuple[float, ...] = param((0.6, 0.5), "rad", "upper bound per component")
    shared: tuple[int, ...] = field(default=(), metadata={"numeric": False})
    label = "(3.11), reflected"

    def __post_init__(self) -> None:
        super().__post_init__()
        _checked_box("ReflectedRandomWalk", self.sigma, self.low, self.high)
        shared = tuple(self.shared)
        if any(isinstance(c, bool) or not isinstance(c, int) or not 0 <= c < len(self.sigma) for c in shared) \
                or len(set(shared)) != len(shared):
            raise ValueError(f"ReflectedRandomWalk's shared must list distinct component indices in 0..{len(self.sigma) - 1}, "
                             f"got {self.shared!r}")
        object.__setattr__(self, "shared", shared)

    def _box(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return _box_tensors(self.low, self.high, like)

    def fold(self, y: torch.Tensor) -> torch.Tensor:
        """``y`` reflected into the box, per component (:func:`fold_into`)."""
        return fold_into(y, *self._box(y))

    def sample(self, x: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        noise = torch.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
        if self.shared:
            if x.dim() < 2:
                raise ValueError("a shared increment needs a link axis: particles [N, L, D]")
            idx = list(self.shared)
            noise[..., idx] = noise[..., :1, idx]  # one draw per particle, every link alike
        return self.fold(x + noise * torch.as_tensor(self.sigma, dtype=x.dtype, device=x.device))

    def log_prob(self, x_new: torch.Tensor, x_old: torch.Tensor, event_dims: int = 2, images: int = 3) -> torch.Tensor:
        """The reflected walk's log-density (the Gaussian's images at ``2 k w +- (x_old - low)``,
        ``|k| <= images``), summed over the last ``event_dims`` axes (a shared component's on the
        first link only; it needs ``event_dims = 2``, the whole ``[L, D]`` event)."""
        lo, width = self._box(x_old)
        s = torch.as_tensor(self.sigma, dtype=x_old.dtype, device=x_old.device)
        lp = reflected_normal_log_prob(x_new, x_old, s, lo, width, images)
        if self.shared:
            if event_dims != 2:
                raise ValueError("a shared increment's density is over the whole [L, D] event: event_dims=2")
            lp[..., 1:, list(self.shared)] = 0.0  # the other links' increments are the first link's
        return lp.sum(dim=tuple(range(lp.dim() - event_dims, lp.dim())))


@dataclass(frozen=True)
class ModulatedRandomWalk(ParameterSet):
    """The coach's modulated dynamics (6.7)-(6.8): ``x_{t+1} = x_t + k a_t + N(0, sigma^2)`` per
    component. The agent's action ``a_t`` holds increments in the state's units, one per
    component and the same for every link; it shifts the random walk's mean by ``k`` times itself.
    With ``k = 0``, or with no action, this is the random walk (3.11): the coach alone. As
    dynamics and proposal it cancels from the weights.

    With ``low`` and ``high`` (one bound per component, rad) the particles stay in the range the
    gait commands (beyond the thesis, issue 12): the push moves a particle only as far as the box
    allows (:meth:`mean`: a push past the gait's cap holds the shape there; reflected, it would turn
    into a push the other way), and the walk's noise from there is reflected into the box as
    :class:`ReflectedRandomWalk` reflects (3.11). With ``k = 0`` it is that walk.

    >>> walk = ModulatedRandomWalk((0.02, 0.04), k=2.0)
    >>> x = torch.zeros(1, 3, 2)
    >>> walk.mean(x, torch.tensor([0.05, -0.1]))[0, 0].tolist()
    [0.10000000149011612, -0.20000000298023224]
    >>> boxed = ModulatedRandomWalk((1e-9, 1e-9), k=1.0, low=(0.2, -0.5), high=(0.6, 0.5))  # 0.55 + 0.1 holds at 0.6
    >>> [round(v, 4) for v in boxed.sample(torch.tensor([[[0.55, 0.0]]]), torch.Generator(), torch.tensor([0.1, 0.0]))[0, 0].tolist()]
    [0.6, 0.0]
    """

    sigma: tuple[float, ...] = param((0.02, 0.04), "rad", "random-walk std per step, per component", low=0.0)
    k: float | tuple[float, ...] = param(1.0, "1", "modulation coefficient (k_alpha, k_gamma), one or one per component",
                                         low=0.0, inclusive=True)
    low: tuple[float, ...] | None = field(default=None, metadata={"numeric": False})
    high: tuple[float, ...] | None = field(default=None, metadata={"numeric": False})
    label = "(6.7)-(6.8)"

    def __post_init__(self) -> None:
        super().__post_init__()
        if (self.low is None) != (self.high is None):
            raise ValueError("ModulatedRandomWalk takes both bounds (low and high) or neither")
        if self.low is not None:
            lo, hi = _checked_box("ModulatedRandomWalk", self.sigma, self.low, self.high)
            object.__setattr__(self, "low", lo)
            object.__setattr__(self, "high", hi)

    def _box(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return _box_tensors(self.low, self.high, like)

    def fold(self, y: torch.Tensor) -> torch.Tensor:
        """``y`` reflected into the box (:func:`fold_into`); ``y`` itself without bounds. The
        backends that draw the step themselves (DisBC's per-link generators) call it."""
        return y if self.low is None else fold_into(y, *self._box(y))

    def mean(self, x: torch.Tensor, action: torch.Tensor | None) -> torch.Tensor:
        """``x + k a`` (``x`` itself without an action). With bounds the push moves ``x`` only as
        far as the box allows: by ``clip(x + k a) - clip(x)``, so that a push past the cap holds a
        particle at it, and ``k = 0`` leaves every particle where it is (inside the box or not)."""
        if action is None:
            return x
        a = torch.as_tensor(action, dtype=x.dtype, device=x.device)
        pushed = x + torch.as_tensor(self.k, dtype=x.dtype, device=x.device) * a
        if self.low is None:
            return pushed
        lo, width = self._box(pushed)
        hi = lo + width
        return x + (torch.minimum(torch.maximum(pushed, lo), hi) - torch.minimum(torch.maximum(x, lo), hi))

    def sample(self, x: torch.Tensor, generator: torch.Generator, action: torch.Tensor | None = None) -> torch.Tensor:
        noise = torch.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
        return self.fold(self.mean(x, action) + noise * torch.as_tensor(self.sigma, dtype=x.dtype, device=x.device))

    def log_prob(self, x_new: torch.Tensor, x_old: torch.Tensor, action: torch.Tensor | None = None,
                 event_dims: int = 2) -> torch.Tensor:
        """Summed over the last ``event_dims`` axes (with bounds, the reflected images of
        :func:`reflected_normal_log_prob`)."""
        s = torch.as_tensor(self.sigma, dtype=x_old.dtype, device=x_old.device)
        mean = self.mean(x_old, action)
        lp = normal_log_prob(x_new, mean, s) if self.low is None else reflected_normal_log_prob(x_new, mean, s, *self._box(x_old))
        return lp.sum(dim=tuple(range(lp.dim() - event_dims, lp.dim())))


def bhattacharyya_gaussian(mu1: torch.Tensor, var1: torch.Tensor, mu2: torch.Tensor, var2: torch.Tensor) -> torch.Tensor:
    """Bhattacharyya distance between diagonal Gaussians, summed over the last axis:
    ``(mu1-mu2)^2 / (8 v) + log(v / sqrt(var1 var2)) / 2`` with ``v = (var1 + var2) / 2``."""
    v = 0.5 * (var1 + var2)
    return ((mu1 - mu2) ** 2 / (8 * v) + 0.5 * torch.log(v / torch.sqrt(var1 * var2))).sum(-1)


def shape_likelihood(x: torch.Tensor, q: torch.Tensor, sigma_m: float, particle_var: float = 0.01,
                     observation_var: float = 0.01) -> torch.Tensor:
    """(3.15): ``log p(Q | X) = -d_m^2 / sigma_m^2`` with ``d_m`` the Bhattacharyya distance between
    the predicted shape ``N(x, particle_var)`` and the observed ``N(q, observation_var)``, summed
    over links. ``x``: ``[N, L, D]``, ``q``: ``[L, D]``. (The constant ``alpha_m`` cancels.)"""
    if particle_var == observation_var:  # the log term vanishes: d = |x - q|^2 / (8 v)
        diff = x - q
        d = (diff * diff).sum(dim=(-2, -1)) / (8 * particle_var)
    else:
        v1 = torch.full_like(x, particle_var)
        v2 = torch.full_like(q, observation_var).expand_as(x)
        d = bhattacharyya_gaussian(x, v1, q.expand_as(x), v2).sum(-1)
    return -(d**2) / sigma_m**2


def gaussian_observation(x: torch.Tensor, q: torch.Tensor, sigma_o: float, event_dims: int = 2) -> torch.Tensor:
    """Section 5.2.3: ``q ~ N(x, sigma_o^2)`` per component, summed over the last ``event_dims``
    axes (``[N, L, D] -> [N]`` with 2; per-link ``[L, N, D]`` with ``q`` ``[L, 1, D]`` and 1)."""
    lp = normal_log_prob(q, x, float(sigma_o))
    return lp.sum(dim=tuple(range(lp.dim() - event_dims, lp.dim())))


def target_attraction(link_xy: torch.Tensor, target: torch.Tensor | None, sigma_a: float, reach_a: float = 0.0) -> torch.Tensor:
    """(3.13)/(5.19): ``log p(O_a | X) = -d_a^2 / sigma_a^2`` with ``d_a`` the predicted head's
    distance to the target (m); with ``reach_a > 0`` linear beyond it (:func:`attraction_log_factor`).
    ``link_xy``: ``[N, links, 2]`` predicted; ``target``: ``[2]`` or None (no target: a flat density, zeros)."""
    if target is None:
        return torch.zeros(link_xy.shape[0], dtype=link_xy.dtype, device=link_xy.device)
    diff = link_xy[:, 0, :] - target
    dx, dy = diff[:, 0], diff[:, 1]  # not .sum(-1): a reduction over an axis of 2 is slow on CPU
    return attraction_log_factor(dx * dx + dy * dy, sigma_a, reach_a)


def attraction_log_factor(squared_distance: torch.Tensor, sigma_a: float, reach_a: float = 0.0) -> torch.Tensor:
    """(3.13)/(5.19) on squared distances (m^2) to the target, elementwise: ``-d_a^2 / sigma_a^2``.
    The one definition; :func:`target_attraction`, the fused step and the per-link form of DisBC call it.

    With ``reach_a = r > 0`` (beyond the thesis, issue 12) the log-factor is (3.13) within ``r`` of
    the target and continues linearly beyond, ``-(2 r d_a - r^2) / sigma_a^2`` (a Huber form: the
    value and the slope match at ``r``). Its pull, the slope per metre of progress, then stops
    growing with the distance: ``2 r / sigma_a^2`` far away, where (3.13)'s is ``2 d_a / sigma_a^2``.

    >>> d2 = torch.tensor([0.01, 1.0, 9.0])
    >>> [round(v, 2) for v in attraction_log_factor(d2, 0.2).tolist()]
    [-0.25, -25.0, -225.0]
    >>> [round(v, 2) for v in attraction_log_factor(d2, 0.2, reach_a=0.5).tolist()]
    [-0.25, -18.75, -68.75]
    """
    if reach_a <= 0.0:
        return squared_distance * (-1.0 / sigma_a**2)
    r2 = reach_a * reach_a
    far = (2.0 * reach_a * torch.sqrt(torch.clamp(squared_distance, min=r2)) - r2) * (-1.0 / sigma_a**2)
    return torch.where(squared_distance <= r2, squared_distance * (-1.0 / sigma_a**2), far)


def repulsion_log_factor(distance: torch.Tensor, sigma_r: float, alpha_r: float, weight_r: float = 1.0) -> torch.Tensor:
    """(3.14)/(5.20) on distances (m) from obstacle edges, elementwise:
    ``weight_r * log(1 - exp(-d^2 / sigma_r^2) / alpha_r)``, ``d`` taken as 0 inside an obstacle.
    The one definition: :func:`obstacle_repulsion`, :func:`object_link_stimulus`, the MNSF and
    DisBC call it. ``weight_r`` (beyond the thesis, issue 12; 1: (3.14)) tempers the factor, an
    exponent on it: the bounded shape ``alpha_r`` sets (at most ``-log(1 - 1 / alpha_r)`` nats at
    contact, 0.46 nats a ``sigma_r`` away at ``alpha_r`` near 1) scaled, where ``alpha_r`` alone
    only sharpens it at contact.

    >>> import torch
    >>> repulsion_log_factor(torch.tensor([0.0, 10.0]), 0.15, 2.0)
    tensor([-0.6931,  0.0000])
    >>> repulsion_log_factor(torch.tensor([0.0, 10.0]), 0.15, 2.0, weight_r=3.0)
    tensor([-2.0794,  0.0000])
    """
    d = torch.clamp(distance, min=0.0)
    if d.requires_grad:
        arg = torch.clamp(d * d * (1.0 / sigma_r**2), max=_MAX_EXP)
        # log(1 - u) with u <= 1 / alpha_r: torch's log is vectorised where log1p is not, and the
        # absolute error for tiny u (~1e-7) does not matter in a log-weight
        out = torch.log(1.0 - torch.exp(-arg) * (1.0 / alpha_r))
        return out if weight_r == 1.0 else out * weight_r
    # the same arithmetic in place (no temporaries; the hot path of every filter step)
    out = d.mul_(d).mul_(1.0 / sigma_r**2).clamp_(max=_MAX_EXP).neg_().exp_().mul_(1.0 / alpha_r).neg_().add_(1.0).log_()
    return out if weight_r == 1.0 else out.mul_(weight_r)


def relative_posture(link_xy: torch.Tensor, link_heading: torch.Tensor, centres: torch.Tensor,
                     radii: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Fig. 4.5's relative posture of obstacles and links: the gap (m) from the link's centre to
    the obstacle's edge and the bearing (rad, in [-pi, pi)) of the obstacle's centre from the
    link's heading. ``link_xy`` ``[..., 2]``, ``link_heading`` ``[...]``, ``centres`` ``[..., 2]``
    and ``radii`` ``[...]`` broadcast. The one definition: the collected data
    (:mod:`pgm_snake.density_data`) and the learned object-link stimulus's call sites use it.

    >>> import torch
    >>> gap, bearing = relative_posture(torch.zeros(2), torch.tensor(0.0), torch.tensor([0.0, 1.0]), torch.tensor(0.25))
    >>> round(float(gap), 4), round(float(bearing), 4)
    (0.75, 1.5708)
    """
    rel = centres - link_xy
    gap = torch.linalg.vector_norm(rel, dim=-1) - radii
    bearing = torch.remainder(torch.atan2(rel[..., 1], rel[..., 0]) - link_heading + math.pi, 2 * math.pi) - math.pi
    return gap, bearing


def stimulus_log_factor(gap: torch.Tensor, bearing: torch.Tensor | None, sigma_r: float, alpha_r: float,
                        stimulus: Any = None, weight_r: float = 1.0) -> torch.Tensor:
    """The log-factor of a link at ``gap`` (m) and ``bearing`` (rad) from an obstacle: the (3.14)
    kernel (:func:`repulsion_log_factor`, which ignores the bearing) or, with a learned
    object-link ``stimulus`` (:class:`models.learned.LearnedStimulus`), ``log P(no contact |
    bearing, gap)``, which falls back to (3.14) outside its box; either tempered by ``weight_r``."""
    if stimulus is None:
        return repulsion_log_factor(gap, sigma_r, alpha_r, weight_r)
    out = stimulus.log_free(gap, bearing, lambda g: repulsion_log_factor(g, sigma_r, alpha_r))
    return out if weight_r == 1.0 else out * weight_r


def near_obstacles(link_xy: torch.Tensor, obstacles: torch.Tensor, radii: torch.Tensor, radius: float) -> torch.Tensor:
    """``[links, K]`` mask of the obstacles whose edge lies within ``radius`` of each link's current
    centre (``link_xy`` ``[links, 2]``): only these enter (3.14) ("we only consider neighbouring
    obstacles", Section 3.2.1)."""
    if obstacles.numel() == 0:
        return torch.zeros(link_xy.shape[0], 0, dtype=torch.bool, device=link_xy.device)
    gap = torch.cdist(link_xy, obstacles) - radii[None, :]
    return gap <= radius


def near_predicted_obstacles(link_xy: torch.Tensor, obstacles: torch.Tensor, radii: torch.Tensor, radius: float) -> torch.Tensor:
    """``[links, K]`` mask of the obstacles whose edge lies within ``radius`` of *some* particle's
    predicted centre of each link (``link_xy`` ``[N, links, 2]``): the union over the particles of
    their neighbours. (3.14) is then evaluated on these pairs for every particle; for a particle
    whose own link is farther than ``radius`` the factor is at most ``exp(-radius^2 / sigma_r^2) /
    alpha_r`` from 1 (1.5e-5 at the defaults), so this equals the per-particle neighbour set to
    within that."""
    links = link_xy.shape[1]
    if obstacles.numel() == 0:
        return torch.zeros(links, 0, dtype=torch.bool, device=link_xy.device)
    lo = link_xy.reshape(-1, 2).amin(0) - radius - radii.max()
    hi = link_xy.reshape(-1, 2).amax(0) + radius + radii.max()
    inside = ((obstacles >= lo) & (obstacles <= hi)).all(-1)  # a box around every predicted link first
    mask = torch.zeros(links, obstacles.shape[0], dtype=torch.bool, device=link_xy.device)
    k = inside.nonzero().flatten()
    if k.numel():
        gap = torch.cdist(link_xy.transpose(0, 1), obstacles[k][None].expand(links, -1, -1)).amin(1) - radii[k]  # [links, K']
        mask[:, k] = gap <= radius
    return mask


def obstacle_repulsion(link_xy: torch.Tensor, obstacles: torch.Tensor, radii: torch.Tensor, mask: torch.Tensor,
                       sigma_r: float, alpha_r: float,
                       pairs: tuple[torch.Tensor, torch.Tensor] | None = None, weight_r: float = 1.0) -> torch.Tensor:
    """(3.14)/(5.20): ``sum over links l and near obstacles k of log(1 - exp(-d_lk^2 / sigma_r^2) / alpha_r)``
    with ``d_lk`` the predicted link's distance to obstacle ``k``'s edge (m); ``alpha_r > 1`` keeps
    the factor positive; tempered by ``weight_r`` (:func:`repulsion_log_factor`). ``link_xy``: ``[N, links, 2]``; ``mask``: ``[links, K]`` from
    :func:`near_obstacles` (or its ``nonzero`` pairs, precomputed, as ``pairs``)."""
    li, ki = pairs if pairs is not None else mask.nonzero(as_tuple=True)
    return obstacle_repulsion_xy(link_xy[..., 0], link_xy[..., 1], obstacles, radii, (li, ki), sigma_r, alpha_r, weight_r)


def obstacle_repulsion_xy(link_x: torch.Tensor, link_y: torch.Tensor, obstacles: torch.Tensor, radii: torch.Tensor,
                          pairs: tuple[torch.Tensor, torch.Tensor], sigma_r: float, alpha_r: float,
                          weight_r: float = 1.0) -> torch.Tensor:
    """:func:`obstacle_repulsion` on the links' predicted x and y ``[N, links]`` apart (contiguous, as
    :func:`models.kinematics.link_centres` makes them with ``stacked=False``), over the near
    (link, obstacle) ``pairs``."""
    n = link_x.shape[0]
    li, ki = pairs
    if obstacles.numel() == 0 or li.numel() == 0:
        return torch.zeros(n, dtype=link_x.dtype, device=link_x.device)
    # only the near pairs: the transcendental functions dominate, so never evaluate the others
    dx = link_x.index_select(1, li).sub_(obstacles[:, 0].index_select(0, ki))  # [N, P]
    dy = link_y.index_select(1, li).sub_(obstacles[:, 1].index_select(0, ki))
    if dx.requires_grad or dy.requires_grad:
        gap = torch.sqrt(dx * dx + dy * dy) - radii.index_select(0, ki)
    else:  # the same arithmetic in place (the hot path of every filter step)
        gap = dx.mul_(dx).add_(dy.mul_(dy)).sqrt_().sub_(radii.index_select(0, ki))
    return repulsion_log_factor(gap, sigma_r, alpha_r, weight_r).sum(-1)


# ------------------------------------------------------------------ MNSF terms (4.15), (4.19)
def link_constraint(v_next: torch.Tensor, v: torch.Tensor, sigma_c: float) -> torch.Tensor:
    """(4.15) "link-constraint" ``p(v^{l+1} | v^l)``: the state increments of neighbouring links are
    Gaussian-coupled, ``v^{l+1} ~ N(v^l, sigma_c^2)``. Increments ``[N, D]`` -> ``[N]``."""
    return normal_log_prob(v_next, v, float(sigma_c)).sum(-1)


def stimulus_propagation(v_next: torch.Tensor, v: torch.Tensor, gap_next: torch.Tensor, sigma_c: float,
                         reach: float) -> torch.Tensor:
    """(4.15) "stimulus-propagation" ``p(v^{l+1} | v^l, o^k)``: near the object the coupling tightens,
    ``v^{l+1} ~ N(v^l, sigma_c^2 (1 + gap / reach) / 2)`` with ``gap`` the next link's distance to the
    object's edge (m): the stimulus propagates along the body where the object presses."""
    return normal_log_prob(v_next, v, propagation_scale(gap_next, sigma_c, reach).unsqueeze(-1)).sum(-1)


def propagation_scale(gap_next: torch.Tensor, sigma_c: float, reach: float) -> torch.Tensor:
    """The std of (4.15)'s stimulus propagation at the next link's gap to the object (m):
    ``sigma_c sqrt((1 + gap / reach) / 2)``, the gap clamped at 0; ``sigma_c / sqrt(2)`` at
    contact, ``sigma_c`` at ``gap = reach``."""
    return sigma_c * torch.sqrt(0.5 * (1.0 + torch.clamp(gap_next, min=0.0) / reach))


def propagation_kernel_ratio(v_next: torch.Tensor, v: torch.Tensor, gap_next: torch.Tensor, sigma_c: float,
                             reach: float) -> torch.Tensor:
    """(4.15)'s propagation ratio ``p(v^{l+1} | v^l, o) / p(v^{l+1} | v^l)`` as a kernel ratio (the
    ``"kernel"`` form, issue 12): the two Gaussians' exponents without their normalisers, the
    propagation's std :func:`propagation_scale` at the gap clamped to ``reach`` (so never wider than
    the constraint's ``sigma_c``). Its log, ``-|v^{l+1} - v^l|^2 (1/s^2 - 1/sigma_c^2) / 2``, is at
    most 0, 0 for coherent increments or beyond ``reach``, and never larger nearer the object: near
    an object the body is asked to move coherently, and nearness itself earns nothing.
    Increments ``[N, D]``, gaps ``[N]`` -> ``[N]``.

    >>> v = torch.tensor([[0.1, 0.0]]); w = torch.tensor([[0.0, 0.0]])
    >>> [round(float(propagation_kernel_ratio(v, w, torch.tensor([g]), 0.1, 0.3)), 3) for g in (0.0, 0.15, 0.3, 1.0)]
    [-0.5, -0.167, 0.0, 0.0]
    """
    s = propagation_scale(torch.clamp(gap_next, max=reach), sigma_c, reach)
    d = v_next - v
    return -0.5 * (d * d).sum(-1) * (1.0 / (s * s) - 1.0 / sigma_c**2)


def object_link_stimulus(link_xy: torch.Tensor, obstacle: torch.Tensor, radius: float | torch.Tensor, sigma_r: float,
                         alpha_r: float, weight_r: float = 1.0) -> torch.Tensor:
    """(4.15) "object-link-stimulus" ``p(o^k | v^0)``: a kernel on the relative pose of Fig. 4.5 —
    the (3.14) repulsion of the first link touching the object, from its predicted centre
    ``link_xy`` ``[N, 2]`` (or ``[N, K, 2]`` against ``K`` objects ``[K, 2]`` of radii ``[K]``: the MNSF)."""
    return repulsion_log_factor(torch.linalg.vector_norm(link_xy - obstacle, dim=-1) - radius, sigma_r, alpha_r, weight_r)


def inter_link_likelihood(x_j: torch.Tensor, x_i: torch.Tensor, sigma_c: float) -> torch.Tensor:
    """(5.9) inter-link likelihood ``p(x^j | x^i)``: Gaussian coupling of neighbouring links' states,
    ``x^j ~ N(x^i, sigma_c^2)``; broadcasts over leading axes, sums the last."""
    diff = x_j - x_i
    return inter_link_log_kernel((diff * diff).sum(-1), x_j.shape[-1], sigma_c)


def inter_link_log_kernel(squared_distance: torch.Tensor, dim: int, sigma_c: float) -> torch.Tensor:
    """(5.9) on squared distances between two links' states (rad^2) in ``dim`` dimensions:
    ``-|x^j - x^i|^2 / (2 sigma_c^2) - dim log(sigma_c sqrt(2 pi))``. The one definition:
    :func:`inter_link_likelihood` and DisBC's messages (5.17), which take all pairwise distances
    at once, call it."""
    return squared_distance * (-0.5 / sigma_c**2) - dim * math.log(sigma_c * math.sqrt(2 * math.pi))


def modulated_dynamics(x: torch.Tensor, x_prev: torch.Tensor, action: torch.Tensor, k: tuple[float, float] = (0.5, 0.5),
                       sigma: tuple[float, float] = (0.05, 0.05)) -> torch.Tensor:
    """(6.7)-(6.8): ``p(x_t, a_{t-1} | x_{t-1}) = N(x_t; x_{t-1} + k * a, diag(sigma^2))`` over the
    last axis (amplitude, offset); ``k = 0`` leaves only the coach."""
    kk = torch.as_tensor(k, dtype=x.dtype, device=x.device)
    ss = torch.as_tensor(sigma, dtype=x.dtype, device=x.device)
    return Normal(x_prev + kk * action, ss).log_prob(x).sum(-1)

