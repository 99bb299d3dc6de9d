"""Learned densities in every backend: the filters evaluate the learned moments (not the analytic
stand-in), the per-link messages with a learned inter-link likelihood match brute force, and a
learned density equal to the analytic one reproduces the analytic filter."""

from __future__ import annotations

import pytest
import torch

from inference import compile_filter
from inference.base import Prior
from inference.distributed import gaussian_message, message, pair_log_likelihood, subsampled_message
from models.densities import GaussianObservation
from models.kinematics import SnakeGeometry
from models.learned import LearnedCoupling, LearnedGaussian, LearnedObservation, MomentTable
from models.zoo import controller_model

BOX = ((-1.0, -1.0), (2.0, 1.0))


def table(shift=(0.0, 0.0), scale=1.0, std=0.1, tilt=0.0, size=(17, 17)) -> MomentTable:
    """mean = scale x + shift, std = std exp(tilt x0): affine, so the table is exact."""
    s = torch.tensor(shift)
    return MomentTable.from_function(lambda x: (scale * x + s, std * torch.exp(tilt * x[:, :1]).expand(-1, 2)), *BOX, size)


def learned_obs(**kw) -> LearnedObservation:
    return LearnedObservation(LearnedGaussian("observation", table(**kw), 0.3))


def learned_coupling(**kw) -> LearnedCoupling:
    return LearnedCoupling(LearnedGaussian("inter-link", table(**kw), 0.1))


def with_learned(name: str, n: int = 4, obs=None, coupling=None):
    m = controller_model(name, n)
    for f in list(m.factors):
        if obs is not None and f.kind == "density" and f.child.name in ("q", "Q"):
            m.density(f.text, obs)
        if coupling is not None and f.kind == "potential":
            m.potential(f.text, coupling)
    return m


def compiled(model, backend: str, n: int = 4, particles: int = 64, **kw):
    extra = {"geometry": SnakeGeometry(n_joints=n)} if backend != "distributed" else {"messages": "exact"}
    return compile_filter(model, backend=backend, particles=particles, seed=5, **extra, **kw)


# ------------------------------------------------------------------ the messages (5.17)
def brute_message(x_recv, x_send, send_log_w, coupling):
    out = torch.empty(x_recv.shape[:2])
    for p in range(x_recv.shape[0]):
        for n in range(x_recv.shape[1]):
            mu, std = coupling.moments(x_recv[p, n][None])
            lp = torch.distributions.Normal(mu, std).log_prob(x_send[p]).sum(-1)
            out[p, n] = torch.logsumexp(lp + send_log_w[p], 0)
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exact_messages_with_a_learned_coupling_match_brute_force(seed):
    g = torch.Generator().manual_seed(seed)
    c = learned_coupling(shift=tuple((0.2 * torch.randn(2, generator=g)).tolist()), scale=float(0.5 + torch.rand(1, generator=g)),
                         std=float(0.05 + 0.2 * torch.rand(1, generator=g)), tilt=float(torch.randn(1, generator=g)))
    xr, xs = 0.3 * torch.randn(3, 7, 2, generator=g) + 0.4, 0.3 * torch.randn(3, 9, 2, generator=g) + 0.4
    lw = torch.randn(3, 9, generator=g)
    torch.testing.assert_close(message(xr, xs, lw, c), brute_message(xr, xs, lw, c), atol=1e-4, rtol=1e-4)


def test_a_learned_coupling_equal_to_the_gaussian_gives_the_gaussian_messages():
    sigma_c = 0.1
    c = learned_coupling(std=sigma_c)
    g = torch.Generator().manual_seed(0)
    xr, xs = 0.2 * torch.randn(2, 30, 2, generator=g) + 0.3, 0.2 * torch.randn(2, 40, 2, generator=g) + 0.3
    lw = torch.randn(2, 40, generator=g)
    torch.testing.assert_close(pair_log_likelihood(xr, xs, c), pair_log_likelihood(xr, xs, sigma_c), atol=2e-4, rtol=1e-4)
    torch.testing.assert_close(gaussian_message(xr, xs, lw, c), gaussian_message(xr, xs, lw, sigma_c), atol=2e-4, rtol=1e-4)
    off = torch.rand(2, generator=g)
    torch.testing.assert_close(subsampled_message(xr, xs, lw, c, off, 16), subsampled_message(xr, xs, lw, sigma_c, off, 16),
                               atol=2e-4, rtol=1e-4)


def test_the_gaussian_message_with_a_learned_coupling_is_the_gaussian_integral():
    """A sender cloud that is one weighted Gaussian sample set: the moment-matched message equals
    log mass + log N(mu(x); mu_j, Sigma_j + S(x)), checked with MultivariateNormal."""
    c = learned_coupling(shift=(0.1, -0.05), scale=0.8, std=0.07, tilt=0.5)
    g = torch.Generator().manual_seed(4)
    xr, xs = 0.2 * torch.randn(1, 5, 2, generator=g) + 0.3, 0.2 * torch.randn(1, 50, 2, generator=g) + 0.3
    lw = torch.randn(1, 50, generator=g)
    got = gaussian_message(xr, xs, lw, c)[0]
    w = torch.softmax(lw[0], 0)
    mu = (w[:, None] * xs[0]).sum(0)
    cov = ((xs[0] - mu) * w[:, None]).T @ (xs[0] - mu)
    m_r, s_r = c.moments(xr[0])
    for n in range(5):
        want = torch.logsumexp(lw[0], 0) + torch.distributions.MultivariateNormal(mu, cov + torch.diag(s_r[n] ** 2)).log_prob(m_r[n])
        assert float(got[n]) == pytest.approx(float(want), abs=1e-4)


