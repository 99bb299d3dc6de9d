"""The coach's filter (issue 13): a model with an action compiles, the action shifts the proposal
by k times the increment (the modulated dynamics (6.7)-(6.8)), and bad input is refused by name."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import inference
from inference.base import Prior
from inference.compile import CompileError
from models import DBN
from models.densities import ModulatedRandomWalk, RandomWalk
from models.errors import ModelSpecError
from models.kinematics import SnakeGeometry
from models.roles import model_roles
from models.zoo import coach_model, controller_model

GEOMETRY = SnakeGeometry(n_joints=6)


def coach(k, sigma=(0.02, 0.04), seed=0, particles=64):
    f = inference.compile(coach_model(k, sigma), particles=particles, geometry=GEOMETRY, seed=seed)
    f.init(Prior(torch.tensor([[0.5, 0.1]] * 6), torch.full((6, 2), 0.05)))
    return f


@settings(max_examples=25, deadline=None)
@given(k=st.floats(0.0, 5.0), sa=st.floats(0.005, 0.2), sg=st.floats(0.005, 0.2),
       a=st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2)), seed=st.integers(0, 2**16))
def test_a_fixed_action_shifts_the_proposal_by_k_times_the_increment(k, sa, sg, a, seed):
    """Same seed, same noise: the particles drawn with the action minus those drawn without are
    exactly k a on every particle and joint (before any weighting: rounds see the same draws)."""
    walk = ModulatedRandomWalk((sa, sg), k)
    x = torch.randn(32, 6, 2, generator=torch.Generator().manual_seed(seed))
    with_a = walk.sample(x, torch.Generator().manual_seed(seed), torch.tensor(a))
    without = walk.sample(x, torch.Generator().manual_seed(seed))
    shift = torch.tensor([k * a[0], k * a[1]], dtype=torch.float32)
    assert torch.allclose(with_a - without, shift.expand_as(x), atol=1e-5)
    # and its density is the Gaussian around x + k a
    lp = walk.log_prob(with_a, x, torch.tensor(a))
    z = ((with_a - x - shift) / torch.tensor([sa, sg])) ** 2
    want = (-0.5 * z - torch.log(torch.tensor([sa, sg])) - 0.5 * math.log(2 * math.pi)).sum((1, 2))
    assert torch.allclose(lp, want, rtol=1e-4, atol=1e-3)


def test_the_compiled_coach_moves_its_estimate_by_k_times_the_action():
    k, a = 2.5, torch.tensor([0.04, -0.06])
    plain, pushed = coach(k, seed=3), coach(k, seed=3)
    e0 = plain.step(None, None)  # no observation, no objects: the estimate is the proposal's mean
    e1 = pushed.step(None, None, action=a)
    assert torch.allclose(e1.state - e0.state, (k * a).expand(6, 2), atol=1e-5)
    assert "A[t]" in plain.factors[0] and plain.roles.action == "A"
    assert any(c.startswith("(6.3)") for c in plain.checked_claims) and any(c.startswith("(6.7)") for c in plain.checked_claims)


def test_without_an_action_or_with_k_zero_the_coach_is_cenbc():
    cen = inference.compile(controller_model("cenbc", 6), particles=64, geometry=GEOMETRY, seed=5,
                            dynamics=RandomWalk((0.02, 0.04)))
    prior = Prior(torch.tensor([[0.5, 0.1]] * 6), torch.full((6, 2), 0.05))
    cen.init(prior)
    zero = coach(0.0, seed=5)
    q = torch.tensor([[0.45, 0.05]] * 6)
    for _ in range(3):
        e_cen = cen.step(q, None)
        e_zero = zero.step(q, None, action=torch.tensor([0.1, 0.1]))
        assert torch.equal(e_cen.particles, e_zero.particles) and torch.equal(e_cen.log_weights, e_zero.log_weights)


def test_bad_actions_and_models_are_refused_by_name():
    f = coach(1.0)
    with pytest.raises(ValueError, match="shape \\[2\\]"):
        f.step(None, None, action=torch.zeros(3))
    with pytest.raises(ValueError, match="NaN or inf"):
        f.step(None, None, action=torch.tensor([float("nan"), 0.0]))
    with pytest.raises(ValueError, match="numbers of shape"):
        f.step(None, None, action="left")
    cen = inference.compile(controller_model("cenbc", 6), particles=16, geometry=GEOMETRY)
    cen.init(Prior(torch.zeros(6, 2), torch.ones(6, 2)))
    with pytest.raises(ValueError, match="has no action"):
        cen.step(None, None, action=torch.zeros(2))
    with pytest.raises(CompileError, match="fuse"):
        inference.compile(coach_model(1.0), particles=16, geometry=GEOMETRY, fused="eager")
    with pytest.raises(CompileError, match="needs an action to modulate"):
        inference.compile(controller_model("cenbc", 6), geometry=GEOMETRY, dynamics=ModulatedRandomWalk())
    with pytest.raises(CompileError, match="must read it"):
        inference.compile(coach_model(1.0), geometry=GEOMETRY, dynamics=RandomWalk((0.02, 0.04)))


def test_compile_refuses_a_coach_whose_action_depends_on_its_state():
    """(6.7) drops p(a | x): exact only when the action is an input to the coach, as in Fig. 6.2."""
    m = coach_model(1.0)
    m.add("X[t] -> A[t]")  # a policy reading the coach's state
    with pytest.raises(CompileError, match="\\(6.7\\) A\\[t\\] _\\|\\|_ X\\[0:t\\]"):
        inference.compile(m, geometry=GEOMETRY)


def test_the_action_role_needs_an_edge_into_the_transition():
    m = DBN(roles={"y": "observed", "a": "action"}).add("x[t] -> x[t+1]", "x[t] -> y[t]", "a[t] -> y[t]")
    with pytest.raises(ModelSpecError, match="must modulate the transition"):
        model_roles(m)
    ok = DBN(roles={"y": "observed", "a": "action"}).add("x[t] -> x[t+1]", "x[t] -> y[t]", "a[t] -> x[t+1]")
    assert model_roles(ok).action == "a"
    # an action in another factor than the transition is refused
    both = DBN(roles={"y": "observed", "a": "action"}).add("x[t] -> x[t+1]", "x[t] -> y[t]", "a[t] -> x[t+1]", "a[t] -> y[t]")
    both.density("x[t+1] | a[t], x[t]", ModulatedRandomWalk((0.1,), 1.0))
    both.density("y[t] | a[t], x[t]", lambda a, x, p: torch.distributions.Normal(x, 1.0))
    with pytest.raises(CompileError, match="only the state's transition may depend on the action"):
        inference.compile(both, check=False)


def test_a_users_transition_builder_reads_the_action():
    """Any torch distribution of x[t+1] given x[t] and a[t] is a modulated transition."""
    m = DBN(roles={"y": "observed", "a": "action"}).add("x[t] -> x[t+1]", "x[t] -> y[t]", "a[t] -> x[t+1]")
    m.density("x[t+1] | a[t], x[t]", lambda a, x, p: torch.distributions.Normal(x + 3.0 * a, 0.01))
    m.density("y[t] | x[t]", lambda x, p: torch.distributions.Normal(x, 1.0))
    f = inference.compile(m, particles=200, seed=1, action_shape=(1,))
    f.init(Prior(torch.tensor(0.0), torch.tensor(1e-3)))
    e = f.step(None, None, action=torch.tensor([0.5]))
    assert abs(float(e.state) - 1.5) < 0.01


def test_dcrls_per_link_coach_shifts_each_link_by_k_times_its_own_action():
    from models.zoo import link_coach_model

    k = 1.7
    f = inference.compile(link_coach_model(4, k), backend="distributed", particles=32, seed=2)
    prior = Prior(torch.full((4, 2), 0.3), torch.full((4, 2), 0.01))
    f.init(prior)
    e0 = f.step(None, None)
    f.init(prior)
    a = torch.tensor([[0.05, 0.0], [0.0, 0.05], [0.0, 0.0], [-0.05, 0.02]])
    e1 = f.step(None, None, action=a)
    assert torch.allclose(e1.particles - e0.particles, (k * a)[:, None, :].expand_as(e0.particles), atol=1e-6)
    assert any(c.startswith("(7.3)") for c in f.checked_claims) and any(c.startswith("(7.11)") for c in f.checked_claims)
    with pytest.raises(ValueError, match="one per link"):
        f.step(None, None, action=torch.zeros(2))


def test_dcrls_per_link_coach_in_worker_processes_gives_the_batched_numbers():
    """The per-link actions go to the worker processes with each group's links: the same numbers
    as the batched filter, step for step, at random actions; a bad action is refused by name."""
    from models.zoo import link_coach_model
    from tests.inference.modes import assert_same_steps

    prior = Prior(torch.full((4, 2), 0.3), torch.full((4, 2), 0.05))
    batched = inference.compile(link_coach_model(4, 1.3), backend="distributed", particles=24, seed=4)
    procs = inference.compile(link_coach_model(4, 1.3), backend="distributed", particles=24, seed=4, workers="processes")
    try:
        batched.init(prior)
        procs.init(prior)
        assert_same_steps(batched, procs, None, links=4, steps=3, seed=2, actions=True)
        with pytest.raises(ValueError, match="one per link"):
            procs.step(None, None, action=torch.zeros(3, 2))
    finally:
        procs.close()
