import pytest

from models import DBN, ChainGraph, ModelSpecError, PartiallyDirectedCycleError, UnknownNodeError, coverage
from models.errors import ClaimError, ClaimSyntaxError


def snake(L=3):
    dbn = DBN(plates={"l": L}, roles={"q": "observed", "o": "input"}, name="snake")
    return dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]", "x[t,l] -- x[t,l+1]", "o[t] -> x[t+1,l]")


def test_unroll_counts_and_names():
    g = snake(L=4).unroll(5)
    assert len(g.nodes) == 5 * (4 + 4 + 1)
    assert len(g.directed_edges) == 4 * 4 + 5 * 4 + 4 * 4  # dynamics, observations, inputs
    assert len(g.undirected_edges) == 5 * 3
    assert "x[3,2]" in g and "o[4]" in g
    assert g.attributes("x[3,2]") == {"variable": "x", "time": 3, "member": 2, "plate": "l", "role": "hidden"}
    assert g.attributes("q[0,1]")["role"] == "observed"


def test_plate_alignment_and_boundaries():
    g = snake(L=3).unroll(2)
    assert g.neighbours("x[0,1]") == ("x[0,2]",)  # l+1 beyond the last member drops out
    assert set(g.neighbours("x[0,2]")) == {"x[0,1]", "x[0,3]"}
    assert g.parents("x[0,1]") == ()  # slice 0 has no parents
    assert g.children("o[1]") == ()  # o[t] -> x[t+1]: nothing after the last slice
    assert set(g.children("o[0]")) == {"x[1,1]", "x[1,2]", "x[1,3]"}  # every member


def test_plated_variable_without_index_means_every_member():
    dbn = DBN(plates={"l": 2}).add("x[t,l] -- x[t,l+1]", "x[t] -> x[t+1]")
    g = dbn.unroll(2)
    assert set(g.parents("x[1,1]")) == {"x[0,1]", "x[0,2]"}


def test_offsets_in_time_and_plate():
    dbn = DBN(plates={"l": 3}).add("x[t,l] -> x[t+2,l+1]")
    g = dbn.unroll(4)
    assert g.parents("x[2,2]") == ("x[0,1]",)
    assert g.parents("x[2,1]") == ()
    assert g.parents("x[3,3]") == ("x[1,2]",)


def test_literal_indices_and_two_plates():
    dbn = DBN(plates={"l": 3, "k": 2})
    dbn.declare("o", plate="k")
    dbn.add("o[t,2] -> x[t,l]", "o[t,1] -- o[t,2]")
    g = dbn.unroll(1)
    assert set(g.children("o[0,2]")) == {"x[0,1]", "x[0,2]", "x[0,3]"}
    assert g.children("o[0,1]") == ()


def test_static_nodes():
    g = DBN().add("theta -> x[t]", "x[t] -> x[t+1]").unroll(3)
    assert g.children("theta") == ("x[0]", "x[1]", "x[2]")


def test_backwards_edges_and_claims_on_them():
    dbn = DBN(name="cenbc").add("X[t] -> X[t+1]", "X[t] -> Q[t]", "X[t] -> O[t]", "X[t+1] -> O[t]")
    assert dbn.unroll(2).parents("O[0]") == ("X[0]", "X[1]")
    r = dbn.check("p(O[t] | O[0:t-1], X[0:t+1], Q[1:t]) = p(O[t] | X[t+1], X[t])")
    assert r.holds and len(r.instances) == 6


def test_check_reports_for_which_t_it_fails():
    dbn = DBN().add("x[t] -> x[t+1]", "x[t] -> q[t]", "x[3] -> q[5]")
    r = dbn.check("p(q[t] | x[0:t]) = p(q[t] | x[t])", times=range(1, 7))
    assert not r.holds
    assert r.failing == ({"t": 5},)
    assert "fails for t = 5" in str(r)
    assert r.witness.path == ("q[5]", "x[3]")


def test_symbolic_plate_indices_are_checked_for_every_member():
    r = snake().check("p(q[t,l] | x[t], q[t,1:l-1]) = p(q[t,l] | x[t,l])", times=[2])
    assert r.holds and [dict(i.bindings) for i in r.instances] == [{"t": 2, "l": l} for l in (1, 2, 3)]
    r = snake().check("x[t+1,l] _||_ x[t,l+1] | x[t,l]", times=[1], members={"l": [1]})
    assert not r.holds and [dict(b) for b in r.failing] == [{"t": 1, "l": 1}]


@pytest.mark.parametrize(
    "edge, message",
    [
        ("x[s] -> y[t]", "only t is a time symbol"),
        ("x[t,k] -> y[t]", "'k' is not a plate"),
        ("x[t,l,1] -> y[t]", "at most one plate index"),
        ("x[t:t+1] -> y[t]", "one slice"),
        ("x[t,l:l+1] -> y[t]", "cannot be a range"),
        ("x[t,7] -> y[t]", "members 1..3"),
        ("x[t] -> x[t]", "joins x\\[0\\] to itself"),
    ],
)
def test_template_errors(edge, message):
    with pytest.raises(ModelSpecError, match=message):
        DBN(plates={"l": 3}).add(edge)


