"""The target attraction with a reach (``reach_a``, :func:`models.densities.attraction_log_factor`):
(3.13) within ``reach_a`` of the target, linear beyond, so that its pull stops growing with the
distance. The formula against a brute-force form at drawn parameters, and in every backend
(CenBC, DecBC, DisBC, PFC) the weights it gives: beyond the reach the gap between a particle that
advances further and one that does not grows linearly with the reach; with a reach past both
predicted heads the weights are those of (3.13)."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import inference
from inference import Prior, Surroundings
from models.densities import RandomWalk, SnakeInput, attraction_log_factor, check_density_params
from models.kinematics import SnakeGeometry
from models.zoo import controller_model, head_filter_model

L, N = 5, 32
GEO = SnakeGeometry(n_joints=L, horizon=1.0)
BODY = torch.stack([torch.tensor([-GEO.link_length * i, 0.0]) for i in range(L + 1)])
SLOW, FAST = torch.tensor([0.25, 0.0]), torch.tensor([0.6, 0.0])  # the nominal gains: the larger amplitude advances further


def brute_force(d: float, sigma_a: float, reach_a: float) -> float:
    if reach_a == 0 or d <= reach_a:
        return -(d**2) / sigma_a**2
    return -(reach_a**2 + 2 * reach_a * (d - reach_a)) / sigma_a**2  # (3.13) at the reach, then its slope there


@settings(max_examples=200, deadline=None)
@given(d=st.floats(0.0, 20.0), sigma_a=st.floats(0.05, 2.0), reach_a=st.one_of(st.just(0.0), st.floats(0.01, 5.0)))
def test_the_attraction_is_3_13_within_the_reach_and_linear_beyond(d, sigma_a, reach_a):
    got = float(attraction_log_factor(torch.tensor([d * d], dtype=torch.float64), sigma_a, reach_a)[0])
    assert math.isclose(got, brute_force(d, sigma_a, reach_a), rel_tol=1e-9, abs_tol=1e-9)
    if reach_a > 0 and d > reach_a + 1e-3:  # beyond the reach the pull is 2 r / sigma^2, whatever the distance
        nearer = float(attraction_log_factor(torch.tensor([(d - 1e-3) ** 2], dtype=torch.float64), sigma_a, reach_a)[0])
        assert math.isclose((nearer - got) / 1e-3, 2 * reach_a / sigma_a**2, rel_tol=1e-5)
    assert got <= 0.0


def test_reach_a_is_a_checked_density_parameter_and_0_is_the_default():
    assert SnakeInput().reach_a == 0.0
    assert check_density_params({"reach_a": 0.5}) == {"reach_a": 0.5}
    with pytest.raises(ValueError, match="reach_a"):
        check_density_params({"reach_a": -0.1})


def compiled(name: str, sigma_a: float, reach_a: float):
    params = {"sigma_a": sigma_a, "reach_a": reach_a}
    if name == "pfc":
        return inference.compile(head_filter_model(True, RandomWalk(1e-5)), particles=N, rounds=1, geometry=GEO, params=params)
    backend = {"cenbc": "sis", "decbc": "decoupled", "disbc": "distributed"}[name]
    return inference.compile(controller_model(name, L), backend=backend, particles=N, rounds=1, geometry=GEO,
                             dynamics=RandomWalk(1e-5), params=params)


def weight_gap(name: str, target_x: float, sigma_a: float, reach_a: float) -> float:
    """The log-weight of the FAST particles minus the SLOW ones' after one step toward a target
    ``target_x`` m straight ahead (no observation, no obstacles; for DisBC on every link)."""
    f = compiled(name, sigma_a, reach_a)
    joints = 1 if name == "pfc" else L
    f.init(Prior(torch.full((joints, 2), 0.3), torch.full((joints, 2), 0.1)))
    x = torch.empty(N, joints, 2)
    x[: N // 2], x[N // 2:] = SLOW, FAST
    f.particles = x.transpose(0, 1).clone() if name == "disbc" else x
    f.log_weights = torch.full((L, N) if name == "disbc" else (N,), -math.log(N))
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, torch.tensor([target_x, 0.0]), torch.zeros(0, 2), torch.zeros(0))
    lw = f.step(None, s).log_weights
    lw = lw.sum(0) if name == "disbc" else lw  # every link's particles split the same way
    return float(lw[N // 2:].mean() - lw[: N // 2].mean())


@pytest.mark.parametrize("name", ["cenbc", "decbc", "disbc", "pfc"])
@pytest.mark.parametrize("seed", [0, 1])
def test_every_backend_scores_the_attraction_with_its_reach(name, seed):
    g = torch.Generator().manual_seed(seed)
    sigma_a = float(0.3 + 0.7 * torch.rand((), generator=g))
    r1, r2, r3 = sorted(float(v) for v in 0.1 + 0.8 * torch.rand(3, generator=g))  # all short of the predicted heads
    far = 4.0 + 2.0 * float(torch.rand((), generator=g))
    plain = weight_gap(name, far, sigma_a, 0.0)
    gaps = [weight_gap(name, far, sigma_a, r) for r in (r1, r2, r3)]
    assert plain > 0 and all(v > 0 for v in gaps), (plain, gaps)  # advancing further is preferred either way
    # beyond the reach the gap is 2 r (d_slow - d_fast) / sigma^2 (+ whatever else differs, the same at every reach)
    assert math.isclose((gaps[2] - gaps[1]) / (gaps[1] - gaps[0]), (r3 - r2) / (r2 - r1), rel_tol=2e-3), gaps
    assert gaps[2] < plain  # the pull far from the target is weaker than (3.13)'s
    # a reach past both predicted heads leaves (3.13)
    assert math.isclose(weight_gap(name, far, sigma_a, far + 5.0), plain, rel_tol=1e-4)


def test_the_fused_steps_refuse_a_reach():
    with pytest.raises(ValueError, match="reach_a"):
        inference.compile(controller_model("cenbc", L), backend="sis", particles=N, geometry=GEO, dynamics=RandomWalk(1e-5),
                          fused="eager", params={"reach_a": 0.5})


# ------------------------------------------------------------------ the attraction on the body's centroid
@pytest.mark.parametrize("name", ["cenbc", "decbc"])
def test_the_attraction_on_the_centroid_scores_the_predicted_links_mean(name):
    """attraction_point='centroid': the (3.13) log-factor of the mean of the predicted link centres
    (brute force with predict_links), at drawn particles and parameters; DisBC and the fused steps refuse it."""
    from models.densities import target_attraction
    from models.kinematics import centroid_offset, predict_links

    g = torch.Generator().manual_seed(3)
    sigma_a = float(0.3 + torch.rand((), generator=g))
    geo = SnakeGeometry(n_joints=L, horizon=1.0, anchor="centroid")
    backend = {"cenbc": "sis", "decbc": "decoupled"}[name]
    f = inference.compile(controller_model(name, L), backend=backend, particles=N, rounds=1, geometry=geo,
                          dynamics=RandomWalk(1e-7), params={"sigma_a": sigma_a}, attraction_point="centroid")
    f.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))
    x = torch.stack([torch.tensor([0.2, -0.3]) + torch.tensor([0.4, 0.6]) * torch.rand(L, 2, generator=g) for _ in range(N)])
    f.particles = x.clone()
    f.log_weights = torch.full((N,), -math.log(N))
    target = torch.tensor([3.0, 1.0])
    s = Surroundings(BODY, torch.zeros(L + 1), 0.4, target, torch.zeros(0, 2), torch.zeros(0))
    est = f.step(None, s)  # the estimate's particles and weights: before any resampling after the weighting
    lw = est.log_weights
    centre = predict_links(est.particles, BODY[0], 0.0, 0.4, geo, offset=centroid_offset(BODY)).mean(1, keepdim=True)
    expected = target_attraction(centre, target, sigma_a)
    torch.testing.assert_close(lw - lw.mean(), expected - expected.mean(), rtol=1e-4, atol=1e-4)
    with pytest.raises(inference.CompileError, match="attraction_point"):
        inference.compile(controller_model("disbc", L), backend="distributed", particles=N, geometry=geo,
                          attraction_point="centroid")
    with pytest.raises(ValueError, match="attraction_point"):
        inference.compile(controller_model("cenbc", L), backend="sis", particles=N, geometry=SnakeGeometry(n_joints=L),
                          dynamics=RandomWalk(1e-5), fused="eager", attraction_point="centroid")
    with pytest.raises(ValueError, match="attraction_point"):
        inference.compile(controller_model("cenbc", L), backend="sis", particles=N, geometry=geo, attraction_point="tail")
