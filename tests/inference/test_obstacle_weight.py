"""The obstacle factor exists to lower the weight of a particle whose predicted body runs into an
obstacle: for each backend and each fast form, an obstacle placed on one particle's predicted
links (and farther than the interaction radius from the body as it is now) lowers that
particle's weight against one whose predicted links stay clear. With the near set taken around
the *current* links (``near="current"``, the default so far) it does not: the case issue 12
reported."""

import pytest
import torch

import inference
from inference import Prior, Surroundings
from models.densities import RandomWalk
from models.kinematics import SnakeGeometry, predict_link_local, predict_links
from models.zoo import controller_model
from tests.inference.modes import native_available

L, N = 6, 64
GEO = SnakeGeometry(n_joints=L, horizon=1.0)
HIT = torch.tensor([0.6, 0.3])  # (A, gamma) of the particles that will run into the obstacle
CLEAR = torch.tensor([0.6, -0.3])  # the same amplitude, turning the other way
BODY = torch.stack([torch.tensor([-GEO.link_length * i, 0.0]) for i in range(L + 1)])




def joint_particles():
    x = torch.empty(N, L, 2)
    x[: N // 2], x[N // 2:] = HIT, CLEAR
    return x


def obstacle_on_predicted_head():
    head = predict_links(HIT.expand(1, L, 2), BODY[0], 0.0, 0.0, GEO)[0, 0]
    clear = predict_links(CLEAR.expand(1, L, 2), BODY[0], 0.0, 0.0, GEO)[0, 0]
    assert torch.linalg.vector_norm(head - clear) > 0.5  # the other particles' heads stay clear of it
    assert torch.cdist(head[None], BODY).min() > 0.5 + 0.05  # and it is beyond the radius of every link now
    return head


def weights_of(f, x, s):
    f.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))
    f.particles = x.clone()
    f.log_weights = torch.full((N,), -torch.log(torch.tensor(float(N))).item())
    return f.step(None, s).log_weights


FORMS = [("sis", False), ("sis", "eager"), ("sis", "compiled"), ("sis", "native"), ("decoupled", False), ("decoupled", "native")]


