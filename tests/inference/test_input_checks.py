"""Inputs checked at the door of the Python API: density parameters, sample sizes, priors and
surroundings are refused with a message naming them, never failing deep in torch or giving NaN;
the distributed backend's message memory stays within its bound at any sample size."""

import math

import pytest
import torch

import inference
from inference import CompileError, DistributedFilter, Prior, Surroundings
from inference.distributed import message
from models.densities import RandomWalk
from models.kinematics import SnakeGeometry
from models.zoo import controller_model, thesis_model
from pgm_snake.controllers import ControllerError, make_controller


@pytest.mark.parametrize("params, message", [
    ({"sigma_a": 0}, "sigma_a must be a finite number, positive; got 0"),
    ({"sigma_a": -1}, "sigma_a must be a finite number, positive; got -1"),
    ({"sigma_o": math.nan}, "sigma_o must be a finite number, positive; got nan"),
    ({"radius": -1}, "radius must be a finite number, positive"),
    ({"alpha_r": 0.5}, "alpha_r must be a finite number, at least 1"),
    ({"sigma_r": math.inf}, "sigma_r must be a finite number"),
    ({"sigma_c": True}, "sigma_c must be a finite number"),
    ({"sigma_c": "0.1"}, "sigma_c must be a finite number"),
    ({"sigma_z": 1.0}, "unknown density parameter 'sigma_z'"),
])
@pytest.mark.parametrize("backend", ["sis", "decoupled", "distributed"])
def test_bad_density_parameters_are_refused_by_compile(params, message, backend):
    with pytest.raises(CompileError, match=message):
        inference.compile(thesis_model("disbc-full"), backend=backend, particles=10, params=params)


@pytest.mark.parametrize("name", ["cenbc", "decbc", "disbc", "bf", "pfc"])
def test_bad_density_parameters_are_refused_by_the_controllers(name):
    with pytest.raises(ControllerError, match="sigma_a must be a finite number, positive; got 0"):
        make_controller(name, params={"sigma_a": 0})


@pytest.mark.parametrize("particles", [2.5, True, math.nan, 0, -3, "10"])
def test_sample_sizes_must_be_positive_integers(particles):
    with pytest.raises(CompileError, match="particles must be a positive integer"):
        inference.compile(thesis_model("disbc-full"), backend="sis", particles=particles)
    with pytest.raises(ValueError, match="particles must be a positive integer"):
        DistributedFilter(particles, {0: ()}, RandomWalk(0.05))
    with pytest.raises(ControllerError, match="particles must be a positive integer"):
        make_controller("cenbc", particles=particles)


@pytest.mark.parametrize("mean, std, message", [
    (torch.zeros(3, 2), torch.full((3, 2), math.inf), "std must be finite and non-negative"),
    (torch.zeros(3, 2), torch.full((3, 2), -0.1), "std must be finite and non-negative"),
    (torch.full((3, 2), math.nan), torch.ones(3, 2), "mean must be finite"),
    ([[0.0, 0.0]] * 3, [[math.inf, 0.1]] * 3, "std must be finite"),
    ("abc", torch.ones(3, 2), "prior mean must be an"),
])
def test_priors_that_would_give_nan_are_refused(mean, std, message):
    with pytest.raises(ValueError, match=message):
        Prior(mean, std)


@pytest.mark.parametrize("backend, fused", [("sis", False), ("sis", "eager"), ("sis", "native"), ("decoupled", False),
                                             ("decoupled", "native"), ("distributed", False)])
