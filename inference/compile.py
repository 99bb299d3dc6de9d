"""Compile a filter from a declared model: check the Markov properties the backend relies on,
then assemble its weight update from the densities attached to the model's new slice.

The model carries its densities (:meth:`models.dbn.DBN.density`, :mod:`models.factors`); the
compiler finds the state, its observation and the inputs from the roles, checks that every
family the backend needs has a density (naming the one that lacks it), and builds the weight
update from the factors of the new slice: the observation, the inputs and the potentials on the
state's lines, divided by the proposal where one is attached (else the proposal is the
dynamics: the bootstrap filter). It returns a :class:`CompiledFilter`.

>>> from models.zoo import thesis_model
>>> from models.kinematics import SnakeGeometry
>>> f = compile_filter(thesis_model("cenbc"), backend="sis", particles=100, geometry=SnakeGeometry(n_joints=8))
>>> for line in f.factors: print(line)
dynamics p(X[t+1] | X[t]) / proposal f(X[t+1] | X[t]) = 1 (the proposal is the dynamics)
input influence p(O[t] | X[t+1], X[t]) (3.12)-(3.14)
measurement p(Q[t+1] | X[t+1]) (3.15)
>>> print(f.checked_claims[0])
(3.2a)/(4.1a) p(O[t] | O[0:t-1], X[0:t+1], Q[1:t]) = p(O[t] | X[t+1], X[t])
>>> f.parameters["O[t] | X[t+1], X[t]"].sigma_a
0.2
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import torch

from inference.base import Estimate, Prior, positive_int
from inference.decoupled import MNSF
from inference.distributed import DistributedFilter, message_scheme_for
from inference.factor_terms import FactorProposal, FactorTerm, StateLayout, sample_from
from inference.sis import JointStateFilter, WeightTerm
from inference.terms import MEASUREMENT_DENSITIES, InputInfluence, Measurement
from models.dbn import DBN, TemporalModel
from models.densities import (
    DENSITY_PARAMETERS,
    BhattacharyyaMeasurement,
    GaussianCoupling,
    GaussianObservation,
    HeadInput,
    ModulatedRandomWalk,
    RandomWalk,
    ReflectedRandomWalk,
    SnakeInput,
)
from models.errors import FamilyError, GraphError
from models.factors import Factor, _literal_time
from models.image_density import ImageObservation
from models.kinematics import SnakeGeometry
from models.learned import LearnedCoupling, LearnedObservation
from models.parameters import ParameterSet
from models.roles import ModelRoles, RoleError, families, state_lines
from models.roles import model_roles as _model_roles

__all__ = ["CompileError", "CompiledFilter", "ModelRoles", "compile_filter", "model_roles", "required_claims", "BACKENDS"]

BACKENDS = ("sis", "decoupled", "distributed")
Backend = Literal["sis", "decoupled", "distributed"]


class CompileError(GraphError):
    """The model cannot be compiled for the backend; the message says which claim fails and why."""


def model_roles(model: DBN) -> ModelRoles:
    """The state, observation and inputs of ``model`` (:func:`models.roles.model_roles`), or a :class:`CompileError`."""
    try:
        return _model_roles(model)
    except RoleError as err:
        raise CompileError(str(err)) from None


def _t(k: int) -> str:
    """``t``, ``t+k`` or ``t-k``."""
    return "t" if k == 0 else f"t{k:+d}"


def required_claims(roles: ModelRoles, backend: Backend) -> list[tuple[str, str]]:
    """(equation, claim) pairs the backend's update relies on, written in the model's names."""
    x, q, s = roles.state, roles.observation, roles.input_offset
    out: list[tuple[str, str]] = []
    past_o = ", ".join(f"{o}[0:{_t(s - 1)}]" for o in roles.inputs)
    now_o = ", ".join(f"{o}[{_t(s)}]" for o in roles.inputs)
    if backend in ("sis", "decoupled"):
        cond_o = f"{past_o}, " if past_o else ""
        if roles.inputs:
            qs = f", {q}[1:t]" if q else ""
            out.append(("(3.2a)/(4.1a)", f"p({now_o} | {cond_o}{x}[0:t+1]{qs}) = p({now_o} | {x}[t+1], {x}[t])"))
        if q:
            out.append(("(3.2b)/(4.1b)", f"p({q}[t] | {cond_o}{x}[0:t+1], {q}[1:t-1]) = p({q}[t] | {x}[t])"))
        a = roles.action
        if a is None:
            out.append(("(3.2c)/(4.1c)", f"p({x}[t+1] | {cond_o}{x}[0:t]) = p({x}[t+1] | {x}[t])"))
        else:  # the coach (chapter 6): the modulated transition, and the action an input to it (what (6.7) drops)
            out.append(("(6.3)", f"p({x}[t+1] | {cond_o}{x}[0:t], {a}[0:t]) = p({x}[t+1] | {x}[t], {a}[t])"))
            out.append(("(6.7)", f"{a}[t] _||_ {x}[0:t]"))
        if backend == "decoupled" and roles.inputs:
            out.append(("(4.9)", f"{now_o} _||_ {past_o} | {x}[t+1], {x}[t]"))
    else:
        if roles.plate is None:
            raise CompileError(f"the distributed backend needs the state {x} on a plate of links")
        l = roles.plate
        nb = f"{q}[{{r}},{l}], {q}[{{r}},{l}-1], {q}[{{r}},{l}+1]" if q else ""
        for o in roles.inputs:
            s_ = _t(s)
            past = f"{o}[0:{_t(s - 1)},{l}]"
            qs = f", {nb.format(r='1:t')}" if q else ""
            out.append(("(5.2)", f"p({o}[{s_},{l}] | {past}, {x}[0:t+1,{l}]{qs}) = p({o}[{s_},{l}] | {x}[t+1,{l}], {x}[t,{l}])"))
        if q:
            out.append(("(5.3)", f"p({nb.format(r='t')} | {x}[0:t+1,{l}], {nb.format(r='1:t-1')}) = p({nb.format(r='t')} | {x}[t,{l}])"))
            out.append(("(5.6)-(5.7)", f"p({q}[t,{l}], {q}[t,{l}-1], {q}[t,{l}+1] | {x}[t,{l}]) = "
                                        f"p({q}[t,{l}] | {x}[t,{l}]) p({q}[t,{l}-1] | {x}[t,{l}]) p({q}[t,{l}+1] | {x}[t,{l}])"))
            out.append(("(5.9)", f"p({q}[t,{l}-1] | {x}[t,{l}], {x}[t,{l}-1]) = p({q}[t,{l}-1] | {x}[t,{l}-1])"))
            out.append(("(5.5)", f"p({x}[t+1,{l}] | {x}[0:t,{l}], {nb.format(r='1:t-1')}) = p({x}[t+1,{l}] | {x}[t,{l}])"))
        else:
            out.append(("(5.5)", f"p({x}[t+1,{l}] | {x}[0:t,{l}]) = p({x}[t+1,{l}] | {x}[t,{l}])"))
        if roles.action is not None:  # DCRL's per-link coach: the modulated transition, the action an input to it
            a = roles.action
            out.append(("(7.3)", f"p({x}[t+1,{l}] | {x}[0:t,{l}], {a}[0:t,{l}]) = p({x}[t+1,{l}] | {x}[t,{l}], {a}[t,{l}])"))
            out.append(("(7.11)", f"{a}[t,{l}] _||_ {x}[0:t,{l}]"))
    return out


def _check(model: TemporalModel, claims: list[tuple[str, str]], backend: str) -> list[str]:
    done = []
    for eq, claim in claims:
        result = model.check(claim)
        if not result.holds:
            raise CompileError(
                f"backend {backend!r} relies on {eq} {claim}, which does not hold in {model.name}: {result}"
            )
        done.append(f"{eq} {claim}")
    return done




@dataclass(frozen=True)
class SliceFactors:
    """The densities of one step's new slice, as attached to the model."""

    dynamics: Factor
    proposal: Factor | None
    observation: Factor | None
    inputs: tuple[Factor, ...]
    lines: tuple[Factor, ...]
    prior: Factor | None

    def all(self) -> tuple[Factor, ...]:
        out = [self.dynamics, self.proposal, self.observation, *self.inputs, *self.lines, self.prior]
        return tuple(f for f in out if f is not None)


