"""Densities attached to a model: the factor layer every backend assembles its weights from.

A DBN's families and lines get densities in the notation the model is written in
(:meth:`models.dbn.DBN.density`, :meth:`~models.dbn.DBN.potential`,
:meth:`~models.dbn.DBN.proposal`). A density is one of

- a toolkit density (:mod:`models.densities`: ``RandomWalk``, ``GaussianObservation``, ...),
  which is its own typed, frozen parameter set;
- a builder ``fn(*parents, params) -> torch.distributions.Distribution`` (Pyro's distributions
  are ones too), the parents in the order the family lists them;
- a log-density callable ``log_density(value, *parents, params) -> tensor`` with a declared
  ``event_shape``.

A potential on a line ``a -- b`` is ``log_potential(a, b, params) -> tensor``. Tensors are
particles first: a variable on a plate of ``L`` members with event shape ``E`` is
``[N, L, *E]`` for particles, ``[L, *E]`` for an observation; one without a plate drops the
``L``. Whatever a density returns beyond the particle axis is summed (the members' factors
multiply).

Attaching checks the family against the graph: every node it names exists, the child's
parents in the graph are exactly the ones listed, a line is a line of the graph. The
conventions (which factor belongs to which slice, the normaliser of lines inside a slice)
are in ``docs/design.md``.

>>> from torch.distributions import Normal
>>> from models.dbn import DBN
>>> m = DBN(plates={"l": 3}, roles={"y": "observed"}).add("x[t,l] -> x[t+1,l]", "x[t,l] -> y[t,l]")
>>> m = m.density("x[t+1,l] | x[t,l]", lambda x, p: Normal(p.a * x, p.s), params={"a": 0.9, "s": 0.5})
>>> m.density("y[t,l] | x[t+1,l]", lambda x, p: Normal(x, 1.0))  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
models.errors.FamilyError: y[t,l] | x[t+1,l]: y[1,1] has parents x[1,1] in the graph, not x[2,1] (the family lacks x[t,l] and names ...)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from models.errors import ClaimSyntaxError, FamilyError
from models.notation import Ref, parse_edge, parse_family
from models.parameters import ParameterSet, as_parameter_set

if TYPE_CHECKING:
    from models.dbn import DBN

__all__ = ["Factor", "resolve_family", "resolve_line", "FactorKind", "Form"]

FactorKind = Literal["density", "potential", "proposal"]
Form = Literal["toolkit", "distribution", "log_density", "potential"]


def _offset(ref: Ref) -> int | None:
    """The time offset of ``x[t+k,...]`` (``k``), None for a literal time or a static node."""
    if not ref.indices or ref.indices[0].start.symbol is None:
        return None
    return ref.indices[0].start.offset


def _literal_time(ref: Ref) -> int | None:
    if ref.indices and ref.indices[0].start.symbol is None and ref.indices[0].stop is None:
        return ref.indices[0].start.offset
    return None


@dataclass(frozen=True)
class Factor:
    """One density (or potential, or proposal) attached to a model.

    ``child`` is None for a potential, whose two ends are ``parents``. ``members`` holds, per
    reference (child first), the plate member each evaluation reads for each member of the
    child's plate (identity for ``x[t,l]``; None for a variable without a plate), so that a
    backend can gather them. ``params`` is the density's parameter set (a toolkit density is its own).
    """

    text: str
    kind: FactorKind
    child: Ref | None
    parents: tuple[Ref, ...]
    density: Any
    params: ParameterSet
    form: Form
    event_shape: tuple[int, ...] | None
    label: str
    members: tuple[tuple[int, ...] | None, ...] = ()
    pairs: tuple[tuple[int, int], ...] = ()  # a potential's (member a, member b) lines

    @property
    def refs(self) -> tuple[Ref, ...]:
        return ((self.child,) if self.child is not None else ()) + self.parents

    @property
    def variables(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.refs)

    def describe(self) -> str:
        what = {"toolkit": type(self.density).__name__, "distribution": "distribution",
                "log_density": "log-density", "potential": "log-potential"}[self.form]
        label = f" {self.label}" if self.label else ""
        sep = " -- " if self.kind == "potential" else None
        body = sep.join(map(str, self.parents)) if sep else self.family
        return f"{self.kind} {body}: {what}{label}"

    @property
    def family(self) -> str:
        if self.child is None:
            return " -- ".join(map(str, self.parents))
        return f"{self.child} | {', '.join(map(str, self.parents))}" if self.parents else str(self.child)

    def with_params(self, **overrides: Any) -> Factor:
        """This factor with some parameters replaced (validated by its parameter set)."""
        try:
            params = self.params.replace(**overrides)
        except ValueError as err:
            raise FamilyError(f"{self.family}: {err}") from None
        density = params if self.form == "toolkit" else self.density
        return dataclasses.replace(self, params=params, density=density)

    # -- evaluation (user shapes; the backends adapt their particles to them)
    def distribution(self, *parents: Any) -> Any:
        """The distribution a builder makes from the parents' values."""
        if self.form != "distribution":
            raise FamilyError(f"{self.family}: a {self.form} density makes no distribution object")
        return self.density(*parents, self.params)

    def log_prob(self, value: Any, *parents: Any) -> Any:
        """``log p(value | parents)`` as the density defines it (not yet summed over members)."""
        if self.form == "toolkit":
            return self.density.log_prob(value, *parents)
        if self.form == "distribution":
            return self.distribution(*parents).log_prob(value)
        return self.density(value, *parents, self.params)  # a log-density, or a potential (a, b, params)