def test_other_declaration_errors():
    with pytest.raises(ModelSpecError, match="positive size"):
        DBN(plates={"l": 0})
    with pytest.raises(ModelSpecError, match="role of 'q'"):
        DBN(roles={"q": "seen"})
    with pytest.raises(ModelSpecError, match="no edge or declaration"):
        DBN(roles={"q": "observed"}).add("x[t] -> x[t+1]").unroll(2)
    with pytest.raises(ModelSpecError, match="static node"):
        DBN().add("x -> y[t]", "x[t] -> y[t]")
    with pytest.raises(ModelSpecError, match="which plate"):
        DBN(plates={"l": 2, "k": 2}).add("x[t,1] -> y[t]")
    with pytest.raises(ClaimSyntaxError):
        DBN().add("x[t] -> ")
    with pytest.raises(ModelSpecError, match="positive number of slices"):
        DBN().add("x[t] -> x[t+1]").unroll(0)


def test_a_cycle_across_slices_is_named_and_the_add_rolled_back():
    dbn = DBN().add("x[t] -> y[t+1]")
    with pytest.raises(PartiallyDirectedCycleError, match="cycle") as err:
        dbn.add("y[t+1] -- z[t+1]", "z[t+1] -> x[t]")
    assert any("unrolled" in n for n in err.value.__notes__)
    assert dbn.edges == ("x[t] -> y[t+1]",)
    assert set(dbn.variables) == {"x", "y"}


def test_unknown_symbols_in_claims_are_errors():
    with pytest.raises(ClaimError, match="unknown index symbol k"):
        snake().check("x[t,k] _||_ x[0]")
    with pytest.raises(UnknownNodeError, match="no variable 'z'"):
        snake().check("z[t] _||_ x[0]")


def test_cluster_fig_4_2a():
    c = snake().cluster({"X": "x[t]", "Q": "q[t]"})
    g = c.unroll(3)
    assert set(g.nodes) == {f"{v}[{t}]" for v in ("X", "Q", "o") for t in range(3)}
    assert set(g.directed_edges) == {("X[0]", "X[1]"), ("X[1]", "X[2]"), ("o[0]", "X[1]"), ("o[1]", "X[2]")} | {
        (f"X[{t}]", f"Q[{t}]") for t in range(3)
    }
    assert g.undirected_edges == ()
    assert g.attributes("Q[1]")["role"] == "observed"
    assert c.check("p(X[t+1] | X[0:t], o[0:t-1]) = p(X[t+1] | X[t])")


def test_cluster_errors():
    with pytest.raises(ModelSpecError, match="two clusters"):
        snake().cluster({"A": "x[t,1:2]", "B": "x[t,2:3]"}).unroll(2)
    with pytest.raises(ModelSpecError, match="only t may be symbolic"):
        snake().cluster({"A": "x[t,l]"})
    with pytest.raises(ModelSpecError, match="cluster A"):
        snake().cluster({"A": "w[t]"})


def test_cluster_that_creates_a_cycle_is_named():
    dbn = DBN().add("a[t] -> b[t]", "b[t] -> c[t]")
    with pytest.raises(PartiallyDirectedCycleError) as err:
        dbn.cluster({"AC": "a[t], c[t]"}).unroll(1)
    assert any("clustering" in n for n in err.value.__notes__)


def test_decompose_per_link_fig_5_2():
    d = snake().decompose()
    g = d.unroll(2, l=2)
    assert set(g.children("x[0,2]")) == {"x[1,2]", "q[0,2]", "x[0,1]", "x[0,3]"}  # lines became arrows
    assert g.children("x[0,1]") == ("q[0,1]",)  # neighbour's observation kept
    assert "x[1,1]" in g and g.parents("x[1,1]") == ("x[1,2]",)  # neighbour's dynamics dropped
    assert g.undirected_edges == ()
    with pytest.raises(ModelSpecError, match="needs l="):
        d.unroll(2)
    with pytest.raises(ModelSpecError, match="outside 1..3"):
        d.unroll(2, l=4)
    full = snake().unroll(3)
    assert coverage(full, [d.unroll(3, l=i) for i in (1, 2, 3)]).complete
    assert not coverage(full, [d.unroll(3, l=1)]).complete


def test_restrict():
    r = snake().restrict(["x", "q"])
    g = r.unroll(2)
    assert "o[0]" not in g and g.parents("x[1,1]") == ("x[0,1]",)
    with pytest.raises(ModelSpecError, match="unknown variable w"):
        snake().restrict(["w"])


def test_draw_and_networkx():
    import matplotlib

    matplotlib.use("Agg")
    ax = snake().draw(T=2)
    assert ax.get_title() == "snake"
    ax = snake().decompose().draw(T=2, l=1)
    d = snake().to_networkx(2)
    assert d.number_of_edges() == len(snake().unroll(2).directed_edges) + 2 * len(snake().unroll(2).undirected_edges)
    ChainGraph(directed=[("a", "b")], undirected=[("b", "c")]).draw()
    import matplotlib.pyplot as plt

    plt.close("all")
    assert ax is not None