def _missing(model: DBN, family: str | None, what: str) -> CompileError:
    fam = family or what
    return CompileError(f"{model.name} has no density for the {what} {fam}; attach one with "
                        f"model.density({fam!r}, ...) (a toolkit density, a builder returning a torch distribution, "
                        f"or log_density=... with event_shape=...)")


def slice_factors(model: DBN, roles: ModelRoles) -> SliceFactors:
    """The model's densities for the filter's new slice; a :class:`CompileError` names a family with none."""
    fam = families(model)
    by_child: dict[str, list[Factor]] = {}
    lines: list[Factor] = []
    proposal = prior = None
    for f in model.factors:
        if f.kind == "potential":
            if all(r.name == roles.state for r in f.parents):
                lines.append(f)
            continue
        assert f.child is not None
        if f.kind == "proposal":
            proposal = f
        elif f.child.name == roles.state and _literal_time(f.child) == 0 and not f.parents:
            prior = f
        else:
            by_child.setdefault(f.child.name, []).append(f)

    def one(var: str, what: str) -> Factor:
        got = [f for f in by_child.get(var, []) if _literal_time(f.child) is None]  # type: ignore[arg-type]
        if not got:
            raise _missing(model, fam.get(var), what)
        return got[-1]

    dynamics = one(roles.state, "transition of the state")
    if not any(r.name == roles.state for r in dynamics.parents):
        raise CompileError(f"{model.name}: the density {dynamics.family} is not a transition (no earlier {roles.state})")
    observation = one(roles.observation, "observation") if roles.observation else None
    inputs = tuple(one(o, "input") for o in roles.inputs)
    wanted = _state_line_pairs(model, roles.state)
    covered = {frozenset(p) for f in lines for p in f.pairs}
    missing = wanted - covered
    if missing:
        texts = ", ".join(state_lines(model, roles.state)) or "lines of the state"
        raise CompileError(f"{model.name}: the lines {texts} have no potential on "
                           f"{len(missing)} pair(s) of members; attach one with model.potential({state_lines(model, roles.state)[0]!r}, ...)"
                           if state_lines(model, roles.state) else f"{model.name}: {texts} have no potential")
    return SliceFactors(dynamics, proposal, observation, inputs, tuple(lines), prior)


def _state_line_pairs(model: DBN, state: str) -> set[frozenset[int]]:
    g = model.unroll(1)
    out = set()
    for n in g.nodes:
        a = g.attributes(n)
        if a["variable"] != state:
            continue
        for u in g.neighbours(n):
            b = g.attributes(u)
            if b["variable"] == state:
                out.add(frozenset(((a["member"] or 1) - 1, (b["member"] or 1) - 1)))
    return out