def make_factor(model: DBN, kind: FactorKind, text: str, density: Any, log_density: Any, params: Any,
                event_shape: Any, label: str) -> Factor:
    """Check and build the factor ``kind`` on ``text`` for ``model`` (see :meth:`DBN.density`)."""
    if not isinstance(text, str):
        raise FamilyError(f"a family is written as text such as 'x[t+1,l] | x[t,l]', got {type(text).__name__}")
    if kind == "potential":
        fn = density if density is not None else log_density
        if isinstance(fn, ParameterSet):  # a toolkit potential, e.g. GaussianCoupling
            if params is not None:
                raise FamilyError(f"{text}: {type(fn).__name__} holds its own parameters; pass them to it, not as params=")
            a, b, pairs = resolve_line(model, text)
            return Factor(text, kind, None, (a, b), fn, fn, "toolkit", None, label or getattr(fn, "label", ""), pairs=pairs)
        if not callable(fn):
            raise FamilyError(f"{text}: a potential is a callable log_potential(a, b, params), got {type(fn).__name__}")
        a, b, pairs = resolve_line(model, text)
        return Factor(text, kind, None, (a, b), fn, _params(text, params), "potential", None, label, pairs=pairs)
    if (density is None) == (log_density is None):
        raise FamilyError(f"{text}: give either a density (a toolkit density or a builder returning a distribution) "
                          f"or log_density= with event_shape=, not {'both' if density is not None else 'neither'}")
    child, parents, members = resolve_family(model, text, proposal=kind == "proposal")
    if event_shape is not None:
        event_shape = _shape(text, event_shape)
    if log_density is not None:
        if not callable(log_density):
            raise FamilyError(f"{text}: log_density must be callable (value, *parents, params) -> log-density")
        if event_shape is None:
            raise FamilyError(f"{text}: a log-density callable needs its event shape declared: event_shape=(...) (() for a scalar)")
        return Factor(text, kind, child, parents, log_density, _params(text, params), "log_density", event_shape, label,
                      members)
    if isinstance(density, ParameterSet):
        if params is not None:
            raise FamilyError(f"{text}: {type(density).__name__} holds its own parameters; pass them to it, not as params=")
        return Factor(text, kind, child, parents, density, density, "toolkit", event_shape,
                      label or getattr(density, "label", ""), members)
    if not callable(density):
        raise FamilyError(f"{text}: a density is a toolkit density or a callable (*parents, params) -> distribution, "
                          f"got {type(density).__name__}")
    return Factor(text, kind, child, parents, density, _params(text, params), "distribution", event_shape, label, members)


def _params(text: str, params: Any) -> ParameterSet:
    try:
        return as_parameter_set(params)
    except ValueError as err:
        raise FamilyError(f"{text}: {err}") from None


