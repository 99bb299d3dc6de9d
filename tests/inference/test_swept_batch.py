"""The sweep's instants in one batch (``predicted_pose(..., horizons=)``) give, to the bit, what
one call per instant gives: the predicted bodies, the near set, CenBC's repulsion and DecBC's MNSF.
The batch exists for speed only (fewer tensor operations per step), so any difference is a bug;
drawn sizes, parameters, anchors and sweeps, never the defaults alone."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from inference.base import Surroundings
from inference.decoupled import MNSF
from inference.terms import InputInfluence, body_obstacle_log_factor
from models.densities import near_predicted_obstacles
from models.kinematics import SnakeGeometry, centroid_offset, link_centres, predicted_pose, swept, swept_horizons


def _draw(seed: int):
    """A geometry, particles, a current body and obstacles, all drawn."""
    g = torch.Generator().manual_seed(seed)
    u = lambda lo, hi: float(lo + (hi - lo) * torch.rand(1, generator=g))  # noqa: E731
    L = int(torch.randint(2, 12, (1,), generator=g))
    n = int(torch.randint(1, 200, (1,), generator=g))
    geo = SnakeGeometry(n_joints=L, link_length=u(0.05, 0.3), omega=u(0.5, 4.0), speed_gain=u(0.0, 2.0), speed_offset=u(0.0, 0.6),
                        turn_gain=u(0.0, 5.0), horizon=u(0.1, 2.0), anchor=("head", "centroid")[seed % 2],
                        sweep=int(torch.randint(2, 7, (1,), generator=g)))
    x = torch.stack([u(0.1, 0.8) + 0.2 * torch.randn(n, L, generator=g), 0.3 * torch.randn(n, L, generator=g)], dim=-1)
    body = torch.stack([-geo.link_length * torch.arange(L + 1, dtype=torch.float32), 0.05 * torch.randn(L + 1, generator=g)], dim=-1)
    k = int(torch.randint(1, 30, (1,), generator=g))
    obstacles = 2.0 * torch.randn(k, 2, generator=g)
    radii = 0.02 + 0.2 * torch.rand(k, generator=g)
    s = Surroundings(body, 0.1 * torch.randn(L + 1, generator=g), u(0.0, 40.0), torch.tensor([3.0, 0.5]), obstacles, radii)
    return geo, x, s, u


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([torch.float32, torch.float64]))
def test_the_batched_prediction_is_each_instants_to_the_bit(seed, dtype):
    geo, x, s, u = _draw(seed)
    x, head, offset = x.to(dtype), s.link_xy[0].to(dtype), centroid_offset(s.link_xy).to(dtype)
    heading = u(-3.0, 3.0)
    batch = predicted_pose(x, head, heading, s.time, geo, offset=offset, horizons=swept_horizons(geo))
    centres = link_centres(*batch, geo)
    for k, g in enumerate(swept(geo)):
        one = predicted_pose(x, head, heading, s.time, g, offset=offset)
        for a, b in zip((*one, link_centres(*one, g)), (batch[0][k], batch[1][k], batch[2][k], centres[k]), strict=True):
            assert torch.equal(a, b)


@pytest.mark.parametrize("seed", range(8))
def test_the_near_set_of_the_batch_is_the_union_of_each_instants(seed):
    geo, x, s, u = _draw(seed)
    radius = u(0.05, 0.6)
    term = InputInfluence(geo, 0.2, 0.15, 1.5, radius, near="predicted")
    got = term.mask(s, x)
    want = None
    for g in swept(geo):
        m = near_predicted_obstacles(link_centres(*predicted_pose(x, s.link_xy[0], term.heading(s), s.time, g, offset=term.offset(s)), g),
                                     s.obstacles, s.radii, radius)
        want = m if want is None else want | m
    assert torch.equal(got, want)


@pytest.mark.parametrize("seed", range(8))
def test_the_batched_repulsion_is_the_one_of_each_instant_multiplied(seed):
    geo, x, s, u = _draw(seed)
    sigma_r, alpha_r, weight_r = u(0.05, 0.4), u(1.01, 3.0), u(0.5, 10.0)
    offset, heading = centroid_offset(s.link_xy), u(-3.0, 3.0)
    batch = predicted_pose(x, s.link_xy[0], heading, s.time, geo, offset=offset, horizons=swept_horizons(geo))
    one_by_one = [predicted_pose(x, s.link_xy[0], heading, s.time, g, offset=offset) for g in swept(geo)]
    pairs = torch.ones(geo.n_joints + 1, s.obstacles.shape[0], dtype=torch.bool).nonzero(as_tuple=True)  # every pair
    got = body_obstacle_log_factor(batch, geo, s, pairs, sigma_r, alpha_r, weight_r)
    want = None
    for pose in one_by_one:  # each instant on its own, added in the sweep's order
        term = body_obstacle_log_factor([pose], geo, s, pairs, sigma_r, alpha_r, weight_r)
        want = term if want is None else want + term
    assert torch.equal(got, want)
    assert torch.equal(got, body_obstacle_log_factor(one_by_one, geo, s, pairs, sigma_r, alpha_r, weight_r))
    assert float(got.max() - got.min()) > 0.0  # the drawn obstacles move the weights


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("stimulus_link", ["nearest", "first"])
def test_the_batched_mnsf_is_the_one_with_the_earlier_instants_given_apart(seed, stimulus_link):
    geo, x, s, u = _draw(seed)
    offset, heading = centroid_offset(s.link_xy), u(-3.0, 3.0)
    x_old = x + 0.05 * torch.randn(x.shape, generator=torch.Generator().manual_seed(seed))
    hx, hy, hh = predicted_pose(x, s.link_xy[0], heading, s.time, geo, offset=offset, horizons=swept_horizons(geo))
    xy = link_centres(hx, hy, hh, geo)
    near = InputInfluence(geo, 0.2, 0.15, 1.5, u(0.3, 1.0), near="predicted").mask(s, x_old)
    m = MNSF(geo, 0.5, u(0.05, 0.3), u(0.05, 0.4), u(1.01, 3.0), u(0.1, 1.0), stimulus_link=stimulus_link, propagation_ratio="kernel",
             weight_r=u(0.5, 5.0), object_combine=("product", "sum")[seed % 2])
    got = m.evaluate(x, x_old, xy, s, near, hh)
    apart = m.evaluate(x, x_old, xy[-1], s, near, hh[-1], earlier=[(xy[k], hh[k]) for k in range(geo.sweep - 1)])
    assert torch.equal(got, apart)
    with pytest.raises(ValueError, match="either in one batch or as earlier"):
        m.evaluate(x, x_old, xy, s, near, hh, earlier=[(xy[0], hh[0])])


def test_the_input_influence_scores_the_sweep_as_before_on_a_closed_loop_step():
    """The whole term (target, near set, repulsion) against its parts worked out one instant at a
    time, at a drawn step with a sweep of four."""
    geo, x, s, u = _draw(11)
    geo = dataclasses.replace(geo, sweep=4)
    term = InputInfluence(geo, 0.3, 0.2, 1.2, 0.5, near="predicted", weight_r=2.0)
    x_old = x + 0.02
    got = term(x, x_old, None, s)
    offset, heading = term.offset(s), term.heading(s)
    poses = [predicted_pose(x, s.link_xy[0], heading, s.time, g, offset=offset) for g in swept(geo)]
    hx, hy, _ = poses[-1]
    dx, dy = hx - s.target[0], hy - s.target[1]
    target = (dx * dx + dy * dy) * (-1.0 / 0.3**2)
    rep = body_obstacle_log_factor(poses, geo, s, term.near_pairs(s, x_old), 0.2, 1.2, 2.0)
    assert torch.equal(got, target + rep)
