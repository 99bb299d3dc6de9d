"""User-declared models compiled from the graph, against exact answers: a linear-Gaussian chain of
links with lines between them (Kalman filter on the joint state), the distributed backend on it
(the exact Gaussian recursion of its per-link update), and a nonlinear model (stochastic
volatility) against Pyro's SMCFilter on the same densities. No test here builds a filter by hand:
every filter comes out of ``inference.compile``."""

import math

import numpy as np
import pyro
import pyro.distributions as pdist
import pytest
import torch
from pyro.infer import SMCFilter
from torch.distributions import Independent, Normal

import inference
from inference import CompileError, Prior
from models import DBN
from models.densities import GaussianCoupling, GaussianObservation, RandomWalk
from models.errors import FamilyError


def chain_structure(L: int) -> DBN:
    dbn = DBN(plates={"l": L}, roles={"y": "observed"}, name=f"linear-Gaussian chain of {L}")
    return dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -- x[t,l+1]", "x[t,l] -> y[t,l]")


def lg_chain(L: int, a: float, s: float, c: float, r: float) -> DBN:
    """x[t+1,l] ~ N(a x[t,l], s^2); lines x[t,l] -- x[t,l+1] with log-potential -(x_l - x_l+1)^2 / 2c^2;
    y[t,l] ~ N(x[t,l], r^2): densities written as a user writes them (torch distributions)."""
    dbn = chain_structure(L)
    dbn.density("x[t+1,l] | x[t,l]", lambda x, p: Normal(p.a * x, p.s), params={"a": a, "s": s})
    dbn.potential("x[t,l] -- x[t,l+1]", lambda u, v, p: -0.5 * (u - v) ** 2 / p.c**2, params={"c": c})
    return dbn.density("y[t,l] | x[t,l]", lambda x, p: Normal(x, p.r), params={"r": r})


def kalman_with_lines(ys, L, a, s, c, r, m0, p0):
    """The exact filter: transition a I, noise s^2 I; observations y (r^2 I) and, for each line, the
    pseudo-observation 0 = x_l - x_{l+1} (c^2): the slice's potentials as factors (docs/design.md)."""
    D = np.zeros((L - 1, L))
    for i in range(L - 1):
        D[i, i], D[i, i + 1] = 1.0, -1.0
    H = np.vstack([np.eye(L), D])
    R = np.diag([r**2] * L + [c**2] * (L - 1))
    m, P = m0.copy(), p0.copy()
    out = []
    for y in ys:
        m, P = a * m, a * a * P + s**2 * np.eye(L)
        z = np.concatenate([y, np.zeros(L - 1)])
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        m, P = m + K @ (z - H @ m), (np.eye(L) - K @ H) @ P
        out.append((m.copy(), P.copy()))
    return out


def simulate(L, T, a, s, r, rng):
    x, ys = np.zeros(L), []
    for _ in range(T):
        x = a * x + rng.normal(0, s, L)
        ys.append(x + rng.normal(0, r, L))
    return ys


def weighted_moments(est):
    w = torch.exp(est.log_weights).double()
    x = est.particles.double().reshape(w.shape[0], -1)
    m = (w[:, None] * x).sum(0)
    d = x - m
    return m.numpy(), (d.T @ (w[:, None] * d)).numpy()


def assert_close_to_gaussian(m, C, km, kP, ess, inflate=1.5):
    """Within Monte Carlo error of the exact mean and covariance (5 standard errors; resampling
    correlates particles, hence ``inflate``)."""
    se_m = inflate * np.sqrt(np.diag(kP) / ess)
    assert np.all(np.abs(m - km) < 5 * se_m), (m, km, se_m)
    se_C = inflate * np.sqrt((np.outer(np.diag(kP), np.diag(kP)) + kP**2) / ess)
    assert np.all(np.abs(C - kP) < 5 * se_C), (C, kP)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sis_on_a_user_linear_gaussian_chain_with_lines_is_the_kalman_filter(seed):
    rng = np.random.default_rng(seed)
    L, T, N = 4, 8, 20000
    a, s, c, r = rng.uniform(0.5, 1.0), rng.uniform(0.1, 0.4), rng.uniform(0.15, 0.5), rng.uniform(0.1, 0.5)
    ys = simulate(L, T, a, s, r, rng)
    f = inference.compile(lg_chain(L, a, s, c, r), backend="sis", particles=N, seed=seed, dtype=torch.float64)
    assert f.state_shape == (L,) and f.observation_shape == (L,)
    assert any("potential x[t,l] -- x[t,l+1]" in line for line in f.factors)
    m0, p0 = np.zeros(L), np.eye(L) * 0.3**2
    f.init(Prior(torch.zeros(L, dtype=torch.float64), torch.full((L,), 0.3, dtype=torch.float64)))
    for y, (km, kP) in zip(ys, kalman_with_lines(ys, L, a, s, c, r, m0, p0), strict=True):
        est = f.step(torch.tensor(y))
        assert est.state.shape == (L,)
        m, C = weighted_moments(est)
        assert_close_to_gaussian(m, C, km, kP, est.ess)


