"""DisBC's target term on the anchored body (``predictor="anchored"``): each link's hypothesis of
the head is the one CenBC's kinematic model gives for the body with every joint at the link's
state, placed by the geometry's anchor; with the head anchor it is the head-anchored ``body`` one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

import inference
from inference import Surroundings
from inference.compile import CompileError
from inference.terms import InputInfluence
from models.densities import RandomWalk
from models.kinematics import SnakeGeometry
from models.zoo import controller_model
from pgm_snake.controllers.base import ControllerError
from pgm_snake.controllers.bayesian import BayesianSettings

L, N = 6, 24
GEO = SnakeGeometry(n_joints=L, horizon=1.0)
BODY = torch.stack([torch.tensor([-GEO.link_length * i, 0.0]) for i in range(L + 1)])


def target_terms(predictor: str, geo: SnakeGeometry, draw: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, Surroundings, float]:
    rng = np.random.default_rng(draw)
    sigma_a = float(rng.uniform(0.1, 0.8))
    f = inference.compile(controller_model("disbc", L), backend="distributed", particles=N, geometry=geo, dynamics=RandomWalk(1e-5),
                          target_prediction=predictor, params={"sigma_a": sigma_a}).filter
    g = torch.Generator().manual_seed(draw)
    yaw = 0.3 * torch.randn(L + 1, generator=g)
    xy = BODY + 0.05 * torch.randn(L + 1, 2, generator=g)
    s = Surroundings(xy, yaw, float(rng.uniform(0, 3)), torch.tensor([float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2))]),
                     torch.zeros(0, 2), torch.zeros(0))
    x = torch.stack([0.2 + 0.6 * torch.rand(L, N, generator=g), 0.4 * torch.randn(L, N, generator=g)], -1)
    return f._inputs(x, s), x, f.last_input_parts["target"], s, sigma_a


@pytest.mark.parametrize("draw", range(4))
def test_each_link_s_target_term_is_cenbc_s_on_the_body_with_every_joint_at_the_link_s_state(draw):
    geo = dataclasses.replace(GEO, anchor="centroid", horizon=float(np.random.default_rng(draw).uniform(0.5, 1.5)))
    got, x, _, s, sigma_a = target_terms("anchored", geo, draw)
    cenbc = InputInfluence(geo, sigma_a, 0.15, 1.001, 0.5)
    want = torch.stack([cenbc(x[link][:, None, :].expand(N, L, 2), None, None, s) for link in range(L)])
    assert float(want.std(1).min()) > 1e-3  # the drawn shapes do tell the particles apart
    torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-4)
    body, *_ = target_terms("body", geo, draw)
    assert float((got - body).abs().max()) > 1e-2  # the centroid anchor places the head elsewhere than the head-anchored model


@pytest.mark.parametrize("draw", range(3))
def test_with_the_head_anchor_the_anchored_head_is_the_head_anchored_one(draw):
    got, *_ = target_terms("anchored", GEO, draw)
    want, *_ = target_terms("body", GEO, draw)
    torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-4)


def test_only_the_distributed_backend_and_known_names_take_a_target_prediction():
    with pytest.raises(CompileError, match="target_prediction must be one of body, anchored, local"):
        inference.compile(controller_model("disbc", L), backend="distributed", particles=N, geometry=GEO, target_prediction="centre")
    with pytest.raises(CompileError, match="the distributed backend's"):
        inference.compile(controller_model("cenbc", L), backend="sis", particles=N, geometry=GEO, target_prediction="anchored")
    with pytest.raises(ControllerError, match="target_prediction must be one of"):
        BayesianSettings(target_prediction="centre")
