"""Drawing chain graphs with matplotlib: slices as columns, variables and plate members as rows.

Node shapes follow the thesis's figures: circles for hidden states, squares for
observations, diamonds for inputs (environmental objects). Arrows are drawn with heads,
lines without.
"""

from __future__ import annotations

from typing import Any

import networkx as nx

from models.chain_graph import ChainGraph

__all__ = ["draw_chain_graph", "layout"]

_SHAPES = {"hidden": "o", "observed": "s", "input": "D"}
_OFFSETS = {"hidden": 0.0, "observed": 0.3, "input": -0.3}  # within a slice's column
_COLOURS = {"hidden": "#9ecae1", "observed": "#a1d99b", "input": "#fcae91"}


def layout(g: ChainGraph) -> dict[str, tuple[float, float]]:
    """Positions: ``time`` attribute as the column, (variable, member) as the row, when the
    nodes carry them (an unrolled DBN); otherwise layers of the chain-component order."""
    attrs = {n: g.attributes(n) for n in g.nodes}
    if any(a.get("time") is not None for a in attrs.values()):
        variables: dict[str, int] = {}
        for n in g.nodes:
            variables.setdefault(attrs[n].get("variable", n), len(variables))
        keys = sorted(
            {(m if (m := attrs[n].get("member")) is not None else 0, variables[attrs[n].get("variable", n)]) for n in g.nodes}
        )
        row = {k: i for i, k in enumerate(keys)}  # plate members as row bands, variables inside
        pos = {}
        for n in g.nodes:
            a = attrs[n]
            t = a.get("time")
            x = (float(t) if t is not None else -1.0) + _OFFSETS.get(a.get("role", "hidden"), 0.0)
            m = a.get("member")
            pos[n] = (x, -float(row[(m if m is not None else 0, variables[a.get("variable", n)])]))
        return pos
    level: dict[str, int] = {}
    for comp in g.chain_components():
        depth = max((level[p] + 1 for n in comp for p in g.parents(n) if p in level), default=0)
        for n in comp:
            level[n] = depth
    nxg = nx.Graph()
    for n in g.nodes:
        nxg.add_node(n, layer=level[n])
    return {n: (float(x), float(y)) for n, (x, y) in nx.multipartite_layout(nxg, subset_key="layer").items()}


def draw_chain_graph(g: ChainGraph, ax: Any = None, title: str | None = None, node_size: int = 700) -> Any:
    """Draw ``g`` on ``ax`` (a new figure when None) and return the axes."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(2 + 1.6 * _columns(g), 1 + 0.7 * _rows(g)))
    pos = layout(g)
    nxg = nx.DiGraph()
    nxg.add_nodes_from(g.nodes)
    for role, shape in _SHAPES.items():
        members = [n for n in g.nodes if g.attributes(n).get("role", "hidden") == role]
        if members:
            nx.draw_networkx_nodes(
                nxg, pos, nodelist=members, node_shape=shape, node_color=_COLOURS[role],
                edgecolors="black", node_size=node_size, ax=ax, label=role,
            )
    same_column = [e for e in g.directed_edges if pos[e[0]][0] == pos[e[1]][0]]
    other = [e for e in g.directed_edges if pos[e[0]][0] != pos[e[1]][0]]
    kw = dict(ax=ax, node_size=node_size, arrowsize=12)
    nx.draw_networkx_edges(nxg, pos, edgelist=other, arrows=True, **kw)
    nx.draw_networkx_edges(nxg, pos, edgelist=same_column, arrows=True, connectionstyle="arc3,rad=0.25", **kw)
    nx.draw_networkx_edges(
        nxg, pos, edgelist=list(g.undirected_edges), arrows=True, arrowstyle="-", edge_color="#3182bd", width=2, **kw
    )
    nx.draw_networkx_labels(nxg, pos, font_size=7, ax=ax)
    if title:
        ax.set_title(title)
    ax.set_axis_off()
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, markerscale=0.5, frameon=False)
    return ax


def _columns(g: ChainGraph) -> int:
    return len({g.attributes(n).get("time") for n in g.nodes}) or 1


def _rows(g: ChainGraph) -> int:
    return len({(g.attributes(n).get("variable", n), g.attributes(n).get("member")) for n in g.nodes}) or 1