def test_the_kalman_comparison_fails_when_the_potential_is_left_out():
    """The test above can fail: the same filter without the lines' potential is far from the Kalman answer."""
    rng = np.random.default_rng(5)
    L, T, N, a, s, c, r = 4, 6, 20000, 0.9, 0.3, 0.15, 0.3
    ys = simulate(L, T, a, s, r, rng)
    dbn = chain_structure(L)
    dbn.density("x[t+1,l] | x[t,l]", lambda x, p: Normal(p.a * x, p.s), params={"a": a, "s": s})
    dbn.potential("x[t,l] -- x[t,l+1]", lambda u, v, p: torch.zeros_like(u), params={"c": c})  # flat: no coupling
    dbn.density("y[t,l] | x[t,l]", lambda x, p: Normal(x, p.r), params={"r": r})
    f = inference.compile(dbn, particles=N, seed=0, dtype=torch.float64)
    f.init(Prior(torch.zeros(L, dtype=torch.float64), torch.full((L,), 0.3, dtype=torch.float64)))
    failures = 0
    for y, (km, kP) in zip(ys, kalman_with_lines(ys, L, a, s, c, r, np.zeros(L), np.eye(L) * 0.09), strict=True):
        m, C = weighted_moments(f.step(torch.tensor(y)))
        try:
            assert_close_to_gaussian(m, C, km, kP, N / 2)
        except AssertionError:
            failures += 1
    assert failures == T


def test_an_attached_proposal_is_divided_out():
    """A proposal wider than the dynamics, attached to the model: the weights divide by it and the
    filter is still the Kalman filter."""
    rng = np.random.default_rng(3)
    L, T, N, a, s, c, r = 3, 6, 20000, 0.8, 0.2, 0.3, 0.25
    ys = simulate(L, T, a, s, r, rng)
    dbn = lg_chain(L, a, s, c, r).proposal("x[t+1,l] | x[t,l]", lambda x, p: Normal(p.a * x, p.w), params={"a": a, "w": 2 * s})
    f = inference.compile(dbn, particles=N, seed=1, dtype=torch.float64)
    assert any("proposal f(x[t+1] | x[t])" in line for line in f.factors)
    f.init(Prior(torch.zeros(L, dtype=torch.float64), torch.full((L,), 0.3, dtype=torch.float64)))
    for y, (km, kP) in zip(ys, kalman_with_lines(ys, L, a, s, c, r, np.zeros(L), np.eye(L) * 0.09), strict=True):
        est = f.step(torch.tensor(y))
        assert_close_to_gaussian(*weighted_moments(est), km, kP, est.ess)


def test_a_first_slice_density_starts_the_filter():
    L = 3
    dbn = lg_chain(L, 0.9, 0.2, 0.3, 0.2).density("x[0,l]", lambda p: Normal(torch.full((L,), 1.0), p.p0), params={"p0": 0.5})
    f = inference.compile(dbn, particles=4000, seed=0)
    est = f.init()
    assert est.particles.shape == (4000, L)
    assert est.state.numpy() == pytest.approx(np.ones(L), abs=0.06)
    assert est.particles.std(0).numpy() == pytest.approx(np.full(L, 0.5), abs=0.03)
    again = f.init()
    assert torch.equal(est.particles, again.particles)  # the filter's own generator: same seed, same draw


