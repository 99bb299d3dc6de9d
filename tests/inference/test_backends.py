"""The backends against exact answers and each other: decoupled = SIS without objects,
distributed without coupling = independent per-link filters, Section 4.2's grouping, and
compile's refusals."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import inference
from inference import CompileError, DistributedFilter, Prior, Surroundings, group_interactions
from models import DBN
from models.densities import RandomWalk
from models.kinematics import SnakeGeometry
from models.zoo import controller_model, thesis_model


def prior(L, D=2):
    return Prior(torch.full((L, D), 0.3), torch.full((L, D), 0.1))


def surroundings(L, obstacles=(), radii=(), target=None):
    xy = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(L + 1)])
    obs = torch.tensor(obstacles, dtype=torch.float32).reshape(-1, 2)
    return Surroundings(xy, torch.zeros(L + 1), 0.0, None if target is None else torch.tensor(target),
                        obs, torch.tensor(radii, dtype=torch.float32))


def test_decoupled_without_interacting_objects_equals_sis_with_a_flat_input_density():
    model = controller_model("decbc", 6)
    geo = SnakeGeometry(n_joints=6)
    sis = inference.compile(model, backend="sis", particles=200, seed=4, geometry=geo)
    dec = inference.compile(model, backend="decoupled", particles=200, seed=4, geometry=geo)
    for f in (sis, dec):
        f.init(prior(6))
    far = surroundings(6, obstacles=[(50.0, 50.0)], radii=[0.1])  # no object within reach: flat
    q = torch.full((6, 2), 0.25)
    for _ in range(5):
        a, b = sis.step(q, far), dec.step(q, far)
        torch.testing.assert_close(a.state, b.state)
        torch.testing.assert_close(a.log_weights, b.log_weights)
    assert dec.terms[0].fn.mnsf.last_groups == []


def test_grouping_reproduces_section_4_2():
    # K=5 objects touching links {1}, {3}, {4,5,6} of six: M=3 groups {o1}, {o2}, {o3,o4,o5}.
    near = torch.zeros(6, 5, dtype=torch.bool)
    for k, links in {0: [0], 1: [2], 2: [3, 4], 3: [4], 4: [4, 5]}.items():
        near[links, k] = True
    groups = group_interactions(near)
    assert [g.objects for g in groups] == [(0,), (1,), (2, 3, 4)]
    assert [g.links for g in groups] == [(0,), (2,), (3, 4, 5)]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 10), st.integers(1, 12), st.floats(0.0, 0.6), st.integers(0, 2**31 - 1))
def test_the_groups_are_the_connected_components_of_the_link_object_graph(links, objects, density, seed):
    """Against networkx: each group is one component's objects and links, both in increasing
    order, the groups in the order of their first link; links and objects in no pair are left out."""
    import networkx as nx

    g = torch.Generator().manual_seed(seed)
    near = torch.rand(links, objects, generator=g) < density
    graph = nx.Graph()
    graph.add_edges_from((("link", int(l)), ("object", int(k))) for l, k in near.nonzero().tolist())
    expected = []
    for comp in nx.connected_components(graph):
        expected.append((tuple(sorted(i for kind, i in comp if kind == "object")), tuple(sorted(i for kind, i in comp if kind == "link"))))
    expected.sort(key=lambda t: t[1][0])
    assert [(gr.objects, gr.links) for gr in group_interactions(near)] == expected


def test_mnsf_groups_objects_near_the_robot():
    dec = inference.compile(controller_model("decbc", 6), backend="decoupled", particles=64, seed=0,
                            geometry=SnakeGeometry(n_joints=6), params={"radius": 0.3})
    dec.init(prior(6))
    # obstacles beside links 1 and 4-5 (state indices 0 and 3-4) and one far away
    s = surroundings(6, obstacles=[(-0.2, 0.25), (-0.9, 0.25), (-0.9, -0.3), (9.0, 9.0)], radii=[0.05, 0.05, 0.05, 0.05])
    est = dec.step(torch.full((6, 2), 0.3), s)
    groups = dec.terms[0].fn.mnsf.last_groups
    assert [g.objects for g in groups] == [(0,), (1, 2)]
    assert torch.isfinite(est.state).all()


def test_distributed_without_coupling_equals_independent_per_link_filters():
    L, N = 4, 128
    chain = {i: tuple(j for j in (i - 1, i + 1) if 0 <= j < L) for i in range(L)}
    joint = DistributedFilter(N, chain, RandomWalk(0.05), coupling=False, seed=7, dtype=torch.float64)
    singles = [DistributedFilter(N, {0: ()}, RandomWalk(0.05), coupling=False, link_seeds=[7 * 1009 + i],
                                 dtype=torch.float64) for i in range(L)]
    p = Prior(torch.full((L, 2), 0.3, dtype=torch.float64), torch.full((L, 2), 0.1, dtype=torch.float64))
    joint.init(p)
    for i, f in enumerate(singles):
        f.init(Prior(p.mean[i : i + 1], p.std[i : i + 1]))
    g = torch.Generator().manual_seed(0)
    for _ in range(6):
        q = 0.3 + 0.05 * torch.randn(L, 2, generator=g, dtype=torch.float64)
        est = joint.step(q)
        for i, f in enumerate(singles):
            e = f.step(q[i : i + 1])
            torch.testing.assert_close(est.state[i], e.state[0])
            torch.testing.assert_close(est.log_weights[i], e.log_weights[0])


def test_distributed_coupling_pulls_neighbours_together_and_tolerates_a_failed_link():
    N = 200
    chain = {0: (1,), 1: (0, 2), 2: (1,)}
    f = DistributedFilter(N, chain, RandomWalk(0.05), sigma_c=0.05, seed=1)
    f.init(Prior(torch.tensor([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]), torch.full((3, 2), 0.3)))
    q = torch.tensor([[0.4, 0.0], [float("nan"), float("nan")], [0.4, 0.0]])  # the middle link's reading is lost
    for _ in range(8):
        est = f.step(q)
    assert est.state[1, 0] > 0.2  # pulled by both neighbours through the messages
    est = f.step(q, failed=[0])
    assert est.info["missing_messages"] == [(1, 0)]
    assert torch.isfinite(est.state).all()


def test_distributed_messages_stay_under_the_memory_budget():
    L, N = 8, 300
    chain = {i: tuple(j for j in (i - 1, i + 1) if 0 <= j < L) for i in range(L)}
    f = DistributedFilter(N, chain, RandomWalk(0.05), chunk_bytes=4 * 2**20, seed=0)
    f.init(prior(L))
    f.step(torch.full((L, 2), 0.3))
    assert 0 < f.peak_message_bytes <= 4 * 2**20


def test_compile_refuses_a_model_that_breaks_a_needed_property():
    dbn = DBN(roles={"q": "observed", "o": "input"}, name="leaky")
    dbn.add("x[t] -> x[t+1]", "x[t] -> q[t]", "x[t] -> q[t+1]", "x[t] -> o[t]", "x[t+1] -> o[t]")
    with pytest.raises(CompileError) as err:
        inference.compile(dbn, backend="sis", geometry=SnakeGeometry(n_joints=4))
    text = str(err.value)
    assert "(3.2b)" in text and "fails for t = 1..6" in text and "q[1] <- x[0]" in text


def test_compile_errors_name_the_problem():
    with pytest.raises(CompileError, match="unknown backend 'kalman'"):
        inference.compile(thesis_model("cenbc"), backend="kalman")
    with pytest.raises(CompileError, match="variable s, r is neither"):
        inference.compile(thesis_model("ccrl-full"), geometry=SnakeGeometry(n_joints=4))
    with pytest.raises(CompileError, match="needs the state X on a plate"):
        inference.compile(thesis_model("cenbc"), backend="distributed", geometry=SnakeGeometry(n_joints=4))
    with pytest.raises(CompileError, match="unknown density parameter 'sigma_z'"):
        inference.compile(thesis_model("disbc-full"), params={"sigma_z": 1})


def test_same_seed_same_result_and_never_nan():
    def run(seed):
        f = inference.compile(thesis_model("disbc-full"), backend="sis", particles=100, seed=seed)
        f.init(prior(3))
        s = surroundings(3, obstacles=[(-0.3, 0.1)], radii=[0.05], target=(2.0, 0.0))
        out = [f.step(torch.full((3, 2), 0.3), s).state for _ in range(4)]
        return torch.stack(out)

    torch.testing.assert_close(run(3), run(3))
    assert not torch.equal(run(3), run(4))


def test_degenerate_weights_recover_by_the_documented_rule():
    from inference.sis import JointStateFilter, WeightTerm

    kill = WeightTerm("impossible", lambda xn, xo, o, s: torch.full((xn.shape[0],), float("nan")))
    f = JointStateFilter(50, 2, [kill], RandomWalk(0.05), rounds=2, seed=0)
    f.init(prior(2))
    est = f.step(None)
    assert est.recovered and f.degenerate_steps == 2
    assert torch.isfinite(est.state).all() and torch.isfinite(est.log_weights).all()


def test_distributed_body_predictor_attracts_each_link_s_hypothesis_of_the_head():
    """With predictor="body", link i's target factor is the (3.13) attraction of the head that
    predict_links gives when every joint takes link i's state."""
    from inference.base import Surroundings
    from inference.distributed import DistributedFilter
    from models.densities import RandomWalk, target_attraction
    from models.kinematics import SnakeGeometry, predict_links

    geo = SnakeGeometry(n_joints=3)
    f = DistributedFilter(5, {0: (1,), 1: (0, 2), 2: (1,)}, RandomWalk(0.05), geometry=geo, sigma_a=0.4)
    x = torch.rand(3, 5, 2)
    s = Surroundings(torch.tensor([[0.0, 0.0], [-0.2, 0.0], [-0.4, 0.0], [-0.6, 0.0]]), torch.zeros(4), 0.3,
                     torch.tensor([2.0, 0.5]))
    got = f._inputs(x, s)
    for i in range(3):
        body = x[i][:, None, :].expand(5, 3, 2)
        expected = target_attraction(predict_links(body, s.link_xy[0], 0.0, 0.3, geo), s.target, 0.4)
        torch.testing.assert_close(got[i], expected)


