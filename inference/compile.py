"""Compile a filter from a declared model: check the Markov properties the backend relies on,
then assemble its weight update from the factors the graph attaches to the new slice.

>>> from models.zoo import thesis_model
>>> from models.kinematics import SnakeGeometry
>>> f = compile_filter(thesis_model("cenbc"), backend="sis", particles=100, geometry=SnakeGeometry(n_joints=8))
>>> for line in f.factors: print(line)
dynamics p(X[t+1] | X[t]) / proposal f(X[t+1] | X[t]) = 1 (the proposal is the dynamics)
input influence p(O[t] | X[t+1], X[t]) (3.12)-(3.14)
measurement p(Q[t+1] | X[t+1]) (3.15)
>>> print(f.checked_claims[0])
(3.2a)/(4.1a) p(O[t] | O[0:t-1], X[0:t+1], Q[1:t]) = p(O[t] | X[t+1], X[t])
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import torch

from inference.base import positive_int
from inference.decoupled import MNSF
from inference.distributed import DistributedFilter, message_scheme_for
from inference.sis import JointStateFilter, WeightTerm
from inference.terms import InputInfluence, Measurement
from models.chain_graph import ChainGraph
from models.dbn import DBN, TemporalModel
from models.densities import RandomWalk, check_density_params
from models.errors import GraphError
from models.kinematics import SnakeGeometry

__all__ = ["CompileError", "ModelRoles", "compile_filter", "model_roles", "required_claims", "BACKENDS"]

BACKENDS = ("sis", "decoupled", "distributed")
Backend = Literal["sis", "decoupled", "distributed"]


class CompileError(GraphError):
    """The model cannot be compiled for the backend; the message says which claim fails and why."""


@dataclass(frozen=True)
class ModelRoles:
    """The variables the filters use: the hidden state (with a transition), its observation, inputs."""

    state: str
    observation: str | None
    inputs: tuple[str, ...]
    input_offset: int  # the input at o[t + offset] belongs to the new slice x[t+1]
    plate: str | None
    extra: tuple[str, ...] = field(default=())


def model_roles(model: DBN) -> ModelRoles:
    """Identify the state, observation and input variables of a DBN from its roles and edges."""
    if not isinstance(model, DBN):
        raise CompileError(f"compile needs a DBN template, got {type(model).__name__}")
    vars_ = model.variables
    g = model.unroll(3)
    def var(n: str) -> str:
        return str(g.attributes(n)["variable"])
    def time(n: str) -> int:
        return int(g.attributes(n)["time"])
    states = []
    for v in vars_.values():
        if v.role != "hidden" or not v.timed:
            continue
        nodes = [n for n in g.nodes if var(n) == v.name and time(n) == 1]
        if any(var(p) == v.name and time(p) == 0 for n in nodes for p in g.parents(n)):
            states.append(v.name)
    if len(states) != 1:
        raise CompileError(
            f"{model.name}: the filters need exactly one hidden variable with a transition x[t] -> x[t+1]; "
            f"found {', '.join(states) or 'none'}"
        )
    state = states[0]
    observed = [v.name for v in vars_.values() if v.role == "observed"
                and any(var(p) == state for n in g.nodes if var(n) == v.name for p in g.parents(n))]
    if len(observed) > 1:
        raise CompileError(f"{model.name}: more than one observation of {state}: {', '.join(observed)}")
    inputs = tuple(v.name for v in vars_.values() if v.role == "input")
    extra = tuple(v for v in vars_ if v not in {state, *observed, *inputs})
    if extra:
        raise CompileError(
            f"{model.name}: variable {', '.join(extra)} is neither the state {state}, its observation nor an "
            f"input; the filters do not model it (the coach RL models need their own layer)"
        )
    offset = 0
    if inputs:
        # find the slice of the input node that touches the state at slice 1 in the new slice
        o = inputs[0]
        touching = sorted({time(n) for n in g.nodes if var(n) == o
                           for m in (*g.parents(n), *g.children(n)) if var(m) == state and time(m) == 2})
        offset = (touching[0] - 1) if touching else 0
    return ModelRoles(state, observed[0] if observed else None, inputs, offset, vars_[state].plate)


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
        out.append(("(3.2c)/(4.1c)", f"p({x}[t+1] | {cond_o}{x}[0:t]) = p({x}[t+1] | {x}[t])"))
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


def _slice_factors(model: DBN, roles: ModelRoles) -> list[str]:
    """Describe the factors the graph attaches to the new slice (x[t+1], its observation, inputs)."""
    x, q = roles.state, roles.observation
    out = []
    g: ChainGraph = model.unroll(3)
    node = next(n for n in g.nodes if g.attributes(n)["variable"] == x and g.attributes(n)["time"] == 1)
    out.append(("dynamics", f"p({x}[t+1] | {x}[t])"))
    if g.neighbours(node):
        out.append(("coupling", f"lines between the links of {x}"))
    if roles.inputs:
        o = roles.inputs[0]
        s = roles.input_offset
        parents = sorted({f"{x}[t]" if g.attributes(p)["time"] == 1 else f"{x}[t+1]" for n in g.nodes
                          if g.attributes(n)["variable"] == o and g.attributes(n)["time"] == 1 + s
                          for p in (*g.parents(n), *g.children(n)) if g.attributes(p)["variable"] == x})
        out.append(("input", f"p({o}[t{'+' + str(s) if s else ''}] | {', '.join(parents)})"))
    if q:
        out.append(("observation", f"p({q}[t+1] | {x}[t+1])"))
    return out


def compile_filter(
    model: DBN | str,
    backend: Backend = "sis",
    particles: int = 300,
    rounds: int = 3,
    resampler: str = "systematic",
    ess_threshold: float = 0.5,
    seed: int = 0,
    device: str | torch.device = "cpu",
    dtype: torch.dtype = torch.float32,
    geometry: SnakeGeometry | None = None,
    dynamics: RandomWalk | None = None,
    proposal: RandomWalk | None = None,
    measurement: str = "bhattacharyya",
    params: dict[str, Any] | None = None,
    check: bool = True,
    workers: Literal["batched", "processes", "ray"] = "batched",
    densities: dict[str, Any] | None = None,
    fused: bool | str = False,
    messages: str = "auto",
    message_samples: int = 128,
) -> JointStateFilter | DistributedFilter:
    """Build a filter for ``model`` (a DBN, or a thesis model key such as ``"cenbc"``).

    Refuses, with the claim and the witness path, a model whose graph breaks a property the
    backend needs. ``params`` overrides density parameters (``sigma_a``, ``sigma_r``,
    ``alpha_r``, ``sigma_m``, ``sigma_o``, ``sigma_c``, ``radius``). For ``distributed``,
    ``workers="processes"`` runs worker processes (one per core, each hosting a group of links),
    ``workers="ray"`` one Ray actor per link
    (``pgm-snake[cluster]``; a local Ray unless ``RAY_ADDRESS`` names a cluster); close either with
    ``.close()``.
    ``densities`` replaces the analytic factor of the new slice named ``"input"`` or
    ``"observation"`` by any callable ``(x_new [N, L, D], x_old, observation [L, D] | None,
    objects | None) -> log-factor [N]``, e.g. a learned ``torch.nn.Module`` (``sis`` and
    ``decoupled``); the graph still decides which factors there are. ``fused`` (``sis`` and
    ``decoupled``) runs the whole step as one program (:mod:`inference.fused`): ``"native"`` as C
    built on first use, ``"compiled"`` through :func:`torch.compile`, ``"eager"`` in plain torch,
    ``True`` the native form where it can be built (else the compiled one; the MNSF of
    ``decoupled`` has the native form only); a model whose factors are not all analytic is refused.
    ``messages`` (``distributed``) picks how the inter-link messages (5.17) are computed:
    ``"exact"``, ``"subsample"`` (``message_samples`` sending particles), ``"gaussian"``, or
    ``"auto"`` (exact while links x particles^2 <= 2e6, e.g. 8 links x 500, Gaussian above);
    ``filter.factors`` says which.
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
        raise CompileError("the distributed backend's per-link factors cannot be replaced yet; use sis or decoupled")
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
    if measurement not in ("bhattacharyya", "gaussian"):
        raise CompileError(f"measurement must be 'bhattacharyya' (3.15) or 'gaussian' (5.2.3), got {measurement!r}")
    p = {"sigma_a": 2.0, "sigma_r": 0.15, "alpha_r": 1.05, "sigma_m": 0.5, "sigma_o": 0.1, "sigma_c": 0.1, "radius": 0.3}
    try:
        p.update(check_density_params(params))
    except ValueError as err:
        raise CompileError(str(err)) from None
    roles = model_roles(model)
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
    factors = _slice_factors(model, roles)
    dynamics = dynamics or RandomWalk(0.05)
    proposal = proposal or dynamics
    L = model.plates[roles.plate] if roles.plate else 1
    if roles.plate is None and geometry is None:
        raise CompileError(f"{model.name}: a joint state without a plate of links needs geometry=SnakeGeometry(...)")
    geometry = geometry or SnakeGeometry(n_joints=L)
    if roles.plate is None:
        L = geometry.n_joints
    described: list[str] = []
    if backend == "distributed":
        g = model.unroll(1)
        x = roles.state
        members = {int(g.attributes(n)["member"]): n for n in g.nodes if g.attributes(n)["variable"] == x}
        neighbours = {m - 1: tuple(sorted(int(g.attributes(u)["member"]) - 1 for u in g.neighbours(n)
                                          if g.attributes(u)["variable"] == x)) for m, n in members.items()}
        if workers not in ("batched", "processes", "ray"):
            raise CompileError(f"workers must be 'batched', 'processes' or 'ray', got {workers!r}")
        try:
            scheme = message_scheme_for(messages, particles, L)
        except ValueError as err:
            raise CompileError(str(err)) from None
        common = dict(messages=scheme, message_samples=message_samples,
                      sigma_o=p["sigma_o"], sigma_c=p["sigma_c"], geometry=geometry if roles.inputs else None,
                      sigma_a=p["sigma_a"], sigma_r=p["sigma_r"], alpha_r=p["alpha_r"], radius=p["radius"],
                      resampler=resampler, ess_threshold=ess_threshold, dtype=dtype)
        if workers == "processes":
            from inference.workers import ProcessDistributedFilter

            f = ProcessDistributedFilter(particles, neighbours, proposal, seed=seed, **common)
        elif workers == "ray":
            from inference.ray_workers import RayDistributedFilter, ray_available

            ok, why = ray_available()
            if not ok:
                raise CompileError(f"workers='ray': {why}")
            f = RayDistributedFilter(particles, neighbours, proposal, seed=seed, **common)
        else:
            f = DistributedFilter(particles, neighbours, proposal, seed=seed, device=device, **common)
        for kind, text in factors:
            described.append({
                "dynamics": f"dynamics {text} / proposal: per link, the proposal is the dynamics",
                "coupling": "inter-link likelihood p(x^j | x^i) (5.9), messages from the neighbours A(i) (5.17): "
                            + {"exact": "exact, O(L N^2)", "gaussian": "the sending cloud moment-matched (gaussian), O(L N)",
                               "subsample": f"{message_samples} sending particles drawn by weight (subsample), O(L N M)"}[scheme],
                "input": f"environmental input {text} per link (5.19)-(5.20)",
                "observation": f"observation {text} (5.2.3)",
            }[kind])
    else:
        terms: list[WeightTerm] = []
        for kind, text in factors:
            if kind == "dynamics":
                if proposal is dynamics:
                    described.append(f"dynamics {text} / proposal f({text[2:]} = 1 (the proposal is the dynamics)")
                else:
                    terms.append(WeightTerm(f"dynamics {text}", lambda xn, xo, o, s: dynamics.log_prob(xn, xo), every_round=False))
                    terms.append(WeightTerm(f"proposal f{text[1:]}", lambda xn, xo, o, s: proposal.log_prob(xn, xo), -1.0, False))
                    described.append(f"dynamics {text} / proposal f{text[1:]}")
            elif kind == "coupling":
                described.append(f"{text}: inside the joint state" + (" and the MNSF link-constraint (4.15)" if backend == "decoupled" else ""))
            elif kind in densities:
                terms.append(WeightTerm(f"{kind} {text} (given)", densities.pop(kind)))
                described.append(f"{kind} {text}: {type(terms[-1].fn).__name__} (given)")
            elif kind == "input":
                mnsf = MNSF(geometry, p["radius"], p["sigma_c"], p["sigma_r"], p["alpha_r"]) if backend == "decoupled" else None
                terms.append(WeightTerm(f"input {text}", InputInfluence(geometry, p["sigma_a"], p["sigma_r"], p["alpha_r"], p["radius"], mnsf)))
                if mnsf is None:
                    described.append(f"input influence {text} (3.12)-(3.14)")
                else:
                    described.append(f"input influence {text}: target (3.13) and the MNSF (4.19)")
            elif kind == "observation":
                terms.append(WeightTerm(f"measurement {text}", Measurement(measurement, p["sigma_m"], p["sigma_o"])))
                described.append(f"measurement {text} ({'3.15' if measurement == 'bhattacharyya' else '5.2.3'})")
        if densities:
            raise CompileError(f"{model.name} has no {' or '.join(sorted(densities))} factor to replace")
        try:
            f = JointStateFilter(particles, L, terms, proposal, rounds=rounds, resampler=resampler,
                                 ess_threshold=ess_threshold, seed=seed, device=device, dtype=dtype, name=backend,
                                 fused=fused)
        except ValueError as e:
            if fused is False:
                raise
            raise CompileError(str(e)) from None
    f.factors = described  # type: ignore[attr-defined]
    f.checked_claims = checked  # type: ignore[attr-defined]
    f.roles = roles  # type: ignore[attr-defined]
    f.geometry = geometry  # type: ignore[attr-defined]
    return f
