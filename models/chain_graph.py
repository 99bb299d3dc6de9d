"""Chain graphs: directed and undirected edges, no partially directed cycle (LWF reading).

A DAG is the chain graph with no undirected edge. Graph algorithms are free functions in
:mod:`models.separation`; the methods here are thin wrappers, as networkx does it.

>>> g = ChainGraph(directed=[("a", "b"), ("c", "b")], undirected=[("b", "d")])
>>> [sorted(c) for c in g.chain_components()]
[['a'], ['c'], ['b', 'd']]
>>> g.separated("a", "c")
True
>>> g.separated("a", "c", "d")
False
>>> print(g.witness("a", "c", "d"))
a -> b <- c
>>> print(g.witness("a", "c", "b"))
a ~ c  (married: parents of the chain component {b, d})
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Iterator, Mapping
from functools import cached_property
from typing import TYPE_CHECKING, Any

import networkx as nx

from models.errors import (
    ConflictingEdgeError,
    PartiallyDirectedCycleError,
    SelfLoopError,
    UnknownNodeError,
)

if TYPE_CHECKING:  # pragma: no cover
    from models.claims import ClaimResult
    from models.separation import WermuthConfiguration, Witness

__all__ = ["ChainGraph", "NodeArg"]

NodeArg = str | Iterable[str]


def _check_name(node: Any) -> str:
    if not isinstance(node, str) or not node:
        raise TypeError(f"chain-graph nodes are non-empty strings, got {node!r}")
    return node


class ChainGraph:
    """An immutable chain graph over string-named nodes.

    ``nodes`` may be omitted (the edges' ends are the nodes); when given, every edge end must
    be one of them. Self-loops, a pair given both a directed and an undirected edge, and
    partially directed cycles are rejected with an error that names them.
    """

    __slots__ = ("_nodes", "_pa", "_ch", "_ne", "__dict__")

    def __init__(
        self,
        nodes: Iterable[str] | None = None,
        directed: Iterable[tuple[str, str]] = (),
        undirected: Iterable[tuple[str, str]] = (),
        attributes: Mapping[str, Mapping[str, Hashable]] | None = None,
    ) -> None:
        directed = [tuple(e) for e in directed]
        undirected = [tuple(e) for e in undirected]
        explicit = nodes is not None
        order: dict[str, None] = {}
        if explicit:
            for n in nodes:
                order[_check_name(n)] = None
        for a, b in (*directed, *undirected):
            for n in (a, b):
                _check_name(n)
                if n not in order:
                    if explicit:
                        raise UnknownNodeError(
                            f"edge {a!r}-{b!r} names node {n!r}, which is not among the nodes",
                            (n,),
                        )
                    order[n] = None
        self._nodes: dict[str, dict[str, Hashable]] = {n: {} for n in order}
        if attributes:
            for n, attrs in attributes.items():
                if n not in self._nodes:
                    raise UnknownNodeError(f"attributes given for unknown node {n!r}", (n,))
                self._nodes[n] = dict(attrs)
        self._pa: dict[str, dict[str, None]] = {n: {} for n in order}
        self._ch: dict[str, dict[str, None]] = {n: {} for n in order}
        self._ne: dict[str, dict[str, None]] = {n: {} for n in order}
        for a, b in directed:
            if a == b:
                raise SelfLoopError(f"self-loop {a} -> {a}")
            self._pa[b][a] = None
            self._ch[a][b] = None
        for a, b in undirected:
            if a == b:
                raise SelfLoopError(f"self-loop {a} -- {a}")
            if b in self._pa[a] or b in self._ch[a]:
                arrow = f"{a} -> {b}" if b in self._ch[a] else f"{b} -> {a}"
                raise ConflictingEdgeError(
                    f"{a} and {b} are joined both by {arrow} and by {a} -- {b}"
                )
            self._ne[a][b] = None
            self._ne[b][a] = None
        self._check_no_partially_directed_cycle()

    # ------------------------------------------------------------------ structure
    @property
    def nodes(self) -> tuple[str, ...]:
        """The nodes, in the order they were given."""
        return tuple(self._nodes)

    @property
    def directed_edges(self) -> tuple[tuple[str, str], ...]:
        """Every arrow ``(a, b)`` meaning ``a -> b``."""
        return tuple((a, b) for b, ps in self._pa.items() for a in ps)

    @property
    def undirected_edges(self) -> tuple[tuple[str, str], ...]:
        """Every line ``(a, b)``, each listed once (``a`` before ``b`` in node order)."""
        rank = {n: i for i, n in enumerate(self._nodes)}
        return tuple(
            (a, b) for a, ns in self._ne.items() for b in ns if rank[a] < rank[b]
        )

    def attributes(self, node: str) -> dict[str, Hashable]:
        """The attributes attached to ``node`` (a copy)."""
        self._require(node)
        return dict(self._nodes[node])

    def parents(self, node: str) -> tuple[str, ...]:
        """The nodes ``p`` with ``p -> node``."""
        self._require(node)
        return tuple(self._pa[node])

    def children(self, node: str) -> tuple[str, ...]:
        """The nodes ``c`` with ``node -> c``."""
        self._require(node)
        return tuple(self._ch[node])

    def neighbours(self, node: str) -> tuple[str, ...]:
        """The nodes joined to ``node`` by a line."""
        self._require(node)
        return tuple(self._ne[node])

    def adjacent(self, a: str, b: str) -> bool:
        """Whether ``a`` and ``b`` are joined by any edge."""
        self._require(a)
        self._require(b)
        return b in self._pa[a] or b in self._ch[a] or b in self._ne[a]

    @property
    def is_dag(self) -> bool:
        """True when the graph has no undirected edge."""
        return not any(self._ne.values())

    def __contains__(self, node: object) -> bool:
        return node in self._nodes

    def __iter__(self) -> Iterator[str]:
        return iter(self._nodes)

    def __len__(self) -> int:
        return len(self._nodes)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ChainGraph):
            return NotImplemented
        return (
            set(self._nodes) == set(other._nodes)
            and set(self.directed_edges) == set(other.directed_edges)
            and {frozenset(e) for e in self.undirected_edges}
            == {frozenset(e) for e in other.undirected_edges}
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"ChainGraph({len(self)} nodes, {len(self.directed_edges)} directed, "
            f"{len(self.undirected_edges)} undirected)"
        )

    def subgraph(self, nodes: Iterable[str]) -> ChainGraph:
        """The subgraph induced on ``nodes``."""
        keep = {self._require(n): None for n in nodes}
        return ChainGraph(
            nodes=list(keep),
            directed=[(a, b) for a, b in self.directed_edges if a in keep and b in keep],
            undirected=[(a, b) for a, b in self.undirected_edges if a in keep and b in keep],
            attributes={n: self._nodes[n] for n in keep},
        )

    def to_networkx(self) -> nx.DiGraph:
        """A ``networkx.DiGraph``: arrows once, lines as two arcs, ``kind`` on each edge."""
        out = nx.DiGraph()
        for n, attrs in self._nodes.items():
            out.add_node(n, **attrs)
        for a, b in self.directed_edges:
            out.add_edge(a, b, kind="directed")
        for a, b in self.undirected_edges:
            out.add_edge(a, b, kind="undirected")
            out.add_edge(b, a, kind="undirected")
        return out

    # ------------------------------------------------------------------ thin methods
    def chain_components(self) -> list[frozenset[str]]:
        """See :func:`models.separation.chain_components`."""
        return [frozenset(c) for c in self._components]

    def anterior_set(self, nodes: NodeArg) -> set[str]:
        """See :func:`models.separation.anterior_set`."""
        from models.separation import anterior_set

        return anterior_set(self, nodes)

    def moralize(self) -> nx.Graph:
        """See :func:`models.separation.moral_graph`."""
        from models.separation import moral_graph

        return moral_graph(self)

    def wermuth_configurations(self) -> list[WermuthConfiguration]:
        """See :func:`models.separation.wermuth_configurations`."""
        from models.separation import wermuth_configurations

        return wermuth_configurations(self)

    def separated(self, x: NodeArg, y: NodeArg, z: NodeArg = ()) -> bool:
        """See :func:`models.separation.separated`."""
        from models.separation import separated

        return separated(self, x, y, z)

    def witness(self, x: NodeArg, y: NodeArg, z: NodeArg = ()) -> Witness | None:
        """See :func:`models.separation.witness`."""
        from models.separation import witness

        return witness(self, x, y, z)

    def check(self, claim: str, **bindings: int) -> ClaimResult:
        """Check a claim such as ``"a _||_ c | d"``; see :mod:`models.claims`."""
        from models.claims import check_claim

        return check_claim(self, claim, bindings=bindings)

    def draw(self, ax: Any = None, **kwargs: Any) -> Any:
        """Draw with matplotlib; see :func:`models.drawing.draw_chain_graph`."""
        from models.drawing import draw_chain_graph

        return draw_chain_graph(self, ax=ax, **kwargs)

    # ------------------------------------------------------------------ internals
    def _require(self, node: str) -> str:
        if node not in self._nodes:
            from models.separation import unknown_node_error

            raise unknown_node_error(self, node)
        return node

    @cached_property
    def _components(self) -> list[tuple[str, ...]]:
        """Chain components in a topological order of the component graph."""
        comps = self._raw_components
        comp_of = self._comp_of
        dag = nx.DiGraph()
        dag.add_nodes_from(range(len(comps)))
        for a, b in self.directed_edges:
            dag.add_edge(comp_of[a], comp_of[b])
        return [comps[i] for i in nx.lexicographical_topological_sort(dag)]

    @cached_property
    def _raw_components(self) -> list[tuple[str, ...]]:
        seen: set[str] = set()
        comps: list[tuple[str, ...]] = []
        for start in self._nodes:
            if start in seen:
                continue
            comp = [start]
            seen.add(start)
            i = 0
            while i < len(comp):
                for u in self._ne[comp[i]]:
                    if u not in seen:
                        seen.add(u)
                        comp.append(u)
                i += 1
            comps.append(tuple(comp))
        return comps

    @cached_property
    def _comp_of(self) -> dict[str, int]:
        return {n: i for i, c in enumerate(self._raw_components) for n in c}

    @cached_property
    def _comp_parents(self) -> list[tuple[str, ...]]:
        """For each raw component, the union of its members' parents."""
        out = []
        for comp in self._raw_components:
            ps: dict[str, None] = {}
            for n in comp:
                ps.update(self._pa[n])
            out.append(tuple(ps))
        return out

    @cached_property
    def _child_components(self) -> dict[str, tuple[int, ...]]:
        """For each node, the raw components it is a parent of."""
        out: dict[str, dict[int, None]] = {n: {} for n in self._nodes}
        for i, ps in enumerate(self._comp_parents):
            for p in ps:
                out[p][i] = None
        return {n: tuple(cs) for n, cs in out.items()}

    def _undirected_path(self, a: str, b: str) -> list[str]:
        """A shortest path of lines from ``a`` to ``b`` inside one chain component."""
        prev = {a: a}
        queue = [a]
        for v in queue:
            if v == b:
                break
            for u in self._ne[v]:
                if u not in prev:
                    prev[u] = v
                    queue.append(u)
        path = [b]
        while path[-1] != a:
            path.append(prev[path[-1]])
        return path[::-1]

    def _check_no_partially_directed_cycle(self) -> None:
        comp_of = self._comp_of
        for a, b in self.directed_edges:
            if comp_of[a] == comp_of[b]:
                back = self._undirected_path(b, a)
                self._raise_cycle([(a, "->", b)] + _lines(back))
        witness_edge: dict[tuple[int, int], tuple[str, str]] = {}
        for a, b in self.directed_edges:
            witness_edge.setdefault((comp_of[a], comp_of[b]), (a, b))
        if _acyclic(len(self._raw_components), witness_edge):  # linear; networkx's find_cycle is not when there is none
            return
        dag = nx.DiGraph(list(witness_edge))
        cycle = nx.find_cycle(dag)
        steps: list[tuple[str, str, str]] = []
        arrows = [witness_edge[(u, v)] for u, v, *_ in cycle]
        for i, (a, b) in enumerate(arrows):
            steps.append((a, "->", b))
            nxt_tail = arrows[(i + 1) % len(arrows)][0]
            steps.extend(_lines(self._undirected_path(b, nxt_tail)))
        self._raise_cycle(steps)

    @staticmethod
    def _raise_cycle(steps: list[tuple[str, str, str]]) -> None:
        text = steps[0][0] + "".join(f" {kind} {b}" for _, kind, b in steps)
        nodes = tuple(s[0] for s in steps) + (steps[0][0],)
        raise PartiallyDirectedCycleError(f"partially directed cycle: {text}", nodes)


def _acyclic(n: int, edges: Iterable[tuple[int, int]]) -> bool:
    """Whether the directed graph on ``0..n-1`` with ``edges`` has no cycle (Kahn's algorithm)."""
    out: list[list[int]] = [[] for _ in range(n)]
    indegree = [0] * n
    for a, b in edges:
        out[a].append(b)
        indegree[b] += 1
    ready = [i for i in range(n) if indegree[i] == 0]
    done = 0
    while ready:
        v = ready.pop()
        done += 1
        for u in out[v]:
            indegree[u] -= 1
            if indegree[u] == 0:
                ready.append(u)
    return done == n


def _lines(path: list[str]) -> list[tuple[str, str, str]]:
    return [(path[i], "--", path[i + 1]) for i in range(len(path) - 1)]