def _apply_params(model: DBN, factors: SliceFactors, params: Mapping[str, Any] | None) -> SliceFactors:
    """``params`` given to the densities that take them; a name no density takes is refused
    unless it is one of the toolkit's (a snake parameter for a density this model lacks)."""
    if params is None:
        return factors
    if not isinstance(params, Mapping):
        raise CompileError(f"params must be a mapping of density parameter to number, got {type(params).__name__}")
    known = {n for f in factors.all() for n in f.params.names()}
    unknown = [n for n in params if n not in known and n not in DENSITY_PARAMETERS]
    if unknown:
        raise CompileError(f"unknown density parameter {unknown[0]!r}; {model.name}'s densities take: {', '.join(sorted(known)) or 'none'}")
    for name in params:  # toolkit names this model has no density for: checked all the same
        if name not in known:
            try:
                DENSITY_PARAMETERS[name][-1].checked(name, params[name])
            except (ValueError, TypeError) as err:
                raise CompileError(str(err)) from None

    def upd(f: Factor | None) -> Factor | None:
        if f is None:
            return None
        mine = {k: v for k, v in params.items() if k in f.params.names()}
        if not mine:
            return f
        try:
            return f.with_params(**mine)
        except FamilyError as err:
            raise CompileError(str(err)) from None

    return SliceFactors(upd(factors.dynamics), upd(factors.proposal), upd(factors.observation),  # type: ignore[arg-type]
                        tuple(upd(f) for f in factors.inputs), tuple(upd(f) for f in factors.lines), upd(factors.prior))  # type: ignore[misc]


def _replace_density(f: Factor, density: ParameterSet) -> Factor:
    return dataclasses.replace(f, density=density, params=density, form="toolkit", label=getattr(density, "label", ""))


@dataclass(eq=False)
class CompiledFilter:
    """A filter compiled from a model: the filter itself, the factors of its weight update (in words),
    the claims checked, the roles, each density's parameters (by family), the geometry of the snake
    densities (None without them), and the shapes the model declares: ``state_shape`` per particle
    (``[*plate, *event]``) and ``observation_shape``.

    ``init(prior)`` and ``step(observation, objects)`` take and return values in the model's shapes;
    other attributes (``particles``, ``generator``, ...) are the filter's.
    """

    filter: Any
    backend: str
    model: str
    factors: tuple[str, ...]
    checked_claims: tuple[str, ...]
    roles: ModelRoles
    parameters: Mapping[str, ParameterSet]
    geometry: SnakeGeometry | None
    layout: StateLayout
    observation_shape: tuple[int, ...] | None
    prior_density: Factor | None = None
    observation_form: str | None = None

    @property
    def state_shape(self) -> tuple[int, ...]:
        return self.layout.user_shape

    def __getattr__(self, name: str) -> Any:
        if name in ("filter", "__setstate__", "__getstate__") or name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.filter, name)

    def __setattr__(self, name: str, value: Any) -> None:
        """The compiled record is frozen; any other attribute is the filter's state (e.g. ``particles``)."""
        if name in _RECORD_FIELDS:
            if name in self.__dict__:
                raise dataclasses.FrozenInstanceError(f"cannot assign to field {name!r} of a CompiledFilter")
            object.__setattr__(self, name, value)
        else:
            setattr(self.filter, name, value)

    def _user(self, est: Estimate) -> Estimate:
        lay = self.layout
        if lay.user_shape == (lay.links, lay.dim):
            return est
        if self.backend == "distributed":  # per link: particles [L, N, D] -> [L, N, *event]
            x = est.particles
            return dataclasses.replace(est, state=lay.to_user(est.state), particles=x.reshape(*x.shape[:2], *lay.event_shape))
        return dataclasses.replace(est, state=lay.to_user(est.state), particles=lay.to_user(est.particles))

    def init(self, prior: Prior | None = None) -> Estimate:
        """Start the filter: from ``prior`` (a :class:`Prior` in the state's shape), or by drawing from
        the model's first-slice density (e.g. ``model.density("x[0,l]", ...)``) when none is given."""
        lay = self.layout
        if prior is None:
            if self.prior_density is None:
                first = f"{self.roles.state}[0{',' + self.roles.plate if self.roles.plate else ''}]"
                raise CompileError(f"{self.model}: init needs a Prior(mean, std) of shape {list(lay.user_shape)}, or a "
                                   f"first-slice density on the model, e.g. model.density({first!r}, ...)")
            if not isinstance(self.filter, JointStateFilter):
                raise CompileError(f"backend {self.backend!r} starts from a Prior(mean, std)")
            f = self.filter
            f.generator.manual_seed(f.seed)
            dist = self.prior_density.distribution()
            x = sample_from(dist, f.generator, (f.n,))
            if tuple(x.shape[1:]) != lay.user_shape:
                raise CompileError(f"{self.prior_density.family}: draws have shape {list(x.shape[1:])}, the state {list(lay.user_shape)}")
            return self._user(f.start(lay.to_internal(x.to(f.dtype))))
        if not isinstance(prior, Prior):
            raise TypeError(f"init needs an inference.base.Prior(mean, std), got {type(prior).__name__}")
        if tuple(prior.mean.shape) != lay.user_shape:
            raise ValueError(f"prior must be {list(lay.user_shape)} (the state's shape), got {list(prior.mean.shape)}")
        if lay.user_shape != (lay.links, lay.dim):
            prior = Prior(lay.to_internal(prior.mean, "prior mean"), lay.to_internal(prior.std, "prior std"))
        return self._user(self.filter.init(prior))

    def step(self, observation: Any = None, objects: Any = None, **kwargs: Any) -> Estimate:
        """One filter step: weigh the new slice by ``observation`` (the observation's shape, or None) and ``objects``."""
        lay = self.layout
        if observation is not None and self.internal_observation and lay.user_shape != (lay.links, lay.dim):
            observation = torch.as_tensor(observation)
            if tuple(observation.shape) != lay.user_shape:
                raise ValueError(f"observation must be {list(lay.user_shape)}, got {list(observation.shape)}")
            observation = observation.reshape(lay.links, lay.dim)
        return self._user(self.filter.step(observation, objects, **kwargs))

    @property
    def internal_observation(self) -> bool:
        """Whether the observation density reads the filter's own ``[L, D]`` layout (the toolkit's
        snake observations, and every distributed one), so that a step reshapes the user's."""
        return self.backend == "distributed" or (self.observation_form == "toolkit")

    def close(self) -> None:
        close = getattr(self.filter, "close", None)
        if close is not None:
            close()

    def __enter__(self) -> CompiledFilter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