def per_link_recursion(ys, L, s, c, r, m0, p0):
    """The exact Gaussian answer of DisBC's per-link update (5.14)-(5.17) with one message round: each
    link's belief N(m_i, P_i) predicts N(m_i, P_i + s^2), takes its own observation and the messages
    int pred_j(x_j) N(y_j; x_j, r^2) N(x_j; x_i, c^2) dx_j = N(x_i; mu_j, V_j + c^2) (up to a constant)
    of its neighbours, where N(mu_j, V_j) is pred_j updated by y_j."""
    m, P = m0.copy(), p0.copy()
    out = []
    for y in ys:
        pm, pP = m, P + s**2
        V = 1 / (1 / pP + 1 / r**2)
        mu = V * (pm / pP + y / r**2)
        new_m, new_P = np.empty(L), np.empty(L)
        for i in range(L):
            prec = 1 / pP[i] + 1 / r**2
            lin = pm[i] / pP[i] + y[i] / r**2
            for j in (i - 1, i + 1):
                if 0 <= j < L:
                    prec += 1 / (V[j] + c**2)
                    lin += mu[j] / (V[j] + c**2)
            new_P[i] = 1 / prec
            new_m[i] = lin / prec
        m, P = new_m, new_P
        out.append((m.copy(), P.copy()))
    return out


def toolkit_chain(L, s, c, r):
    dbn = chain_structure(L)
    dbn.density("x[t+1,l] | x[t,l]", RandomWalk(s))
    dbn.potential("x[t,l] -- x[t,l+1]", GaussianCoupling(sigma_c=c))
    return dbn.density("y[t,l] | x[t,l]", GaussianObservation(sigma_o=r))


@pytest.mark.parametrize("seed", [0, 1])
def test_distributed_on_the_chain_is_the_exact_recursion_of_its_per_link_update(seed):
    rng = np.random.default_rng(10 + seed)
    L, T, N = 4, 8, 4000
    s, c, r = rng.uniform(0.1, 0.3), rng.uniform(0.1, 0.4), rng.uniform(0.1, 0.4)
    ys = simulate(L, T, 1.0, s, r, rng)
    f = inference.compile(toolkit_chain(L, s, c, r), backend="distributed", particles=N, seed=seed, messages="exact",
                          dtype=torch.float64)
    assert f.state_shape == (L,)
    f.init(Prior(torch.zeros(L, dtype=torch.float64), torch.full((L,), 0.3, dtype=torch.float64)))
    exact = per_link_recursion(ys, L, s, c, r, np.zeros(L), np.full(L, 0.09))
    for y, (km, kP) in zip(ys, exact, strict=True):
        est = f.step(torch.tensor(y))
        w = torch.exp(est.log_weights.double())  # [L, N]
        x = est.particles.double()  # per link: [L, N] (the state's event shape is ())
        m = (w * x).sum(1).numpy()
        v = (w * (x - torch.tensor(m)[:, None]) ** 2).sum(1).numpy()
        ess = (1 / (w * w).sum(1)).numpy()
        assert np.all(np.abs(m - km) < 5 * 1.5 * np.sqrt(kP / ess)), (m, km)
        assert np.all(np.abs(v - kP) < 5 * 1.5 * kP * np.sqrt(2 / ess)), (v, kP)


def test_distributed_first_step_on_two_links_is_the_exact_joint_marginal():
    """With two links and one step from independent priors, one round of messages is exact: each
    link's weighted cloud is the marginal of the Kalman filter on the joint state."""
    L, N, s, c, r = 2, 8000, 0.2, 0.25, 0.3
    y = np.array([0.4, -0.2])
    f = inference.compile(toolkit_chain(L, s, c, r), backend="distributed", particles=N, seed=3, messages="exact",
                          dtype=torch.float64)
    f.init(Prior(torch.zeros(L, dtype=torch.float64), torch.full((L,), 0.3, dtype=torch.float64)))
    est = f.step(torch.tensor(y))
    ((km, kP),) = kalman_with_lines([y], L, 1.0, s, c, r, np.zeros(L), np.eye(L) * 0.09)
    w = torch.exp(est.log_weights.double())
    x = est.particles.double()
    m = (w * x).sum(1).numpy()
    ess = (1 / (w * w).sum(1)).numpy()
    assert np.all(np.abs(m - km) < 5 * np.sqrt(np.diag(kP) / ess)), (m, km)


# ---------------------------------------------------------------- nonlinear: stochastic volatility
MU, PHI, SIGMA = -0.5, 0.9, 0.35


