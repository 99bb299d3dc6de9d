"""SIS against the exact answer: a Kalman filter on a linear-Gaussian state-space model, the
filter compiled from a declared model with the toolkit's densities attached."""

import numpy as np
import torch

import inference
from inference.base import Prior
from models import DBN
from models.densities import GaussianObservation, RandomWalk


def random_walk_model(L: int, s: float, r: float) -> DBN:
    """Two numbers per link, a random walk observed with Gaussian noise; no lines between links."""
    dbn = DBN(plates={"l": L}, roles={"q": "observed"}, name="random walk").add("x[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]")
    dbn.density("x[t+1,l] | x[t,l]", RandomWalk(s), event_shape=(2,))
    return dbn.density("q[t,l] | x[t,l]", GaussianObservation(sigma_o=r))


def kalman(q, m0, p0, s2, r2):
    """Scalar random walk x_t = x_{t-1} + N(0, s2), q_t = x_t + N(0, r2), independent per component."""
    m, p = m0.copy(), p0.copy()
    means, vars_ = [], []
    for obs in q:
        p = p + s2
        k = p / (p + r2)
        m = m + k * (obs - m)
        p = (1 - k) * p
        means.append(m.copy())
        vars_.append(p.copy())
    return np.array(means), np.array(vars_)


def test_sis_matches_kalman_mean_and_variance_at_every_step():
    rng = np.random.default_rng(0)
    L, D, T, N = 2, 2, 15, 20000
    s, r = 0.1, 0.2
    x = np.zeros((L, D))
    q = []
    for _ in range(T):
        x = x + rng.normal(0, s, (L, D))
        q.append(x + rng.normal(0, r, (L, D)))
    m0, p0 = np.zeros((L, D)), np.full((L, D), 0.3**2)
    km, kv = kalman(q, m0, p0, s**2, r**2)

    f = inference.compile(random_walk_model(L, s, r), particles=N, rounds=1, ess_threshold=0.5, seed=0, dtype=torch.float64)
    f.init(Prior(torch.zeros(L, D, dtype=torch.float64), torch.full((L, D), 0.3, dtype=torch.float64)))
    for t in range(T):
        est = f.step(torch.tensor(q[t]))
        w = torch.exp(est.log_weights)
        mean = est.state.numpy()
        var = torch.einsum("n,nld->ld", w, (est.particles - est.state) ** 2).numpy()
        n_eff = est.ess
        se_mean = np.sqrt(kv[t] / n_eff)
        se_var = kv[t] * np.sqrt(2 / n_eff) * 1.5  # resampling correlates particles a little
        assert np.all(np.abs(mean - km[t]) < 5 * se_mean), (t, mean, km[t])
        assert np.all(np.abs(var - kv[t]) < 5 * se_var), (t, var, kv[t])