#: the toolkit's random walks, which the filters draw from directly
_WALKS = (RandomWalk, ReflectedRandomWalk, ModulatedRandomWalk)

#: the toolkit's input densities that predict the body with a kinematic model (compile's ``geometry``)
_GEOMETRIC = (SnakeInput, HeadInput)

_RECORD_FIELDS = frozenset(f.name for f in dataclasses.fields(CompiledFilter))


def _layout(model: DBN, roles: ModelRoles, fs: SliceFactors, geometry: SnakeGeometry | None) -> StateLayout:
    """The state's layout: its event shape as declared on the transition; else the snake shape,
    ``(A, gamma)`` per link or ``[joints, 2]`` for a joint state (from the geometry); else one
    number per random-walk component; else a scalar."""
    plate = model.plates[roles.plate] if roles.plate else None
    walk = fs.dynamics.density if isinstance(fs.dynamics.density, _WALKS) else None
    snake = any(isinstance(f.density, SnakeInput) for f in fs.inputs)
    if fs.dynamics.event_shape is not None:
        event: tuple[int, ...] = fs.dynamics.event_shape
    elif snake and plate is not None:
        event = (2,)
    elif plate is None and (snake or (walk is not None and geometry is not None)):
        if geometry is None:
            raise CompileError(f"{model.name}: a joint state without a plate of links needs geometry=SnakeGeometry(...)")
        event = (geometry.n_joints, 2)
    elif walk is not None and not isinstance(walk.sigma, float):
        event = (len(walk.sigma),)
    else:
        event = ()
    return StateLayout.of(plate, tuple(event))


def _observation_shape(model: DBN, roles: ModelRoles, fs: SliceFactors, layout: StateLayout) -> tuple[int, ...] | None:
    if fs.observation is None:
        return None
    if fs.observation.form == "toolkit":  # the snake measurements observe the state's own shape, an image model an image
        return tuple(getattr(fs.observation.density, "observation_shape", (layout.links, layout.dim)))
    plate = model.variables[roles.observation].plate  # type: ignore[index]
    event = fs.observation.event_shape or ()
    return ((model.plates[plate],) if plate else ()) + tuple(event)