# ------------------------------------------------------------------ the filters use the learned moments
@pytest.mark.parametrize("name,backend", [("cenbc", "sis"), ("decbc", "decoupled"), ("disbc", "distributed")])
def test_the_learned_observation_moves_the_weights_where_its_mean_says(name, backend):
    """The learned observation predicts q = x + 0.25 (amplitude): with q observed at 0.55, a
    particle at 0.30 explains it and one at 0.55 (the analytic density's favourite) does not."""
    obs = learned_obs(shift=(0.25, 0.0), std=0.05)
    f = compiled(with_learned(name, obs=obs), backend, particles=400)
    m_ref = compiled(controller_model(name, 4), backend, particles=400)
    q = torch.tensor([[0.55, 0.0]] * 4)
    for filt in (f, m_ref):
        filt.init(Prior(torch.full((4, 2), 0.42), torch.full((4, 2), 0.12)))
    est, ref = f.step(q, None), m_ref.step(q, None)
    learned, analytic = float(est.state[:, 0].mean()), float(ref.state[:, 0].mean())
    assert learned < 0.42 < analytic and analytic - learned > 0.04, (learned, analytic)  # 0.42: the prior mean


@pytest.mark.parametrize("name,backend", [("cenbc", "sis"), ("disbc", "distributed")])
def test_a_learned_observation_equal_to_the_gaussian_reproduces_the_analytic_filter(name, backend):
    sigma_o = GaussianObservation().sigma_o
    f = compiled(with_learned(name, obs=learned_obs(std=sigma_o)), backend)
    ref = compiled(controller_model(name, 4), backend)
    g = torch.Generator().manual_seed(1)
    for filt in (f, ref):
        filt.init(Prior(torch.full((4, 2), 0.4), torch.full((4, 2), 0.1)))
    for _ in range(3):
        q = 0.4 + 0.1 * torch.randn(4, 2, generator=g)
        a, b = f.step(q, None), ref.step(q, None)
        torch.testing.assert_close(a.state, b.state, atol=2e-5, rtol=1e-4)


@pytest.mark.parametrize("messages", ["exact", "gaussian", "subsample"])
def test_disbc_with_a_learned_coupling_equal_to_the_gaussian_reproduces_the_analytic_filter(messages):
    from models.densities import SIGMA_C

    f = compile_filter(with_learned("disbc", coupling=learned_coupling(std=SIGMA_C)), backend="distributed", particles=64, seed=5,
                       messages=messages)
    ref = compile_filter(controller_model("disbc", 4), backend="distributed", particles=64, seed=5, messages=messages)
    assert any("learned" in line for line in f.factors) and not any("learned" in line for line in ref.factors)
    g = torch.Generator().manual_seed(2)
    for filt in (f, ref):
        filt.init(Prior(torch.full((4, 2), 0.4), torch.full((4, 2), 0.1)))
    for _ in range(3):
        q = 0.4 + 0.1 * torch.randn(4, 2, generator=g)
        torch.testing.assert_close(f.step(q, None).state, ref.step(q, None).state, atol=1e-4, rtol=1e-4)


def test_a_tighter_learned_coupling_moves_the_messages_more():
    """The learned std is half the analytic one: the messages' spread over a link's particles grows."""
    from models.densities import SIGMA_C

    spreads = []
    for c in (learned_coupling(std=SIGMA_C), learned_coupling(std=SIGMA_C / 4)):
        f = compile_filter(with_learned("disbc", coupling=c), backend="distributed", particles=128, seed=5, messages="exact")
        f.record_factors = True
        f.init(Prior(torch.full((4, 2), 0.4), torch.full((4, 2), 0.1)))
        spreads.append(f.step(torch.full((4, 2), 0.4), None).info["factor_spread"]["messages"])
    assert spreads[1] > 2 * spreads[0]


def test_learned_densities_are_refused_where_they_cannot_run():
    with pytest.raises(ValueError, match="learned"):
        compiled(with_learned("cenbc", obs=learned_obs()), "sis", fused=True)


def test_worker_processes_with_learned_densities_give_the_batched_numbers():
    """The learned observation and inter-link likelihood travel to DisBC's worker processes: the
    same steps as the batched filter, at a learned density unlike the analytic one."""
    from tests.inference.modes import assert_same_steps

    model = with_learned("disbc", obs=learned_obs(shift=(0.05, -0.02), std=0.08, tilt=0.4),
                         coupling=learned_coupling(scale=0.9, std=0.15))
    batched = compile_filter(model, backend="distributed", particles=32, seed=5, messages="exact")
    procs = compile_filter(model, backend="distributed", particles=32, seed=5, messages="exact", workers="processes")
    try:
        assert procs.factors == batched.factors and any("learned" in line for line in procs.factors)
        prior = Prior(torch.full((4, 2), 0.3), torch.full((4, 2), 0.1))
        batched.init(prior)
        procs.init(prior)
        assert_same_steps(batched, procs, None, links=4, steps=3)
    finally:
        procs.close()


