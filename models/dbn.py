"""Dynamic Bayesian networks with lines (chain graphs) declared in the thesis's notation.

A :class:`DBN` is a two-slice template: edge templates over variables indexed by time
(``t``, ``t+k``, ``t-k``) and optionally by one plate (``l``, ``l+k``; members numbered from 1,
as the thesis numbers links). :meth:`DBN.unroll` gives a :class:`ChainGraph` whose nodes are
named ``x[3]`` and ``x[3,2]``.

- An edge whose two ends carry the same plate symbol joins aligned members
  (``x[t,l] -- x[t,l+1]`` joins each link to the next); members outside the plate are dropped.
- An edge where only one end carries the symbol joins every member
  (``o[t] -> x[t+1,l]``); a plated variable written without a plate index means every member
  (``x[t] -> x[t+1]`` joins every link at ``t`` to every link at ``t+1``, the joint state).
- Time indices that fall outside slices ``0..T-1`` drop the edge at that boundary.

>>> dbn = DBN(plates={"l": 3}, roles={"q": "observed", "o": "input"})
>>> _ = dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]", "x[t,l] -- x[t,l+1]",
...             "o[t] -> x[t+1,l]")
>>> g = dbn.unroll(3)
>>> len(g.nodes), len(g.directed_edges), len(g.undirected_edges)
(21, 21, 6)
>>> g.parents("x[1,2]")
('x[0,2]', 'o[0]')
>>> bool(dbn.check("p(q[t] | x[0:t], q[1:t-1]) = p(q[t] | x[t])"))
True
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import networkx as nx

from models.chain_graph import ChainGraph
from models.claims import ClaimInstance, ClaimResult, as_claim, instance_tests, resolve
from models.errors import ClaimError, GraphError, ModelSpecError, UnknownNodeError
from models.factors import Factor
from models.notation import EdgeTemplate, IndexItem, Ref, parse_edge, parse_set
from models.transforms import cluster as cluster_graph
from models.transforms import decompose_link

__all__ = ["ROLES", "MAX_SLICES", "Variable", "TemporalModel", "DBN", "ClusteredModel", "RestrictedModel", "LinkDecomposition"]

ROLES = ("hidden", "observed", "input", "action")
TIME = "t"
DEFAULT_TIMES = range(1, 7)
#: the most slices a claim check unrolls to (a claim naming a later slice, or times beyond it, is refused)
MAX_SLICES = 1000


@dataclass(frozen=True)
class Variable:
    """A template variable: its plate (or None), role, and whether it is indexed by time."""

    name: str
    plate: str | None = None
    role: str = "hidden"
    timed: bool = True


class TemporalModel:
    """Something that unrolls to a chain graph for ``T`` slices: a DBN or a view of one.

    Subclasses implement :meth:`_graph`; checking, drawing, clustering, restriction and
    decomposition are shared.
    """

    name: str = "model"

    # -- to implement
    def _graph(self, T: int, bindings: Mapping[str, int]) -> ChainGraph:  # pragma: no cover
        raise NotImplementedError

    @property
    def plates(self) -> dict[str, int]:  # pragma: no cover
        raise NotImplementedError

    def _backward_lag(self) -> int:
        """How many slices ahead of a node its parents may lie (0 for forward-only models)."""
        return 0

    def _required(self) -> dict[str, range]:
        """Symbols the model itself must have bound (a decomposition's link)."""
        return {}

    # -- shared
    def unroll(self, T: int, **bindings: int) -> ChainGraph:
        """The chain graph over slices ``0..T-1``."""
        if not isinstance(T, int) or isinstance(T, bool) or T < 1:
            raise ModelSpecError(f"T must be a positive number of slices, got {T!r}")
        for sym, allowed in self._required().items():
            if sym not in bindings:
                raise ModelSpecError(
                    f"{self.name} needs {sym}= (one of {allowed.start}..{allowed.stop - 1})"
                )
            if bindings[sym] not in allowed:
                raise ModelSpecError(
                    f"{sym}={bindings[sym]} is outside {allowed.start}..{allowed.stop - 1}"
                )
        return self._graph(T, bindings)

    def to_networkx(self, T: int = 3, **bindings: int) -> nx.DiGraph:
        """The unrolled graph as a ``networkx.DiGraph`` (lines as two arcs, ``kind`` on edges)."""
        return self.unroll(T, **bindings).to_networkx()

    def draw(self, T: int = 3, ax: Any = None, **bindings: int) -> Any:
        """Draw ``T`` slices: slices as columns, variables and plate members as rows."""
        from models.drawing import draw_chain_graph

        return draw_chain_graph(self.unroll(T, **bindings), ax=ax, title=self.name)

    def check_derivation(self, steps: str | Iterable[str], draws: int = 3, seed: int = 0, proposal: Any = None,
                         **bindings: int) -> Any:
        """Check every step of a derivation (one step per line, ``=``, ``∝`` or ``≈`` between them)
        on random positive distributions that factorize over this model (:mod:`models.derivation`;
        ``f(...)`` densities over ``proposal``, default this model with its observations cut off);
        the result names, for a step that fails, an assignment and the values of both sides."""
        from models.derivation import check_derivation

        return check_derivation(self, steps, draws=draws, seed=seed, proposal=proposal, **bindings)

    def check(
        self,
        claim: str,
        times: Iterable[int] = DEFAULT_TIMES,
        members: Mapping[str, Iterable[int]] | None = None,
    ) -> ClaimResult:
        """Check a claim for every ``t`` in ``times`` and every member of each plate symbol used.

        The unrolling is made long enough for the latest slice the claim names. The result
        says for which bindings the claim fails and gives a witness path.
        """
        parsed = as_claim(claim)
        plates = self.plates
        members = dict(members or {})
        for sym in members:
            if sym not in plates:
                raise ClaimError(f"members given for {sym!r}, which is not a plate of {self.name}")
        symbols = parsed.symbols | set(self._required())
        unknown = symbols - {TIME} - set(plates)
        if unknown:
            raise ClaimError(
                f"unknown index symbol {', '.join(sorted(unknown))} in {parsed.text!r}; "
                f"{self.name} knows t and the plates {', '.join(plates) or '(none)'}"
            )
        axes: list[tuple[str, list[int]]] = []
        if TIME in symbols:
            ts = list(times)
            if not ts or any(isinstance(t, bool) or not isinstance(t, int) or t < 0 for t in ts):
                raise ClaimError(f"times must be non-negative integers, got {ts!r}")
            if max(ts) >= MAX_SLICES:
                raise ClaimError(f"times up to {max(ts)}: a check unrolls at most {MAX_SLICES} slices (models.dbn.MAX_SLICES)")
            axes.append((TIME, ts))
        for sym in sorted(symbols & set(plates)):
            given = list(members.get(sym, range(1, plates[sym] + 1)))
            wrong = [m for m in given if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= plates[sym]]
            if wrong or not given:
                raise ClaimError(f"members of {sym!r}: plate {sym!r} has members 1..{plates[sym]}, got {wrong or given!r}")
            axes.append((sym, given))
        all_bindings = [dict(zip([a for a, _ in axes], combo, strict=True)) for combo in itertools.product(*[v for _, v in axes])]
        latest = max(self._latest_slice(parsed.refs, b) for b in all_bindings)
        T = latest + 2 + self._backward_lag()
        if T > MAX_SLICES:
            raise ClaimError(f"{parsed.text!r} names slice {latest} (with the times given); a check unrolls at most "
                             f"{MAX_SLICES} slices (models.dbn.MAX_SLICES)")
        instances = []
        for b in all_bindings:
            g = self._graph(T, b)
            instances.append(ClaimInstance(b, instance_tests(g, parsed, b)))
        return ClaimResult(parsed, tuple(instances), self.name, (f"unrolled to T={T}",))

    @staticmethod
    def _latest_slice(refs: Iterable[Ref], bindings: Mapping[str, int]) -> int:
        latest = 0
        for ref in refs:
            if ref.indices:
                try:
                    latest = max(latest, ref.indices[0].bounds(bindings)[1])
                except KeyError:  # an unbound symbol: reported by resolution
                    pass
        return latest

    # -- views
    def cluster(self, groups: Mapping[str, str | Iterable[str]], name: str | None = None) -> ClusteredModel:
        """Merge groups of nodes slice by slice (Fig. 4.2a).

        ``groups`` maps a cluster name to references with ``t``, e.g.
        ``{"X": "x[t]", "O": "o[t]", "Q": "q[t]"}`` or ``{"O3": "o[t,3:5]"}``; the cluster at
        slice ``s`` is named ``X[s]``.
        """
        return ClusteredModel(self, groups, name)

    def restrict(self, variables: Iterable[str], name: str | None = None) -> RestrictedModel:
        """The sub-model induced on some variables (the coach and agent models, Fig. 6.2)."""
        return RestrictedModel(self, variables, name)

    def decompose(self, plate: str | None = None, name: str | None = None) -> LinkDecomposition:
        """Per-link decomposition (Fig. 5.2); claims are then checked for every link."""
        return LinkDecomposition(self, plate, name)


class DBN(TemporalModel):
    """A dynamic Bayesian network (chain graph) template; see the module docstring."""

    def __init__(
        self,
        plates: Mapping[str, int] | None = None,
        roles: Mapping[str, str] | None = None,
        name: str = "dbn",
    ) -> None:
        self.name = name
        self._plates: dict[str, int] = {}
        for p, size in (plates or {}).items():
            if not isinstance(p, str) or not p.isidentifier() or p == TIME:
                raise ModelSpecError(f"plate names are identifiers other than 't', got {p!r}")
            if not isinstance(size, int) or isinstance(size, bool) or size < 1:
                raise ModelSpecError(f"plate {p!r} needs a positive size, got {size!r}")
            self._plates[p] = size
        self._pending_roles: dict[str, str] = {}
        for v, r in (roles or {}).items():
            self._pending_roles[v] = self._check_role(v, r)
        self._vars: dict[str, Variable] = {}
        self._templates: list[EdgeTemplate] = []
        self._cache: dict[int, ChainGraph] = {}
        self._factors: dict[tuple[str, str], Factor] = {}

    # -- declaration
    @property
    def plates(self) -> dict[str, int]:
        return dict(self._plates)

    @property
    def variables(self) -> dict[str, Variable]:
        return dict(self._vars)

    @property
    def edges(self) -> tuple[str, ...]:
        """The edge templates, normalised (``<-`` turned round)."""
        return tuple(str(t) for t in self._templates)

    @staticmethod
    def _check_role(var: str, role: str) -> str:
        if role not in ROLES:
            raise ModelSpecError(f"role of {var!r} must be one of {', '.join(ROLES)}, got {role!r}")
        return role

    def declare(self, name: str, plate: str | None = None, role: str | None = None, static: bool = False) -> DBN:
        """Declare a variable explicitly (its plate, role, or a variable with no edge yet)."""
        if not isinstance(name, str) or not name.isidentifier():
            raise ModelSpecError(f"variable names are identifiers, got {name!r}")
        if plate is not None and plate not in self._plates:
            raise ModelSpecError(f"unknown plate {plate!r} for {name}; plates: {', '.join(self._plates) or 'none'}")
        if static and plate is not None:
            raise ModelSpecError(f"{name}: static variables cannot be plated")
        old = self._vars.get(name)
        if old is not None and ((plate and old.plate and old.plate != plate) or old.timed == static):
            raise ModelSpecError(f"{name} is already declared as {old}")
        role = self._check_role(name, role) if role is not None else self._pending_roles.get(name, old.role if old else "hidden")
        self._vars[name] = Variable(name, plate or (old.plate if old else None), role, not static)
        self._cache.clear()
        return self

    def set_role(self, name: str, role: str) -> DBN:
        """Give a variable a role: hidden (default), observed, input, or action (an agent's action that modulates the transition)."""
        role = self._check_role(name, role)
        if name in self._vars:
            self._vars[name] = replace(self._vars[name], role=role)
        else:
            self._pending_roles[name] = role
        self._cache.clear()
        return self

    def resized(self, name: str | None = None, **sizes: int) -> DBN:
        """A copy with other plate sizes (e.g. ``resized(l=8)`` for an 8-joint robot); the edge
        templates are re-checked, so a template naming a member the new plate lacks is refused."""
        unknown = set(sizes) - set(self._plates)
        if unknown:
            raise ModelSpecError(f"{self.name}: unknown plate {', '.join(sorted(unknown))}; plates: {', '.join(self._plates) or 'none'}")
        out = DBN(plates={**self._plates, **sizes}, name=name or self.name)
        for v in self._vars.values():
            out.declare(v.name, plate=v.plate, role=v.role, static=not v.timed)
        out.add(*self.edges)
        for f in self._factors.values():  # re-checked against the resized graph
            out._attach(f.kind, f.text, f.density if f.form != "log_density" else None,
                        f.density if f.form == "log_density" else None,
                        None if f.form == "toolkit" else f.params, f.event_shape, f.label)
        return out

    # -- densities (the factor layer, models.factors)
    def density(self, family: str, density: Any = None, *, log_density: Any = None, params: Any = None,
                event_shape: Any = None, label: str = "") -> DBN:
        """Attach a density to ``family``, written as the model is (``"x[t+1,l] | x[t,l]"``,
        ``"q[t,l] | x[t,l]"``, ``"o[t] | x[t+1], x[t]"``): a toolkit density
        (:mod:`models.densities`), a builder ``(*parents, params) -> torch.distributions.Distribution``,
        or ``log_density=(value, *parents, params) -> tensor`` with ``event_shape``. ``params`` is a
        :class:`models.parameters.ParameterSet` or a mapping of numbers; ``label`` an equation
        number. The family must be the child's family in the graph (:class:`FamilyError` names what
        differs). A state's ``event_shape`` (default ``()``: one number per member) is declared
        on its transition. Replaces an earlier density of the same family; returns the model."""
        return self._attach("density", family, density, log_density, params, event_shape, label)

    def potential(self, line: str, log_potential: Any, *, params: Any = None, label: str = "") -> DBN:
        """Attach a log-potential ``(a, b, params) -> tensor`` to the lines ``line`` (``"x[t,l] -- x[t,l+1]"``):
        a factor of the slice the line lies in (``docs/design.md``: lines as factors)."""
        return self._attach("potential", line, log_potential, None, params, None, label)

    def proposal(self, family: str, density: Any, *, params: Any = None, label: str = "") -> DBN:
        """Attach a proposal ``f(x[t+1] | ...)`` for the state's transition: the filters draw from it
        and divide by it (without one they draw from the dynamics: the bootstrap filter)."""
        return self._attach("proposal", family, density, None, params, None, label)

    def _attach(self, kind: str, text: str, density: Any, log_density: Any, params: Any, event_shape: Any, label: str) -> DBN:
        from models.factors import make_factor

        f = make_factor(self, kind, text, density, log_density, params, event_shape, label)  # type: ignore[arg-type]
        key = (kind, f.family if kind != "proposal" else str(f.child))
        if kind == "density":  # one density per child template: x[t+1,l] | ... replaces x[t,l] | ... written otherwise
            key = (kind, self._child_key(f))
        self._factors[key] = f
        return self

    @staticmethod
    def _child_key(f: Factor) -> str:
        """One density per child template: ``x[t+1,l] | x[t,l]`` and ``x[t,l] | x[t-1,l]`` are one
        family; a first-slice density ``x[0,l]`` and a member written literally are others."""
        from models.factors import _literal_time

        assert f.child is not None
        lit = _literal_time(f.child)
        member = str(f.child.indices[1]) if len(f.child.indices) == 2 and f.child.indices[1].is_literal else "*"
        return f"{f.child.name}@{'rel' if lit is None else lit}:{member}"

    @property
    def factors(self) -> tuple[Factor, ...]:
        """The attached densities, potentials and proposals, in the order they were attached."""
        return tuple(self._factors.values())

    def without_densities(self, name: str | None = None) -> DBN:
        """A copy of the structure with no densities attached."""
        out = self.resized(name=name)
        out._factors.clear()
        return out

    def add(self, *edges: str) -> DBN:
        """Add edge templates such as ``"x[t] -> x[t+1]"`` or ``"x[t,l] -- x[t,l+1]"``.

        All are checked (syntax, index symbols, plates, and that the unrolled graph is a
        chain graph); if any fails, none is added.
        """
        saved_vars, saved_templates = dict(self._vars), list(self._templates)
        try:
            for text in edges:
                tmpl = parse_edge(text)
                for ref in (tmpl.tail, tmpl.head):
                    self._register(ref, text)
                self._templates.append(tmpl)
            self._cache.clear()
            span = max((self._span(t) for t in self._templates), default=0)
            self._graph(span + 2, {})
        except GraphError:
            self._vars, self._templates = saved_vars, saved_templates
            self._cache.clear()
            raise
        return self

    def _register(self, ref: Ref, text: str) -> None:
        where = f"{ref} (at position {ref.pos} of {text!r})"
        if len(ref.indices) > 2:
            raise ModelSpecError(f"{where}: a node takes a time index and at most one plate index")
        timed = bool(ref.indices)
        plate: str | None = None
        if timed:
            item = ref.indices[0]
            if item.stop is not None:
                raise ModelSpecError(f"{where}: the time index must be one slice (t, t+k, t-k or a number)")
            if item.start.symbol not in (None, TIME):
                raise ModelSpecError(f"{where}: the time index uses {item.start.symbol!r}; only t is a time symbol")
        if len(ref.indices) == 2:
            item = ref.indices[1]
            syms = item.symbols
            if syms:
                (sym,) = syms
                if sym not in self._plates:
                    raise ModelSpecError(
                        f"{where}: {sym!r} is not a plate; plates: {', '.join(self._plates) or 'none'}"
                    )
                if item.stop is not None:
                    raise ModelSpecError(f"{where}: a symbolic plate index cannot be a range")
                plate = sym
            else:
                lo, hi = item.bounds({})
                old = self._vars.get(ref.name)
                plate = old.plate if old and old.plate else None
                if plate is None:
                    if len(self._plates) != 1:
                        raise ModelSpecError(
                            f"{where}: which plate does {ref.name} belong to? declare it with "
                            f"dbn.declare({ref.name!r}, plate=...)"
                        )
                    plate = next(iter(self._plates))
                size = self._plates[plate]
                if not (1 <= lo <= hi <= size):
                    raise ModelSpecError(f"{where}: plate {plate!r} has members 1..{size}")
        old = self._vars.get(ref.name)
        if old is None:
            role = self._pending_roles.get(ref.name, "hidden")
            self._vars[ref.name] = Variable(ref.name, plate, role, timed)
            return
        if old.timed != timed:
            kind = "with a time index" if old.timed else "as a static node"
            raise ModelSpecError(f"{where}: {ref.name} was used {kind} before")
        if plate and old.plate and plate != old.plate:
            raise ModelSpecError(f"{where}: {ref.name} is on plate {old.plate!r}, not {plate!r}")
        if plate and not old.plate:
            self._vars[ref.name] = replace(old, plate=plate)

    @staticmethod
    def _offset(ref: Ref) -> int | None:
        if not ref.indices or ref.indices[0].start.symbol is None:
            return None
        return ref.indices[0].start.offset

    def _span(self, tmpl: EdgeTemplate) -> int:
        a, b = self._offset(tmpl.tail), self._offset(tmpl.head)
        return abs(a - b) if a is not None and b is not None else 0

    def _backward_lag(self) -> int:
        lags = [0]
        for tmpl in self._templates:
            a, b = self._offset(tmpl.tail), self._offset(tmpl.head)
            if a is not None and b is not None:
                lags.append(a - b)
        return max(lags)

    # -- unrolling
    def node_name(self, var: str, t: int | None, member: int | None) -> str:
        if t is None:
            return var
        return f"{var}[{t}]" if member is None else f"{var}[{t},{member}]"

    def unroll(self, T: int, **bindings: int) -> ChainGraph:
        for v in self._pending_roles:
            if v not in self._vars:
                raise ModelSpecError(f"a role is given for {v!r}, which no edge or declaration uses")
        return super().unroll(T, **bindings)

    def _graph(self, T: int, bindings: Mapping[str, int]) -> ChainGraph:
        if T in self._cache:
            return self._cache[T]
        nodes: dict[str, dict[str, Any]] = {}
        for var in self._vars.values():
            for t in range(T) if var.timed else [None]:
                for m in self._all_members(var):
                    nodes[self.node_name(var.name, t, m)] = {
                        "variable": var.name,
                        "time": t,
                        "member": m,
                        "plate": var.plate,
                        "role": var.role,
                    }
        directed: dict[tuple[str, str], None] = {}
        undirected: dict[tuple[str, str], None] = {}
        for tmpl in self._templates:
            va, vb = self._vars[tmpl.tail.name], self._vars[tmpl.head.name]
            for t in range(T) if (va.timed or vb.timed) else [0]:
                ta, tb = self._time(tmpl.tail, va, t), self._time(tmpl.head, vb, t)
                if (va.timed and not 0 <= ta < T) or (vb.timed and not 0 <= tb < T):
                    continue
                for ma, mb in self._member_pairs(tmpl.tail, va, tmpl.head, vb):
                    a = self.node_name(va.name, ta if va.timed else None, ma)
                    b = self.node_name(vb.name, tb if vb.timed else None, mb)
                    if a == b:
                        raise ModelSpecError(f"{tmpl.text!r} joins {a} to itself")
                    target = directed if tmpl.kind == "->" else undirected
                    if tmpl.kind == "--" and (b, a) in undirected:
                        continue
                    target[(a, b)] = None
        try:
            g = ChainGraph(nodes=list(nodes), directed=list(directed), undirected=list(undirected), attributes=nodes)
        except GraphError as err:
            err.add_note(f"in {self.name} unrolled to T={T}")
            raise
        self._cache[T] = g
        return g

    def _all_members(self, var: Variable) -> list[int | None]:
        return list(range(1, self._plates[var.plate] + 1)) if var.plate else [None]

    @staticmethod
    def _time(ref: Ref, var: Variable, t: int) -> int:
        if not var.timed:
            return 0
        return ref.indices[0].start.evaluate({TIME: t})

    def _members(self, ref: Ref, var: Variable) -> list[int | None]:
        if var.plate is None:
            return [None]
        size = self._plates[var.plate]
        if len(ref.indices) < 2:
            return list(range(1, size + 1))
        item: IndexItem = ref.indices[1]
        if item.symbols:
            off = item.start.offset
            return [m + off for m in range(1, size + 1) if 1 <= m + off <= size]
        lo, hi = item.bounds({})
        return list(range(lo, hi + 1))

    def _member_pairs(self, a: Ref, va: Variable, b: Ref, vb: Variable) -> Iterable[tuple[int | None, int | None]]:
        sa = a.indices[1].symbols if len(a.indices) == 2 else set()
        sb = b.indices[1].symbols if len(b.indices) == 2 else set()
        if sa and sa == sb:
            size = self._plates[va.plate]  # type: ignore[index]
            oa, ob = a.indices[1].start.offset, b.indices[1].start.offset
            return [(m + oa, m + ob) for m in range(1, size + 1) if 1 <= m + oa <= size and 1 <= m + ob <= size]
        return list(itertools.product(self._members(a, va), self._members(b, vb)))

    def __repr__(self) -> str:
        plates = ", ".join(f"{p}={n}" for p, n in self._plates.items())
        return f"DBN({self.name!r}, plates: {plates or 'none'}, {len(self._vars)} variables, {len(self._templates)} edge templates)"


class _View(TemporalModel):
    def __init__(self, base: TemporalModel, name: str):
        self.base = base
        self.name = name
        self._cache: dict[tuple, ChainGraph] = {}

    @property
    def plates(self) -> dict[str, int]:
        return self.base.plates

    def _backward_lag(self) -> int:
        return self.base._backward_lag()

    def _required(self) -> dict[str, range]:
        return self.base._required()

    def _key(self, T: int, bindings: Mapping[str, int]) -> tuple:
        return (T, *((s, bindings[s]) for s in sorted(self._required())))

    def _graph(self, T: int, bindings: Mapping[str, int]) -> ChainGraph:
        key = self._key(T, bindings)
        if key not in self._cache:
            self._cache[key] = self._transform(self.base._graph(T, bindings), T, bindings)
        return self._cache[key]

    def _transform(self, g: ChainGraph, T: int, bindings: Mapping[str, int]) -> ChainGraph:  # pragma: no cover
        raise NotImplementedError


class ClusteredModel(_View):
    """A model whose groups of nodes are merged slice by slice (Fig. 4.2a); see
    :meth:`TemporalModel.cluster`."""

    def __init__(self, base: TemporalModel, groups: Mapping[str, str | Iterable[str]], name: str | None = None):
        super().__init__(base, name or f"{base.name} (clustered)")
        self.groups: dict[str, tuple[Ref, ...]] = {}
        if not groups:
            raise ModelSpecError("cluster needs at least one group")
        for cname, spec in groups.items():
            if not isinstance(cname, str) or not cname.isidentifier():
                raise ModelSpecError(f"cluster names are identifiers, got {cname!r}")
            text = spec if isinstance(spec, str) else ", ".join(spec)
            refs = parse_set(text)
            for r in refs:
                bad = r.symbols - {TIME}
                if bad:
                    raise ModelSpecError(f"cluster {cname}: {r} uses {', '.join(sorted(bad))}; only t may be symbolic")
            self.groups[cname] = refs
        g = base.unroll(2, **{s: r.start for s, r in base._required().items()})
        for cname, refs in self.groups.items():
            try:
                resolve(g, refs, {TIME: 0})
            except UnknownNodeError as err:
                raise ModelSpecError(f"cluster {cname}: {err}") from None

    def _transform(self, g: ChainGraph, T: int, bindings: Mapping[str, int]) -> ChainGraph:
        groups: dict[str, tuple[str, ...]] = {}
        attrs: dict[str, dict[str, Any]] = {}
        for cname, refs in self.groups.items():
            timed = any(TIME in r.symbols for r in refs)
            for s in range(T) if timed else [None]:
                members = resolve(g, refs, {TIME: s} if s is not None else {})
                if not members:
                    continue
                node = f"{cname}[{s}]" if s is not None else cname
                groups[node] = members
                roles = {g.attributes(n).get("role", "hidden") for n in members}
                attrs[node] = {
                    "variable": cname,
                    "time": s,
                    "member": None,
                    "plate": None,
                    "role": roles.pop() if len(roles) == 1 else "hidden",
                }
        return cluster_graph(g, groups, attrs)


class RestrictedModel(_View):
    """The sub-model induced on some variables (Fig. 6.2's coach and agent, Fig. 7.4's LCM
    and LAM); see :meth:`TemporalModel.restrict`."""

    def __init__(self, base: TemporalModel, variables: Iterable[str], name: str | None = None):
        self.variables = tuple(variables)
        super().__init__(base, name or f"{base.name} restricted to {', '.join(self.variables)}")
        g = base.unroll(2, **{s: r.start for s, r in base._required().items()})
        known = {g.attributes(n).get("variable") for n in g.nodes}
        unknown = [v for v in self.variables if v not in known]
        if unknown:
            raise ModelSpecError(
                f"restrict: unknown variable {', '.join(unknown)}; {base.name} has {', '.join(sorted(map(str, known)))}"
            )

    def _transform(self, g: ChainGraph, T: int, bindings: Mapping[str, int]) -> ChainGraph:
        keep = set(self.variables)
        return g.subgraph(n for n in g.nodes if g.attributes(n).get("variable") in keep)


class LinkDecomposition(_View):
    """The per-link models of a plated DBN (Fig. 5.2); see :func:`models.transforms.decompose_link`.

    Its plate symbol is bound to the link: ``check`` runs each claim on the model of every
    link, and ``unroll(T, l=2)`` gives the model of link 2.
    """

    def __init__(self, base: TemporalModel, plate: str | None = None, name: str | None = None):
        plates = base.plates
        if plate is None:
            if len(plates) != 1:
                raise ModelSpecError(f"decompose: name the plate, one of {', '.join(plates) or '(none)'}")
            plate = next(iter(plates))
        if plate not in plates:
            raise ModelSpecError(f"decompose: {plate!r} is not a plate of {base.name}")
        self.plate = plate
        super().__init__(base, name or f"{base.name} (per-link decomposition)")

    def _required(self) -> dict[str, range]:
        return {**self.base._required(), self.plate: range(1, self.plates[self.plate] + 1)}

    def _transform(self, g: ChainGraph, T: int, bindings: Mapping[str, int]) -> ChainGraph:
        return decompose_link(g, bindings[self.plate], self.plate)
