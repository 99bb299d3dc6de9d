"""Separation in chain graphs: anterior sets, moralization, witnesses (Section 1.1.2).

The global Markov property of a chain graph (Lauritzen-Wermuth-Frydenberg reading):
``X _||_ Y | Z`` holds in every distribution that factorizes over ``g`` when ``Z`` separates
``X`` from ``Y`` in the moral graph of the subgraph induced on the anterior set of
``X | Y | Z``. Moralization marries the parents of each chain component and drops directions
(Fig. 1.5 for a DAG). On a DAG this is exactly d-separation.

>>> from models.chain_graph import ChainGraph
>>> g = ChainGraph(directed=[("x0", "x1"), ("x1", "x2"), ("x1", "q1")])
>>> separated(g, "x0", "x2", "x1")
True
>>> print(witness(g, "x0", "x2"))
x0 -> x1 -> x2
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

import networkx as nx

from models.chain_graph import ChainGraph, NodeArg
from models.errors import OverlappingSetsError, UnknownNodeError

__all__ = [
    "chain_components",
    "parents",
    "anterior_set",
    "moral_graph",
    "wermuth_configurations",
    "WermuthConfiguration",
    "separated",
    "witness",
    "Witness",
    "WitnessEdge",
    "as_node_set",
    "unknown_node_error",
]

EdgeKind = Literal["->", "<-", "--", "~"]


def unknown_node_error(g: ChainGraph, node: object) -> UnknownNodeError:
    """An error naming ``node`` and, when there are, the graph's closest node names."""
    close = difflib.get_close_matches(str(node), list(g.nodes), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return UnknownNodeError(f"unknown node {node!r}{hint}", (node,))


def as_node_set(g: ChainGraph, nodes: NodeArg, label: str = "nodes") -> dict[str, None]:
    """A node or an iterable of nodes as an ordered set, every one checked to exist."""
    items = [nodes] if isinstance(nodes, str) else list(nodes)
    out: dict[str, None] = {}
    for n in items:
        if n not in g:
            raise unknown_node_error(g, n)
        out[n] = None
    return out


def chain_components(g: ChainGraph) -> list[frozenset[str]]:
    """The chain components (connected components of the lines), in a topological order."""
    return g.chain_components()


def parents(g: ChainGraph, nodes: NodeArg) -> set[str]:
    """``pa(A)``: nodes outside ``A`` with an arrow into ``A``.

    >>> g = ChainGraph(directed=[("a", "b"), ("b", "c")])
    >>> sorted(parents(g, ["b", "c"]))
    ['a']
    """
    members = as_node_set(g, nodes)
    return {p for n in members for p in g._pa[n] if p not in members}


def anterior_set(g: ChainGraph, nodes: NodeArg) -> set[str]:
    """The smallest set containing ``nodes`` closed under parents and neighbours.

    These are the nodes with a path to ``nodes`` that never goes against an arrow (the
    ancestors, on a DAG); ``nodes`` themselves are included.

    >>> g = ChainGraph(directed=[("a", "b")], undirected=[("b", "c")])
    >>> sorted(anterior_set(g, "c"))
    ['a', 'b', 'c']
    """
    start = as_node_set(g, nodes)
    return _anterior(g, start)


def _anterior(g: ChainGraph, start: Iterable[str]) -> set[str]:
    pa, ne = g._pa, g._ne
    seen = set(start)
    stack = list(seen)
    while stack:
        v = stack.pop()
        for u in pa[v]:
            if u not in seen:
                seen.add(u)
                stack.append(u)
        for u in ne[v]:
            if u not in seen:
                seen.add(u)
                stack.append(u)
    return seen


def moral_graph(g: ChainGraph) -> nx.Graph:
    """The moral graph: marry the parents of each chain component, drop directions.

    Edges carry ``kind``: ``"directed"`` and ``"undirected"`` for the graph's own edges,
    ``"married"`` for added ones, which also carry ``via``, the chain component whose
    parents were married.

    >>> m = moral_graph(ChainGraph(directed=[("a", "c"), ("b", "c")]))
    >>> m.edges["a", "b"]["kind"], sorted(m.edges["a", "b"]["via"])
    ('married', ['c'])
    """
    out = nx.Graph()
    for n in g.nodes:
        out.add_node(n, **g._nodes[n])
    for a, b in g.undirected_edges:
        out.add_edge(a, b, kind="undirected")
    for a, b in g.directed_edges:
        out.add_edge(a, b, kind="directed")
    for comp, ps in zip(_frozen_components(g), g._comp_parents, strict=True):  # one frozenset per component, shared
        for i, a in enumerate(ps):
            for b in ps[i + 1 :]:
                if not out.has_edge(a, b):
                    out.add_edge(a, b, kind="married", via=comp)
    return out


@dataclass(frozen=True)
class WermuthConfiguration:
    """A forbidden Wermuth configuration (Fig. 1.4): ``a -> b <- c`` or ``a -> b -- c``,
    with ``a`` and ``c`` not adjacent."""

    a: str
    b: str
    c: str
    kind: Literal["a -> b <- c", "a -> b -- c"]

    def __str__(self) -> str:
        link = "<-" if self.kind == "a -> b <- c" else "--"
        return f"{self.a} -> {self.b} {link} {self.c}"


def wermuth_configurations(g: ChainGraph) -> list[WermuthConfiguration]:
    """Every forbidden Wermuth configuration of ``g``; immoralities listed once.

    >>> g = ChainGraph(directed=[("a", "b"), ("c", "b")], undirected=[("b", "d")])
    >>> [str(w) for w in wermuth_configurations(g)]
    ['a -> b <- c', 'a -> b -- d', 'c -> b -- d']
    """
    rank = {n: i for i, n in enumerate(g.nodes)}
    out: list[WermuthConfiguration] = []
    for b in g.nodes:
        ps = list(g._pa[b])
        for i, a in enumerate(ps):
            for c in ps[i + 1 :]:
                if not g.adjacent(a, c):
                    a_, c_ = sorted((a, c), key=rank.__getitem__)
                    out.append(WermuthConfiguration(a_, b, c_, "a -> b <- c"))
        for a in ps:
            for c in g._ne[b]:
                if not g.adjacent(a, c):
                    out.append(WermuthConfiguration(a, b, c, "a -> b -- c"))
    return out


def _query_sets(
    g: ChainGraph, x: NodeArg, y: NodeArg, z: NodeArg
) -> tuple[dict[str, None], dict[str, None], dict[str, None]]:
    xs, ys, zs = as_node_set(g, x, "X"), as_node_set(g, y, "Y"), as_node_set(g, z, "Z")
    for (na, a), (nb, b) in ((("X", xs), ("Y", ys)), (("X", xs), ("Z", zs)), (("Y", ys), ("Z", zs))):
        shared = [n for n in a if n in b]
        if shared:
            raise OverlappingSetsError(
                f"{na} and {nb} must be disjoint; both contain {', '.join(shared)}"
            )
    return xs, ys, zs


def separated(g: ChainGraph, x: NodeArg, y: NodeArg, z: NodeArg = ()) -> bool:
    """Whether ``z`` separates ``x`` from ``y`` (the moralization criterion, see module doc).

    Each argument is a node or an iterable of nodes; unknown nodes and overlapping sets raise.
    An empty ``x`` or ``y`` is separated from anything.
    """
    xs, ys, zs = _query_sets(g, x, y, z)
    if not xs or not ys:
        return True
    an = _anterior(g, (*xs, *ys, *zs))
    pa, ch, ne = g._pa, g._ch, g._ne
    child_comps, comp_parents, comp_rep = g._child_components, g._comp_parents, g._raw_components
    seen = set(xs)
    seen.update(zs)
    stack = list(xs)
    married: set[int] = set()  # components whose parents were all reached already: each is expanded once
    while stack:
        v = stack.pop()
        for nbrs in (ne[v], pa[v], ch[v]):
            for u in nbrs:
                if u not in seen and u in an:
                    if u in ys:
                        return False
                    seen.add(u)
                    stack.append(u)
        for ci in child_comps[v]:
            if ci in married or comp_rep[ci][0] not in an:  # anterior sets hold whole chain components
                continue
            married.add(ci)
            for u in comp_parents[ci]:
                if u not in seen:
                    if u in ys:
                        return False
                    seen.add(u)
                    stack.append(u)
    return True


@dataclass(frozen=True)
class WitnessEdge:
    """One step of a witness path: ``a -> b``, ``a <- b``, ``a -- b`` or married ``a ~ b``."""

    a: str
    b: str
    kind: EdgeKind
    via: frozenset[str] | None = None  # for "~": the chain component whose parents married

    @property
    def married(self) -> bool:
        return self.kind == "~"


@dataclass(frozen=True)
class Witness:
    """A path connecting ``X`` to ``Y`` that avoids ``Z`` in the moral graph of the anterior set."""

    edges: tuple[WitnessEdge, ...]

    @property
    def path(self) -> tuple[str, ...]:
        return (self.edges[0].a, *(e.b for e in self.edges))

    @property
    def married_edges(self) -> tuple[WitnessEdge, ...]:
        """The steps that exist only because moralization married two parents."""
        return tuple(e for e in self.edges if e.married)

    def __str__(self) -> str:
        text = self.path[0] + "".join(f" {e.kind} {e.b}" for e in self.edges)
        notes = [
            f"{e.a} ~ {e.b}: parents of the chain component {{{', '.join(sorted(e.via or ()))}}}"
            for e in self.married_edges
        ]
        if len(notes) == 1:
            return f"{text}  (married: {notes[0].split(': ', 1)[1]})"
        if notes:
            return f"{text}  (married: " + "; ".join(notes) + ")"
        return text


def witness(g: ChainGraph, x: NodeArg, y: NodeArg, z: NodeArg = ()) -> Witness | None:
    """A shortest path from ``x`` to ``y`` avoiding ``z`` in the moral graph of the anterior
    set of ``x | y | z``, or ``None`` when ``z`` separates them. A path along the graph's own
    edges is preferred: one through married parents only when no such path connects.

    Each step says whether it is an arrow, a line, or an edge added by marrying parents.

    >>> g = ChainGraph(directed=[("a", "c"), ("b", "c")])
    >>> print(witness(g, "a", "b", "c"))
    a ~ b  (married: parents of the chain component {c})
    >>> witness(g, "a", "b") is None
    True
    """
    xs, ys, zs = _query_sets(g, x, y, z)
    if not xs or not ys:
        return None
    an = _anterior(g, (*xs, *ys, *zs))
    # a path along the graph's own edges says more than one through married parents: look for one
    # first, and marry the parents only when none connects
    return _search(g, xs, ys, set(zs), an, marry=False) or _search(g, xs, ys, set(zs), an, marry=True)


def _search(g: ChainGraph, xs, ys, blocked: set[str], an, marry: bool) -> Witness | None:
    """Breadth-first from ``xs`` to ``ys`` in the anterior set, avoiding ``blocked``; with ``marry``
    also across the married parents of each anterior chain component (the moral graph)."""
    prev: dict[str, tuple[str, str, int] | None] = dict.fromkeys(xs)  # node -> (from, kind, component or -1)
    queue = list(xs)
    married: set[int] = set()  # each component's parents are married in once: near-linear in the graph's size
    ne, pa, ch = g._ne, g._pa, g._ch
    for v in queue:
        for kind, nbrs in (("--", ne[v]), ("<-", pa[v]), ("->", ch[v])):
            for u in nbrs:
                if u not in prev and u in an and u not in blocked:
                    prev[u] = (v, kind, -1)
                    if u in ys:
                        return _trace(g, prev, u)
                    queue.append(u)
        if not marry:
            continue
        for ci in g._child_components[v]:
            if ci in married or g._raw_components[ci][0] not in an:
                continue
            married.add(ci)
            for u in g._comp_parents[ci]:
                if u not in prev and u not in blocked:  # parents of an anterior component are anterior
                    prev[u] = (v, "~", ci)
                    if u in ys:
                        return _trace(g, prev, u)
                    queue.append(u)
    return None


def _frozen_components(g: ChainGraph) -> list[frozenset[str]]:
    """The chain components as frozensets, built once per graph (witness edges share them)."""
    cached = g.__dict__.get("_frozen_components")
    if cached is None:
        cached = [frozenset(c) for c in g._raw_components]
        g.__dict__["_frozen_components"] = cached
    return cached


def _trace(g: ChainGraph, prev: dict[str, tuple[str, str, int] | None], end: str) -> Witness:
    frozen = _frozen_components(g)
    edges: list[WitnessEdge] = []
    node, step = end, prev[end]
    while step is not None:
        a, kind, ci = step
        edges.append(WitnessEdge(a, node, kind, frozen[ci] if ci >= 0 else None))  # type: ignore[arg-type]
        node, step = a, prev[a]
    return Witness(tuple(reversed(edges)))