def sv_model() -> DBN:
    """x[t+1] ~ N(mu + phi (x[t] - mu), sigma^2), y[t] ~ N(0, exp(x[t] / 2)^2): log-volatility."""
    dbn = DBN(roles={"y": "observed"}, name="stochastic volatility").add("x[t] -> x[t+1]", "x[t] -> y[t]")
    dbn.density("x[t+1] | x[t]", lambda x, p: Normal(p.mu + p.phi * (x - p.mu), p.sigma),
                params={"mu": MU, "phi": PHI, "sigma": SIGMA})
    return dbn.density("y[t] | x[t]", lambda x, p: Normal(torch.zeros_like(x), torch.exp(x / 2)))


class PyroSV:
    def init(self, state, initial):
        self.t = 0
        state["x"] = pyro.sample("x_init", pdist.Normal(initial, 0.5))

    def step(self, state, y=None):
        self.t += 1
        state["x"] = pyro.sample(f"x_{self.t}", pdist.Normal(MU + PHI * (state["x"] - MU), SIGMA))
        pyro.sample(f"y_{self.t}", pdist.Normal(0.0, torch.exp(state["x"] / 2)), obs=y)


class PyroSVGuide:
    def init(self, state, initial):
        self.t = 0
        pyro.sample("x_init", pdist.Normal(initial, 0.5))

    def step(self, state, y=None):
        self.t += 1
        pyro.sample(f"x_{self.t}", pdist.Normal(MU + PHI * (state["x"] - MU), SIGMA))


def test_stochastic_volatility_compiled_from_the_graph_agrees_with_pyro_smcfilter():
    rng = np.random.default_rng(4)
    T, N = 25, 20000
    x, ys = MU, []
    for _ in range(T):
        x = MU + PHI * (x - MU) + rng.normal(0, SIGMA)
        ys.append(rng.normal(0, math.exp(x / 2)))
    ours = inference.compile(sv_model(), particles=N, seed=0)
    assert ours.state_shape == () and ours.observation_shape == ()
    ours.init(Prior(torch.tensor(MU), torch.tensor(0.5)))
    pyro.set_rng_seed(0)
    smc = SMCFilter(PyroSV(), PyroSVGuide(), num_particles=N, max_plate_nesting=0)
    smc.init(initial=torch.tensor(MU))
    for y in ys:
        y = torch.tensor(y, dtype=torch.float32)
        est = ours.step(y)
        smc.step(y)
        emp = smc.get_empirical()["x"]
        se = torch.sqrt(emp.variance / N * 4)  # two filters' Monte Carlo errors, some resampling loss
        assert abs(float(est.state) - float(emp.mean)) < 5 * float(se) + 1e-3, (est.state, emp.mean)


# ---------------------------------------------------------------- errors naming the family or parameter
def test_a_model_without_a_needed_density_is_refused_naming_the_family():
    dbn = chain_structure(3)
    dbn.density("x[t+1,l] | x[t,l]", lambda x, p: Normal(x, 0.1))
    with pytest.raises(CompileError, match=r"no density for the observation y\[t,l\] \| x\[t,l\]"):
        inference.compile(dbn)
    dbn.density("y[t,l] | x[t,l]", lambda x, p: Normal(x, 0.1))
    with pytest.raises(CompileError, match=r"lines x\[t,l\] -- x\[t,l\+1\] have no potential"):
        inference.compile(dbn)
    with pytest.raises(CompileError, match=r"no density for the transition of the state x\[t\+1,l\] \| x\[t,l\]"):
        inference.compile(chain_structure(3))


def test_a_density_with_the_wrong_event_shape_is_refused_naming_the_family():
    dbn = lg_chain(3, 0.9, 0.2, 0.3, 0.2)
    dbn.density("y[t,l] | x[t,l]", lambda x, p: Independent(Normal(x.unsqueeze(-1).expand(*x.shape, 2), 0.2), 1))
    f = inference.compile(dbn, particles=10)
    f.init(Prior(torch.zeros(3), torch.ones(3)))
    with pytest.raises(FamilyError, match=r"y\[t,l\] \| x\[t,l\]: the density has event shape \(2,\), the model declares \(\)"):
        f.step(torch.zeros(3))
    declared = lg_chain(3, 0.9, 0.2, 0.3, 0.2).density("x[t+1,l] | x[t,l]", lambda x, p: Normal(x, 0.1), event_shape=(2,))
    with pytest.raises((CompileError, FamilyError), match=r"x\[t\+1,l\] \| x\[t,l\]"):
        g = inference.compile(declared, particles=10)
        g.init(Prior(torch.zeros(3, 2), torch.ones(3, 2)))
        g.step(torch.zeros(3))