@pytest.mark.parametrize("backend, fused", FORMS)
@pytest.mark.parametrize("near", ["predicted", "current"])
def test_an_obstacle_on_a_particle_s_predicted_links_lowers_its_weight(backend, fused, near):
    if fused == "native" and not native_available():
        pytest.skip("the install could not build the native step")
    if fused == "compiled":
        pytest.importorskip("torch._inductor")
    name = "cenbc" if backend == "sis" else "decbc"
    f = inference.compile(controller_model(name, L), backend=backend, particles=N, rounds=1, geometry=GEO, fused=fused,
                          dynamics=RandomWalk(1e-5), near=near, params={"sigma_r": 0.15})
    obstacle = obstacle_on_predicted_head()
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacle[None], torch.tensor([0.05]))
    lw = weights_of(f, joint_particles(), s)
    hit, clear = lw[: N // 2].mean(), lw[N // 2:].mean()
    if near == "predicted":
        assert hit < clear - 0.5, (float(hit), float(clear))  # more than half a nat lower
    else:
        assert abs(float(hit - clear)) < 1e-6  # the current near set misses the obstacle: the defect


@pytest.mark.parametrize("near", ["predicted", "current"])
def test_distributed_an_obstacle_on_a_link_s_predicted_centre_lowers_that_link_s_particle(near):
    model = controller_model("disbc", L)
    f = inference.compile(model, backend="distributed", particles=N, geometry=GEO, near=near,
                          dynamics=RandomWalk(1e-5))
    link = 2  # joint index: drives link 3
    xl = torch.empty(L, N, 2)
    xl[:] = torch.tensor([0.3, 0.0])
    xl[link, : N // 2] = torch.tensor([0.0, 1.4])  # this link's hypothesis: a large offset, it moves 0.7 m aside
    xl[link, N // 2:] = torch.tensor([0.0, 0.0])  # the other: it stays on the body's line
    ahead = predict_link_local(xl[link : link + 1, :1], BODY[link + 1][None], torch.zeros(1), GEO)[0, 0]
    assert torch.cdist(ahead[None], BODY).min() > 0.5 + 0.05
    def link_weights(obstacles):
        s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacles, torch.full((len(obstacles),), 0.05))
        f.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))  # the same random numbers each time
        f.particles = xl.clone()
        return f.step(None, s).log_weights[link]

    # the obstacle's own effect: the weights with it against the weights without it (the links'
    # messages also weigh these particles, the same in both)
    drop = link_weights(ahead[None]) - link_weights(torch.zeros(0, 2))
    hit, clear = drop[: N // 2].mean(), drop[N // 2:].mean()
    if near == "predicted":
        assert hit < clear - 0.5, (float(hit), float(clear))
    else:
        assert abs(float(hit - clear)) < 1e-5


@pytest.mark.parametrize("near", ["predicted", "current"])
def test_pfc_an_obstacle_on_a_particle_s_predicted_head_lowers_its_weight(near):
    from models.zoo import head_filter_model

    f = inference.compile(head_filter_model(True, RandomWalk(1e-5)), particles=N, rounds=1, geometry=GEO, near=near)
    obstacle = obstacle_on_predicted_head()  # the head of the body whose joints all take HIT
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacle[None], torch.tensor([0.05]))
    f.init(Prior(torch.full((1, 2), 0.3), torch.full((1, 2), 0.1)))
    x = torch.empty(N, 1, 2)
    x[: N // 2], x[N // 2:] = HIT, CLEAR
    f.particles = x
    f.record_factors = True
    est = f.step(None, s)
    lw, spreads = est.log_weights, est.info["factor_spread"]
    hit, clear = lw[: N // 2].mean(), lw[N // 2:].mean()
    if near == "predicted":
        assert hit < clear - 0.5, (float(hit), float(clear))
        assert spreads["input_obstacles"] > 0.5  # the run's factor spreads show the head's repulsion apart from the target's
    else:
        assert abs(float(hit - clear)) < 1e-6
        assert spreads["input_obstacles"] < 1e-6
    assert set(spreads) >= {"input", "input_target", "input_obstacles"}


@pytest.mark.parametrize("backend, extra", [("sis", {}), ("decoupled", {"stimulus_link": "nearest"}),
                                            ("decoupled", {"propagation_ratio": "kernel"})])
def test_with_the_centroid_anchor_an_obstacle_on_a_particle_s_predicted_links_lowers_its_weight(backend, extra):
    import dataclasses

    from models.kinematics import centroid_offset

    geo = dataclasses.replace(GEO, anchor="centroid")
    name = "cenbc" if backend == "sis" else "decbc"
    # DecBC: on a group's first link the density form of the propagation ratio, which rewards nearness
    # (issue 12), outweighs the stimulus here; the stimulus on each particle's nearest link, or the
    # kernel form of the ratio, lets the obstacle lower the weight
    f = inference.compile(controller_model(name, L), backend=backend, particles=N, rounds=1, geometry=geo,
                          dynamics=RandomWalk(1e-5), near="predicted", params={"sigma_r": 0.15}, **extra)
    off = centroid_offset(BODY)
    head = predict_links(HIT.expand(1, L, 2), BODY[0], 0.0, 0.0, geo, offset=off)[0, 0]
    clear = predict_links(CLEAR.expand(1, L, 2), BODY[0], 0.0, 0.0, geo, offset=off)[0]
    assert torch.cdist(head[None], clear).min() > 0.5 and torch.cdist(head[None], BODY).min() > 0.55
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, head[None], torch.tensor([0.05]))
    lw = weights_of(f, joint_particles(), s)
    assert lw[: N // 2].mean() < lw[N // 2:].mean() - 0.5