def compile_filter(
    model: DBN | str,
    backend: Backend = "sis",
    particles: int = 300,
    rounds: int = 1,
    resampler: str = "systematic",
    ess_threshold: float = 0.5,
    seed: int = 0,
    device: str | torch.device = "cpu",
    dtype: torch.dtype = torch.float32,
    geometry: SnakeGeometry | None = None,
    dynamics: RandomWalk | ReflectedRandomWalk | ModulatedRandomWalk | None = None,
    proposal: RandomWalk | ReflectedRandomWalk | ModulatedRandomWalk | None = None,
    measurement: str | None = None,
    params: Mapping[str, Any] | None = None,
    check: bool = True,
    workers: Literal["batched", "processes", "ray"] = "batched",
    densities: dict[str, Any] | None = None,
    fused: bool | str = False,
    messages: str = "auto",
    message_samples: int = 128,
    near: str | None = None,
    attraction_point: str | None = None,
    stimulus_link: str | None = None,
    object_combine: str | None = None,
    propagation_ratio: str | None = None,
    obstacle_prediction: str = "local",
    target_prediction: str = "body",
    action_shape: tuple[int, ...] | None = None,
) -> CompiledFilter:
    """Build a filter for ``model`` (a DBN with densities attached, or a thesis model key such as ``"cenbc"``).

    Refuses, with the claim and the witness path, a model whose graph breaks a property the
    backend needs, and names any family the backend needs that has no density. ``rounds`` is the
    ``J`` of Table 3.1 (re-weightings per step; the controllers run 3; 1 is the standard
    filter). ``params`` overrides density parameters by name (``sigma_a``, ``sigma_o``, or a user
    density's own), checked by each density's parameter set; ``geometry`` is the snake
    densities' kinematic model. ``dynamics`` / ``proposal`` replace the state's transition /
    proposal by a random walk, ``measurement`` (``"gaussian"`` (5.2.3) or ``"bhattacharyya"``
    (3.15)) the snake observation. For ``distributed``, ``workers="processes"`` runs worker
    processes (one per core, each hosting a group of links), ``workers="ray"`` one Ray actor per
    link (``pgm-snake[cluster]``; a local Ray unless ``RAY_ADDRESS`` names a cluster); close
    either with ``.close()``. ``densities`` replaces the factor of the new slice named
    ``"input"`` or ``"observation"`` by a callable ``(x_new [N, L, D], x_old, observation [L, D] |
    None, objects | None) -> log-factor [N]``, e.g. a learned ``torch.nn.Module`` (``sis`` and
    ``decoupled``). ``fused`` (``sis`` and ``decoupled``) runs the whole step as one program
    (:mod:`inference.fused`): ``"native"`` as C, ``"compiled"`` through :func:`torch.compile`,
    ``"eager"`` in plain torch, ``True`` the native form where it can be built (else the compiled
    one; the MNSF of ``decoupled`` has the native form only); only the snake densities have one.
    ``messages`` (``distributed``) picks how the inter-link messages (5.17) are computed:
    ``"exact"``, ``"subsample"`` (``message_samples`` sending particles), ``"gaussian"``, or
    ``"auto"`` (exact while links x particles^2 <= 2e6, e.g. 8 links x 500, Gaussian above);
    ``.factors`` says which. ``near`` (``"current"`` or ``"predicted"``) sets where the snake
    input densities look for the obstacles near a link (their ``near`` field; Section 3.2.1).
    ``stimulus_link`` (``"first"`` or ``"nearest"``) sets which link of an interaction group the
    decoupled MNSF's object-link stimulus acts on (the snake input density's field);
    ``propagation_ratio`` (``"density"`` or ``"kernel"``) the form of its propagation ratio (4.15).
    ``obstacle_prediction`` (``distributed``: ``"local"``, ``"body"``, ``"conditional"`` or
    ``"conditional-share"``) where a link's obstacles are scored: its own straight local prediction,
    its place in the body predicted from its state, or the whole body predicted with the other
    joints at their estimates (whole, or a 1/J share per link)
    (:class:`~inference.distributed.DistributedFilter`). ``target_prediction`` (``distributed``:
    ``"body"``, ``"anchored"`` or ``"local"``, :data:`~inference.distributed.PREDICTORS`) which head
    a link's target term attracts: the head-anchored body's, the body's as the geometry's anchor
    places it, or the link's own local prediction.

    A model with an *action* (a variable with role ``"action"`` and an edge ``a[t] -> x[t+1]``,
    the coach models of chapters 6-7) compiles to a filter whose step takes it:
    ``step(observation, objects, action=a)``, ``a`` of ``action_shape`` (default one increment per
    state component, the same for every link, as :class:`models.densities.ModulatedRandomWalk`
    (6.7)-(6.8) reads it); without an action a step is the unmodulated one. Only the state's
    transition (and a proposal) may depend on the action. ``distributed`` takes one action per
    link (``[L, D]``, DCRL's per-link coaches), in every worker mode.
    """
    if backend not in BACKENDS:
        raise CompileError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    densities = dict(densities or {})
    bad = set(densities) - {"input", "observation"}
    if bad:
        raise CompileError(f"densities can replace the 'input' and 'observation' factors, not {', '.join(sorted(bad))}")
    if messages != "auto" and backend != "distributed":
        raise CompileError(f"messages= chooses the distributed backend's inter-link messages; backend {backend!r} has none")
    if fused is not False and backend == "distributed":
        raise CompileError("fused steps exist for the sis and decoupled backends, not 'distributed'")
    if densities and backend == "distributed":
        raise CompileError("the distributed backend's per-link factors cannot be replaced by callables; attach densities to the model")
    for kind, fn in densities.items():
        if not callable(fn):
            raise CompileError(f"densities[{kind!r}] must be callable (x_new, x_old, observation, objects) -> [N], got {type(fn).__name__}")
    if isinstance(model, str):
        from models.zoo import thesis_model

        model = thesis_model(model)  # type: ignore[assignment]
    if not isinstance(model, DBN):
        raise CompileError(f"compile needs a DBN template (not a view such as {type(model).__name__})")
    try:
        positive_int("particles", particles)
        positive_int("rounds", rounds)
    except ValueError as err:
        raise CompileError(str(err)) from None
    if measurement not in (None, "bhattacharyya", "gaussian"):
        raise CompileError(f"measurement must be 'bhattacharyya' (3.15) or 'gaussian' (5.2.3), got {measurement!r}")
    if geometry is not None and not isinstance(geometry, SnakeGeometry):
        raise CompileError(f"geometry must be a models.kinematics.SnakeGeometry, got {type(geometry).__name__}")
    for what, rw in (("dynamics", dynamics), ("proposal", proposal)):
        if rw is not None and not isinstance(rw, _WALKS):
            raise CompileError(f"{what}= takes a models.densities.RandomWalk, ReflectedRandomWalk or ModulatedRandomWalk; "
                               f"attach any other density to the model")
    roles = model_roles(model)
    if roles.action is None and any(isinstance(rw, ModulatedRandomWalk) for rw in (dynamics, proposal)):
        raise CompileError(f"{model.name}: a ModulatedRandomWalk needs an action to modulate it: give a variable the role "
                           f"'action' and add 'a[t] -> {roles.state}[t+1]'")
    if backend == "distributed" and any(getattr(rw, "shared", ()) for rw in (dynamics, proposal)):
        raise CompileError("the distributed backend filters each link apart, so an increment shared by the links "
                           "(ReflectedRandomWalk(shared=...)) has no form there; use sis or decoupled")
    if backend == "distributed":
        if roles.plate is None:
            raise CompileError(f"the distributed backend needs the state {roles.state} on a plate of links")
        off = [v for v in (*roles.inputs, roles.observation) if v is not None and model.variables[v].plate != roles.plate]
        if off:
            where = ", ".join(f"{v} on {model.variables[v].plate or 'no plate'}" for v in off)
            raise CompileError(f"the distributed backend runs one filter per member of plate {roles.plate!r}, so every input "
                               f"and observation must be on that plate too (one per link); {model.name} has {where}")
    checked: list[str] = []
    if check:
        view = model.decompose(roles.plate) if backend == "distributed" else model
        checked = _check(view, required_claims(roles, backend), backend)
    fs = slice_factors(model, roles)
    if roles.action is not None:
        reading = [f.family for f in (fs.observation, *fs.inputs, *fs.lines) if f is not None
                   and any(r.name == roles.action for r in (*f.parents, *([f.child] if f.child is not None else [])))]
        if reading:
            raise CompileError(f"{model.name}: only the state's transition may depend on the action {roles.action}; "
                               f"{', '.join(reading)} does")
    # the overrides: a random walk, a named snake measurement; then the parameters by name
    if dynamics is not None:
        fs = dataclasses.replace(fs, dynamics=_replace_density(fs.dynamics, dynamics))
    if proposal is not None:
        fs = dataclasses.replace(fs, proposal=dataclasses.replace(_replace_density(fs.dynamics, proposal), kind="proposal"))
    if measurement is not None and fs.observation is not None:
        if fs.observation.form != "toolkit":
            raise CompileError(f"measurement= names a snake measurement; {model.name}'s observation {fs.observation.family} "
                               f"has its own density")
        obs = GaussianObservation() if measurement == "gaussian" else BhattacharyyaMeasurement()
        fs = dataclasses.replace(fs, observation=_replace_density(fs.observation, obs))
    fs = _apply_params(model, fs, params)
    # the snake input densities' settings given here: where they look for obstacles, the MNSF's stimulus link
    for field_name, value, owners in (("near", near, _GEOMETRIC), ("stimulus_link", stimulus_link, SnakeInput),
                                      ("attraction_point", attraction_point, SnakeInput),
                                      ("object_combine", object_combine, SnakeInput),
                                          ("propagation_ratio", propagation_ratio, SnakeInput)):
        if value is None:
            continue
        try:
            fs = dataclasses.replace(fs, inputs=tuple(_replace_density(f, f.density.replace(**{field_name: value}))
                                                      if isinstance(f.density, owners) else f for f in fs.inputs))
        except ValueError as err:
            raise CompileError(str(err)) from None
    snake_inputs = [f for f in fs.inputs if isinstance(f.density, _GEOMETRIC)]
    if snake_inputs:
        geometry = geometry or snake_inputs[0].density.geometry
        if geometry is None:
            if roles.plate is None:
                raise CompileError(f"{model.name}: a joint state without a plate of links needs geometry=SnakeGeometry(...)")
            geometry = SnakeGeometry(n_joints=model.plates[roles.plate])
        fs = dataclasses.replace(fs, inputs=tuple(_replace_density(f, f.density.replace(geometry=geometry))
                                                  if isinstance(f.density, _GEOMETRIC) else f for f in fs.inputs))
    layout = _layout(model, roles, fs, geometry)
    if any(isinstance(f.density, SnakeInput) for f in fs.inputs) and geometry is not None and geometry.n_joints != layout.links:
        raise CompileError(f"{model.name}: the geometry has {geometry.n_joints} joints, the state {layout.links} links")
    obs_shape = _observation_shape(model, roles, fs, layout)
    parameters = {f.family: f.params for f in fs.all()}
    if backend == "distributed":
        f, described = _distributed(model, roles, fs, layout, particles, resampler, ess_threshold, seed, device, dtype,
                                    workers, messages, message_samples, obstacle_prediction, target_prediction)
    else:
        if target_prediction != "body":
            raise CompileError(f"target_prediction={target_prediction!r} is the distributed backend's; {backend} predicts the whole body")
        f, described = _joint(model, roles, fs, layout, obs_shape, backend, particles, rounds, resampler, ess_threshold,
                              seed, device, dtype, densities, fused, action_shape)
    user_obs = layout.user_shape if fs.observation is not None and (backend == "distributed" or fs.observation.form == "toolkit") \
        else obs_shape
    return CompiledFilter(f, backend, model.name, tuple(described), tuple(checked), roles, parameters,
                          geometry if snake_inputs else None, layout, user_obs, fs.prior,
                          None if fs.observation is None else fs.observation.form)


