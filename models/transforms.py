"""Graph transforms the thesis uses: clustering (Fig. 4.2a), per-link decomposition
(Figs. 5.2, 7.2b) and restriction to a sub-model (Figs. 6.2, 7.4).

>>> from models.chain_graph import ChainGraph
>>> g = ChainGraph(directed=[("o1", "x1"), ("o2", "x2")], undirected=[("x1", "x2")])
>>> c = cluster(g, {"O": ["o1", "o2"], "X": ["x1", "x2"]})
>>> c.directed_edges, c.undirected_edges
((('O', 'X'),), ())
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass

from models.chain_graph import ChainGraph
from models.errors import GraphError, ModelSpecError
from models.separation import as_node_set

__all__ = ["cluster", "decompose_link", "DecompositionCoverage", "coverage"]


def cluster(
    g: ChainGraph,
    groups: Mapping[str, Iterable[str]],
    attributes: Mapping[str, Mapping[str, Hashable]] | None = None,
) -> ChainGraph:
    """Merge each group of nodes into one node named by its key (Fig. 4.2a).

    Edges inside a group disappear; edges between groups (or a group and a kept node) are
    merged. A node may belong to one group only; a merge that creates a partially directed
    cycle or joins two nodes by both an arrow and a line raises, naming them.
    """
    owner: dict[str, str] = {}
    for name, members in groups.items():
        for n in as_node_set(g, members, name):
            if n in owner:
                raise ModelSpecError(f"{n} is in two clusters: {owner[n]} and {name}")
            owner[n] = name
        if name in g and name not in owner:
            raise ModelSpecError(f"cluster name {name!r} is already a node of the graph")

    def rep(n: str) -> str:
        return owner.get(n, n)

    nodes: dict[str, None] = {}
    for n in g.nodes:
        nodes[rep(n)] = None
    directed = {(rep(a), rep(b)) for a, b in g.directed_edges if rep(a) != rep(b)}
    undirected = {
        frozenset((rep(a), rep(b))) for a, b in g.undirected_edges if rep(a) != rep(b)
    }
    attrs: dict[str, dict[str, Hashable]] = {n: g.attributes(n) for n in g.nodes if n not in owner}
    for name in groups:
        if name in nodes:
            attrs[name] = dict((attributes or {}).get(name, {}))
    rank = {n: i for i, n in enumerate(nodes)}
    key = lambda e: (rank[e[0]], rank[e[1]])  # noqa: E731
    try:
        return ChainGraph(
            nodes=list(nodes),
            directed=sorted(directed, key=key),
            undirected=sorted((tuple(sorted(e, key=rank.__getitem__)) for e in undirected), key=key),
            attributes=attrs,
        )
    except GraphError as err:
        err.add_note(f"while clustering {', '.join(groups)}")
        raise


def decompose_link(g: ChainGraph, link: int, plate: str = "l") -> ChainGraph:
    """The model of one link (Figs. 5.2 and 7.2b), from an unrolled DBN.

    Keeps every node of link ``link``, every node on no plate (shared inputs such as ``o[t]``)
    and every edge touching a node of the link or joining two shared nodes; each line to a
    neighbouring link ``j`` becomes the arrow ``x^i -> x^j`` (the inter-link likelihood
    ``p(x^j | x^i)`` of (5.9)), and the neighbour's observations of that node (children with
    role ``observed``, e.g. ``q^j``) are kept with their arrows, as (5.8)-(5.9) and (7.8)-(7.9)
    use ``p(q^j | x^j)``. Nodes of other links reached by no such edge are dropped.

    Nodes must carry the attributes that :meth:`models.dbn.DBN.unroll` sets (``plate``,
    ``member``, ``role``).
    """
    own = [n for n in g.nodes if g.attributes(n).get("plate") == plate and g.attributes(n).get("member") == link]
    if not own:
        members = sorted({a["member"] for n in g.nodes if (a := g.attributes(n)).get("plate") == plate})
        raise ModelSpecError(
            f"no node of link {link} on plate {plate!r} (members: {members or 'none'})"
        )
    own_set = set(own)
    shared = {n for n in g.nodes if g.attributes(n).get("plate") is None}
    keep: dict[str, None] = dict.fromkeys(own)
    keep.update(dict.fromkeys(n for n in g.nodes if n in shared))
    own_or_shared = own_set | shared
    directed: dict[tuple[str, str], None] = {}
    undirected: dict[tuple[str, str], None] = {}
    for a, b in g.directed_edges:
        if a in own_set or b in own_set or (a in shared and b in shared):
            keep.setdefault(a)
            keep.setdefault(b)
            directed[(a, b)] = None
    neighbour_ends: list[str] = []
    for a, b in g.undirected_edges:
        if a in own_or_shared and b in own_or_shared:
            undirected[(a, b)] = None  # inside the link, or between the link and shared nodes
        elif a in own_set or b in own_set:
            mine, other = (a, b) if a in own_set else (b, a)
            keep.setdefault(other)
            directed[(mine, other)] = None
            neighbour_ends.append(other)
    for n in neighbour_ends:
        for c in g.children(n):
            if g.attributes(c).get("role") == "observed":
                keep.setdefault(c)
                directed[(n, c)] = None
    rank = {n: i for i, n in enumerate(g.nodes)}
    nodes = sorted(keep, key=rank.__getitem__)
    return ChainGraph(
        nodes=nodes,
        directed=list(directed),
        undirected=list(undirected),
        attributes={n: g.attributes(n) for n in nodes},
    )


@dataclass(frozen=True)
class DecompositionCoverage:
    """What of a full graph its parts keep; a line counts as kept if kept as a line or as an
    arrow either way (a graphical decomposition may split a line into arrows)."""

    missing_nodes: tuple[str, ...]
    missing_directed: tuple[tuple[str, str], ...]
    missing_undirected: tuple[tuple[str, str], ...]

    @property
    def complete(self) -> bool:
        return not (self.missing_nodes or self.missing_directed or self.missing_undirected)

    def __str__(self) -> str:
        if self.complete:
            return "every node and edge kept"
        parts = []
        if self.missing_nodes:
            parts.append("nodes " + ", ".join(self.missing_nodes))
        if self.missing_directed:
            parts.append("arrows " + ", ".join(f"{a} -> {b}" for a, b in self.missing_directed))
        if self.missing_undirected:
            parts.append("lines " + ", ".join(f"{a} -- {b}" for a, b in self.missing_undirected))
        return "lost " + "; ".join(parts)


def coverage(full: ChainGraph, parts: Sequence[ChainGraph]) -> DecompositionCoverage:
    """Which nodes and edges of ``full`` appear in none of ``parts``.

    >>> from models.chain_graph import ChainGraph
    >>> full = ChainGraph(directed=[("a", "b"), ("b", "c")])
    >>> print(coverage(full, [ChainGraph(directed=[("a", "b")])]))
    lost nodes c; arrows b -> c
    """
    nodes = set().union(*(set(p.nodes) for p in parts)) if parts else set()
    arrows = set().union(*(set(p.directed_edges) for p in parts)) if parts else set()
    lines = set().union(*({frozenset(e) for e in p.undirected_edges} for p in parts)) if parts else set()
    return DecompositionCoverage(
        tuple(n for n in full.nodes if n not in nodes),
        tuple(e for e in full.directed_edges if e not in arrows),
        tuple(
            (a, b)
            for a, b in full.undirected_edges
            if frozenset((a, b)) not in lines and (a, b) not in arrows and (b, a) not in arrows
        ),
    )
