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
    with pytest.raises(ClaimSyntaxError, match="'=', '∝' or '≈'"):
        parse_derivation("p(x[t])\np(x[t])")
    with pytest.raises(ClaimError, match="at least two lines"):
        parse_derivation("p(x[t])")
    big = DBN(plates={"l": 4}).add("x[t,l] -> x[t+1,l]")
    with pytest.raises(ClaimError, match=f"limited to {MAX_VARIABLES}"):
        check_derivation(big, "p(x[t+5,1:4])\n= p(x[t+5,1:4])", t=1)  # the anterior set: 4 links x 7 slices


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


T, F = True, False
#: the verdict on each step of each encoded chain, (equations, model, as printed?) -> {reading: verdicts};
#: one list for both readings where they agree. Fixed from the thesis's text, then checked.
CHAIN_VERDICTS = {
    ("(3.3)-(3.8)", "cenbc", False): [T] * 6,
    ("(3.9)-(3.11)", "cenbc", False): [T] * 3,
    ("(4.2)-(4.9)", "decbc-clustered", False): [T] * 7,     # (4.10), then the MNSF is 1
    ("(4.11)-(4.13)", "decbc-full", False): [T, T, T, F],   # (4.13) is an approximation, and not of the integral
    ("(4.14)-(4.15)", "decbc-stimulus", False): [F],         # not a Markov chain with and without the object
    ("(4.16)-(4.18)", "decbc-clustered", False): [T] * 3,
    ("(5.1)-(5.5)", "disbc-link", True): [F, F, F, T, T],   # the printed (5.1), (5.2) are wrong, (5.3) starts from them
    ("(5.1)-(5.5)", "disbc-link", False): [T] * 5,
    ("(5.11)-(5.14)", "disbc-link", False): [T] * 4,
    ("(5.6)-(5.9)", "disbc-link", False): [T] * 4,
    ("(5.15)-(5.17)", "disbc-link", False): [T, T, T, T, F],  # (5.17) an approximation
    ("(6.2)-(6.6)", "ccrl-coach", False): {"figure": [T, F, T, T, T], "derivation": [T] * 5},
    ("(6.7)-(6.8)", "ccrl-coach", False): [T, T],
    ("(6.7)-(6.8)", "ccrl-full", False): [T, F],            # the policy makes the action depend on the coach state
    ("(7.2)-(7.4)", "dcrl-lcm", True): {"figure": [T, F, F], "derivation": [T, T, F]},  # (7.4) repeats p(q | x)
    ("(7.2)-(7.6)", "dcrl-lcm", False): {"figure": [T, F, T, T, T], "derivation": [T] * 5},
    ("(7.7)-(7.9)", "dcrl-lcm", False): [T] * 3,
    ("(7.10)-(7.11)", "dcrl-lcm", True): [F],                # the neighbours at t, the rest at t-1
    ("(7.10)-(7.11)", "dcrl-lcm", False): [T, T],
}


def test_the_encoded_thesis_chains_hold_step_by_step_and_both_methods_agree():
    from models.zoo.chains import THESIS_CHAINS, check_chains

    assert {(c.equations, c.model, "as printed" in c.title) for c in THESIS_CHAINS} == set(CHAIN_VERDICTS)
    for chain, reading, result in check_chains():
        assert all(s.agree is not False for s in result.steps), (chain.equations, reading, str(result))
        want = CHAIN_VERDICTS[chain.equations, chain.model, "as printed" in chain.title]
        want = want[reading] if isinstance(want, dict) else want
        assert [s.holds for s in result.steps] == want, (chain.equations, reading, str(result))
        for s in result.steps:  # an approximation is reported as one
            assert s.approximate == s.relation.startswith("≈")
    cenbc = check_chains()[1][2]
    assert cenbc.steps[1].structural is not None and "O[2] _||_" in cenbc.steps[1].structural.needs[0]
    # the witness where the policy acts: the action depends on the coach state through the agent
    full = next(r for c, rd, r in check_chains() if c.model == "ccrl-full")
    assert "a[1] <- s[1] <- q[1] <- x[1]" in full.steps[1].structural.witness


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
    assert s.holds and s.structural is not None and s.structural.holds and s.agree
    assert s.structural.rewrite == "a sum that is a marginal under independences" and s.structural.needs == ("x[2] _||_ y[1] | x[1]",)
    # with the observation at t+1 the independence fails: no structural verdict (a sum can hide a difference), numerically wrong
    (s,) = check_derivation(hmm(), "p(x[t+1] | y[t+1])\n= sum_{x[t]} (p(x[t+1] | x[t]) p(x[t] | y[t+1]))", t=1).steps
    assert not s.holds and s.structural is None


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_a_density_split_into_a_product_is_judged_alike_by_both_methods(data):
    """p(A, B | C) = p(A | C) p(B | C) on random chain graphs: the structural method reduces it to
    A _||_ B | C by the chain rule and a conditioning change; the numeric one evaluates it."""
    g = random_chain_graph(data)
    names = list(g.nodes)
    a = data.draw(st.lists(st.sampled_from(names), min_size=1, max_size=2, unique=True))
    b = data.draw(st.lists(st.sampled_from([v for v in names if v not in a]), min_size=1, max_size=2, unique=True))
    rest = [v for v in names if v not in a + b]
    c = data.draw(st.lists(st.sampled_from(rest), max_size=2, unique=True)) if rest else []
    bar = f" | {', '.join(c)}" if c else ""
    step = f"p({', '.join(a + b)}{bar})\n= p({', '.join(a)}{bar}) p({', '.join(b)}{bar})"
    (s,) = check_derivation(g, step, draws=3).steps
    assert s.structural is not None and "by the chain rule" in s.structural.rewrite and s.agree, (step, str(s))
    assert s.holds == g.separated(a, b, c)


