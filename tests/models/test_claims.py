import pytest

from models import ChainGraph, ClaimError, UnknownNodeError, check_claim
from models.errors import ClaimSyntaxError


@pytest.fixture
def chain():
    # x0 -> x1 -> x2 -> x3, each xi -> qi, plated observations of two links at slice 1.
    edges = [(f"x[{i}]", f"x[{i + 1}]") for i in range(3)] + [(f"x[{i}]", f"q[{i}]") for i in range(4)]
    return ChainGraph(directed=edges)


def test_independence_form(chain):
    r = chain.check("x[3] _||_ x[0:1] | x[2]")
    assert r and r.holds and r.witness is None
    (t,) = r.tests
    assert t.x == ("x[3]",) and t.y == ("x[0]", "x[1]") and t.z == ("x[2]",)


def test_equality_form_tests_the_dropped_part(chain):
    r = chain.check("p(q[2] | x[0:3], q[0:1]) = p(q[2] | x[2])")
    assert r.holds
    assert set(r.tests[0].y) == {"x[0]", "x[1]", "x[3]", "q[0]", "q[1]"}
    r = chain.check("p(x[3] | x[0:2]) = p(x[3] | x[0])")
    assert not r and str(r.witness) == "x[3] <- x[2]"


def test_factorization_form(chain):
    assert chain.check("p(q[1], q[2] | x[1], x[2]) = p(q[1] | x[1], x[2]) p(q[2] | x[1], x[2])")
    r = chain.check("p(x[1], x[3] | x[0]) = p(x[1] | x[0]) p(x[3] | x[0])")
    assert not r


def test_result_reports_failing_bindings(chain):
    r = chain.check("x[t+1] _||_ x[0] | x[t]", t=1)
    assert r.holds and r.instances[0].bindings == {"t": 1}
    assert "t = 1" in str(r)


def test_claim_errors(chain):
    with pytest.raises(ClaimError, match="C inside B; x\\[1\\] is in C but not in B"):
        chain.check("p(x[3] | x[2]) = p(x[3] | x[1])")
    with pytest.raises(ClaimError, match="different variables"):
        chain.check("p(x[3] | x[2]) = p(x[2] | x[2])")
    with pytest.raises(ClaimError, match="not bound"):
        chain.check("x[t] _||_ x[0]")
    with pytest.raises(ClaimError, match="share x\\[1\\]"):
        chain.check("x[1] _||_ x[0] | x[1]")
    with pytest.raises(ClaimError, match="same set"):
        chain.check("p(q[1], q[2] | x[1]) = p(q[1] | x[1]) p(q[2] | x[2])")
    with pytest.raises(ClaimError, match="two factors"):
        chain.check("p(q[1], q[2] | x[1]) = p(q[1] | x[1]) p(q[1], q[2] | x[1])")
    with pytest.raises(ClaimError, match="one side only"):
        chain.check("p(q[1], q[2], q[3] | x[1]) = p(q[1] | x[1]) p(q[2] | x[1])")
    with pytest.raises(ClaimSyntaxError):
        chain.check("x[1] _||_")


def test_unknown_references_are_named_with_suggestions(chain):
    with pytest.raises(UnknownNodeError, match="no variable 'y'"):
        chain.check("y[1] _||_ x[0]")
    with pytest.raises(UnknownNodeError, match="did you mean q"):
        chain.check("qq[1] _||_ x[0]")
    with pytest.raises(UnknownNodeError, match="x\\[9\\] .* names no node"):
        chain.check("x[9] _||_ x[0]")
    with pytest.raises(ClaimError, match="at most 1"):
        chain.check("x[1,2] _||_ x[0]")


def test_a_slice_before_the_first_is_refused_not_vacuous(chain):
    # at t = 0, x[t-1] names slice -1: reporting the claim as holding would answer wrongly
    with pytest.raises(ClaimError, match=r"x\[t-1\] \(at position 12.*names slice -1, before the first slice 0"):
        chain.check("x[t+1] _||_ x[t-1] | x[t]", t=0)
    # a range that reaches before slice 0 is the usual empty past, as in the thesis's X[0:t-1] at t = 0
    assert chain.check("x[t+1] _||_ x[0:t-1] | x[t]", t=0).holds


def test_case_insensitive_fallback_and_joint_state():
    g = ChainGraph(directed=[("x[0,1]", "x[1,1]"), ("x[0,2]", "x[1,2]"), ("x[1,1]", "q[1,1]")])
    r = check_claim(g, "p(X[1] | X[0], Q[1]) = p(X[1] | X[0])")
    assert not r.holds  # q[1,1] is a child of x[1,1]
    assert set(r.tests[0].x) == {"x[1,1]", "x[1,2]"}
