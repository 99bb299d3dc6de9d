"""The MNSF's propagation ratio (4.19) in its two forms (``propagation_ratio``): the MNSF against a
brute-force sum over each object's links at randomly drawn parameters, and the kernel form
doing what it exists for: near an object it lowers the weight of a particle whose neighbouring
links move incoherently, and it never raises a particle's weight for being nearer."""

from __future__ import annotations

import pytest
import torch

from inference import Surroundings
from inference.decoupled import MNSF
from models.densities import link_constraint, near_obstacles, propagation_kernel_ratio, repulsion_log_factor, stimulus_propagation
from models.kinematics import SnakeGeometry

L, N = 6, 32
GEO = SnakeGeometry(n_joints=L)
BODY = torch.stack([torch.tensor([-GEO.link_length * i, 0.0]) for i in range(L + 1)])


def brute_force(ratio: str, x_new, x_old, xy, near, obstacles, radii, sigma_c, sigma_r, alpha_r, reach):
    """(4.19) written out for one interaction group per object (objects far apart): per object,
    the stimulus on its first state link times the ratio over its consecutive state links."""
    near_state = near[1:].clone()
    near_state[0] |= near[0]  # the head link counts for the first joint's
    xs, v = xy[:, 1:], x_new - x_old
    total = torch.zeros(x_new.shape[0], dtype=x_new.dtype)
    for k in range(obstacles.shape[0]):
        links = near_state[:, k].nonzero().flatten().tolist()
        if not links:
            continue
        term = repulsion_log_factor(torch.linalg.vector_norm(xs[:, links[0]] - obstacles[k], dim=-1) - radii[k], sigma_r, alpha_r)
        for a, b in zip(links[:-1], links[1:], strict=True):
            gap = torch.linalg.vector_norm(xs[:, b] - obstacles[k], dim=-1) - radii[k]
            if ratio == "kernel":
                term = term + propagation_kernel_ratio(v[:, b], v[:, a], gap, sigma_c, reach)
            else:
                term = term + stimulus_propagation(v[:, b], v[:, a], gap, sigma_c, reach) - link_constraint(v[:, b], v[:, a], sigma_c)
        total = total + term
    return total


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("ratio", ["density", "kernel"])
def test_the_mnsf_equals_the_brute_force_sum_at_random_parameters(ratio, seed):
    g = torch.Generator().manual_seed(seed)
    u = lambda lo, hi: float(lo + (hi - lo) * torch.rand((), generator=g))  # noqa: E731
    sigma_c, sigma_r, alpha_r, reach, radius = u(0.03, 0.3), u(0.05, 0.3), u(1.0, 2.0), u(0.1, 0.6), u(0.2, 0.5)
    obstacles = torch.tensor([[-0.3, 0.15 + u(0, 0.1)], [-0.95, -0.2 - u(0, 0.1)]], dtype=torch.float64)
    radii = torch.tensor([u(0.02, 0.08), u(0.02, 0.08)], dtype=torch.float64)
    body = BODY.double()
    near = near_obstacles(body, obstacles, radii, radius)
    groups_apart = not (near[:, 0] & near[:, 1]).any()
    xy = body[None] + 0.04 * torch.randn(N, L + 1, 2, generator=g, dtype=torch.float64)
    x_old = 0.3 * torch.randn(N, L, 2, generator=g, dtype=torch.float64)
    x_new = x_old + 0.1 * torch.randn(N, L, 2, generator=g, dtype=torch.float64)
    m = MNSF(GEO, radius, sigma_c, sigma_r, alpha_r, reach, propagation_ratio=ratio)
    got = m.evaluate(x_new, x_old, xy, Surroundings(body, torch.zeros(L + 1), 0.0, None, obstacles, radii), near)
    if groups_apart:  # a group of one object each: the sum over a group's objects is that object's term
        expected = brute_force(ratio, x_new, x_old, xy, near, obstacles, radii, sigma_c, sigma_r, alpha_r, reach)
        torch.testing.assert_close(got, expected)
    else:  # one group of both: (4.13) sums their terms
        parts = [brute_force(ratio, x_new, x_old, xy, near & (torch.arange(2) == k), obstacles, radii, sigma_c, sigma_r, alpha_r,
                             reach) for k in range(2)]
        torch.testing.assert_close(got, torch.logsumexp(torch.stack(parts), 0))


def one_peg_beside_the_body(gap: float):
    """A peg of radius 0.05 beside links 2-4 at ``gap`` from link 3's centre line."""
    obstacles = torch.tensor([[float(BODY[3, 0]), 0.05 + gap]])
    return obstacles, torch.tensor([0.05])


def test_near_an_object_the_kernel_ratio_lowers_a_particle_whose_links_move_incoherently():
    x_old = torch.zeros(2, L, 2)
    x_new = x_old.clone()
    x_new[0] += 0.05  # every joint's shape moves alike
    x_new[1, ::2] += 0.05  # every other joint's moves
    x_new[1, 1::2] -= 0.05
    xy = BODY[None].expand(2, -1, -1)
    drops = {}
    for gap in (0.02, 0.2, 0.45):
        obstacles, radii = one_peg_beside_the_body(gap)
        near = near_obstacles(BODY, obstacles, radii, 0.5)
        m = MNSF(GEO, 0.5, 0.1, 0.15, 1.001, 0.3, propagation_ratio="kernel")
        lw = m.evaluate(x_new, x_old, xy, Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacles, radii), near)
        drops[gap] = float(lw[1] - lw[0])
    assert drops[0.02] < -1.0 and drops[0.02] < drops[0.2] < 0.0, drops  # the nearer, the stronger
    assert drops[0.45] > -0.25, drops  # beyond the reach only the links nearer than it are asked to move alike


def test_the_kernel_ratio_never_rewards_nearness_where_the_density_ratio_does():
    """Coherent increments, the body moved nearer the peg: the kernel form's MNSF does not rise
    (the stimulus falls); the density form's does (its narrower Gaussian's normaliser)."""
    x_old = torch.zeros(1, L, 2)
    x_new = x_old + 0.02
    obstacles, radii = one_peg_beside_the_body(0.3)
    near = near_obstacles(BODY, obstacles, radii, 0.5)
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacles, radii)
    closer = torch.stack([BODY + torch.tensor([0.0, dy]) for dy in (0.0, 0.1, 0.2, 0.25)])  # towards the peg
    got = {}
    for ratio in ("density", "kernel"):
        m = MNSF(GEO, 0.5, 0.1, 0.15, 1.001, 0.3, propagation_ratio=ratio)
        got[ratio] = [float(m.evaluate(x_new, x_old, xy[None], s, near)[0]) for xy in closer]
    assert all(b <= a + 1e-6 for a, b in zip(got["kernel"], got["kernel"][1:], strict=False)), got
    assert max(got["density"][1:]) > got["density"][0] + 0.5, got