def test_worker_processes_with_the_image_model_give_the_batched_numbers():
    """Every worker decodes the whole frame and weighs its own links by their rows."""
    from models.image_density import ImageObservation

    g = torch.Generator().manual_seed(7)
    obs = ImageObservation(constant_image_model(0.3 + 0.1 * torch.randn(4, 2, generator=g), 0.12), observation_weight=0.7)
    model = with_learned("disbc", obs=obs, coupling=learned_coupling(std=0.15))
    batched = compile_filter(model, backend="distributed", particles=32, seed=5, messages="exact")
    procs = compile_filter(model, backend="distributed", particles=32, seed=5, messages="exact", workers="processes")
    try:
        prior = Prior(torch.full((4, 2), 0.3), torch.full((4, 2), 0.1))
        batched.init(prior)
        procs.init(prior)
        image = torch.zeros(32, 32, 3)
        for _ in range(3):
            a, b = batched.step(image, None), procs.step(image, None)
            torch.testing.assert_close(a.state, b.state, atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(a.log_weights, b.log_weights, atol=1e-4, rtol=1e-4)
    finally:
        procs.close()


# ------------------------------------------------------------------ the image observation model (4.2.4)
def constant_image_model(mean: torch.Tensor, std: float, size: int = 32):
    """An image model that decodes every frame to ``mean`` ``[L, 2]`` with std ``std`` exactly."""
    from models.image_density import ImageEncoder, ImageGaussian

    torch.manual_seed(0)
    enc = ImageEncoder(size, 8, channels=(4, 4, 4, 4, 4))
    L = mean.shape[0]
    bias = torch.cat([mean.reshape(-1), torch.full((2 * L,), float(torch.log(torch.expm1(torch.tensor(std - 1e-3)))))])
    layers = [{"weight_loc": torch.zeros(4 * L, 8), "weight_scale": torch.zeros(4 * L, 8), "bias_loc": bias,
               "bias_scale": torch.zeros(4 * L)}]
    big = torch.full((8,), 1e9)
    return ImageGaussian(enc, layers, 0.0, torch.zeros(2 * L), torch.ones(2 * L), -big, big, passes=2)


@pytest.mark.parametrize("name,backend", [("cenbc", "sis"), ("decbc", "decoupled"), ("disbc", "distributed")])
def test_an_image_model_decoding_q_reproduces_the_gaussian_observation_of_q(name, backend):
    """Every backend takes the image as its observation: an image model that decodes the frame to
    ``q`` with std ``s`` gives the filter of the Gaussian observation (5.2.3) of ``q`` with
    ``sigma_o = s``, step for step, at randomly drawn ``q`` and ``s``."""
    from models.densities import GaussianObservation
    from models.image_density import ImageObservation

    g = torch.Generator().manual_seed({"cenbc": 0, "decbc": 1, "disbc": 2}[name])
    s = float(0.05 + 0.3 * torch.rand(1, generator=g))
    q = 0.4 + 0.1 * torch.randn(4, 2, generator=g)
    f = compiled(with_learned(name, obs=ImageObservation(constant_image_model(q, s))), backend)
    ref = compiled(with_learned(name, obs=GaussianObservation(sigma_o=s)), backend)
    for filt in (f, ref):
        filt.init(Prior(torch.full((4, 2), 0.4), torch.full((4, 2), 0.1)))
    image = torch.zeros(32, 32, 3)
    for _ in range(3):
        a, b = f.step(image, None), ref.step(q, None)
        torch.testing.assert_close(a.state, b.state, atol=2e-5, rtol=1e-4)
        torch.testing.assert_close(a.log_weights, b.log_weights, atol=1e-4, rtol=1e-4)


def test_an_image_observation_is_refused_in_the_fused_step_and_checked_for_its_shape():
    from models.image_density import ImageObservation

    obs = ImageObservation(constant_image_model(torch.zeros(4, 2), 0.1))
    with pytest.raises(ValueError, match="learned"):
        compiled(with_learned("cenbc", obs=obs), "sis", fused=True)
    for name, backend in (("cenbc", "sis"), ("disbc", "distributed")):
        f = compiled(with_learned(name, obs=obs), backend)
        f.init(Prior(torch.full((4, 2), 0.4), torch.full((4, 2), 0.1)))
        with pytest.raises(ValueError, match=r"32, 32, 3"):
            f.step(torch.zeros(4, 2), None)
        bad = torch.full((32, 32, 3), float("nan"))
        a = f.step(bad, None)  # a corrupt frame weighs by the other factors only
        assert torch.isfinite(a.state).all() and torch.isfinite(a.log_weights).all()
