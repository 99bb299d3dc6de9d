"""Claims never answer for nodes that do not exist: plate members outside the plate, slices before
the first, and unrollings beyond the documented limit are refused with the message ``add()`` uses."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models import DBN, ClaimError, ModelSpecError
from models.dbn import MAX_SLICES


def chain(L: int) -> DBN:
    dbn = DBN(plates={"l": L}, roles={"q": "observed", "o": "input"}, name="chain")
    return dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -- x[t,l+1]", "x[t,l] -> q[t,l]", "o[t,l] -> x[t+1,l]")


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6), st.integers(0, 10), st.integers(1, 6))
def test_a_literal_member_is_refused_exactly_when_outside_the_plate(L, member, t):
    dbn = chain(L)
    claim = f"q[{t},{member}] _||_ o[0,1] | x[{t},1]"
    inside = 1 <= member <= L
    try:
        dbn.check(claim)
    except ClaimError as err:
        assert not inside and f"plate 'l' has members 1..{L}" in str(err)
    else:
        assert inside
    # add() refuses the same index with the same words
    if not inside:
        with pytest.raises(ModelSpecError, match=f"plate 'l' has members 1..{L}"):
            chain(L).add(f"o[t,{member}] -> q[t,1]")


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 5), st.lists(st.integers(-2, 8), min_size=1, max_size=4))
def test_members_given_to_check_must_be_in_the_plate(L, members):
    dbn = chain(L)
    try:
        result = dbn.check("q[t,l] _||_ o[t-1,l] | x[t,l], x[t-1,l]", members={"l": members})
    except ClaimError as err:
        assert any(not 1 <= m <= L for m in members) and f"members 1..{L}" in str(err)
    else:
        assert all(1 <= m <= L for m in members)
        assert {b["l"] for b in (i.bindings for i in result.instances)} == set(members)


def test_slices_beyond_the_limit_are_refused_without_unrolling():
    dbn = chain(3)
    with pytest.raises(ClaimError, match=f"at most {MAX_SLICES} slices"):
        dbn.check("x[t+99999999999999999999,1] _||_ q[1,1]")
    with pytest.raises(ClaimError, match=f"at most {MAX_SLICES} slices"):
        dbn.check("x[t,1] _||_ q[t,2] | x[t,2]", times=range(1, 100_001))
    assert dbn.check("x[t,1] _||_ o[t,1]", times=[MAX_SLICES - 3]).holds  # within the limit it answers


def test_a_single_slice_before_the_first_is_refused_but_an_empty_past_is_not():
    dbn = chain(2)
    with pytest.raises(ClaimError, match="names slice -1, before the first slice 0"):
        dbn.check("q[t-1,1] _||_ q[t,2] | x[t,1]", times=[0])
    assert dbn.check("p(x[t+1,1] | x[0:t,1], x[t,2]) = p(x[t+1,1] | x[t,1], x[t,2])", times=[0]) is not None


def test_long_chain_components_check_quickly_and_correctly():
    # one chain component of L links per slice: the married-parent step used to cost O(L^2) per node
    dbn = chain(300)
    result = dbn.check("q[t,1] _||_ q[t-1,l] | x[t-1,1]", members={"l": [300]})
    assert not result.holds
    path = result.witness.path
    assert path[0] == "q[1,1]" and path[-1] == "q[0,300]"
    assert dbn.check("q[t,1] _||_ o[t-2,l] | x[t-1]", members={"l": [300]}, times=[2]).holds
