"""The reflected random walk (issue 12): particles kept inside the range the gait commands."""

import pytest
import torch

import inference
from inference import CompileError, Prior, Surroundings
from models.densities import ModulatedRandomWalk, ReflectedRandomWalk
from models.kinematics import SnakeGeometry
from models.zoo import coach_model, controller_model

BOX = ReflectedRandomWalk((0.05, 0.08), (0.2, -0.5), (0.6, 0.5))


def test_draws_stay_in_the_box_and_the_density_integrates_to_one():
    g = torch.Generator().manual_seed(0)
    x = torch.tensor([[[0.59, 0.49]]]).expand(50000, 1, 2)
    y = BOX.sample(x, g)
    assert bool((y[..., 0] >= 0.2).all() and (y[..., 0] <= 0.6).all() and (y[..., 1].abs() <= 0.5).all())
    # the density of the reflected walk integrates to one over the box (midpoint sums, 200 x 200 cells)
    a = 0.2 + (torch.arange(200) + 0.5) * (0.4 / 200)
    o = -0.5 + (torch.arange(200) + 0.5) * (1.0 / 200)
    pts = torch.stack(torch.meshgrid(a, o, indexing="ij"), -1).reshape(-1, 1, 2)
    dens = torch.exp(BOX.log_prob(pts, torch.tensor([[[0.59, 0.49]]]).expand(len(pts), 1, 2)))
    assert float(dens.sum() * (0.4 / 200) * (1.0 / 200)) == pytest.approx(1.0, abs=0.01)


def test_a_filter_with_the_reflected_walk_keeps_its_particles_in_the_gait_s_range():
    L = 4
    f = inference.compile(controller_model("cenbc", L), particles=200, rounds=3, geometry=SnakeGeometry(n_joints=L),
                          dynamics=ReflectedRandomWalk((0.05, 0.08), (0.2, -0.5), (0.6, 0.5)))
    f.init(Prior(torch.full((L, 2), 0.55), torch.full((L, 2), 0.1)))
    xy = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(L + 1)])
    s = Surroundings(xy, torch.zeros(L + 1), 0.0, torch.tensor([5.0, 0.0]))  # a far target rewards amplitude
    for _ in range(20):
        est = f.step(torch.full((L, 2), 0.58), s)
    amp = est.particles[..., 0]
    assert float(amp.max()) <= 0.6 + 1e-6 and float(amp.min()) >= 0.2 - 1e-6
    with pytest.raises(CompileError, match="reflects at bounds"):
        inference.compile(controller_model("cenbc", L), particles=20, geometry=SnakeGeometry(n_joints=L), fused="eager",
                          dynamics=BOX)


def test_bad_boxes_are_refused():
    with pytest.raises(ValueError, match="low < high"):
        ReflectedRandomWalk((0.1, 0.1), (0.6, 0.0), (0.2, 1.0))
    with pytest.raises(ValueError, match="ReflectedRandomWalk parameter sigma must be a finite number"):
        ReflectedRandomWalk((0.1, float("nan")), (0.2, -0.5), (0.6, 0.5))


# ------------------------------------------------------------------ a shared increment (shared=...)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_shared_increment_is_one_draw_per_particle_and_its_density_counts_it_once(seed):
    g = torch.Generator().manual_seed(seed)
    sigma = tuple(float(v) for v in 0.01 + 0.05 * torch.rand(2, generator=g))
    walk = ReflectedRandomWalk(sigma, (-5.0, -5.0), (5.0, 5.0), shared=(0,))  # a box too wide to reflect here
    L = int(torch.randint(2, 7, (), generator=g))
    x = 0.3 * torch.randn(100, L, 2, generator=g)
    y = walk.sample(x, g)
    step = y - x
    torch.testing.assert_close(step[..., 0], step[..., :1, 0].expand(-1, L))  # every link alike
    assert float((step[..., 1] - step[..., :1, 1]).abs().max()) > 1e-3  # the offsets' apart
    # the density: the first link's amplitude increment once, every offset's increment
    expected = (torch.distributions.Normal(0.0, sigma[0]).log_prob(step[:, 0, 0])
                + torch.distributions.Normal(0.0, sigma[1]).log_prob(step[..., 1]).sum(-1))
    torch.testing.assert_close(walk.log_prob(y, x), expected, rtol=1e-4, atol=1e-4)
    with pytest.raises(ValueError, match="event_dims=2"):
        walk.log_prob(y, x, event_dims=1)


def test_a_filter_with_the_shared_amplitude_moves_a_particle_s_amplitudes_as_one():
    L = 5
    spreads = {}
    for shared in ((), (0,)):
        f = inference.compile(controller_model("cenbc", L), particles=200, rounds=3, geometry=SnakeGeometry(n_joints=L),
                              dynamics=ReflectedRandomWalk((0.03, 0.04), (0.2, -0.5), (0.6, 0.5), shared=shared))
        f.init(Prior(torch.tensor([[0.4, 0.0]] * L), torch.tensor([[1e-6, 0.05]] * L)))
        xy = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(L + 1)])
        s = Surroundings(xy, torch.zeros(L + 1), 0.0, torch.tensor([5.0, 0.0]))
        for _ in range(10):
            est = f.step(torch.full((L, 2), 0.4), s)
        amp = est.particles[..., 0]
        spreads[shared] = (float(amp.std(dim=1).max()), float(amp[:, 0].std()))  # within a particle, across particles
    assert spreads[(0,)][0] < 1e-5 and spreads[(0,)][1] > 1e-3, spreads  # the particles still differ
    assert spreads[()][0] > 0.01, spreads


