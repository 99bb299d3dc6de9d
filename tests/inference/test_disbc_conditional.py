"""DisBC's conditional obstacle prediction (``obstacle_prediction="conditional"``): each link's
particle is scored by CenBC's repulsion (3.14) on the whole body predicted with that link's joint
at the particle's state and every other joint at its current estimate. Checked against CenBC's
own input term (:class:`inference.terms.InputInfluence`) body by body at drawn parameters, for
the weight it exists to lower (the worker mode: tests/inference/test_workers.py)."""

import dataclasses

import numpy as np
import pytest
import torch

import inference
from inference import Prior, Surroundings
from inference.distributed import DistributedFilter
from inference.terms import InputInfluence
from models.densities import RandomWalk
from models.kinematics import SnakeGeometry, centroid_offset, link_centres, predict_links, predicted_pose, swept, travel_heading
from models.zoo import controller_model

L, N = 6, 24
GEO = SnakeGeometry(n_joints=L, horizon=1.0)
BODY = torch.stack([torch.tensor([-GEO.link_length * i, 0.0]) for i in range(L + 1)])


@pytest.mark.parametrize("draw", range(4))
def test_each_link_s_factor_is_cenbc_s_repulsion_of_the_body_with_the_others_at_their_estimates(draw):
    rng = np.random.default_rng(draw)
    sigma_r, alpha_r, weight_r = rng.uniform(0.05, 0.3), rng.uniform(1.0005, 1.5), rng.uniform(0.3, 5.0)
    geo = dataclasses.replace(GEO, sweep=int(rng.integers(1, 5)), anchor=("head", "centroid")[draw % 2])
    params = {"sigma_r": sigma_r, "alpha_r": alpha_r, "weight_r": weight_r, "radius": 1.5}
    f = inference.compile(controller_model("disbc", L), backend="distributed", particles=N, geometry=geo, near="current",
                          dynamics=RandomWalk(1e-5), obstacle_prediction="conditional", params=params).filter
    g = torch.Generator().manual_seed(draw)
    yaw = 0.2 * torch.randn(L + 1, generator=g)
    xy = BODY + 0.05 * torch.randn(L + 1, 2, generator=g)
    t = float(rng.uniform(0, 3))
    others = torch.stack([0.2 + 0.6 * torch.rand(L, generator=g), 0.3 * torch.randn(L, generator=g)], -1)
    ahead = link_centres(*predicted_pose(others[None], xy[0], travel_heading(yaw), t, geo, offset=centroid_offset(xy)), geo)[0]
    obstacles = ahead[torch.randint(0, L + 1, (5,), generator=g)] + 0.15 * torch.randn(5, 2, generator=g)  # where the body goes
    s = Surroundings(xy, yaw, t, None, obstacles, torch.full((5,), 0.05))
    x = torch.stack([0.2 + 0.6 * torch.rand(L, N, generator=g), 0.4 * torch.randn(L, N, generator=g)], -1)
    got = f._conditional_obstacles(x, s, travel_heading(yaw), others)
    cenbc = InputInfluence(geo, 0.2, sigma_r, alpha_r, 1.5, near="current", weight_r=weight_r)
    want = torch.empty(L, N)
    for link in range(L):
        bodies = others.expand(N, L, 2).clone()
        bodies[:, link] = x[link]
        want[link] = cenbc(bodies, None, None, s)
    assert float(want.std(1).max()) > 0.05  # the drawn scenes do move the weights
    torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-4)


def predicted_body(link_state, others, geo):
    x = others.clone()
    x[LINK] = link_state
    return [predict_links(x[None], BODY[0], 0.0, 0.0, g)[0] for g in swept(geo)]


LINK = 4
HIT, CLEAR = torch.tensor([0.3, 1.2]), torch.tensor([0.3, -1.2])  # joint LINK bent one way or the other


