"""DisBC's message schemes (5.17) against the exact messages: each within its stated error of the
weights the exact messages give, exact where the scheme is exact, the same numbers in the
one-process-per-link mode, and named in ``filter.factors``."""

import pytest
import torch

import inference
from inference import CompileError, Prior, Surroundings
from inference.distributed import (
    AUTO_EXACT_BUDGET,
    MESSAGE_ERRORS,
    DistributedFilter,
    gaussian_message,
    message,
    subsampled_message,
)
from inference.resampling import normalise_log_weights
from inference.workers import ProcessDistributedFilter
from models.densities import RandomWalk
from models.kinematics import SnakeGeometry
from models.zoo import thesis_model
from tests.inference.modes import assert_same_steps

L = 8
NEIGHBOURS = {i: tuple(j for j in (i - 1, i + 1) if 0 <= j < L) for i in range(L)}


def link_weights(n, spread, seed, schemes, samples=128):
    """Each scheme's normalised link weights [L, N] after one step from the same particles."""
    filters = {m: DistributedFilter(n, NEIGHBOURS, RandomWalk(0.05), sigma_c=0.1, sigma_o=0.1, messages=m, message_samples=samples,
                                    seed=seed) for m in ("exact", *schemes)}
    g = torch.Generator().manual_seed(seed)
    mean = 0.3 + 0.1 * torch.randn(L, 2, generator=g)
    for f in filters.values():
        f.init(Prior(mean, torch.full((L, 2), spread)))
    x, prev, obs = filters["exact"].propagate(mean + 0.05 * torch.randn(L, 2, generator=g))
    return {m: torch.exp(normalise_log_weights(prev + obs + f.messages(x, prev, obs, set()))) for m, f in filters.items()}


def tv(a, b):
    return 0.5 * (a - b).abs().sum(-1).max().item()


@pytest.mark.parametrize("n", [200, 1000])
@pytest.mark.parametrize("spread", [0.05, 0.1, 0.2])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_each_scheme_is_within_its_stated_error_of_the_exact_messages(n, spread, seed):
    w = link_weights(n, spread, seed, ("subsample", "gaussian"))
    for scheme, bound in MESSAGE_ERRORS.items():
        assert tv(w[scheme], w["exact"]) < bound, scheme


def test_more_samples_bring_the_subsampled_messages_closer():
    errors = [max(tv(*(lambda w: (w["subsample"], w["exact"]))(link_weights(1000, 0.1, s, ("subsample",), samples=m)))
                  for s in range(3)) for m in (16, 128, 1000)]
    assert errors[0] > errors[1] > errors[2]


def test_with_one_sending_particle_every_scheme_is_exact():
    g = torch.Generator().manual_seed(5)
    x_recv, x_send = torch.randn(3, 40, 2, generator=g), torch.randn(3, 1, 2, generator=g)
    lw = torch.randn(3, 1, generator=g)
    exact = message(x_recv, x_send, lw, 0.2)
    torch.testing.assert_close(gaussian_message(x_recv, x_send, lw, 0.2), exact, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(subsampled_message(x_recv, x_send, lw, 0.2, torch.rand(3, generator=g), 7), exact,
                               rtol=1e-5, atol=1e-5)


def test_the_gaussian_message_is_the_kernel_integrated_against_the_moment_matched_cloud():
    # a two-point cloud at +-s along one axis: mean 0, variance s^2 on that axis
    s, sigma_c = 0.07, 0.1
    x_send = torch.tensor([[[s, 0.0], [-s, 0.0]]])
    lw = torch.log(torch.tensor([[0.5, 0.5]]))
    x_recv = torch.tensor([[[0.0, 0.0], [0.1, -0.05]]])
    got = gaussian_message(x_recv, x_send, lw, sigma_c)
    var = torch.tensor([sigma_c**2 + s**2, sigma_c**2])
    want = torch.distributions.Normal(0.0, var.sqrt()).log_prob(x_recv[0]).sum(-1)
    torch.testing.assert_close(got[0], want)


def scene():
    xy = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(4)])
    return Surroundings(xy, torch.zeros(4), 0.0, torch.tensor([2.0, 0.0]), torch.tensor([[-0.3, 0.15]]), torch.tensor([0.05]))


@pytest.mark.parametrize("scheme", ["subsample", "gaussian"])
def test_worker_processes_give_the_batched_numbers_with_every_scheme(scheme):
    chain = {0: (1,), 1: (0, 2), 2: (1,)}
    kw = dict(sigma_c=0.1, geometry=SnakeGeometry(n_joints=3), messages=scheme, message_samples=16)
    prior = Prior(torch.full((3, 2), 0.3), torch.full((3, 2), 0.1))
    batched = DistributedFilter(64, chain, RandomWalk(0.05), seed=2, **kw)
    batched.init(prior)
    with ProcessDistributedFilter(64, chain, RandomWalk(0.05), seed=2, timeout=60, **kw) as procs:
        procs.init(prior)
        assert_same_steps(batched, procs, scene(), links=3)


def test_compile_chooses_and_names_the_scheme():
    model = thesis_model("disbc-full")
    most = int((AUTO_EXACT_BUDGET / 3) ** 0.5)  # disbc-full has 3 links
    small = inference.compile(model, backend="distributed", particles=most)
    large = inference.compile(model, backend="distributed", particles=most + 1)
    assert small.message_scheme == "exact" and large.message_scheme == "gaussian"
    assert any("exact, O(L N^2)" in f for f in small.factors)
    assert any("moment-matched (gaussian), O(L N)" in f for f in large.factors)
    sub = inference.compile(model, backend="distributed", particles=100, messages="subsample", message_samples=32)
    assert any("32 sending particles" in f for f in sub.factors)
    with pytest.raises(CompileError, match="messages must be 'auto' or one of exact, subsample, gaussian"):
        inference.compile(model, backend="distributed", messages="fgt")
    with pytest.raises(CompileError, match="backend 'sis' has none"):
        inference.compile(model, backend="sis", messages="gaussian")
