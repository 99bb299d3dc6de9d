"""Derivations checked step by step (the numeric method): textbook derivations hold, and each
mutation of them fails with a counterexample that names an assignment and the two values."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models import DBN
from models.chain_graph import ChainGraph
from models.derivation import MAX_VARIABLES, check_derivation, parse_derivation
from models.errors import ClaimError, ClaimSyntaxError


def random_chain_graph(data, most: int = 7, components: int = 4) -> ChainGraph:
    """A random chain graph: nodes v0.. in ordered chain components, arrows only from earlier
    components to later ones, lines only inside a component (so never a partially directed cycle)."""
    n = data.draw(st.integers(3, most))
    comp = data.draw(st.lists(st.integers(0, components - 1), min_size=n, max_size=n))
    names = [f"v{i}" for i in range(n)]
    directed = [(names[i], names[j]) for i in range(n) for j in range(n) if comp[i] < comp[j] and data.draw(st.booleans())]
    undirected = [(names[i], names[j]) for i in range(n) for j in range(i + 1, n) if comp[i] == comp[j] and data.draw(st.booleans())]
    return ChainGraph(nodes=names, directed=directed, undirected=undirected)


def hmm() -> DBN:
    return DBN(roles={"y": "observed"}, name="HMM").add("x[t] -> x[t+1]", "x[t] -> y[t]")


FORWARD = """
  p(x[t+1] | y[0:t+1])
  ∝_{x[t+1]} p(y[t+1] | x[t+1]) p(x[t+1] | y[0:t])                             # Bayes' rule
  = p(y[t+1] | x[t+1]) sum_{x[t]} (p(x[t+1] | x[t]) p(x[t] | y[0:t]))         # marginalisation, Markov
