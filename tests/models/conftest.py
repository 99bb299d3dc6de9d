"""Hypothesis strategies for random DAGs and chain graphs, shared by the model tests."""

from __future__ import annotations

from hypothesis import strategies as st

from models.chain_graph import ChainGraph


@st.composite
def chain_graphs(draw, min_nodes: int = 2, max_nodes: int = 7, dag: bool = False) -> ChainGraph:
    """A random chain graph: nodes are put in ordered blocks; arrows go from an earlier block
    to a later one, lines stay inside a block, so there is never a partially directed cycle."""
    n = draw(st.integers(min_nodes, max_nodes))
    nodes = [f"v{i}" for i in range(n)]
    blocks = list(range(n)) if dag else draw(st.lists(st.integers(0, n - 1), min_size=n, max_size=n))
    directed, undirected = [], []
    for i in range(n):
        for j in range(i + 1, n):
            bi, bj = blocks[i], blocks[j]
            if not draw(st.booleans()):
                continue
            if bi == bj:
                undirected.append((nodes[i], nodes[j]))
            elif bi < bj:
                directed.append((nodes[i], nodes[j]))
            else:
                directed.append((nodes[j], nodes[i]))
    return ChainGraph(nodes=nodes, directed=directed, undirected=undirected)


@st.composite
def queries(draw, g: ChainGraph):
    """Disjoint (X, Y, Z) with X and Y non-empty."""
    nodes = list(g.nodes)
    labels = draw(st.lists(st.sampled_from("xyzn"), min_size=len(nodes), max_size=len(nodes)))
    if "x" not in labels:
        labels[0] = "x"
    if "y" not in labels:
        i = max(i for i, lab in enumerate(labels) if lab != "x" or labels.count("x") > 1)
        labels[i] = "y"
    x, y, z = ([n for n, lab in zip(nodes, labels, strict=True) if lab == c] for c in "xyz")
    return x, y, z