def test_a_shared_increment_is_refused_where_it_has_no_form():
    with pytest.raises(ValueError, match="distinct component indices"):
        ReflectedRandomWalk((0.1, 0.1), (0.2, -0.5), (0.6, 0.5), shared=(2,))
    with pytest.raises(ValueError, match="distinct component indices"):
        ReflectedRandomWalk((0.1, 0.1), (0.2, -0.5), (0.6, 0.5), shared=(0, 0))
    with pytest.raises(CompileError, match="distributed backend filters each link apart"):
        inference.compile(controller_model("disbc", 3), backend="distributed", particles=20, geometry=SnakeGeometry(n_joints=3),
                          dynamics=ReflectedRandomWalk((0.1, 0.1), (0.2, -0.5), (0.6, 0.5), shared=(0,)))
    from pgm_snake.controllers import ControllerError, make_controller

    with pytest.raises(ControllerError, match="DisBC filters each link apart"):
        make_controller("disbc", shared_amplitude=True)
    with pytest.raises(ControllerError, match="reflect=True"):
        make_controller("cenbc", shared_amplitude=True, reflect=False)
    with pytest.raises(ControllerError, match="shared_amplitude must be True or False"):
        make_controller("decbc", shared_amplitude="yes")


# ------------------------------------------------------------------ the coach's modulated walk, bounded
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_bounded_modulated_walk_is_the_reflected_walk_shifted_by_k_times_the_action(seed):
    """At drawn parameters: with k = 0 (or no action) it draws exactly what ReflectedRandomWalk
    draws; with an action it is that walk from ``x + k a`` held in the box, its draws in the box,
    its density one over the box, a mean shift of k a away from the bounds, and a push past the
    cap holding the draws at the cap's side."""
    g = torch.Generator().manual_seed(seed)
    sigma = tuple(float(v) for v in 0.02 + 0.08 * torch.rand(2, generator=g))
    k = float(0.5 + 3 * torch.rand((), generator=g))
    low, high = (0.2, -0.5), (0.6, 0.5)
    boxed, plain = ModulatedRandomWalk(sigma, k, low=low, high=high), ReflectedRandomWalk(sigma, low, high)
    x = torch.stack([0.2 + 0.4 * torch.rand(300, 3, generator=g), -0.5 + torch.rand(300, 3, generator=g)], -1)
    for action in (None, torch.zeros(2)):
        a = boxed.sample(x, torch.Generator().manual_seed(seed), action) if action is not None else \
            boxed.sample(x, torch.Generator().manual_seed(seed))
        torch.testing.assert_close(a, plain.sample(x, torch.Generator().manual_seed(seed)), rtol=0, atol=0)
    act = torch.tensor([0.05, -0.1]) * float(torch.rand((), generator=g))
    y = boxed.sample(x, g, act)
    assert bool((y[..., 0] >= 0.2).all() and (y[..., 0] <= 0.6).all() and (y[..., 1].abs() <= 0.5).all())
    torch.testing.assert_close(boxed.log_prob(y, x, act), plain.log_prob(y, boxed.mean(x, act)))
    # the density over the box integrates to one, from a mean the action pushes out of it
    x0, push = torch.tensor([[[0.59, 0.49]]]), torch.tensor([0.03, 0.04])
    a_ = 0.2 + (torch.arange(200) + 0.5) * (0.4 / 200)
    o_ = -0.5 + (torch.arange(200) + 0.5) * (1.0 / 200)
    pts = torch.stack(torch.meshgrid(a_, o_, indexing="ij"), -1).reshape(-1, 1, 2)
    dens = torch.exp(boxed.log_prob(pts, x0.expand(len(pts), 1, 2), push))
    assert float(dens.sum() * (0.4 / 200) * (1.0 / 200)) == pytest.approx(1.0, abs=0.01)
    # well inside the box, the draws' mean moves by k a
    mid = torch.tensor([[[0.4, 0.0]]]).expand(40000, 1, 2)
    small = ModulatedRandomWalk((0.005, 0.005), k, low=low, high=high)
    shift = small.sample(mid, g, torch.tensor([0.01, -0.01])).mean(0)[0] - mid[0, 0]
    torch.testing.assert_close(shift, torch.tensor([0.01 * k, -0.01 * k]), atol=2e-4, rtol=0)
    # at the cap a push up keeps the amplitude there: it never becomes a push down
    top = torch.tensor([[[0.6, 0.0]]]).expand(40000, 1, 2)
    held = small.sample(top, g, torch.tensor([0.05, 0.0]))[:, 0, 0]
    kept = small.sample(top, g, torch.tensor([0.0, 0.0]))[:, 0, 0]
    assert float(held.mean()) == pytest.approx(float(kept.mean()), abs=2e-4) and float(held.mean()) > 0.6 - 0.005


def test_the_bounded_modulated_walk_refuses_half_a_box_and_has_no_fused_form():
    with pytest.raises(ValueError, match="both bounds"):
        ModulatedRandomWalk((0.02, 0.04), 1.0, low=(0.2, -0.5))
    with pytest.raises(ValueError, match="low < high"):
        ModulatedRandomWalk((0.02, 0.04), 1.0, low=(0.6, -0.5), high=(0.2, 0.5))
    with pytest.raises(ValueError, match="one sigma, low and high per component"):
        ModulatedRandomWalk((0.02, 0.04), 1.0, low=(0.2,), high=(0.6,))
    L = 3
    with pytest.raises((CompileError, ValueError), match="modulated by an action"):
        inference.compile(coach_model(1.0, bounds=((0.2, -0.5), (0.6, 0.5))), particles=20, geometry=SnakeGeometry(n_joints=L),
                          fused="eager")
