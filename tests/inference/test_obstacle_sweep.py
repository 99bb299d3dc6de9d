"""The sweep (``SnakeGeometry.sweep``, :func:`models.kinematics.swept`) exists for the obstacle a
particle's predicted body passes through *before* the horizon's end: scored on the end alone
(``sweep = 1``) it costs that particle nothing; scored along the horizon it lowers its weight
against one whose body stays clear all along. For each backend (CenBC, DecBC, DisBC, PFC)."""

import dataclasses

import pytest
import torch

import inference
from inference import Prior, Surroundings
from models.densities import RandomWalk
from models.kinematics import SnakeGeometry, predict_link_local, predict_links, swept
from models.zoo import controller_model, head_filter_model

L, N = 6, 64
GEO = SnakeGeometry(n_joints=L, horizon=1.0)
HIT = torch.tensor([0.6, 0.3])  # (A, gamma) of the particles whose body passes the obstacle half-way
CLEAR = torch.tensor([0.6, -0.3])  # the same amplitude, turning the other way
BODY = torch.stack([torch.tensor([-GEO.link_length * i, 0.0]) for i in range(L + 1)])
RADIUS = 0.05


def body(x, geo):
    return predict_links(x.expand(1, L, 2), BODY[0], 0.0, 0.0, geo)[0]