def test_bad_parameters_are_refused_naming_the_parameter():
    with pytest.raises(FamilyError, match="parameter s must be a finite number"):
        chain_structure(3).density("x[t+1,l] | x[t,l]", lambda x, p: Normal(x, p.s), params={"s": math.nan})
    with pytest.raises(ValueError, match="RandomWalk parameter sigma must be a finite number, positive; got -0.1"):
        RandomWalk(-0.1)
    with pytest.raises(CompileError, match="unknown density parameter 'sgima'"):
        inference.compile(lg_chain(3, 0.9, 0.2, 0.3, 0.2), params={"sgima": 1.0})
    with pytest.raises(CompileError, match="GaussianObservation parameter sigma_o must be a finite number, positive; got 0"):
        inference.compile(toolkit_chain(3, 0.1, 0.2, 0.3), params={"sigma_o": 0})
    f = inference.compile(lg_chain(3, 0.9, 0.2, 0.3, 0.2), params={"r": 0.7})
    assert f.parameters["y[t,l] | x[t,l]"].r == 0.7


@pytest.mark.parametrize("family, message", [
    ("y[t,l] | x[t+1,l]", r"y\[\d,1\] has parents x\[\d,1\] in the graph"),
    ("z[t,l] | x[t,l]", "no variable 'z'"),
    ("y[t,l] | x[t,l], x[t,l+1]", r"outside the plate|not a parent"),
    ("y[t] | x[t,l]", "on plate 'l'"),
    ("y[t,l] | x[t,", "expected"),
    ("y[t,l], x[t,l] | x[t-1,l]", "one child"),
])
def test_families_the_graph_does_not_have_are_refused_when_attached(family, message):
    with pytest.raises(FamilyError, match=message):
        chain_structure(3).density(family, lambda *a: Normal(0.0, 1.0))


def test_a_log_density_needs_its_event_shape_and_a_line_must_exist():
    with pytest.raises(FamilyError, match="needs its event shape declared"):
        chain_structure(3).density("y[t,l] | x[t,l]", log_density=lambda y, x, p: -(y - x) ** 2)
    with pytest.raises(FamilyError, match=r"is not a line"):
        chain_structure(3).potential("x[t,l] -- x[t,l+2]", lambda u, v, p: u * 0)
    ok = lg_chain(3, 0.9, 0.2, 0.3, 0.2).density("y[t,l] | x[t,l]", log_density=lambda y, x, p: -0.5 * (y - x) ** 2 / 0.04,
                                                 event_shape=())
    f = inference.compile(ok, particles=50)
    f.init(Prior(torch.zeros(3), torch.ones(3)))
    assert f.step(torch.zeros(3)).state.shape == (3,)


def test_densities_survive_resizing_and_are_checked_against_the_new_graph():
    big = lg_chain(3, 0.9, 0.2, 0.3, 0.2).resized(l=7)
    f = inference.compile(big, particles=20)
    assert f.state_shape == (7,)
    pot = next(x for x in big.factors if x.kind == "potential")
    assert len(pot.pairs) == 6


def test_pyro_distributions_attach_as_densities_too():
    """Pyro's distributions are torch distributions: the stochastic-volatility model written with
    them compiles and gives the torch version's numbers (same seed, same draws)."""
    dbn = DBN(roles={"y": "observed"}, name="stochastic volatility (pyro)").add("x[t] -> x[t+1]", "x[t] -> y[t]")
    dbn.density("x[t+1] | x[t]", lambda x, p: pdist.Normal(p.mu + p.phi * (x - p.mu), p.sigma),
                params={"mu": MU, "phi": PHI, "sigma": SIGMA})
    dbn.density("y[t] | x[t]", lambda x, p: pdist.Normal(torch.zeros_like(x), torch.exp(x / 2)))
    a, b = inference.compile(dbn, particles=500, seed=3), inference.compile(sv_model(), particles=500, seed=3)
    for f in (a, b):
        f.init(Prior(torch.tensor(MU), torch.tensor(0.5)))
    for y in (0.3, -1.2, 0.05):
        ea, eb = a.step(torch.tensor(y)), b.step(torch.tensor(y))
        torch.testing.assert_close(ea.state, eb.state)