def _shape(text: str, shape: Any) -> tuple[int, ...]:
    if isinstance(shape, int) and not isinstance(shape, bool):
        shape = (shape,)
    if not isinstance(shape, (tuple, list)) or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 1 for s in shape):
        raise FamilyError(f"{text}: event_shape must be a tuple of positive integers (() for a scalar), got {shape!r}")
    return tuple(shape)


def _parse(text: str, parse: Callable[[str], Any]) -> Any:
    try:
        return parse(text)
    except ClaimSyntaxError as err:
        raise FamilyError(str(err)) from None


def _check_refs(model: DBN, text: str, refs: tuple[Ref, ...]) -> None:
    variables = model.variables
    for ref in refs:
        var = variables.get(ref.name)
        if var is None:
            raise FamilyError(f"{text}: no variable {ref.name!r} in {model.name}; its variables: {', '.join(variables)}")
        if not var.timed:
            raise FamilyError(f"{text}: {ref.name} is static; a density's fixed numbers belong in its params")
        if not ref.indices:
            raise FamilyError(f"{text}: {ref.name} needs a time index, e.g. {ref.name}[t]")
        item = ref.indices[0]
        if item.stop is not None:
            raise FamilyError(f"{text}: {ref} names a range of slices; a family names one slice per node")
        if var.plate is not None:
            if len(ref.indices) != 2:
                raise FamilyError(f"{text}: {ref.name} is on plate {var.plate!r}; write {ref.name}[{item},{var.plate}]")
            m = ref.indices[1]
            if m.stop is not None:
                raise FamilyError(f"{text}: {ref} names a range of members; a family names one member per node")
            if m.symbols and m.symbols != {var.plate}:
                raise FamilyError(f"{text}: {ref} indexes {ref.name} with {', '.join(sorted(m.symbols))}, not its plate {var.plate!r}")
        elif len(ref.indices) != 1:
            raise FamilyError(f"{text}: {ref.name} has no plate; write {ref.name}[{item}]")
    times = {_literal_time(r) is None for r in refs}
    if len(times) > 1:
        raise FamilyError(f"{text}: mixes literal slices and slices relative to t")


def _member(ref: Ref, m: int | None, size: int | None) -> int | None:
    """The member ``ref`` names when the child's member is ``m`` (None: no plate; 0: outside the plate)."""
    if size is None:
        return None
    item = ref.indices[1].start
    k = item.offset if item.symbol is None else (m or 0) + item.offset
    return k if 1 <= k <= size else 0


def _window(model: DBN, refs: tuple[Ref, ...]) -> tuple[int, int]:
    """A slice ``t`` at which every ref and every parent of it lies inside an unrolling of ``T`` slices."""
    offsets = [_offset(r) for r in refs if _offset(r) is not None]
    lag = model._backward_lag() + 1
    if not offsets:  # literal slices
        times = [_literal_time(r) or 0 for r in refs]
        return 0, max(times) + lag + 2
    t = max(0, -min(offsets)) + lag
    return t, t + max(offsets) + lag + 2


