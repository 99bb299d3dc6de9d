"""The reflected random walk (issue 12): particles kept inside the range the gait commands."""

import pytest
import torch

import inference
from inference import CompileError, Prior, Surroundings
from models.densities import ReflectedRandomWalk
from models.kinematics import SnakeGeometry
from models.zoo import controller_model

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