def _joint(model: DBN, roles: ModelRoles, fs: SliceFactors, layout: StateLayout, obs_shape: tuple[int, ...] | None,
           backend: str, particles: int, rounds: int, resampler: str, ess_threshold: float, seed: int,
           device: str | torch.device, dtype: torch.dtype, densities: dict[str, Any], fused: bool | str,
           action_shape: tuple[int, ...] | None = None):
    """The sis / decoupled filter over the joint state, its weight terms from the slice's factors."""
    x, q = roles.state, roles.observation
    terms: list[WeightTerm] = []
    described: list[str] = []

    act = roles.action
    if act is not None:
        action_shape = tuple(action_shape) if action_shape is not None else (layout.dim,)
    elif action_shape is not None:
        raise CompileError(f"action_shape= is for a model with an action; {model.name} has none")
    dyn_text = f"p({x}[t+1] | {x}[t]{', ' + act + '[t]' if act else ''})"

    def sampler(f: Factor):
        if f.form == "toolkit":
            if not isinstance(f.density, _WALKS):
                raise CompileError(f"{f.family}: the filters draw from a random walk or a distribution, not {type(f.density).__name__}")
            if act is not None and not isinstance(f.density, ModulatedRandomWalk):
                raise CompileError(f"{f.family}: the transition depends on the action {act}; its density must read it "
                                   f"(models.densities.ModulatedRandomWalk (6.7), or a builder of {act})")
            return f.density
        try:
            return FactorProposal(f, x, layout, layout.event_shape, act)
        except FamilyError as err:
            raise CompileError(str(err)) from None

    def term(f: Factor, event: tuple[int, ...] | None = None):
        try:
            return FactorTerm(f, x, q, roles.inputs, layout, event, act)
        except FamilyError as err:
            raise CompileError(str(err)) from None

    def given(kind: str, text: str) -> None:
        """A callable the caller passed in place of the model's factor ``kind`` (``densities=``)."""
        fn = densities.pop(kind)
        terms.append(WeightTerm(f"{kind} {text} (given)", fn))
        described.append(f"{kind} {text}: {type(fn).__name__} (given)")

    prop_factor = fs.proposal or fs.dynamics
    proposal = sampler(prop_factor)
    if fs.proposal is None:
        described.append(f"dynamics {dyn_text} / proposal f{dyn_text[1:]} = 1 (the proposal is the dynamics)")
    else:
        if fs.dynamics.form == "toolkit":
            dyn_density = fs.dynamics.density
            if act is not None:
                dyn = lambda xn, xo, o, s, action=None: dyn_density.log_prob(xn, xo, action)  # noqa: E731
            else:
                dyn = lambda xn, xo, o, s: dyn_density.log_prob(xn, xo)  # noqa: E731
        else:
            dyn = term(fs.dynamics, layout.event_shape)
        prop = proposal
        prop_acts = act is not None and (isinstance(prop, ModulatedRandomWalk) or getattr(prop, "uses_action", False))
        terms.append(WeightTerm(f"dynamics {dyn_text}", dyn, every_round=False,
                                uses_action=act is not None and (fs.dynamics.form == "toolkit" or dyn.uses_action)))
        if prop_acts:
            terms.append(WeightTerm(f"proposal f{dyn_text[1:]}", lambda xn, xo, o, s, action=None: prop.log_prob(xn, xo, action),
                                    -1.0, False, uses_action=True))
        else:
            terms.append(WeightTerm(f"proposal f{dyn_text[1:]}", lambda xn, xo, o, s: prop.log_prob(xn, xo), -1.0, False))
        described.append(f"dynamics {dyn_text} / proposal f{dyn_text[1:]}")
    for f in fs.inputs:
        o = f.child.name  # type: ignore[union-attr]
        s = roles.input_offset
        text = f"p({o}[t{'+' + str(s) if s else ''}] | {', '.join(str(p) for p in f.parents)})"
        if "input" in densities:
            given("input", text)
        elif isinstance(f.density, SnakeInput):
            p = f.density
            mnsf = (MNSF(p.geometry, p.radius, p.sigma_c, p.sigma_r, p.alpha_r, p.reach, stimulus=p.stimulus,
                         stimulus_link=p.stimulus_link, constraint=p.constraint, propagation=p.propagation,
                         propagation_ratio=p.propagation_ratio, weight_r=p.weight_r, object_combine=p.object_combine)
                    if backend == "decoupled" else None)
            terms.append(WeightTerm(f"input {text}", InputInfluence(p.geometry, p.sigma_a, p.sigma_r, p.alpha_r, p.radius, mnsf,
                                                                    near=p.near, near_margin=p.near_margin, stimulus=p.stimulus,
                                                                    reach_a=p.reach_a, attraction_point=p.attraction_point,
                                                                    weight_r=p.weight_r)))
            described.append(f"input influence {text}" + (" (3.12)-(3.14)" if mnsf is None else ": target (3.13) and the MNSF (4.19)")
                             + (f", the learned object-link stimulus {p.stimulus.name}" if p.stimulus is not None else ""))
        else:
            if backend == "decoupled":
                raise CompileError(f"the decoupled backend's MNSF (4.19) is built on the snake input density; "
                                   f"{f.family} has {f.describe().split(': ', 1)[1]}")
            terms.append(WeightTerm(f"input {text}", term(f)))
            described.append(f"input {f.describe()}")
    if fs.observation is not None:
        f = fs.observation
        text = f"p({q}[t+1] | {x}[t+1])"
        if "observation" in densities:
            given("observation", text)
        elif isinstance(f.density, MEASUREMENT_DENSITIES):
            terms.append(WeightTerm(f"measurement {text}", Measurement(f.density)))
            described.append(f"measurement {text} {f.density.label}")
        else:
            terms.append(WeightTerm(f"observation {text}", term(f, f.event_shape or ())))
            described.append(f"observation {f.describe()}")
    for f in fs.lines:
        terms.append(WeightTerm(f"potential {f.family}", term(f)))
        described.append(f"{f.describe()} on the new slice's lines (a factor of the slice, docs/design.md)")
    if densities:
        raise CompileError(f"{model.name} has no {' or '.join(sorted(densities))} factor to replace")
    try:
        filt = JointStateFilter(particles, layout.links, terms, proposal, rounds=rounds, resampler=resampler,
                                ess_threshold=ess_threshold, seed=seed, device=device, dtype=dtype, name=backend,
                                fused=fused, state_dim=layout.dim, observation_shape=obs_shape,
                                action_shape=action_shape if act is not None else None)
    except ValueError as e:
        raise CompileError(str(e)) from None
    return filt, described