def resolve_family(model: DBN, text: str, proposal: bool = False) -> tuple[Ref, tuple[Ref, ...], tuple[tuple[int, ...] | None, ...]]:
    """Check ``text`` (``child | parents``) against ``model``'s graph; returns the child, the
    parents and, per reference, the members read for each member of the child's plate.
    A proposal's family may condition on fewer nodes than the child's parents."""
    prob = _parse(text, parse_family)
    child, parents = prob.head[0], tuple(prob.given)
    _check_refs(model, text, (child, *parents))
    variables, plates = model.variables, model.plates
    cvar = variables[child.name]
    csize = plates[cvar.plate] if cvar.plate else None
    t, T = _window(model, (child, *parents))
    g = model._graph(T, {})  # not unroll(): a role given for a variable still without edges is no concern here

    def name(ref: Ref, m: int | None) -> str | None:
        var = variables[ref.name]
        size = plates[var.plate] if var.plate else None
        k = _member(ref, m, size)
        if k == 0:
            return None
        time = _literal_time(ref)
        time = t + (_offset(ref) or 0) if time is None else time
        return model.node_name(ref.name, time, k)

    if csize is not None and child.indices[1].start.symbol is None:
        child_members: list[int | None] = [child.indices[1].start.offset]
    else:
        child_members = list(range(1, csize + 1)) if csize else [None]
    for m in child_members:
        node = name(child, m)
        if node is None:
            raise FamilyError(f"{text}: {child} names a member outside plate {cvar.plate!r} (1..{csize})")
        wanted = [name(p, m) for p in parents]
        missing = [str(p) for p, w in zip(parents, wanted, strict=True) if w is None]
        if missing:
            raise FamilyError(f"{text}: for {node}, {', '.join(missing)} fall outside the plate; the backends evaluate a "
                              f"family on every member alike, so write one family per member pattern")
        actual = set(g.parents(node))
        if proposal:
            continue
        if set(wanted) != actual:
            lacks = sorted(actual - set(wanted))
            extra = [str(p) for p, w in zip(parents, wanted, strict=True) if w not in actual]
            rel = [_relative(model, n, t) for n in lacks]
            why = []
            if lacks:
                why.append(f"the family lacks {', '.join(rel)}")
            if extra:
                why.append(f"names {', '.join(extra)}, which {'is' if len(extra) == 1 else 'are'} not a parent")
            shown = ", ".join(sorted(actual)) or "none"
            raise FamilyError(f"{text}: {node} has parents {shown} in the graph, not {', '.join(w for w in wanted if w) or 'none'} "
                              f"({' and '.join(why)})")
    members: list[tuple[int, ...] | None] = []
    for ref in (child, *parents):
        var = variables[ref.name]
        if var.plate is None:
            members.append(None)
        else:
            size = plates[var.plate]
            members.append(tuple(_member(ref, m, size) - 1 for m in child_members))  # type: ignore[operator]
    return child, parents, tuple(members)


def _relative(model: DBN, node: str, t: int) -> str:
    """``x[2,1]`` written relative to slice ``t`` in the family's terms, e.g. ``x[t,l]``."""
    var, _, rest = node.partition("[")
    parts = rest.rstrip("]").split(",")
    k = int(parts[0]) - t
    time = "t" if k == 0 else f"t{k:+d}"
    plate = model.variables[var].plate
    return f"{var}[{time},{plate}]" if plate else f"{var}[{time}]"


def resolve_line(model: DBN, text: str) -> tuple[Ref, Ref, tuple[tuple[int, int], ...]]:
    """Check a line ``a -- b`` against ``model``'s graph; returns its ends and the (member a, member b)
    pairs it joins (0-based), every one a line of the graph."""
    edge = _parse(text, parse_edge)
    if edge.kind != "--":
        raise FamilyError(f"{text}: a potential sits on a line 'a -- b'; a directed edge gets a density")
    a, b = edge.tail, edge.head
    _check_refs(model, text, (a, b))
    if _offset(a) != _offset(b) or _literal_time(a) != _literal_time(b):
        raise FamilyError(f"{text}: lines join nodes of one slice")
    variables, plates = model.variables, model.plates
    va, vb = variables[a.name], variables[b.name]
    t, T = _window(model, (a, b))
    g = model._graph(T, {})  # not unroll(): a role given for a variable still without edges is no concern here
    sa = plates[va.plate] if va.plate else None
    sb = plates[vb.plate] if vb.plate else None
    base = sa or sb
    symbolic = (va.plate and a.indices[1].start.symbol) or (vb.plate and b.indices[1].start.symbol)
    ms: list[int | None] = list(range(1, (base or 1) + 1)) if symbolic and base else [None]
    pairs = []
    time = t + (_offset(a) or 0) if _literal_time(a) is None else _literal_time(a)
    for m in ms:
        ka, kb = _member(a, m, sa), _member(b, m, sb)
        if ka == 0 or kb == 0:
            continue
        na, nb = model.node_name(a.name, time, ka), model.node_name(b.name, time, kb)
        if nb not in g.neighbours(na):
            raise FamilyError(f"{text}: {na} -- {nb} is not a line of {model.name}")
        pairs.append(((ka or 1) - 1, (kb or 1) - 1))
    if not pairs:
        raise FamilyError(f"{text}: joins no two nodes of {model.name}")
    return a, b, tuple(pairs)