def test_a_learned_density_plugs_into_the_same_interface():
    """A torch module trained to be the Gaussian observation likelihood (5.2.3) replaces the
    analytic factor; the filter's estimates then agree with the analytic filter's."""
    from inference.base import Prior
    from models.densities import gaussian_observation

    class LearnedObservation(torch.nn.Module):
        """log p(q | x) as a small network over the per-link residual q - x."""

        def __init__(self):
            super().__init__()
            self.net = torch.nn.Sequential(torch.nn.Linear(2, 32), torch.nn.Tanh(), torch.nn.Linear(32, 1))

        def forward(self, x_new, x_old, q, objects):
            if q is None:
                return torch.zeros(x_new.shape[0])
            return self.net(q - x_new).squeeze(-1).sum(-1)

    torch.manual_seed(0)
    learned = LearnedObservation()
    opt = torch.optim.Adam(learned.parameters(), lr=0.02)
    for _ in range(1500):  # fit the per-link log-density (up to a constant) on random residuals
        r = 0.25 * torch.randn(256, 1, 2)
        target = gaussian_observation(torch.zeros_like(r), r, 0.1, event_dims=1).squeeze(-1)
        pred = learned.net(r).squeeze(-1).squeeze(-1)
        loss = ((pred - pred.mean()) - (target - target.mean())).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    model = thesis_model("disbc-full")
    analytic = inference.compile(model, backend="sis", particles=400, seed=1, measurement="gaussian", params={"sigma_o": 0.1})
    plugged = inference.compile(model, backend="sis", particles=400, seed=1, densities={"observation": learned})
    assert any("LearnedObservation (given)" in line for line in plugged.factors)
    prior = Prior(torch.zeros(3, 2), torch.full((3, 2), 0.3))
    q = torch.tensor([[0.2, -0.1], [0.0, 0.15], [-0.2, 0.05]])
    with torch.no_grad():
        for f in (analytic, plugged):
            f.init(prior)
        for _ in range(5):
            a, b = analytic.step(q), plugged.step(q)
    torch.testing.assert_close(a.state, b.state, atol=0.03, rtol=0)
    with pytest.raises(inference.CompileError, match="not prior"):
        inference.compile(model, densities={"prior": learned})
    with pytest.raises(inference.CompileError, match="distributed"):
        inference.compile(model, backend="distributed", densities={"observation": learned})
