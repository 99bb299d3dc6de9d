"""The learned object-link stimulus (4.15) in every backend: a stimulus that tabulates the (3.14)
kernel's contact probability reproduces the analytic filter at random parameters; a stimulus
that says "contact" for obstacles on a link's left lowers a particle's weight when an obstacle
lies left of its predicted links and leaves it alone when the obstacle lies on their right (the
bearing, Fig. 4.5, is what the learned one adds to the kernel); the fused forms refuse it."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

import inference
from inference import Prior, Surroundings
from models.densities import RandomWalk, SnakeInput
from models.kinematics import SnakeGeometry, link_centres, predict_link_local, predicted_pose
from models.learned import LearnedStimulus, MomentTable
from models.zoo import controller_model

L, N = 6, 64
# a speed proportional to the amplitude (not the measured, nearly flat one), so that a particle
# with a tiny amplitude stays where the body is while one with a wide wave moves well ahead
GEO = SnakeGeometry(n_joints=L, horizon=1.0, speed_gain=1.05, speed_offset=0.0)
BODY = torch.stack([torch.tensor([-GEO.link_length * i, 0.0]) for i in range(L + 1)])
LOW, HIGH = (-math.pi, -0.2), (math.pi, 1.2)


def stimulus(prob, size=(65, 281)) -> LearnedStimulus:
    return LearnedStimulus(MomentTable.from_function(lambda x: (prob(x), torch.full_like(x[:, :1], 0.01)), LOW, HIGH, size))


def kernel_stimulus(sigma_r: float, alpha_r: float) -> LearnedStimulus:
    """The (3.14) kernel as a contact probability: exp(-max(gap, 0)^2 / sigma_r^2) / alpha_r."""
    return stimulus(lambda x: torch.exp(-torch.clamp(x[:, 1:], min=0.0) ** 2 / sigma_r**2) / alpha_r)


def left_stimulus() -> LearnedStimulus:
    """Contact (0.95) for an obstacle within 0.25 m on a link's left (bearing in (0.3, pi - 0.3)), else none."""
    return stimulus(lambda x: 0.95 * ((x[:, :1] > 0.3) & (x[:, :1] < math.pi - 0.3) & (x[:, 1:] < 0.25)).float(),
                    size=(257, 141))


def with_stimulus(name: str, st: LearnedStimulus | None):
    m = controller_model(name, L)
    if st is None:
        return m
    for f in list(m.factors):
        if f.kind == "density" and isinstance(f.density, SnakeInput):
            m.density(f.text, dataclasses.replace(f.density, stimulus=st))
    return m


def compiled(name: str, backend: str, st: LearnedStimulus | None, params: dict, **kw):
    extra = {"rounds": 1} if backend != "distributed" else {"messages": "exact"}
    return inference.compile(with_stimulus(name, st), backend=backend, particles=N, geometry=GEO, seed=3, near="predicted",
                             params=params, **extra, **kw)


BACKENDS = [("cenbc", "sis", None), ("decbc", "decoupled", "first"), ("decbc", "decoupled", "nearest"), ("disbc", "distributed", None)]


@pytest.mark.parametrize("name, backend, link", BACKENDS)
@pytest.mark.parametrize("draw", range(3))
def test_a_stimulus_tabulating_the_kernel_reproduces_the_analytic_filter(name, backend, link, draw):
    g = torch.Generator().manual_seed(draw)
    sigma_r = float(0.08 + 0.2 * torch.rand(1, generator=g))
    alpha_r = float(1.3 + torch.rand(1, generator=g))  # 1 - p at least 1 - 1/1.3: above the floor MIN_FREE
    params = {"sigma_r": sigma_r, "alpha_r": alpha_r}
    obstacles = torch.tensor([[0.9, 0.15], [0.5, -0.35], [1.3, 0.5]])
    radii = torch.tensor([0.05, 0.08, 0.1])
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, torch.tensor([3.0, 0.0]), obstacles, radii)
    filters = [compiled(name, backend, st, params, **({"stimulus_link": link} if link else {}))
               for st in (None, kernel_stimulus(sigma_r, alpha_r))]
    for f in filters:
        f.init(Prior(torch.full((L, 2), 0.5), torch.full((L, 2), 0.15)))
    for _ in range(3):
        a, b = (f.step(torch.full((L, 2), 0.5), s) for f in filters)
        assert torch.allclose(a.particles, b.particles, atol=1e-5)
        assert torch.allclose(a.log_weights, b.log_weights, atol=2e-3), float((a.log_weights - b.log_weights).abs().max())


