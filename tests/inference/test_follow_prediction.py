"""The head filters' follow-the-leader prediction (``HeadInput.follow_lag``, ``pfc`` with
``follow=True``): joint ``l`` takes a new head shape ``l`` lags on and holds its command until
then, so the body is predicted at each joint's time-weighted mean of the two. Checked against the
kinematic model on hand-built shapes at drawn lags, horizons and sweeps, for the weight the head's
repulsion exists to lower, and in the closed loop."""

import dataclasses
import functools

import numpy as np
import pytest
import torch

import inference
from inference import Prior, Surroundings
from models.densities import HeadInput, RandomWalk, near_predicted_obstacles, obstacle_repulsion, target_attraction
from models.kinematics import SnakeGeometry, centroid_offset, predict_links, swept, travel_heading
from models.zoo import head_filter_model

L, N = 6, 32
GEO = SnakeGeometry(n_joints=L, horizon=1.0)
BODY = torch.stack([torch.tensor([-GEO.link_length * i, 0.0]) for i in range(L + 1)])


@pytest.mark.parametrize("draw", range(3))
def test_the_parts_are_the_head_s_terms_on_the_time_weighted_shapes(draw):
    rng = np.random.default_rng(draw)
    lag, geo = float(rng.uniform(0.05, 0.4)), dataclasses.replace(GEO, horizon=float(rng.uniform(0.5, 1.5)), sweep=int(rng.integers(1, 4)))
    g = torch.Generator().manual_seed(draw)
    held = torch.stack([0.2 + 0.5 * torch.rand(L, generator=g), 0.3 * torch.randn(L, generator=g)], -1)
    x = torch.stack([0.2 + 0.5 * torch.rand(N, 1, generator=g), 0.5 * torch.randn(N, 1, generator=g)], -1)
    yaw = 0.1 * torch.randn(L + 1, generator=g)
    heads = [predict_links(x.expand(-1, L, -1), BODY[0], 0.0, 0.3, gi, offset=centroid_offset(BODY))[:, 0] for gi in swept(geo)]
    obstacles = heads[0][:3] + 0.1  # near some particles' predicted heads
    s = Surroundings(BODY, yaw, 0.3, torch.tensor([3.0, 0.5]), obstacles, torch.full((3,), 0.05), commanded=held)
    density = HeadInput(geometry=geo, avoid_obstacles=True, follow_lag=lag, near="predicted", radius=1.0)
    total, parts = density.log_parts(s, x, x)

    def shapes(h):  # joint l at the new shape for max(0, h - l lag) of the horizon h, at its command for the rest
        share = torch.tensor([min(max((h - l * lag) / h, 0.0), 1.0) for l in range(L)])[None, :, None]
        return share * x + (1 - share) * held[None]

    # the brute force: the kinematic model on those shapes, (3.13) on the head at the horizon's end,
    # (3.14) on the head at every instant over the obstacles near any particle's head at any instant
    xy = {gi.horizon: predict_links(shapes(gi.horizon), BODY[0], travel_heading(yaw), 0.3, gi, offset=centroid_offset(BODY))
          for gi in swept(geo)}
    close = dict(atol=1e-4, rtol=1e-5)  # float32 layouts of two orders of summation
    torch.testing.assert_close(parts["target"], target_attraction(xy[geo.horizon], s.target, density.sigma_a, density.reach_a), **close)
    mask = functools.reduce(torch.logical_or, [near_predicted_obstacles(v[:, :1], obstacles, s.radii, 1.0 + density.near_margin)
                                               for v in xy.values()])
    rep = sum(obstacle_repulsion(v[:, :1], obstacles, s.radii, mask, density.sigma_r, density.alpha_r) for v in xy.values())
    torch.testing.assert_close(parts["obstacles"], rep, **close)
    torch.testing.assert_close(total, parts["target"] + parts["obstacles"])
    assert float(parts["obstacles"].max() - parts["obstacles"].min()) > 0.05  # the drawn obstacles do move the weights
    # with no lag the followers take the head's shape at once: the thesis's prediction, unchanged
    torch.testing.assert_close(HeadInput(geometry=geo, avoid_obstacles=True, near="predicted", radius=1.0).log_prob(s, x, x),
                               HeadInput(geometry=geo, avoid_obstacles=True, near="predicted", radius=1.0, follow_lag=0.0).log_prob(s, x, x))