def test_an_obstacle_on_the_body_one_link_s_hypothesis_predicts_lowers_that_link_s_particle():
    """The obstacle sits on the body predicted if joint LINK took HIT (the others at their
    estimates), clear of CLEAR's body at every instant: it lowers HIT's particles of that link
    against CLEAR's, and moves no other link's weights apart."""
    others = torch.tensor([0.3, 0.0]).expand(L, 2).clone()
    hit, clear = predicted_body(HIT, others, GEO)[-1], torch.cat(predicted_body(CLEAR, others, GEO))
    far = sorted(hit, key=lambda p: -float(torch.cdist(p[None], clear).min()))
    assert torch.cdist(far[0][None], clear).min() > 0.6, "no link of HIT's predicted body lies clear of CLEAR's"
    f = inference.compile(controller_model("disbc", L), backend="distributed", particles=N, geometry=GEO, near="predicted",
                          dynamics=RandomWalk(1e-5), obstacle_prediction="conditional")
    xl = others[:, None, :].expand(L, N, 2).clone()
    xl[LINK, : N // 2], xl[LINK, N // 2:] = HIT, CLEAR

    def log_weights(obstacles):
        f.init(Prior(others, torch.full((L, 2), 1e-7)))  # the estimate: the others' state
        f.particles = xl.clone()
        s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacles, torch.full((len(obstacles),), 0.05))
        return f.step(None, s).log_weights

    drop = log_weights(far[0][None]) - log_weights(torch.zeros(0, 2))
    assert float(drop[LINK, : N // 2].mean() - drop[LINK, N // 2:].mean()) < -0.5
    for other in set(range(L)) - {LINK}:  # every particle of another link holds the same state: its weights stay level
        assert float(drop[other].max() - drop[other].min()) < 1e-4


def test_a_filter_hosting_some_joints_needs_the_others_and_the_sum_has_no_form():
    kw = dict(geometry=SnakeGeometry(n_joints=4), obstacle_prediction="conditional")
    f = DistributedFilter(8, {0: (), 1: ()}, RandomWalk(0.05), link_index=[1, 2], **kw)
    f.init(Prior(torch.full((2, 2), 0.3), torch.full((2, 2), 0.1)))
    xy = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(5)])
    s = Surroundings(xy, torch.zeros(5), 0.0, None, torch.tensor([[0.1, 0.15]]), torch.tensor([0.05]))
    f.propagate(None)
    with pytest.raises(ValueError, match="hosts 2 of the robot's 4 joints"):
        f.weigh(torch.zeros(2, 8), s, [])
    with pytest.raises(ValueError, match=r"others must be every joint's estimate \[4, 2\]"):
        f.weigh(torch.zeros(2, 8), s, [], others=torch.zeros(2, 2))
    assert torch.isfinite(f.weigh(torch.zeros(2, 8), s, [], others=torch.full((4, 2), 0.3)).state).all()
    with pytest.raises(ValueError, match="combine='sum' has no form"):
        DistributedFilter(8, {0: (), 1: ()}, RandomWalk(0.05), combine="sum", **kw)


def test_the_share_is_the_conditional_factor_over_the_number_of_joints():
    g = torch.Generator().manual_seed(7)
    s = Surroundings(BODY, torch.zeros(L + 1), 0.4, None, BODY[1:4] + torch.tensor([0.8, 0.1]), torch.full((3,), 0.05))
    others = torch.stack([0.2 + 0.6 * torch.rand(L, generator=g), 0.3 * torch.randn(L, generator=g)], -1)
    x = torch.stack([0.2 + 0.6 * torch.rand(L, N, generator=g), 0.6 * torch.randn(L, N, generator=g)], -1)
    whole, share = (DistributedFilter(N, {i: () for i in range(L)}, RandomWalk(0.05), geometry=GEO, obstacle_prediction=p, radius=1.5)
                    ._conditional_obstacles(x, s, 0.0, others) for p in ("conditional", "conditional-share"))
    assert float(whole.std(1).max()) > 0.05
    torch.testing.assert_close(share, whole / L)


def test_the_amplitude_form_varies_the_link_s_amplitude_alone():
    """``conditional-amplitude``: the link's joint takes the particle's amplitude and keeps its
    estimated offset, so particles that differ only in their offset score alike, and the factor is
    the conditional one of particles whose offset is the estimate's."""
    g = torch.Generator().manual_seed(3)
    s = Surroundings(BODY, torch.zeros(L + 1), 0.4, None, BODY[1:4] + torch.tensor([0.8, 0.1]), torch.full((3,), 0.05))
    others = torch.stack([0.2 + 0.6 * torch.rand(L, generator=g), 0.3 * torch.randn(L, generator=g)], -1)
    x = torch.stack([0.2 + 0.6 * torch.rand(L, N, generator=g), 0.6 * torch.randn(L, N, generator=g)], -1)
    amp, whole = (DistributedFilter(N, {i: () for i in range(L)}, RandomWalk(0.05), geometry=GEO, obstacle_prediction=p, radius=1.5)
                  for p in ("conditional-amplitude", "conditional"))
    at_estimate = x.clone()
    at_estimate[..., 1] = others[:, None, 1]
    got = amp._conditional_obstacles(x, s, 0.0, others)
    assert float(got.std(1).max()) > 0.05
    torch.testing.assert_close(got, whole._conditional_obstacles(at_estimate, s, 0.0, others))
    shifted = x.clone()
    shifted[..., 1] += 0.5  # the offsets changed, the amplitudes not: the same factor
    torch.testing.assert_close(amp._conditional_obstacles(shifted, s, 0.0, others), got)
