"""Separation against exact answers: networkx's d-separation on DAGs, brute-force numeric
independence on chain graphs (a random positive distribution that factorizes in the LWF way)."""

import itertools

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models import ChainGraph, OverlappingSetsError, UnknownNodeError, moral_graph, separated, witness
from models.separation import anterior_set
from tests.models.conftest import chain_graphs, queries


@given(st.data())
def test_separated_equals_networkx_d_separation_on_dags(data):
    g = data.draw(chain_graphs(dag=True, max_nodes=10))
    x, y, z = data.draw(queries(g))
    assert separated(g, x, y, z) == nx.is_d_separator(g.to_networkx(), set(x), set(y), set(z))


def _check_witness(g, x, y, z, w):
    """A witness is a path from X to Y avoiding Z in the moral graph of the anterior set."""
    an = anterior_set(g, [*x, *y, *z])
    m = moral_graph(g.subgraph(an))
    path = w.path
    assert path[0] in x and path[-1] in y
    assert not set(path) & set(z)
    assert set(path) <= an
    for e in w.edges:
        assert m.has_edge(e.a, e.b)
        if e.kind == "->":
            assert e.b in g.children(e.a)
        elif e.kind == "<-":
            assert e.a in g.children(e.b)
        elif e.kind == "--":
            assert e.b in g.neighbours(e.a)
        else:
            assert e.via is not None and e.a in {p for n in e.via for p in g.parents(n)}
            assert e.b in {p for n in e.via for p in g.parents(n)}


@given(st.data())
def test_witness_exists_exactly_when_not_separated(data):
    g = data.draw(chain_graphs(max_nodes=8))
    x, y, z = data.draw(queries(g))
    w = witness(g, x, y, z)
    assert (w is None) == separated(g, x, y, z)
    if w is not None:
        _check_witness(g, x, y, z, w)


# ---------------------------------------------------------------- brute force on chain graphs
def _lwf_joint(g: ChainGraph, rng: np.random.Generator) -> np.ndarray:
    """p(x) = prod over chain components tau of p(x_tau | x_pa(tau)), each conditional a
    normalised product of random pairwise potentials on the lines inside tau, the arrows into
    tau and a unary term: a positive distribution that factorizes over g (LWF)."""
    n = len(g.nodes)
    axis = {v: i for i, v in enumerate(g.nodes)}
    logp = np.zeros((2,) * n)

    def table(*vs):
        shape = [1] * n
        for v in vs:
            shape[axis[v]] = 2
        return rng.uniform(-1.5, 1.5, size=[2] * len(vs)).reshape(shape)

    for comp in g.chain_components():
        f = np.zeros((1,) * n)
        for v in comp:
            f = f + table(v)
            for p in g.parents(v):
                f = f + table(p, v)
        for a, b in g.undirected_edges:
            if a in comp:
                f = f + table(a, b)
        f = np.broadcast_to(f, logp.shape)
        tau_axes = tuple(axis[v] for v in comp)
        logz = np.log(np.exp(f).sum(axis=tau_axes, keepdims=True))
        logp = logp + (f - logz)
    p = np.exp(logp)
    assert np.isclose(p.sum(), 1.0)
    return p


def _dependence(p: np.ndarray, axis: dict, x, y, z) -> float:
    """max |p(x,y,z) p(z) - p(x,z) p(y,z)| over all values."""
    keep = [axis[v] for v in (*x, *y, *z)]
    drop = tuple(i for i in range(p.ndim) if i not in keep)
    m = p.sum(axis=drop) if drop else p
    order = [sorted(keep).index(axis[v]) for v in (*x, *y, *z)]
    m = np.transpose(m, order).reshape(2 ** len(x), 2 ** len(y), 2 ** len(z))
    pz = m.sum(axis=(0, 1))
    pxz = m.sum(axis=1)
    pyz = m.sum(axis=0)
    return float(np.abs(m * pz[None, None, :] - pxz[:, None, :] * pyz[None, :, :]).max())


@settings(max_examples=120)
@given(st.data(), st.integers(0, 2**32 - 1))
def test_separated_equals_brute_force_independence_on_chain_graphs(data, seed):
    g = data.draw(chain_graphs(min_nodes=3, max_nodes=7))
    x, y, z = data.draw(queries(g))
    p = _lwf_joint(g, np.random.default_rng(seed))
    dep = _dependence(p, {v: i for i, v in enumerate(g.nodes)}, x, y, z)
    if separated(g, x, y, z):
        assert dep < 1e-12
    else:
        assert dep > 1e-9, f"{x} _||_ {y} | {z} is not separated but numerically independent"


def test_brute_force_sees_the_chain_graph_marriage():
    # p -> a -- b <- q: p, q marginally independent, dependent given a (LWF, not a DAG).
    g = ChainGraph(directed=[("p", "a"), ("q", "b")], undirected=[("a", "b")])
    p = _lwf_joint(g, np.random.default_rng(0))
    axis = {v: i for i, v in enumerate(g.nodes)}
    assert separated(g, "p", "q") and _dependence(p, axis, ["p"], ["q"], []) < 1e-12
    assert not separated(g, "p", "q", "a") and _dependence(p, axis, ["p"], ["q"], ["a"]) > 1e-6
    assert witness(g, "p", "q", "a").married_edges


def test_overlapping_and_unknown_sets_are_errors():
    g = ChainGraph(directed=[("a", "b"), ("b", "c")])
    with pytest.raises(OverlappingSetsError, match="X and Z .* b"):
        separated(g, ["a", "b"], "c", "b")
    with pytest.raises(OverlappingSetsError, match="X and Y"):
        witness(g, "a", ["a", "c"])
    with pytest.raises(UnknownNodeError, match="'d'"):
        separated(g, "a", "d")


def test_node_or_set_arguments_and_empty_sets():
    g = ChainGraph(directed=[("a", "b"), ("b", "c")])
    assert separated(g, "a", "c", "b") == separated(g, {"a"}, ["c"], ("b",))
    assert separated(g, [], "c")
    assert witness(g, "a", []) is None


def test_witness_prefers_real_edges_and_reports_marriages():
    g = ChainGraph(directed=[("a", "c"), ("b", "c"), ("c", "d")])
    w = witness(g, "a", "b", "d")  # the graph's own edges connect: that path, not the marriage
    assert w.path == ("a", "c", "b") and not w.married_edges
    w = witness(g, "a", "b", "c")  # only the marriage connects
    assert w.path == ("a", "b") and w.married_edges[0].via == frozenset({"c"})
    assert "married" in str(w)
    assert str(witness(g, "a", "d")) == "a -> c -> d"


def test_exhaustive_small_dags_match_networkx():
    # Every DAG on 4 labelled nodes with a fixed order, every query with |X|=|Y|=1.
    nodes = ["a", "b", "c", "d"]
    pairs = list(itertools.combinations(nodes, 2))
    for mask in range(2 ** len(pairs)):
        edges = [e for i, e in enumerate(pairs) if mask >> i & 1]
        g = ChainGraph(nodes=nodes, directed=edges)
        d = g.to_networkx()
        for x, y in itertools.combinations(nodes, 2):
            rest = [n for n in nodes if n not in (x, y)]
            for k in range(len(rest) + 1):
                for z in itertools.combinations(rest, k):
                    assert separated(g, x, y, z) == nx.is_d_separator(d, {x}, {y}, set(z))