def obstacle_half_way(head_only: bool = False, hit=HIT, clear_shape=CLEAR, clearance: float = 0.5, sweep: int = 4):
    """A point of HIT's body (its head, with ``head_only``) predicted half-way (0.5 s), far from
    HIT's body (head) at the horizon's end, from CLEAR's at every instant and from the body now."""
    geo = dataclasses.replace(GEO, sweep=sweep)  # sweep even: its instants include the half-way one
    pick = slice(0, 1) if head_only else slice(None)
    half, end = body(hit, swept(geo)[sweep // 2 - 1])[pick], body(hit, geo)[pick]
    clear = torch.cat([body(clear_shape, g)[pick] for g in swept(geo)])
    for p in half:
        if min(torch.cdist(p[None], q).min() for q in (end, clear)) > clearance and torch.cdist(p[None], BODY).min() > clearance:
            return p
    raise AssertionError("no point of the half-way body is clear of the others")


def step_weights(f, x, s, prior_shape):
    f.init(Prior(torch.full(prior_shape, 0.3), torch.full(prior_shape, 0.1)))
    f.particles = x.clone()
    f.log_weights = torch.full((N,), -torch.log(torch.tensor(float(N))).item())
    return f.step(None, s).log_weights


def particles(shape):
    x = torch.empty(N, *shape)
    x[: N // 2], x[N // 2:] = HIT, CLEAR
    return x


def surroundings(obstacle):
    return Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacle[None], torch.tensor([RADIUS]))


def test_swept_instants_and_validation():
    assert [g.horizon for g in swept(dataclasses.replace(GEO, sweep=2))] == [0.5, 1.0]
    assert swept(GEO) == [GEO]
    for bad in (0, -1, 1.5, True, "4"):
        with pytest.raises(ValueError, match="sweep"):
            SnakeGeometry(n_joints=3, sweep=bad)


# DecBC with the stimulus on each particle's nearest link of the group (Fig. 4.5). On a group's
# first link (the default) the sweep brings the obstacle into the near set and its group, and the
# analytic propagation ratio, which rewards nearness (docs/design.md), raises this particle's
# weight instead (+1.7 nats here): the sweep does not mend that term (the next test).
@pytest.mark.parametrize("name, extra", [("cenbc", {}), ("decbc", {"stimulus_link": "nearest"})])
def test_an_obstacle_passed_half_way_lowers_the_weight_only_with_the_sweep(name, extra):
    backend = "sis" if name == "cenbc" else "decoupled"
    s = surroundings(obstacle_half_way())
    gaps = {}
    for sweep in (1, 2, 4):
        f = inference.compile(controller_model(name, L), backend=backend, particles=N, rounds=1,
                              geometry=dataclasses.replace(GEO, sweep=sweep), dynamics=RandomWalk(1e-5), near="predicted",
                              params={"sigma_r": 0.15}, **extra)
        lw = step_weights(f, particles((L, 2)), s, (L, 2))
        gaps[sweep] = float(lw[: N // 2].mean() - lw[N // 2:].mean())
    if name == "cenbc":
        assert abs(gaps[1]) < 0.05, gaps  # the end of the horizon alone does not see it
    assert gaps[2] < gaps[1] - 0.5 and gaps[4] < gaps[1] - 0.5, gaps


@pytest.mark.parametrize("ratio", ["density", "kernel"])
def test_decbc_on_a_group_s_first_link_the_density_ratio_rewards_the_obstacle_and_the_kernel_ratio_does_not(ratio):
    """The +1.7 nats of the comment above, and the kernel form of the propagation ratio
    (``propagation_ratio="kernel"``) that cannot reward nearness: the particles' joints move
    alike, so its coherence penalty is 0 and the group's first link is clear of the obstacle,
    and the weight is unmoved (nothing here lowers it either: that needs the nearest link)."""
    s = surroundings(obstacle_half_way())
    f = inference.compile(controller_model("decbc", L), backend="decoupled", particles=N, rounds=1,
                          geometry=dataclasses.replace(GEO, sweep=2), dynamics=RandomWalk(1e-5), near="predicted",
                          params={"sigma_r": 0.15}, propagation_ratio=ratio)
    lw = step_weights(f, particles((L, 2)), s, (L, 2))
    gap = float(lw[: N // 2].mean() - lw[N // 2:].mean())
    assert gap > 1.0 if ratio == "density" else abs(gap) < 0.05, gap


def test_pfc_an_obstacle_passed_half_way_by_the_head_lowers_its_weight_only_with_the_sweep():
    # the head moves 0.3 m in half the horizon: a short repulsion length keeps the others clear of it
    hit, clear = torch.tensor([0.6, 0.5]), torch.tensor([0.6, -0.5])
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None,
                     obstacle_half_way(head_only=True, hit=hit, clear_shape=clear, clearance=0.25, sweep=2)[None], torch.tensor([0.02]))
    gaps = {}
    for sweep in (1, 2):
        f = inference.compile(head_filter_model(True, RandomWalk(1e-5)), particles=N, rounds=1,
                              geometry=dataclasses.replace(GEO, sweep=sweep), near="predicted", params={"sigma_r": 0.05})
        x = torch.empty(N, 1, 2)
        x[: N // 2], x[N // 2:] = hit, clear
        lw = step_weights(f, x, s, (1, 2))
        gaps[sweep] = float(lw[: N // 2].mean() - lw[N // 2:].mean())
    assert abs(gaps[1]) < 0.05 and gaps[2] < -0.5, gaps


def test_distributed_an_obstacle_on_a_link_s_path_lowers_that_link_s_particle_only_with_the_sweep():
    link = 2  # joint index: drives link 3
    xl = torch.empty(L, N, 2)
    xl[:] = torch.tensor([0.3, 0.0])
    xl[link, : N // 2] = torch.tensor([0.6, 1.4])  # this link's hypothesis: it moves ahead and 0.7 m aside
    xl[link, N // 2:] = torch.tensor([0.6, -1.4])  # the other: as far to the other side
    ahead = predict_link_local(xl[link : link + 1, :1], BODY[link + 1][None], torch.zeros(1), GEO)[0, 0]
    half = 0.5 * (BODY[link + 1] + ahead)  # half-way along the link's straight path
    assert torch.linalg.vector_norm(half - ahead) > 0.35 and torch.cdist(half[None], BODY).min() > 0.3

    def link_weights(sweep, obstacles):
        f = inference.compile(controller_model("disbc", L), backend="distributed", particles=N,
                              geometry=dataclasses.replace(GEO, sweep=sweep), near="predicted", dynamics=RandomWalk(1e-5))
        s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacles, torch.full((len(obstacles),), RADIUS))
        f.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))
        f.particles = xl.clone()
        return f.step(None, s).log_weights[link]

    gaps = {}
    for sweep in (1, 2):
        drop = link_weights(sweep, half[None]) - link_weights(sweep, torch.zeros(0, 2))  # the obstacle's own effect
        gaps[sweep] = float(drop[: N // 2].mean() - drop[N // 2:].mean())
    assert gaps[2] < gaps[1] - 0.5, gaps


def test_the_fused_steps_refuse_the_kernel_propagation_ratio():
    with pytest.raises(ValueError, match="propagation_ratio 'density'"):
        inference.compile(controller_model("decbc", L), backend="decoupled", particles=N, geometry=GEO,
                          dynamics=RandomWalk(1e-5), fused="native", propagation_ratio="kernel")


def test_the_fused_steps_refuse_a_sweep():
    with pytest.raises(ValueError, match="sweep 1"):
        inference.compile(controller_model("cenbc", L), backend="sis", particles=N, geometry=dataclasses.replace(GEO, sweep=2),
                          dynamics=RandomWalk(1e-5), fused="eager")


def test_distributed_body_prediction_scores_each_link_where_the_body_model_puts_it():
    """``obstacle_prediction="body"``: link i's obstacles are scored at its centre in the body the
    kinematic model predicts if every joint took link i's state (brute force with predict_links, at
    each instant of the sweep); an obstacle there lowers that link's particle against one clear of it."""
    link = 2
    geo = dataclasses.replace(GEO, sweep=2)
    hit, clear = torch.tensor([0.6, 0.4]), torch.tensor([0.6, -0.4])
    xl = torch.empty(L, N, 2)
    xl[:] = torch.tensor([0.3, 0.0])
    xl[link, : N // 2], xl[link, N // 2:] = hit, clear
    where = {}
    for name, x in (("hit", hit), ("clear", clear)):
        where[name] = [predict_links(x.expand(1, L, 2), BODY[0], 0.0, 0.0, g)[0, link + 1] for g in swept(geo)]
    target = where["hit"][-1]
    assert min(float(torch.linalg.vector_norm(target - p)) for p in where["clear"]) > 0.3

    f = inference.compile(controller_model("disbc", L), backend="distributed", particles=N, geometry=geo, near="predicted",
                          dynamics=RandomWalk(1e-5), obstacle_prediction="body")
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, target[None], torch.tensor([RADIUS]))
    paths = f.filter._body_paths(xl, s, 0.0)
    for k, g in enumerate(swept(geo)):  # every link, every particle, every instant: the brute force
        brute = torch.stack([predict_links(xl[i][:, None, :].expand(N, L, 2), BODY[0], 0.0, 0.0, g)[:, i + 1] for i in range(L)])
        torch.testing.assert_close(paths[k], brute, atol=1e-5, rtol=1e-5)

    def link_weights(obstacles):
        f.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))
        f.particles = xl.clone()
        s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacles, torch.full((len(obstacles),), RADIUS))
        return f.step(None, s).log_weights[link]

    drop = link_weights(target[None]) - link_weights(torch.zeros(0, 2))
    assert float(drop[: N // 2].mean() - drop[N // 2:].mean()) < -0.5
    with pytest.raises(inference.CompileError, match="obstacle_prediction must be one of"):
        inference.compile(controller_model("disbc", L), backend="distributed", particles=N, obstacle_prediction="head")
