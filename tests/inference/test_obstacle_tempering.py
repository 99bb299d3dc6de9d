"""The obstacle factor tempered (``weight_r``, :func:`models.densities.repulsion_log_factor`): the
log of (3.14) times ``weight_r``. The formula against (3.14) at drawn parameters, and in every
backend (CenBC, DecBC's MNSF, DisBC, PFC) the weights it gives: a particle whose predicted links
reach an obstacle loses weight against one whose links stay clear, and the gap grows linearly
with ``weight_r`` (only the obstacle term depends on it); the fused steps refuse it."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import inference
from inference import Prior, Surroundings
from models.densities import RandomWalk, SnakeInput, check_density_params, repulsion_log_factor
from models.kinematics import SnakeGeometry, predict_link_local, predict_links
from models.zoo import controller_model, head_filter_model

L, N = 5, 32
GEO = SnakeGeometry(n_joints=L, horizon=1.0)
BODY = torch.stack([torch.tensor([-GEO.link_length * i, 0.0]) for i in range(L + 1)])
LEFT, RIGHT = torch.tensor([0.3, 0.3]), torch.tensor([0.3, -0.3])  # (amplitude, offset): turning left or right


@settings(max_examples=200, deadline=None)
@given(d=st.floats(-0.5, 3.0), sigma_r=st.floats(0.02, 1.0), alpha_r=st.floats(1.0001, 5.0), w=st.floats(0.0, 50.0))
def test_the_tempered_factor_is_the_weight_times_3_14(d, sigma_r, alpha_r, w):
    x = torch.tensor([d], dtype=torch.float64)
    expected = w * math.log(1.0 - math.exp(-(max(d, 0.0) ** 2) / sigma_r**2) / alpha_r)
    for t in (x.clone(), x.clone().requires_grad_()):  # the in-place hot path and the autograd one
        got = float(repulsion_log_factor(t, sigma_r, alpha_r, w).detach()[0])
        assert math.isclose(got, expected, rel_tol=1e-9, abs_tol=1e-9)


def test_weight_r_is_a_checked_density_parameter_and_1_is_the_default():
    assert SnakeInput().weight_r == 1.0
    assert check_density_params({"weight_r": 3.0}) == {"weight_r": 3.0}
    with pytest.raises(ValueError, match="weight_r"):
        check_density_params({"weight_r": -1.0})


def compiled(name: str, weight_r: float, sigma_r: float):
    """The backend with the controllers' interaction settings: the near set from the predicted links
    and, for DecBC, the MNSF's kernel propagation ratio (its density form rewards nearness)."""
    params = {"weight_r": weight_r, "sigma_r": sigma_r}
    if name == "pfc":
        return inference.compile(head_filter_model(True, RandomWalk(1e-6)), particles=N, rounds=1, geometry=GEO, params=params,
                                 near="predicted")
    backend = {"cenbc": "sis", "decbc": "decoupled", "disbc": "distributed"}[name]
    extra = {"propagation_ratio": "kernel"} if name == "decbc" else {}
    return inference.compile(controller_model(name, L), backend=backend, particles=N, rounds=1, geometry=GEO,
                             dynamics=RandomWalk(1e-6), params=params, near="predicted", **extra)