def test_an_obstacle_where_the_followed_head_goes_lowers_that_particle_only_with_the_follow_prediction():
    """The body holds a straight command; a particle turning hard moves the head much less when
    the followers keep their commands (the follow prediction) than when every joint turns at once.
    An obstacle on the followed prediction's head for the turning particle lowers its weight
    against a particle turning the other way, with ``follow_lag`` and not without it."""
    lag = 0.25
    held = torch.tensor([0.5, 0.0]).expand(L, 2).clone()
    hit, clear = torch.tensor([0.5, 1.0]), torch.tensor([0.5, -1.0])
    share = torch.tensor([min(max((1.0 - l * lag) / 1.0, 0.0), 1.0) for l in range(L)])[:, None]
    followed = {n: predict_links((share * v + (1 - share) * held)[None], BODY[0], 0.0, 0.0, GEO)[0, 0] for n, v in (("hit", hit), ("clear", clear))}
    at_once = {n: predict_links(v.expand(1, L, 2), BODY[0], 0.0, 0.0, GEO)[0, 0] for n, v in (("hit", hit), ("clear", clear))}
    obstacle = followed["hit"]
    assert min(float(torch.linalg.vector_norm(obstacle - p)) for p in (followed["clear"], *at_once.values())) > 0.5

    def weights(follow: float):
        f = inference.compile(head_filter_model(True, RandomWalk(1e-5)), particles=N, rounds=1, geometry=GEO, near="predicted",
                              params={"follow_lag": follow})
        f.init(Prior(torch.full((1, 2), 0.3), torch.full((1, 2), 0.1)))
        x = torch.empty(N, 1, 2)
        x[: N // 2], x[N // 2:] = hit, clear
        f.particles = x
        s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacle[None], torch.tensor([0.05]), commanded=held)
        lw = f.step(None, s).log_weights
        return float(lw[: N // 2].mean() - lw[N // 2:].mean())

    assert weights(lag) < -0.5
    assert abs(weights(0.0)) < 1e-4


def test_the_follow_prediction_needs_the_commands_and_they_are_checked():
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, torch.tensor([1.0, 0.0]))
    with pytest.raises(ValueError, match="Surroundings.commanded"):
        HeadInput(geometry=GEO, follow_lag=0.2).log_prob(s, torch.zeros(4, 1, 2), torch.zeros(4, 1, 2))
    with pytest.raises(ValueError, match=r"Surroundings.commanded must be \[6, 2\]"):
        Surroundings(BODY, torch.zeros(L + 1), commanded=torch.zeros(L + 1, 2))
    with pytest.raises(ValueError, match="commanded holds NaN"):
        Surroundings(BODY, torch.zeros(L + 1), commanded=torch.full((L, 2), float("nan")))
    with pytest.raises(ValueError, match="follow_lag"):
        HeadInput(follow_lag=-0.1)


def test_pfc_follows_in_the_closed_loop_and_records_both_parts():
    from pgm_snake.controllers.registry import make_controller
    from pgm_snake.experiments import RunSpec, run_in_simulation

    c = make_controller("pfc", particles=100, follow=True)
    m = run_in_simulation(RunSpec("pfc", "peg-array", seconds=3.0), controller=c)
    assert c.params["follow_lag"] == pytest.approx(c.lag) and c.lag > 0
    assert m["filter_updates"] > 20 and np.isfinite(m["path_length"])
    assert m["spread_input_target_median"] > 0.0 and "spread_input_obstacles_median" in m
    from pgm_snake.controllers.base import ControllerError

    with pytest.raises(ControllerError, match="follow must be True or False"):
        make_controller("pfc", follow="yes")