def test_a_rewrite_inside_a_sum_is_recognised():
    # the inter-link likelihood step (5.9): inside the integral, p(q | x, x') = p(q | x')
    g = ChainGraph(directed=[("x1", "x2"), ("x1", "q1"), ("x2", "q2")])
    (s,) = check_derivation(g, "int p(q2 | x1, x2) p(x2 | x1) d x2\n= int p(q2 | x2) p(x2 | x1) d x2").steps
    assert s.holds and s.structural is not None and s.structural.holds and s.agree
    assert s.structural.needs == ("q2 _||_ x1 | x2",)
    # and where the sum is no marginal: the same rewrite inside a sum over a variable no density has as head
    g = ChainGraph(directed=[("x1", "x2"), ("x1", "q1"), ("x2", "q2"), ("z", "x2")])
    (s,) = check_derivation(g, "sum_{z} (p(q2 | x1, x2) p(x2 | z))\n= sum_{z} (p(q2 | x2) p(x2 | z))").steps
    assert s.holds and s.structural is not None and s.structural.rewrite.startswith("inside the sums") and s.agree


def test_the_decoupled_stimulus_holds_only_where_the_object_touches_one_link():
    """(4.15) on a group of three links: an identity when the object depends on one link (the
    link-constraint ratios are then 1), not when it depends on all three; the structural method
    never contradicts the numeric one (it proves the first, and leaves the second to it)."""
    step = "p(o | v1, v2, v3)\n= p(v2 | v1, o) p(v3 | v2, o) / (p(v2 | v1) p(v3 | v2)) p(o | v1)"
    one = ChainGraph(directed=[("o", "v1")], undirected=[("v1", "v2"), ("v2", "v3")])
    every = ChainGraph(directed=[("o", "v1"), ("o", "v2"), ("o", "v3")], undirected=[("v1", "v2"), ("v2", "v3")])
    (s,) = check_derivation(one, step).steps
    assert s.holds and s.structural is not None and s.structural.holds
    (s,) = check_derivation(every, step).steps
    assert not s.holds and s.agree is not False
    assert check_derivation(one, "p(v2 | v1, o) / p(v2 | v1)\n= 1").holds


def test_proposal_densities_factorize_over_the_graph_without_the_observations():
    # f(x[0:t] | y[1:t]) = f(x[0:t] | y[1:t-1]): a proposal that ignores the observations; the model's own p fails
    r = check_derivation(hmm(), "f(x[0:t] | y[0:t])\n= f(x[0:t] | y[0:t-1])", t=2)
    assert r.holds and r.steps[0].structural.holds and "(in the proposal)" in r.steps[0].structural.needs[0]
    assert not check_derivation(hmm(), "p(x[0:t] | y[0:t])\n= p(x[0:t] | y[0:t-1])", t=2).holds
    # p and f are different distributions: one is not the other
    assert not check_derivation(hmm(), "p(x[t+1] | x[t])\n= f(x[t+1] | x[t])", t=1).holds
    # the importance weight recursion w_t = w_(t-1) p(y | x) p(x' | x) / f(x' | x) with the dynamics as proposal
    weights = """
      p(x[0:t+1] | y[0:t+1]) / f(x[0:t+1] | y[0:t+1])
      ∝_{x[0:t+1]} p(x[0:t] | y[0:t]) / f(x[0:t] | y[0:t]) p(y[t+1] | x[t+1]) p(x[t+1] | x[t]) / f(x[t+1] | x[t])
    """
    assert check_derivation(hmm(), weights, t=1).holds
    g = ChainGraph(directed=[("x0", "x1"), ("x0", "y0"), ("x1", "y1")])
    with pytest.raises(ClaimError, match="lacks"):
        check_derivation(g, "f(x1 | y1)\n= f(x1)", proposal=ChainGraph(directed=[("x0", "x1")]))


def test_an_approximation_is_reported_not_counted_and_addition_is_evaluated():
    g = ChainGraph(directed=[("x", "a"), ("x", "b")])
    # integrating a conditional density over its head gives 1; the sum of densities is not that
    r = check_derivation(g, "int p(a, b | x) d a, b\n= 1\n≈ p(a | x) + p(b | x)")
    assert r.steps[0].holds and r.holds  # the ≈ step is reported, not counted
    s = r.steps[1]
    assert s.approximate and not s.holds and "an approximation, not an identity" in str(s)
    assert check_derivation(g, "p(a | x) + p(b | x)\n= p(b | x) + p(a | x)").holds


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