def weight_gap(name: str, weight_r: float, sigma_r: float, obstacle: torch.Tensor, radius: float) -> float:
    """The mean log-weight of the LEFT particles minus the RIGHT ones' after one step (no
    observation, no target; DisBC summed over its links, each split the same way)."""
    f = compiled(name, weight_r, sigma_r)
    joints = 1 if name == "pfc" else L
    f.init(Prior(torch.full((joints, 2), 0.3), torch.full((joints, 2), 0.1)))
    x = torch.empty(N, joints, 2)
    x[: N // 2], x[N // 2:] = LEFT, RIGHT
    f.particles = x.transpose(0, 1).clone() if name == "disbc" else x
    f.log_weights = torch.full((L, N) if name == "disbc" else (N,), -math.log(N))
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacle[None], torch.tensor([radius]))
    lw = f.step(None, s).log_weights
    lw = lw.sum(0) if name == "disbc" else lw
    return float(lw[: N // 2].mean() - lw[N // 2:].mean())


def where_left_goes(name: str) -> torch.Tensor:
    """A link centre the LEFT particles predict and the RIGHT ones do not come near, as each
    backend predicts it: PFC's head (the one link it scores), the fourth link of CenBC's body,
    the second of DecBC's (the MNSF's stimulus acts on a group's first link), and the third
    link's own straight prediction in DisBC (joint 1 drives link 2)."""
    if name == "disbc":
        xy = predict_link_local(LEFT.expand(L, 1, 2), BODY[1:], torch.zeros(L), GEO)  # [L, 1, 2]
        return xy[1, 0]
    return predict_links(LEFT.expand(1, L, 2), BODY[0], 0.0, 0.0, GEO)[0, {"pfc": 0, "cenbc": 3, "decbc": 1}[name]]


@pytest.mark.parametrize("name", ["cenbc", "decbc", "disbc", "pfc"])
@pytest.mark.parametrize("seed", [0, 1])
def test_every_backend_tempers_its_obstacle_term(name, seed):
    g = torch.Generator().manual_seed(seed)
    sigma_r = float(0.1 + 0.1 * torch.rand((), generator=g))
    radius = float(0.03 + 0.04 * torch.rand((), generator=g))
    w1, w2, w3 = sorted(float(v) for v in 1.0 + 9.0 * torch.rand(3, generator=g))
    obstacle = where_left_goes(name) + torch.tensor([0.0, radius])  # its edge on that predicted link's centre
    plain = weight_gap(name, 1.0, sigma_r, obstacle, radius)
    gaps = [weight_gap(name, w, sigma_r, obstacle, radius) for w in (w1, w2, w3)]
    assert plain < 0, plain  # the particle heading into the obstacle loses weight at (3.14) already
    assert gaps[0] < plain and gaps[1] < gaps[0] and gaps[2] < gaps[1], (plain, gaps)  # and more with the weight
    # only the obstacle term depends on the weight, linearly
    assert math.isclose((gaps[2] - gaps[1]) / (gaps[1] - gaps[0]), (w3 - w2) / (w2 - w1), rel_tol=2e-3), gaps
    assert math.isclose(weight_gap(name, 0.0, sigma_r, obstacle, radius), 0.0, abs_tol=1e-4)  # weight 0: no obstacle term


def test_the_fused_steps_refuse_a_weight():
    with pytest.raises(ValueError, match="weight_r"):
        inference.compile(controller_model("cenbc", L), backend="sis", particles=N, geometry=GEO, dynamics=RandomWalk(1e-5),
                          fused="eager", params={"weight_r": 3.0})


# ------------------------------------------------------------------ DecBC: how the MNSF combines a group's objects
def decbc_gap(obstacles: torch.Tensor, radii: torch.Tensor, weight_r: float = 1.0, object_combine: str = "sum") -> float:
    f = inference.compile(controller_model("decbc", L), backend="decoupled", particles=N, rounds=1, geometry=GEO,
                          dynamics=RandomWalk(1e-6), params={"weight_r": weight_r}, near="predicted",
                          propagation_ratio="kernel", object_combine=object_combine)
    f.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))
    x = torch.empty(N, L, 2)
    x[: N // 2], x[N // 2:] = LEFT, RIGHT
    f.particles, f.log_weights = x, torch.full((N,), -math.log(N))
    lw = f.step(None, Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacles, radii)).log_weights
    return float(lw[: N // 2].mean() - lw[N // 2:].mean())


@pytest.mark.parametrize("seed", [0, 1])
def test_the_mnsf_sum_over_a_group_s_objects_caps_the_weight_and_the_product_does_not(seed):
    """(4.13) sums over a group's objects: a particle that reaches one object while clear of
    another keeps the other's factor near 1, so the weight hardly moves it; with
    ``object_combine="product"`` each object's factor multiplies, so two objects give the sum of
    their log-factors alone."""
    g = torch.Generator().manual_seed(seed)
    radius = float(0.03 + 0.04 * torch.rand((), generator=g))
    a = where_left_goes("decbc") + torch.tensor([0.0, radius])
    b = torch.tensor([0.6, 0.0]) + 0.05 * torch.rand(2, generator=g)  # ahead of both, clear of the LEFT particles' links
    both, radii = torch.stack([a, b]), torch.tensor([radius, radius])
    alone = [decbc_gap(o[None], radii[:1], 10.0) for o in (a, b)]
    assert alone[0] < -10.0  # alone, object a costs the LEFT particles the weighted (3.14)
    assert math.isclose(decbc_gap(both, radii, 10.0, "product"), alone[0] + alone[1], rel_tol=1e-3, abs_tol=1e-3)
    capped = [decbc_gap(both, radii, w) for w in (1.0, 10.0)]
    assert all(abs(v) < math.log(2.0) for v in capped), capped  # the sum caps it at log 2 for two objects
    with pytest.raises(ValueError, match="object_combine"):
        inference.compile(controller_model("decbc", L), backend="decoupled", particles=N, geometry=GEO,
                          dynamics=RandomWalk(1e-5), fused="native", object_combine="product")
    with pytest.raises(inference.CompileError, match="object_combine"):
        inference.compile(controller_model("decbc", L), backend="decoupled", particles=N, geometry=GEO, object_combine="any")