def _halves(f, x, obstacle) -> float:
    """The first half of the particles' mean log-weight minus the second half's, with ``obstacle``."""
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacle[None], torch.tensor([0.05]))
    f.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))  # the same random numbers each time
    f.particles = x.clone()
    if x.shape[0] == N:
        f.log_weights = torch.full((N,), -math.log(N))
    lw = f.step(None, s).log_weights
    return lw, (lambda w: float(w[..., : N // 2].mean(-1) - w[..., N // 2:].mean(-1)))


def stimulus_effect(name, backend, x, obstacle, link=None, **kw) -> float:
    """What the left stimulus alone does to the first half against the second: the halves' gap
    with it minus the gap with a stimulus that never predicts contact (the rest of the step, e.g.
    the MNSF's propagation ratio, is the same in both)."""
    gaps = []
    for st in (left_stimulus(), stimulus(lambda z: 0.0 * z[:, :1])):
        f = compiled(name, backend, st, {}, dynamics=RandomWalk(1e-5), **kw)
        lw, gap = _halves(f, x, obstacle)
        gaps.append(gap(lw if link is None else lw[link]))
    return gaps[0] - gaps[1]


def _sideways(point, heading, side):
    """``point`` moved 0.12 m to the left (side +1) or the right (side -1) of ``heading``."""
    return point + side * 0.12 * torch.tensor([-math.sin(heading), math.cos(heading)])


@pytest.mark.parametrize("name, backend, link", BACKENDS[:3:2])
def test_an_obstacle_on_the_left_of_a_particle_s_predicted_head_lowers_its_weight_and_one_on_the_right_does_not(name, backend, link):
    """Half the particles (``hit``) predict a head that passes 0.12 m beside the obstacle, the other
    half hardly move (their links stay clear of it)."""
    hit, clear = torch.tensor([0.6, 0.1]), torch.tensor([0.05, 0.0])
    x = torch.empty(N, L, 2)
    x[: N // 2], x[N // 2:] = hit, clear
    hx, hy, heading = predicted_pose(hit.expand(1, L, 2), BODY[0], 0.0, 0.0, GEO)
    head = link_centres(hx, hy, heading, GEO)[0, 0]
    assert torch.cdist(head[None], BODY).min() > 0.6  # far from the body as it is now: only the prediction sees it
    others = link_centres(*predicted_pose(clear.expand(1, L, 2), BODY[0], 0.0, 0.0, GEO), GEO)[0]
    for side, lowered in ((+1.0, True), (-1.0, False)):
        obstacle = _sideways(head, float(heading[0, 0]), side)
        assert torch.cdist(obstacle[None], others).min() > 0.4
        effect = stimulus_effect(name, backend, x, obstacle, **({"stimulus_link": link} if link else {}))
        assert (effect < -1.0) if lowered else (abs(effect) < 1e-5), (side, effect)  # log(1 - 0.95) on the head at least


def test_distributed_an_obstacle_on_the_left_of_a_link_s_predicted_centre_lowers_that_link_s_weight():
    link = 2
    x = torch.full((L, N, 2), 0.3)
    x[link, : N // 2] = torch.tensor([0.9, 0.0])  # half of this link's particles move ahead
    x[link, N // 2:] = torch.tensor([0.0, 1.4])  # the other half move 0.7 m aside
    ahead, aside = predict_link_local(x[link : link + 1, [0, -1]], BODY[link + 1][None], torch.zeros(1), GEO)[0]
    assert torch.cdist(ahead[None], BODY).min() > 0.3
    for side, lowered in ((+1.0, True), (-1.0, False)):
        obstacle = _sideways(ahead, 0.0, side)
        assert torch.linalg.vector_norm(obstacle - aside) > 0.4
        effect = stimulus_effect("disbc", "distributed", x, obstacle, link)
        assert (effect < -1.0) if lowered else (abs(effect) < 1e-5), (side, effect)


def test_the_fused_forms_refuse_a_learned_stimulus_and_the_sum_combination_too():
    with pytest.raises(ValueError, match="object-link stimulus"):
        compiled("cenbc", "sis", left_stimulus(), {}, fused="eager")
    with pytest.raises(ValueError, match="stimulus"):
        SnakeInput(stimulus=object())
    from inference.distributed import DistributedFilter

    with pytest.raises(ValueError, match="combine='product'"):
        DistributedFilter(8, {0: ()}, RandomWalk(0.05), combine="sum", stimulus_density=left_stimulus())


def test_the_stimulus_counts_its_evaluations_in_the_filter():
    st = left_stimulus()
    f = compiled("cenbc", "sis", st, {})
    f.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, torch.tensor([[0.6, 0.1]]), torch.tensor([0.05]))
    f.step(None, s)
    assert st.stats["evaluations"] > 0


def test_the_mnsf_s_nearest_link_is_each_particle_s_link_nearest_the_object():
    """``stimulus_link="nearest"``: the object-link stimulus is the (3.14) kernel of the link of the
    group nearest the object, per particle (brute force over the group's links)."""
    from inference.decoupled import MNSF
    from models.densities import near_obstacles, repulsion_log_factor

    g = torch.Generator().manual_seed(4)
    xy = BODY[None] + 0.05 * torch.randn(N, L + 1, 2, generator=g)
    heading = 0.3 * torch.randn(N, L + 1, generator=g)
    obstacles, radii = torch.tensor([[-0.3, 0.2], [-0.9, -0.25]]), torch.tensor([0.05, 0.1])
    near = near_obstacles(BODY, obstacles, radii, 0.3)
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacles, radii)
    x = torch.zeros(N, L, 2)  # no increments and an endless reach: the propagation ratio is one constant
    parts = {}
    for link in ("first", "nearest"):
        m = MNSF(GEO, 0.3, 0.1, 0.15, 1.001, 1e9, stimulus_link=link)
        parts[link] = m.evaluate(x, x, xy, s, near, heading)
    gaps = torch.cdist(xy, obstacles) - radii  # [N, links, K]
    expected = sum(repulsion_log_factor(torch.where(near[None, :, k], gaps[:, :, k], torch.tensor(float("inf"))).min(1).values,
                                        0.15, 1.001) for k in range(2))
    first_expected = parts["first"] - parts["first"].mean()
    assert torch.allclose(parts["nearest"] - parts["nearest"].mean(), expected - expected.mean(), atol=1e-4)
    assert not torch.allclose(first_expected, expected - expected.mean(), atol=1e-2)  # the first link is another one


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_nearest_link_stimulus_at_drawn_parameters_is_the_brute_force_minimum(seed):
    """The (3.14) fast path of ``stimulus_link="nearest"`` (the least gap over a group's links,
    no bearing) against a brute force over each object's near links, at drawn ``sigma_r``,
    ``alpha_r`` and ``weight_r``, with the objects multiplied, with and without the sweep's earlier
    instants (scored in one batch): a parameter or an instant it ignored would show."""
    from inference.decoupled import MNSF
    from models.densities import near_obstacles, repulsion_log_factor

    g = torch.Generator().manual_seed(100 + seed)
    sigma_r, alpha_r, weight_r = (float(v) for v in (0.05 + 0.3 * torch.rand(1, generator=g), 1.0 + 2.0 * torch.rand(1, generator=g),
                                                     0.5 + 5.0 * torch.rand(1, generator=g)))
    xy = BODY[None] + 0.05 * torch.randn(N, L + 1, 2, generator=g)
    heading = 0.3 * torch.randn(N, L + 1, generator=g)
    obstacles = torch.tensor([[-0.3, 0.2], [-0.9, -0.25], [-0.5, 0.3]]) + 0.05 * torch.randn(3, 2, generator=g)
    radii = torch.tensor([0.05, 0.1, 0.04])
    near = near_obstacles(BODY, obstacles, radii, 0.35)
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, None, obstacles, radii)
    x = torch.zeros(N, L, 2)  # no increments and an endless reach: the propagation ratio is one constant
    m = MNSF(GEO, 0.35, 0.1, sigma_r, alpha_r, 1e9, stimulus_link="nearest", weight_r=weight_r, object_combine="product")
    # the sweep's earlier instants (odd seeds): bodies elsewhere, scored too, their factors multiplying
    earlier = [(xy + 0.1 * k * torch.randn(N, L + 1, 2, generator=g), heading) for k in (1, 2)] if seed % 2 else []
    got = m.evaluate(x, x, xy, s, near, heading, earlier=earlier)
    expected = 0.0
    for body in (xy, *(e[0] for e in earlier)):
        gaps = torch.cdist(body, obstacles) - radii  # [N, links, K]
        expected = expected + sum(repulsion_log_factor(torch.where(near[None, :, k], gaps[:, :, k], torch.tensor(float("inf"))).min(1).values,
                                                       sigma_r, alpha_r, weight_r) for k in range(3) if near[:, k].any())
    assert torch.allclose(got - got.mean(), expected - expected.mean(), atol=1e-4)
    assert float(expected.max() - expected.min()) > 0.05  # the drawn obstacles move the weights


def _increment_density(kind: str, std: float):
    """A learned density of ``v^{l+1}`` given ``v^l``: ``N(v^{l+1}; v^l, std^2)`` (affine: tabulated exactly)."""
    from models.learned import LearnedGaussian

    table = MomentTable.from_function(lambda v: (v, torch.full_like(v, std)), (-1.0, -1.0), (1.0, 1.0), (9, 9))
    return LearnedGaussian(kind, table, std)


def _decbc_weights(constraint=None, propagation=None, sigma_c=0.1):
    m = controller_model("decbc", L)
    for f in list(m.factors):
        if f.kind == "density" and isinstance(f.density, SnakeInput):
            m.density(f.text, dataclasses.replace(f.density, constraint=constraint, propagation=propagation))
    f = inference.compile(m, backend="decoupled", particles=N, geometry=GEO, seed=3, rounds=1, params={"sigma_c": sigma_c})
    f.init(Prior(torch.full((L, 2), 0.5), torch.full((L, 2), 0.15)))
    s = Surroundings(BODY, torch.zeros(L + 1), 0.0, torch.tensor([3.0, 0.0]), torch.tensor([[-0.5, 0.12], [-0.9, -0.15]]),
                     torch.tensor([0.05, 0.05]))
    out = [f.step(torch.full((L, 2), 0.5), s) for _ in range(2)]
    inp = [t for t in f.terms if t.name.startswith("input")][0].fn
    return out, inp


def test_a_learned_link_constraint_equal_to_the_analytic_one_reproduces_decbc():
    sigma_c = 0.07
    (a, b), _ = _decbc_weights(sigma_c=sigma_c)
    (c, d), inp = _decbc_weights(constraint=_increment_density("link-constraint", sigma_c), sigma_c=sigma_c)
    assert inp.mnsf.last_groups  # the obstacles interact: the ratio is evaluated
    assert torch.allclose(b.log_weights, d.log_weights, atol=1e-4) and torch.allclose(b.particles, d.particles)


def test_a_learned_propagation_equal_to_the_learned_constraint_cancels_the_ratio():
    """With p(v' | v, o) = p(v' | v) the MNSF is the object-link stimulus alone: the same weights as an
    MNSF whose ratio is zero, whatever sigma_c is."""
    same = _increment_density("link-constraint", 0.05)
    prop = _increment_density("stimulus-propagation", 0.05)
    (_, b), _ = _decbc_weights(constraint=same, propagation=prop, sigma_c=0.05)
    (_, d), _ = _decbc_weights(constraint=same, propagation=prop, sigma_c=0.3)
    assert torch.allclose(b.log_weights, d.log_weights, atol=1e-5)
    (_, e), _ = _decbc_weights(sigma_c=0.05)  # the analytic ratio does move them
    assert not torch.allclose(b.log_weights, e.log_weights, atol=1e-3)
    with pytest.raises(ValueError, match="stimulus-propagation"):
        SnakeInput(propagation=same)
    with pytest.raises(ValueError, match="learned constraint|analytic link constraint"):
        m = controller_model("decbc", L)
        for f in list(m.factors):
            if f.kind == "density" and isinstance(f.density, SnakeInput):
                m.density(f.text, dataclasses.replace(f.density, constraint=same))
        inference.compile(m, backend="decoupled", particles=N, geometry=GEO, fused="eager")
