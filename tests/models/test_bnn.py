"""Training the learned densities (models.bnn): both variants recover a known heteroscedastic
Gaussian, are calibrated on held-out data, and are reproducible from their seed."""

from __future__ import annotations

import math

import pytest
import torch

from models.bnn import coverage_curve, fit, gaussian_log_lik, score


def truth(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """y = x + 0.1 sin(3 x0) (both components), noise std 0.02 + 0.06 x1 (x in [0, 1]^2)."""
    shift = 0.1 * torch.sin(3 * x[:, :1])
    return x + shift, (0.02 + 0.06 * x[:, 1:]).expand(-1, 2)


def data(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, 2, generator=g)
    mean, std = truth(x)
    return x, mean + std * torch.randn(n, 2, generator=g)


@pytest.fixture(scope="module")
def sets():
    return data(3000, 0), data(800, 1), data(1500, 2)


@pytest.mark.parametrize("variant,options", [
    ("dropout", dict(rates=(0.05,), length_scales=(0.01,), epochs=30, passes=30)),
    ("pyro", dict(epochs=30, passes=30, lr=5e-3)),
])
def test_both_variants_recover_a_heteroscedastic_gaussian(sets, variant, options):
    (x, y), (xv, yv), (xt, yt) = sets
    res = fit(x, y, xv, yv, variant, hidden=(64, 64), seed=0, **options)
    learned = score(res.moments, xt, yt)
    best = float(gaussian_log_lik(yt, *truth(xt)).mean())
    stand_in = score(lambda q: (q, torch.full_like(q, 0.3)), xt, yt)
    assert learned["log_lik"] > stand_in["log_lik"] + 2.0
    assert learned["log_lik"] > best - 0.5, (learned, best)
    assert 0.88 <= learned["coverage_95"] <= 0.995
    # the learned std follows the noise: larger where x1 is larger
    _, std = res.moments(torch.tensor([[0.5, 0.1], [0.5, 0.9]]))
    assert float(std[1].mean()) > 1.5 * float(std[0].mean())
    assert len(res.curve) == options["epochs"] and all(math.isfinite(c["val_log_lik"]) for c in res.curve)


def test_the_same_seed_gives_the_same_density_and_another_seed_another(sets):
    (x, y), (xv, yv), _ = sets
    opts = dict(variant="dropout", hidden=(16, 16), epochs=2, rates=(0.1,), length_scales=(0.01,), passes=10)
    a, b, c = (fit(x[:500], y[:500], xv, yv, seed=s, **opts) for s in (0, 0, 1))
    q = torch.rand(20, 2)
    torch.testing.assert_close(a.moments(q), b.moments(q))
    assert not torch.allclose(a.moments(q)[0], c.moments(q)[0])


def test_the_hyperparameters_are_chosen_on_the_validation_set(sets):
    (x, y), (xv, yv), _ = sets
    res = fit(x[:800], y[:800], xv, yv, "dropout", hidden=(16, 16), epochs=3, rates=(0.05, 0.4), length_scales=(0.01,), passes=10)
    assert len(res.candidates) == 2
    chosen = max(res.candidates, key=lambda c: c["val_log_lik"])
    assert res.hyper["dropout"] == chosen["dropout"]


def test_coverage_curve_is_monotone_and_near_the_diagonal_for_the_true_density(sets):
    _, _, (xt, yt) = sets
    curve = coverage_curve(truth, xt, yt)
    levels, observed = zip(*curve, strict=False)
    assert list(observed) == sorted(observed)
    assert max(abs(a - b) for a, b in curve) < 0.05


@pytest.mark.parametrize("bad,match", [
    ((torch.zeros(5, 2), torch.zeros(5, 3)), "same shape"),
    ((torch.full((5, 2), float("nan")), torch.zeros(5, 2)), "non-finite"),
    ((torch.zeros(1, 2), torch.zeros(1, 2)), "N >= 2"),
])
def test_fit_refuses_bad_data(bad, match):
    with pytest.raises(ValueError, match=match):
        fit(*bad, torch.zeros(4, 2), torch.zeros(4, 2))
    with pytest.raises(ValueError, match="variant"):
        fit(torch.zeros(4, 2), torch.zeros(4, 2), torch.zeros(4, 2), torch.zeros(4, 2), variant="gp")


@pytest.mark.parametrize("variant", ["dropout", "pyro"])
def test_a_bernoulli_head_learns_a_contact_probability(variant):
    """Labels drawn from a known logistic function of two inputs: both variants beat the base rate
    on held-out data and come near the true function's log-likelihood."""
    from models.bnn import bernoulli_score

    g = torch.Generator().manual_seed(1)
    x = torch.rand(3000, 2, generator=g) * torch.tensor([6.28, 0.5]) - torch.tensor([3.14, 0.0])
    truth = lambda z: torch.sigmoid(8 * (0.15 - z[:, 1:]) + 2 * torch.cos(z[:, :1]))  # noqa: E731
    y = torch.bernoulli(truth(x), generator=g)
    res = fit(x[:2000], y[:2000], x[2000:2500], y[2000:2500], variant, hidden=(32, 32), epochs=15 if variant == "dropout" else 40,
              seed=0, head="bernoulli",
              rates=(0.05,), passes=20, lr=3e-3)
    p, sd = res.moments(x[2500:])
    assert p.shape == (500, 1) and ((p >= 0) & (p <= 1)).all() and (sd >= 0).all()
    learned = bernoulli_score(lambda z: res.moments(z)[0], x[2500:], y[2500:])["log_lik"]
    best = bernoulli_score(truth, x[2500:], y[2500:])["log_lik"]
    base = bernoulli_score(lambda z: torch.full((len(z), 1), float(y[:2000].mean())), x[2500:], y[2500:])["log_lik"]
    assert learned > base + 0.1 and learned > best - 0.08, (learned, best, base)


def test_a_bernoulli_head_refuses_labels_that_are_not_0_or_1():
    x = torch.rand(10, 2)
    with pytest.raises(ValueError, match="0 or 1"):
        fit(x, torch.full((10, 1), 0.5), x, torch.zeros(10, 1), head="bernoulli", epochs=1)
    with pytest.raises(ValueError, match="head"):
        fit(x, x, x, x, head="poisson")


def test_the_reliability_curve_bins_the_predicted_probabilities():
    from models.bnn import reliability_curve

    x = torch.linspace(0, 1, 1000)[:, None]
    y = (torch.arange(1000) % 10 == 0).float()[:, None]  # a 10 % rate everywhere
    rows = reliability_curve(lambda z: torch.full((len(z), 1), 0.1), x, y)
    assert len(rows) == 1 and rows[0][0] == pytest.approx(0.1) and rows[0][1] == pytest.approx(0.1) and rows[0][2] == 1000
