import pytest
from hypothesis import given
from hypothesis import strategies as st

from models.errors import ClaimSyntaxError
from models.notation import parse_claim, parse_edge, parse_ref, parse_set


def test_refs_and_ranges():
    r = parse_ref("x[0:t-1,l+1]")
    assert r.name == "x" and len(r.indices) == 2
    assert r.indices[0].bounds({"t": 4}) == (0, 3)
    assert r.indices[1].bounds({"l": 2}) == (3, 3)
    assert str(parse_ref("X")) == "X"
    assert [str(r) for r in parse_set("a, b[2], c[t+3]")] == ["a", "b[2]", "c[t+3]"]


def test_the_three_claim_forms():
    c = parse_claim("A _||_ B, C | D")
    assert c.kind == "independence" and [str(r) for r in c.y] == ["B", "C"]
    for symbol in ("⊥", "⊥⊥", "⫫"):
        assert parse_claim(f"a {symbol} b").kind == "independence"
    c = parse_claim("p(O[t] | O[0:t-1], X[0:t+1], Q[1:t]) = p(O[t] | X[t+1], X[t])")
    assert c.kind == "equality" and str(c.rhs[0]) == "p(O[t] | X[t+1], X[t])"
    c = parse_claim("p(a, b | c) = p(a | c) p(b | c)")
    assert c.kind == "factorization" and len(c.rhs) == 2
    assert parse_claim("f(a | b) = f(a)").kind == "equality"


def test_edges():
    e = parse_edge("x[t] -> x[t+1]")
    assert (str(e.tail), str(e.head), e.kind) == ("x[t]", "x[t+1]", "->")
    e = parse_edge("q[t] <- x[t]")
    assert (str(e.tail), str(e.head), e.kind) == ("x[t]", "q[t]", "->")
    assert parse_edge("x[t,l] -- x[t,l+1]").kind == "--"


@pytest.mark.parametrize(
    "text, position, message",
    [
        ("p(a | b) = p(a | )", 17, "expected a node name"),
        ("a _||_ b |", 10, "expected a node name"),
        ("a _||_ b c", 9, "expected"),
        ("x[t+l] _||_ y", 4, "one symbol"),
        ("x[t _||_ y", 4, "expected ',' or ']'"),
        ("a ? b", 2, "unexpected character '?'"),
        ("p(a | b) p(a)", 9, "expected '='"),
        ("p(a | b) = q(a)", 11, "expected a density"),
        ("a _||_ b) ", 8, "expected"),
    ],
)
def test_syntax_errors_point_at_the_character(text, position, message):
    with pytest.raises(ClaimSyntaxError) as err:
        parse_claim(text)
    assert err.value.position == position
    assert message in err.value.reason
    caret_line = str(err.value).splitlines()[-1]
    assert caret_line.index("^") - 2 == position


def test_edge_syntax_errors():
    with pytest.raises(ClaimSyntaxError, match="'->', '<-' or '--'"):
        parse_edge("x[t] = x[t+1]")
    with pytest.raises(ClaimSyntaxError, match="after a complete"):
        parse_edge("a -> b -> c")


def test_no_evaluation_of_user_text():
    with pytest.raises(ClaimSyntaxError):
        parse_claim("__import__('os').system('true') _||_ b")


_names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,3}", fullmatch=True).filter(lambda s: s not in ("p", "f") and "_||_" not in s)
_expr = st.one_of(
    st.integers(0, 20).map(str),
    st.tuples(st.sampled_from("tl"), st.integers(-3, 3)).map(lambda p: p[0] if p[1] == 0 else f"{p[0]}{p[1]:+d}"),
)
_item = st.one_of(_expr, st.tuples(_expr, _expr).map(":".join))
_ref = st.tuples(_names, st.lists(_item, max_size=3)).map(lambda p: p[0] + (f"[{','.join(p[1])}]" if p[1] else ""))
_set = st.lists(_ref, min_size=1, max_size=3).map(", ".join)


@given(_ref)
def test_refs_round_trip(text):
    assert str(parse_ref(text)) == text


@given(_set, _set, st.one_of(st.none(), _set))
def test_independence_claims_round_trip(a, b, c):
    text = f"{a} _||_ {b}" + (f" | {c}" if c else "")
    claim = parse_claim(text)
    assert ", ".join(map(str, claim.x)) == a and ", ".join(map(str, claim.y)) == b


@given(st.text(max_size=40))
def test_arbitrary_text_raises_only_syntax_errors(text):
    try:
        parse_claim(text)
    except ClaimSyntaxError as err:
        assert 0 <= err.position <= len(text)
