"""The same linear-Gaussian model through Pyro's SMCFilter and through our SIS: statistically
equal filtering means (both also match the Kalman filter)."""

import numpy as np
import pyro
import pyro.distributions as dist
import torch
from pyro.infer import SMCFilter

import inference
from inference.base import Prior
from tests.inference.test_sis_kalman import random_walk_model

S, R, P0 = 0.1, 0.2, 0.3


class RandomWalkModel:
    def __init__(self, dim):
        self.dim = dim

    def init(self, state, initial):
        self.t = 0
        state["x"] = pyro.sample("x_init", dist.Normal(initial, P0).to_event(1))

    def step(self, state, y=None):
        self.t += 1
        state["x"] = pyro.sample(f"x_{self.t}", dist.Normal(state["x"], S).to_event(1))
        pyro.sample(f"y_{self.t}", dist.Normal(state["x"], R).to_event(1), obs=y)


class BootstrapGuide:
    """The proposal is the dynamics (a bootstrap filter); the guide reads but never writes the state."""

    def init(self, state, initial):
        self.t = 0
        pyro.sample("x_init", dist.Normal(initial, P0).to_event(1))

    def step(self, state, y=None):
        self.t += 1
        pyro.sample(f"x_{self.t}", dist.Normal(state["x"], S).to_event(1))


def test_sis_and_pyro_smcfilter_agree():
    L, D, T, N = 2, 2, 10, 10000
    rng = np.random.default_rng(1)
    x = np.zeros(L * D)
    ys = []
    for _ in range(T):
        x = x + rng.normal(0, S, L * D)
        ys.append(x + rng.normal(0, R, L * D))
    pyro.set_rng_seed(0)
    smc = SMCFilter(RandomWalkModel(L * D), BootstrapGuide(), num_particles=N, max_plate_nesting=0)
    smc.init(initial=torch.zeros(L * D))
    ours = inference.compile(random_walk_model(L, S, R), particles=N, rounds=1, ess_threshold=0.5, seed=0)
    ours.init(Prior(torch.zeros(L, D), torch.full((L, D), P0)))
    for y in ys:
        y = torch.tensor(y, dtype=torch.float32)
        smc.step(y)
        est = ours.step(y.reshape(L, D))
        emp = smc.get_empirical()["x"]
        their_mean, their_var = emp.mean.reshape(L, D), emp.variance.reshape(L, D)
        se = torch.sqrt(their_var / N * 4)  # two filters' Monte-Carlo errors, some resampling loss
        assert torch.all(torch.abs(est.state - their_mean) < 5 * se), (est.state, their_mean)
