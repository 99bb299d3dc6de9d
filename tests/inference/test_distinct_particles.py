"""The near set's union taken over each resampled particle once (inference.terms.distinct_particles)."""

from __future__ import annotations

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import inference.terms as terms
from inference.base import Surroundings
from inference.terms import InputInfluence, distinct_particles
from models.kinematics import SnakeGeometry, link_centres


def _rows(x: torch.Tensor) -> list[list[float]]:
    return sorted(x.reshape(x.shape[0], -1).tolist())


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 12), st.integers(1, 60), st.integers(0, 2**31 - 1))
def test_the_distinct_particles_are_each_particle_once(distinct, n, seed):
    g = torch.Generator().manual_seed(seed)
    pool = torch.randn(distinct, 4, 2, generator=g)
    x = pool[torch.randint(0, distinct, (n,), generator=g)]
    got = distinct_particles(x)
    assert _rows(got) == sorted(list(r) for r in {tuple(r) for r in x.reshape(n, -1).tolist()}) and got.shape[1:] == x.shape[1:]


def test_only_exact_copies_merge():
    """Particles one float32 step apart stay apart; the order is that of each first copy."""
    a = torch.tensor([[0.1, 0.2]])
    b = torch.nextafter(a, torch.tensor(1.0))
    x = torch.stack([b, a, b, a])
    assert torch.equal(distinct_particles(x), torch.stack([b, a]))


def test_the_predicted_near_set_is_the_same_with_the_copies_or_without():
    """After resampling, the near set from the particles' predicted links (at every sweep
    instant) equals the one from the distinct particles, and an obstacle that only one rare
    particle's links reach is in it."""
    geo = SnakeGeometry(n_joints=4, horizon=1.0, sweep=3, anchor="centroid")
    g = torch.Generator().manual_seed(3)
    pool = torch.stack([torch.full((4,), 0.4), torch.zeros(4)], -1) + 0.2 * torch.randn(6, 4, 2, generator=g)
    x_old = pool[torch.tensor([0] * 40 + [1] * 30 + [2, 3, 4, 5])]
    body = torch.stack([-0.2 * torch.arange(5.0), torch.zeros(5)], -1)
    rare = link_centres(*terms.predicted_pose(pool[5:6], body[0], 0.0, 0.0, geo, offset=terms.centroid_offset(body)), geo)[0, 2]
    obstacles = torch.cat([rare[None] + torch.tensor([[0.0, 0.3]]), torch.randn(8, 2, generator=g)])
    s = Surroundings(body, torch.zeros(5), 0.0, None, obstacles, torch.full((9,), 0.05))
    masks = []
    for x in (x_old, distinct_particles(x_old)):
        influence = InputInfluence(geo, 0.2, 0.15, 1.001, 0.4, near="predicted")
        masks.append(influence.mask(s, x))
    assert torch.equal(masks[0], masks[1]) and bool(masks[0][:, 0].any())
