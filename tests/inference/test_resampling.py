import pytest
import torch

from inference.resampling import RESAMPLERS, effective_sample_size, get_resampler, normalise_log_weights


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
def test_resamplers_are_unbiased(name):
    scheme = get_resampler(name)
    g = torch.Generator().manual_seed(1)
    w = torch.tensor([0.4, 0.05, 0.3, 0.0, 0.25], dtype=torch.float64)
    n, reps = w.numel(), 4000
    counts = torch.zeros(n, dtype=torch.float64)
    sq = torch.zeros(n, dtype=torch.float64)
    for _ in range(reps):
        c = torch.bincount(scheme(w, g), minlength=n).double()
        assert c.sum() == n
        counts += c
        sq += c * c
    mean = counts / reps
    var = sq / reps - mean**2
    se = torch.sqrt(torch.clamp(var, min=1e-12) / reps)
    assert torch.all(torch.abs(mean - n * w) <= 5 * se + 1e-9), (mean, n * w)
    assert mean[3] == 0  # a zero weight is never drawn


def test_variance_ordering_multinomial_worst_systematic_best():
    g = torch.Generator().manual_seed(2)
    w = torch.softmax(torch.randn(50, generator=g, dtype=torch.float64), 0)
    def spread(name):
        scheme = get_resampler(name)
        cs = torch.stack([torch.bincount(scheme(w, g), minlength=50).double() for _ in range(2000)])
        return cs.var(dim=0).sum().item()
    assert spread("systematic") < spread("residual") < spread("multinomial")
    assert spread("stratified") < spread("multinomial")


def test_same_generator_state_same_indices_and_errors():
    w = torch.tensor([0.2, 0.8])
    a = get_resampler("stratified")(w, torch.Generator().manual_seed(3))
    b = get_resampler("stratified")(w, torch.Generator().manual_seed(3))
    assert torch.equal(a, b)
    with pytest.raises(ValueError, match="unknown resampling scheme 'bogus'"):
        get_resampler("bogus")
    with pytest.raises(ValueError, match="1-D"):
        RESAMPLERS["systematic"](torch.ones(2, 2), torch.Generator())


def test_ess():
    assert effective_sample_size(torch.zeros(10)).item() == pytest.approx(10)
    assert effective_sample_size(torch.tensor([0.0, -1e9, -1e9])).item() == pytest.approx(1)
    assert torch.logsumexp(normalise_log_weights(torch.randn(7)), 0).item() == pytest.approx(0, abs=1e-6)