"""


def test_the_hmm_forward_recursion_holds():
    r = check_derivation(hmm(), FORWARD, t=2)
    assert r.holds and len(r.steps) == 2 and r.variables == 8


@pytest.mark.parametrize("mutation, what", [
    ("p(x[t] | y[0:t])", "p(x[t] | y[0:t-1])"),               # a conditioning variable dropped
    ("p(x[t+1] | x[t])", "p(x[t+1] | x[t-1])"),               # a time index shifted
    ("p(y[t+1] | x[t+1]) sum", "p(y[t+1] | x[t+1]) p(y[t+1] | x[t+1]) sum"),  # a factor duplicated
])
def test_each_mutation_of_the_forward_recursion_fails_with_a_counterexample(mutation, what):
    r = check_derivation(hmm(), FORWARD.replace(mutation, what), t=2)
    assert not r.holds
    bad = next(s for s in r.steps if not s.holds)
    assert bad.counterexample and bad.values and bad.values[0] != pytest.approx(bad.values[1])
    assert "fails at" in str(bad)


def test_bayes_rule_holds_and_the_swapped_quotient_fails():
    bayes = "p(x[t] | y[t])\n= p(y[t] | x[t]) p(x[t]) / p(y[t])"
    assert check_derivation(hmm(), bayes, t=1).holds
    swapped = "p(x[t] | y[t])\n= p(y[t]) / (p(y[t] | x[t]) p(x[t]))"
    assert not check_derivation(hmm(), swapped, t=1).holds


def test_the_particle_filter_weight_recursion_holds_and_its_mutation_fails():
    pf = """
      p(x[0:t+1] | y[0:t+1])
      ∝_{x[0:t+1]} p(x[0:t] | y[0:t]) p(x[t+1] | x[t]) p(y[t+1] | x[t+1])
    """
    assert check_derivation(hmm(), pf, t=2).holds
    assert not check_derivation(hmm(), pf.replace("p(y[t+1] | x[t+1])", "p(y[t+1] | x[t])"), t=2).holds


def test_the_lwf_factorisation_of_a_small_chain_graph():
    g = ChainGraph(directed=[("a", "b"), ("d", "c")], undirected=[("b", "c")])
    assert check_derivation(g, "p(a, b, c, d)\n= p(a) p(d) p(b, c | a, d)").holds
    r = check_derivation(g, "p(a, b, c, d)\n= p(a) p(d) p(b | a) p(c | d)")  # the line's coupling ignored
    assert not r.holds and set(r.steps[0].counterexample) == {"a", "b", "c", "d"}


def test_proportional_in_named_variables_only():
    # p(x | y) is proportional to p(y | x) p(x) as a function of x, not as a function of y
    assert check_derivation(hmm(), "p(x[t] | y[t])\n∝_{x[t]} p(y[t] | x[t]) p(x[t])", t=1).holds
    r = check_derivation(hmm(), "p(x[t] | y[t])\n∝_{y[t]} p(y[t] | x[t]) p(x[t])", t=1)
    assert not r.holds and "ratio" in r.steps[0].detail


def test_a_constant_and_an_integral():
    assert check_derivation(hmm(), "p(x[t+1])\n= int p(x[t+1] | x[t]) p(x[t]) d x[t]", t=1).holds
    assert check_derivation(hmm(), "k_c p(x[t])\n∝ p(x[t])", t=1).holds


@settings(max_examples=30, deadline=None)
@given(st.data())
def test_on_random_chain_graphs_the_lwf_factorisation_holds_and_dropping_a_parent_fails(data):
    g = random_chain_graph(data)
    names = list(g.nodes)
    factors = []
    for c in g.chain_components():
        pa = sorted({p for v in c for p in g.parents(v)} - set(c))
        factors.append((sorted(c), pa))
    rhs = " ".join(f"p({', '.join(c)} | {', '.join(pa)})" if pa else f"p({', '.join(c)})" for c, pa in factors)
    assert check_derivation(g, f"p({', '.join(names)})\n= {rhs}").holds
    with_parents = [(c, pa) for c, pa in factors if pa]
    if with_parents:
        c, pa = with_parents[0]
        dropped = rhs.replace(f"p({', '.join(c)} | {', '.join(pa)})",
                              f"p({', '.join(c)} | {', '.join(pa[1:])})" if len(pa) > 1 else f"p({', '.join(c)})")
        assert not check_derivation(g, f"p({', '.join(names)})\n= {dropped}").holds


def test_malformed_steps_and_large_unrollings_are_refused():
    with pytest.raises(ClaimSyntaxError, match="expected"):
        parse_derivation("p(x[t] | y[t])\n= p(y[t] | x[t]")
    with pytest.raises(ClaimSyntaxError, match="'=' or '∝'"):
        parse_derivation("p(x[t])\np(x[t])")
    with pytest.raises(ClaimError, match="at least two lines"):
        parse_derivation("p(x[t])")
    big = DBN(plates={"l": 4}).add("x[t,l] -> x[t+1,l]")
    with pytest.raises(ClaimError, match=f"limited to {MAX_VARIABLES}"):
        check_derivation(big, "p(x[t+5,1])\n= p(x[t+5,1])", t=1)


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_on_random_chain_graphs_the_structural_and_numeric_methods_agree(data):
    """A step that changes one density's conditioning set: the structural method asks the graph for
    the independence it needs, the numeric one evaluates both sides; they must agree."""
    g = random_chain_graph(data)
    names = list(g.nodes)
    head = data.draw(st.sampled_from(names))
    others = [v for v in names if v != head]
    b = data.draw(st.lists(st.sampled_from(others), min_size=1, max_size=len(others), unique=True))
    c = data.draw(st.lists(st.sampled_from(b), max_size=len(b) - 1, unique=True))
    step = f"p({head} | {', '.join(b)})\n= " + (f"p({head} | {', '.join(c)})" if c else f"p({head})")
    r = check_derivation(g, step, draws=3)
    (s,) = r.steps
    assert s.structural is not None and s.agree, (step, str(r))


def test_the_structural_method_names_the_independence_and_its_witness():
    r = check_derivation(hmm(), "p(x[t+1] | y[0:t])\n= p(x[t+1] | y[t])", t=2)
    (s,) = r.steps
    assert not s.holds and s.structural is not None and not s.structural.holds and s.agree
    assert "x[3] _||_ y[0], y[1] | y[2]" in s.structural.needs[0] and "<-" in s.structural.witness
    ok = check_derivation(hmm(), "p(x[t+1] | x[0:t], y[0:t])\n= p(x[t+1] | x[t])", t=2)
    assert ok.holds and ok.steps[0].structural.holds and ok.steps[0].agree
    dropped = check_derivation(hmm(), "p(y[t] | x[t]) p(x[t]) / p(y[t])\n∝_{x[t]} p(y[t] | x[t]) p(x[t])", t=1)
    assert dropped.steps[0].structural.rewrite == "factors dropped under ∝" and dropped.steps[0].agree


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_mutations_of_the_lwf_factorisation_are_detected_by_both_methods(data):
    """On random chain graphs: the LWF factorisation p(V) = prod p(tau | pa(tau)) with one
    density's conditioning variable dropped, one density duplicated, or one moved to the
    denominator; the numeric and structural verdicts agree on every case, and the last two fail."""
    g = random_chain_graph(data, most=6, components=3)
    names = list(g.nodes)
    terms = []
    for c in g.chain_components():
        pa = sorted({p for v in c for p in g.parents(v)} - set(c))
        terms.append(f"p({', '.join(sorted(c))} | {', '.join(pa)})" if pa else f"p({', '.join(sorted(c))})")
    k = data.draw(st.integers(0, len(terms) - 1))
    kind = data.draw(st.sampled_from(["drop a conditioning variable", "duplicate", "to the denominator"]))
    mutated = list(terms)
    if kind == "drop a conditioning variable":
        if "|" not in terms[k]:
            return
        head, given_ = terms[k][2:-1].split(" | ")
        rest = given_.split(", ")[1:]
        mutated[k] = f"p({head} | {', '.join(rest)})" if rest else f"p({head})"
        rhs = " ".join(mutated)
    elif kind == "duplicate":
        rhs = " ".join(mutated + [terms[k]])
    else:
        rhs = " ".join(t for i, t in enumerate(mutated) if i != k) + f" / {terms[k]}" if len(terms) > 1 else f"1 / {terms[k]}"
    # the factorisation, then the mutated product: the second step is the mutation
    r = check_derivation(g, f"p({', '.join(names)})\n= {' '.join(terms)}\n= {rhs}")
    assert r.steps[0].holds
    s = r.steps[1]
    assert s.structural is not None and s.agree, (kind, rhs, str(r))
    if kind != "drop a conditioning variable":
        assert not s.holds


def test_the_encoded_thesis_chains_hold_step_by_step_and_both_methods_agree():
    from models.zoo.chains import check_chains

    for chain, reading, result in check_chains():
        assert all(s.agree is not False for s in result.steps)
        verdicts = [s.holds for s in result.steps]
        coach = chain.equations in ("(6.2)-(6.6)", "(7.2)-(7.6)", "(7.2)-(7.4)")
        if reading == "figure" and coach:  # objects drawn as causes of the coach state: (6.3)/(7.3) fail, as in the table
            assert verdicts[1] is False, (chain.equations, str(result))
        if "as printed" in chain.title and chain.equations.startswith("(5"):  # the printed (5.1), (5.2) are wrong
            assert verdicts[:2] == [False, False], (reading, str(result))
        elif "as printed" in chain.title:  # the printed (7.4) repeats p(q | x)
            assert verdicts[-1] is False, (reading, str(result))
        elif not (reading == "figure" and coach):
            assert result.holds, (chain.equations, reading, str(result))
        else:
            assert verdicts[:1] + verdicts[2:] == [True] * (len(verdicts) - 1)
    cenbc = check_chains()[1][2]
    assert cenbc.steps[1].structural is not None and "O[2] _||_" in cenbc.steps[1].structural.needs[0]


def test_bayes_rule_the_chain_rule_and_marginalisation_are_recognised_structurally():
    cases = {
        "p(x[t] | y[t])\n= p(y[t] | x[t]) p(x[t]) / p(y[t])": "the chain rule / Bayes' rule",
        "p(x[t], y[t], x[t+1])\n= p(x[t+1] | x[t], y[t]) p(y[t] | x[t]) p(x[t])": "the chain rule / Bayes' rule",
        "p(x[t+1])\n= int p(x[t+1] | x[t]) p(x[t]) d x[t]": "marginalisation",
        "p(x[t])\n= sum_{y[t]} p(x[t], y[t])": "marginalisation",
    }
    for text, rewrite in cases.items():
        (s,) = check_derivation(hmm(), text, t=1).steps
        assert s.holds and s.structural is not None and s.structural.rewrite.startswith(rewrite) and s.agree, text
    # a step that needs an independence: the Chapman-Kolmogorov step with a conditioning set
    (s,) = check_derivation(hmm(), "p(x[t+1] | y[t])\n= sum_{x[t]} (p(x[t+1] | x[t]) p(x[t] | y[t]))", t=1).steps
    assert s.holds and s.structural is None  # judged numerically only


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_any_chain_rule_order_is_an_identity_for_both_methods(data):
    n = data.draw(st.integers(2, 6))
    names = [f"v{i}" for i in range(n)]
    edges = [(names[i], names[j]) for i in range(n) for j in range(i + 1, n) if data.draw(st.booleans())]
    g = ChainGraph(nodes=names, directed=edges)
    order = data.draw(st.permutations(names))
    rhs = " ".join(f"p({v} | {', '.join(order[:k])})" if k else f"p({v})" for k, v in enumerate(order))
    (s,) = check_derivation(g, f"p({', '.join(names)})\n= {rhs}").steps
    assert s.holds and s.structural is not None and s.structural.holds and s.agree
