import math

import torch
from torch.distributions import Normal

from models.densities import (
    RandomWalk,
    bhattacharyya_gaussian,
    near_obstacles,
    normal_log_prob,
    obstacle_repulsion,
    shape_likelihood,
    target_attraction,
)
from models.kinematics import SnakeGeometry, predict_links


def test_normal_log_prob_equals_torch_distributions():
    g = torch.Generator().manual_seed(0)
    x, mu = torch.randn(10, 3, generator=g), torch.randn(10, 3, generator=g)
    torch.testing.assert_close(normal_log_prob(x, mu, 0.3), Normal(mu, 0.3).log_prob(x))
    scale = torch.rand(10, 1, generator=g) + 0.1
    torch.testing.assert_close(normal_log_prob(x, mu, scale), Normal(mu, scale).log_prob(x))


def test_bhattacharyya_closed_forms():
    mu1, mu2 = torch.tensor([0.0]), torch.tensor([2.0])
    v = torch.tensor([0.5])
    assert bhattacharyya_gaussian(mu1, v, mu2, v).item() == 4 / (8 * 0.5)
    x = torch.zeros(3, 2, 2)
    q = torch.ones(2, 2)
    expected = -((4 / (8 * 0.01)) ** 2) / 0.5**2
    torch.testing.assert_close(shape_likelihood(x, q, 0.5), torch.full((3,), expected))
    general = shape_likelihood(x, q, 0.5, particle_var=0.01, observation_var=0.01 + 1e-12)
    torch.testing.assert_close(general, torch.full((3,), expected), rtol=1e-4, atol=1e-3)


def test_repulsion_dense_and_gathered_paths_agree_and_only_near_obstacles_count():
    g = torch.Generator().manual_seed(1)
    xy = torch.randn(40, 9, 2, generator=g)
    obstacles, radii = torch.randn(20, 2, generator=g), torch.full((20,), 0.05)
    mask = near_obstacles(xy[0], obstacles, radii, 0.8)
    dense = obstacle_repulsion(xy, obstacles, radii, mask, 0.15, 1.05)
    gathered = obstacle_repulsion(xy, obstacles, radii, mask, 0.15, 1.05, pairs=mask.nonzero(as_tuple=True))
    torch.testing.assert_close(dense, gathered, atol=1e-5, rtol=1e-5)
    none = torch.zeros_like(mask)
    assert torch.equal(obstacle_repulsion(xy, obstacles, radii, none, 0.15, 1.05), torch.zeros(40))
    assert torch.all(dense <= 0)


def test_attraction_prefers_the_particle_heading_to_the_target():
    geo = SnakeGeometry(n_joints=4, link_length=0.2, horizon=1.0)
    slow, fast = torch.zeros(1, 4, 2), torch.zeros(1, 4, 2)
    fast[..., 0] = 0.6  # larger amplitude: the head advances further
    x = torch.cat([slow, fast])
    xy = predict_links(x, torch.tensor([0.0, 0.0]), 0.0, 0.0, geo)
    lp = target_attraction(xy, torch.tensor([3.0, 0.0]), 2.0)
    assert lp[1] > lp[0]
    assert math.isclose(xy[1, 0, 0].item(), (geo.speed_offset + 0.6 * geo.speed_gain) * 1.0, rel_tol=1e-6)
    assert math.isclose(xy[0, -1, 0].item(), geo.speed_offset * 1.0 - 0.8, abs_tol=1e-6)


def test_random_walk_log_prob_shapes():
    g = torch.Generator().manual_seed(0)
    rw = RandomWalk(0.1)
    x = torch.zeros(5, 3, 2)
    assert rw.log_prob(rw.sample(x, g), x).shape == (5,)
    assert rw.log_prob(x, x, event_dims=1).shape == (5, 3)


# ------------------------------------------------------------------ the MNSF's propagation ratio (4.15)
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from models.densities import SnakeInput, link_constraint, propagation_kernel_ratio, stimulus_propagation  # noqa: E402

_finite = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(v=st.lists(_finite, min_size=4, max_size=4), gaps=st.tuples(st.floats(-0.1, 2.0), st.floats(-0.1, 2.0)),
       sigma_c=st.floats(0.01, 1.0), reach=st.floats(0.01, 1.0))
def test_the_kernel_propagation_ratio_cannot_reward_nearness(v, gaps, sigma_c, reach):
    """At any increments, drawn gaps and parameters: at most 0, never larger at the nearer gap,
    0 beyond ``reach`` and for coherent increments."""
    v_next, v_prev = torch.tensor([v[:2]], dtype=torch.float64), torch.tensor([v[2:]], dtype=torch.float64)
    near, far = sorted(gaps)
    r_near, r_far = (float(propagation_kernel_ratio(v_next, v_prev, torch.tensor([g], dtype=torch.float64), sigma_c, reach))
                     for g in (near, far))
    assert r_near <= r_far + 1e-12 and r_far <= 1e-12
    if near >= reach:
        assert r_near == 0.0
    assert float(propagation_kernel_ratio(v_prev, v_prev, torch.tensor([near], dtype=torch.float64), sigma_c, reach)) == 0.0


def test_the_density_propagation_ratio_rewards_nearness_at_coherent_increments():
    """What the kernel form is for: the normalised ratio is positive at contact for equal increments
    (``D log sqrt(2)`` with D = 2), and larger there than at the reach."""
    v = torch.zeros(1, 2)
    ratio = lambda g: float(stimulus_propagation(v, v, torch.tensor([g]), 0.1, 0.3) - link_constraint(v, v, 0.1))  # noqa: E731
    assert math.isclose(ratio(0.0), math.log(2.0), rel_tol=1e-5) and ratio(0.0) > ratio(0.3) + 0.5


def test_snake_input_checks_its_propagation_ratio():
    import pytest

    assert SnakeInput().propagation_ratio == "density" and SnakeInput(propagation_ratio="kernel").propagation_ratio == "kernel"
    with pytest.raises(ValueError, match="propagation_ratio must be one of density, kernel"):
        SnakeInput(propagation_ratio="flat")

    class Learned:
        kind = "stimulus-propagation"

    with pytest.raises(ValueError, match="'kernel' is the analytic"):
        SnakeInput(propagation_ratio="kernel", propagation=Learned())