def test_every_backend_and_fast_form_refuses_a_prior_changed_to_inf_after_it_was_made(backend, fused):
    from inference.native import NativeKernelUnavailable, load_kernel

    if fused == "native":
        try:
            load_kernel()
        except NativeKernelUnavailable as e:
            pytest.skip(f"the native step cannot be built here: {e}")
    # the fused steps are CenBC's and DecBC's: their models (no lines between links)
    model = thesis_model("disbc-full") if backend == "distributed" else controller_model("cenbc" if backend == "sis" else "decbc", 3)
    f = inference.compile(model, backend=backend, particles=20, fused=fused, geometry=SnakeGeometry(n_joints=3))
    prior = Prior(torch.zeros(3, 2), torch.full((3, 2), 0.1))
    prior.std[1, 0] = math.inf  # tensors are mutable; init checks again
    with pytest.raises(ValueError, match="std must be finite"):
        f.init(prior)
    with pytest.raises(TypeError, match="needs an inference.base.Prior"):
        f.init((torch.zeros(3, 2), torch.ones(3, 2)))


def _xy(links):
    return torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(links)])


@pytest.mark.parametrize("make, message", [
    (lambda: Surroundings(_xy(4), torch.zeros(4), 0.0, None, torch.zeros(2, 3), torch.zeros(2)), r"obstacles must be \[K, 2\]"),
    (lambda: Surroundings(_xy(4), torch.zeros(4), 0.0, None, torch.zeros(2, 2), torch.zeros(3)), r"radii must be \[2\]"),
    (lambda: Surroundings(_xy(4), torch.zeros(4), 0.0, torch.zeros(3)), r"target must be \[2\]"),
    (lambda: Surroundings(_xy(4), torch.zeros(5)), r"link_yaw must be \[4\]"),
    (lambda: Surroundings([[0.0, 0.0]], torch.zeros(1)), "link_xy must be a torch tensor, got list"),
    (lambda: Surroundings(_xy(4), torch.zeros(4), 0.0, torch.tensor([math.nan, 0.0])), "target holds NaN"),
    (lambda: Surroundings(_xy(4), torch.zeros(4), math.inf), "time must be a finite number"),
    (lambda: Surroundings(_xy(4), torch.zeros(4), 0.0, None, torch.zeros(1, 2), torch.tensor([-1.0])), "radii must be non-negative"),
    (lambda: Surroundings(_xy(4).long(), torch.zeros(4)), "link_xy must hold floating-point numbers"),
])
def test_malformed_surroundings_are_refused_where_they_are_made(make, message):
    with pytest.raises(ValueError, match=message):
        make()


@pytest.mark.parametrize("backend", ["sis", "decoupled", "distributed"])
def test_objects_that_are_not_surroundings_are_refused_by_step(backend):
    f = inference.compile(thesis_model("disbc-full"), backend=backend, particles=20)
    f.init(Prior(torch.zeros(3, 2), torch.full((3, 2), 0.1)))
    with pytest.raises(TypeError, match="objects must be inference.base.Surroundings or None, got list"):
        f.step(None, [(0.0, 1.0)])


def test_the_distributed_backend_names_what_it_needs_of_a_model():
    with pytest.raises(CompileError, match="every input and observation must be on that plate.*has o on k"):
        inference.compile(thesis_model("decbc-full"), backend="distributed")


def test_messages_stay_within_their_memory_bound_when_one_pair_exceeds_it():
    """At N = 1e5 one link pair's N x N message is 120 GB; the chunks must cut it into blocks of
    receiving particles. Checked at a size where the exact, unchunked message can be computed."""
    n = 600
    f = DistributedFilter(n, {0: (1,), 1: (0,)}, RandomWalk(0.05), sigma_c=0.2, chunk_bytes=64 * 1024, messages="exact")
    per_pair = n * n * 4 * 3
    assert per_pair > f.chunk_bytes  # the row-block path
    g = torch.Generator().manual_seed(0)
    x = 0.3 * torch.randn(2, n, 2, generator=g)
    log_w = torch.log_softmax(torch.randn(2, n, generator=g), dim=-1)
    obs = -torch.rand(2, n, generator=g)
    got = f.messages(x, log_w, obs, set())
    want = torch.stack([message(x[0:1], x[1:2], (log_w[1] + obs[1])[None], 0.2)[0],
                        message(x[1:2], x[0:1], (log_w[0] + obs[0])[None], 0.2)[0]])
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    assert f.peak_message_bytes <= f.chunk_bytes