def _distributed(model: DBN, roles: ModelRoles, fs: SliceFactors, layout: StateLayout, particles: int, resampler: str,
                 ess_threshold: float, seed: int, device: str | torch.device, dtype: torch.dtype, workers: str,
                 messages: str, message_samples: int, obstacle_prediction: str = "local", target_prediction: str = "body"):
    """DisBC's per-link filters: the per-link forms of the toolkit densities the model carries."""
    from inference.distributed import OBSTACLE_PREDICTIONS, PREDICTORS

    if obstacle_prediction not in OBSTACLE_PREDICTIONS:
        raise CompileError(f"obstacle_prediction must be one of {', '.join(OBSTACLE_PREDICTIONS)}, got {obstacle_prediction!r}")
    if target_prediction not in PREDICTORS:
        raise CompileError(f"target_prediction must be one of {', '.join(PREDICTORS)}, got {target_prediction!r}")
    def need(f: Factor | None, cls: type, what: str) -> Any:
        if f is None:
            return None
        if not isinstance(f.density, cls):
            names = " or ".join(c.__name__ for c in (cls if isinstance(cls, tuple) else (cls,)))
            raise CompileError(f"the distributed backend evaluates the {what} per link in closed form with "
                               f"{names}; {f.family} has {f.describe().split(': ', 1)[1]}")
        return f.density

    act = roles.action
    dyn = need(fs.dynamics, (ModulatedRandomWalk,) if act is not None else (RandomWalk, ReflectedRandomWalk), "transition")
    if fs.proposal is not None:
        raise CompileError("the distributed backend's proposal is each link's dynamics; drop the proposal or use sis")
    obs = need(fs.observation, (GaussianObservation, LearnedObservation, ImageObservation), "observation")
    inp = None
    for f in fs.inputs:
        inp = need(f, SnakeInput, "environmental input")
        if inp.attraction_point != "head":
            raise CompileError("the distributed backend attracts each link's hypothesis of the head (5.19); "
                               "attraction_point 'centroid' has no per-link form: use sis or decoupled")
    line_densities = [need(f, (GaussianCoupling, LearnedCoupling), "inter-link likelihood") for f in fs.lines]
    learned_lines = {id(d): d for d in line_densities if isinstance(d, LearnedCoupling)}
    couplings = {d.sigma_c for d in line_densities if isinstance(d, GaussianCoupling)}
    if len(couplings) + len(learned_lines) > 1:
        raise CompileError(f"the distributed backend takes one inter-link likelihood; {model.name} has "
                           f"{len(couplings) + len(learned_lines)} ({', '.join(f.describe() for f in fs.lines)})")
    learned = {"observation_density": obs if isinstance(obs, (LearnedObservation, ImageObservation)) else None,
               "coupling_density": next(iter(learned_lines.values()), None),
               "stimulus_density": inp.stimulus if inp is not None else None}
    g = model.unroll(1)
    members = {int(g.attributes(n)["member"]): n for n in g.nodes if g.attributes(n)["variable"] == roles.state}
    neighbours = {m - 1: tuple(sorted(int(g.attributes(u)["member"]) - 1 for u in g.neighbours(n)
                                      if g.attributes(u)["variable"] == roles.state)) for m, n in members.items()}
    if workers not in ("batched", "processes", "ray"):
        raise CompileError(f"workers must be 'batched', 'processes' or 'ray', got {workers!r}")
    try:
        scheme = message_scheme_for(messages, particles, layout.links)
    except ValueError as err:
        raise CompileError(str(err)) from None
    sigma_c = couplings.pop() if couplings else GaussianCoupling().sigma_c
    snake = inp if inp is not None else SnakeInput()
    common = dict(messages=scheme, message_samples=message_samples, coupling=bool(fs.lines),
                  sigma_o=obs.sigma_o if isinstance(obs, GaussianObservation) else GaussianObservation().sigma_o, sigma_c=sigma_c,
                  geometry=snake.geometry if inp is not None else None,
                  sigma_a=snake.sigma_a, reach_a=snake.reach_a, sigma_r=snake.sigma_r, alpha_r=snake.alpha_r, weight_r=snake.weight_r, radius=snake.radius,
                  near=snake.near,
                  resampler=resampler, ess_threshold=ess_threshold, dtype=dtype, state_dim=layout.dim, takes_action=act is not None,
                  obstacle_prediction=obstacle_prediction, predictor=target_prediction)
    if workers == "processes":
        from inference.workers import ProcessDistributedFilter

        f = ProcessDistributedFilter(particles, neighbours, dyn, seed=seed, **learned, **common)
    elif workers == "ray":
        from inference.ray_workers import RayDistributedFilter, ray_available

        ok, why = ray_available()
        if not ok:
            raise CompileError(f"workers='ray': {why}")
        f = RayDistributedFilter(particles, neighbours, dyn, seed=seed, **learned, **common)
    else:
        f = DistributedFilter(particles, neighbours, dyn, seed=seed, device=device, **learned, **common)
    x = roles.state
    given_a = f", {act}[t]" if act is not None else ""
    described = [f"dynamics p({x}[t+1] | {x}[t]{given_a}) / proposal: per link, the proposal is the dynamics"]
    if fs.lines:
        which = (f"learned {learned['coupling_density'].density.name} (5.18)" if learned["coupling_density"] is not None
                 else "(5.9)")
        described.append(f"inter-link likelihood p(x^j | x^i) {which}, messages from the neighbours A(i) (5.17): "
                         + {"exact": "exact, O(L N^2)", "gaussian": "the sending cloud moment-matched (gaussian), O(L N)",
                            "subsample": f"{message_samples} sending particles drawn by weight (subsample), O(L N M)"}[scheme])
    for fi in fs.inputs:
        described.append(f"environmental input p({fi.family}) per link (5.19)-(5.20)"
                         + (f", the learned object-link stimulus {inp.stimulus.name}" if inp.stimulus is not None else ""))
    if fs.observation is not None:
        described.append(f"observation p({roles.observation}[t] | {x}[t]) "
                         + (f"learned {obs.density.name}" if isinstance(obs, (LearnedObservation, ImageObservation)) else "(5.2.3)"))
    return f, described
