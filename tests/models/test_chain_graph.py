import networkx as nx
import pytest
from hypothesis import given

from models import (
    ChainGraph,
    ConflictingEdgeError,
    PartiallyDirectedCycleError,
    SelfLoopError,
    UnknownNodeError,
    anterior_set,
    moral_graph,
    parents,
    wermuth_configurations,
)
from tests.models.conftest import chain_graphs


def test_structure_accessors():
    g = ChainGraph(directed=[("a", "b"), ("c", "b")], undirected=[("b", "d")])
    assert g.nodes == ("a", "b", "c", "d")
    assert set(g.directed_edges) == {("a", "b"), ("c", "b")}
    assert g.undirected_edges == (("b", "d"),)
    assert g.parents("b") == ("a", "c")
    assert g.children("a") == ("b",)
    assert g.neighbours("d") == ("b",)
    assert g.adjacent("a", "b") and not g.adjacent("a", "c")
    assert not g.is_dag
    assert ChainGraph(directed=[("a", "b")]).is_dag


def test_self_loops_are_rejected():
    with pytest.raises(SelfLoopError, match="a -> a"):
        ChainGraph(directed=[("a", "a")])
    with pytest.raises(SelfLoopError, match="b -- b"):
        ChainGraph(undirected=[("b", "b")])


def test_edge_both_directed_and_undirected_is_rejected():
    with pytest.raises(ConflictingEdgeError, match="a -> b") as err:
        ChainGraph(directed=[("a", "b")], undirected=[("b", "a")])
    assert "b -- a" in str(err.value)


def test_partially_directed_cycle_names_the_cycle():
    with pytest.raises(PartiallyDirectedCycleError) as err:
        ChainGraph(directed=[("a", "b"), ("c", "a")], undirected=[("b", "c")])
    assert err.value.cycle[0] == err.value.cycle[-1]
    assert set(err.value.cycle) == {"a", "b", "c"}
    assert "c -> a -> b -- c" in str(err.value)


def test_directed_cycle_across_components_is_named():
    with pytest.raises(PartiallyDirectedCycleError, match="->") as err:
        ChainGraph(directed=[("a", "b"), ("c", "d"), ("e", "a")], undirected=[("b", "c"), ("d", "e")])
    assert set(err.value.cycle) == {"a", "b", "c", "d", "e"}


def test_a_two_cycle_is_a_partially_directed_cycle():
    with pytest.raises(PartiallyDirectedCycleError, match=r"(a -> b -> a|b -> a -> b)"):
        ChainGraph(directed=[("a", "b"), ("b", "a")])


def test_unknown_nodes_are_named():
    with pytest.raises(UnknownNodeError, match="'z'"):
        ChainGraph(nodes=["a", "b"], directed=[("a", "z")])
    g = ChainGraph(directed=[("x1", "x2")])
    with pytest.raises(UnknownNodeError, match="did you mean x1"):
        g.parents("x11")
    with pytest.raises(TypeError):
        ChainGraph(directed=[(1, 2)])


def test_components_are_in_topological_order():
    g = ChainGraph(directed=[("c", "a"), ("a", "d")], undirected=[("a", "b")])
    comps = g.chain_components()
    assert comps == [frozenset({"c"}), frozenset({"a", "b"}), frozenset({"d"})]


def test_parents_and_anterior_set():
    g = ChainGraph(directed=[("p", "a"), ("q", "b"), ("b", "z")], undirected=[("a", "b")])
    assert parents(g, ["a", "b"]) == {"p", "q"}
    assert anterior_set(g, "a") == {"a", "b", "p", "q"}
    assert anterior_set(g, "z") == {"z", "b", "a", "p", "q"}


def test_chain_graph_moralization_marries_parents_of_the_component():
    # p -> a -- b <- q: p and q share the component {a, b}, so they are married.
    g = ChainGraph(directed=[("p", "a"), ("q", "b")], undirected=[("a", "b")])
    m = moral_graph(g)
    assert m.edges["p", "q"]["kind"] == "married"
    assert m.edges["p", "q"]["via"] == frozenset({"a", "b"})
    assert m.edges["a", "b"]["kind"] == "undirected"
    assert m.edges["p", "a"]["kind"] == "directed"
    assert m.number_of_edges() == 4


@given(chain_graphs(dag=True, max_nodes=9))
def test_moral_graph_equals_networkx_on_dags(g):
    ours = moral_graph(g)
    theirs = nx.moral_graph(g.to_networkx())
    assert {frozenset(e) for e in ours.edges} == {frozenset(e) for e in theirs.edges}


@given(chain_graphs())
def test_to_networkx_round_trip(g):
    d = g.to_networkx()
    directed = [(a, b) for a, b, k in d.edges(data="kind") if k == "directed"]
    undirected = [(a, b) for a, b, k in d.edges(data="kind") if k == "undirected"]
    assert ChainGraph(nodes=list(d.nodes), directed=directed, undirected=undirected) == g


def test_wermuth_configurations_fig_1_4():
    # Fig. 1.4: a -> b <- c with a, c not adjacent; also the flag a -> b -- c.
    g = ChainGraph(directed=[("a", "b"), ("c", "b"), ("a", "c")])
    assert wermuth_configurations(g) == []  # a and c are adjacent
    g = ChainGraph(directed=[("a", "b"), ("c", "b")])
    (w,) = wermuth_configurations(g)
    assert (w.a, w.b, w.c, w.kind) == ("a", "b", "c", "a -> b <- c")
    g = ChainGraph(directed=[("a", "b")], undirected=[("b", "c")])
    assert [str(w) for w in g.wermuth_configurations()] == ["a -> b -- c"]


def test_subgraph():
    g = ChainGraph(directed=[("a", "b"), ("b", "c")], undirected=[("c", "d")])
    s = g.subgraph(["b", "c", "d"])
    assert s.directed_edges == (("b", "c"),) and s.undirected_edges == (("c", "d"),)
