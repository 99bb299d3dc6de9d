"""The fused SIS step (inference.fused, inference.native) against the generic one: given the same
particles and the same random numbers, every form gives the same estimate, weights and next
particles, in every case the step distinguishes (no target, no obstacles, no or a lost
observation, the Gaussian measurement, stratified resampling, a per-component proposal scale,
degenerate weights)."""

import ctypes
import dataclasses
import math
from pathlib import Path

import pytest
import torch

import inference
from inference import CompileError, Prior, Surroundings
from inference.fused import FusedStep, layout_matrix
from models import DBN
from models.densities import RandomWalk
from models.kinematics import SnakeGeometry
from models.zoo import attach_snake_densities
from tests.inference.modes import native_available


def snake_model(L):
    dbn = DBN(plates={"l": L}, roles={"q": "observed", "o": "input"}, name=f"snake-{L}")
    # no lines between the links: a potential on them has no fused form (the fused step is CenBC's)
    dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]", "x[t,l] -> o[t,l]", "x[t+1,l] -> o[t,l]")
    return attach_snake_densities(dbn)


def scene(L, K=12, seed=0, target=(3.0, 0.5), time=0.37):
    g = torch.Generator().manual_seed(seed)
    xy = torch.stack([torch.tensor([-0.201 * i, 0.02 * i]) for i in range(L + 1)])
    yaw = 0.1 * torch.randn(L + 1, generator=g)
    obstacles = torch.stack([-0.201 * L * torch.rand(K, generator=g), 0.3 * (torch.rand(K, generator=g) - 0.5)], dim=1)
    return Surroundings(xy, yaw, time, None if target is None else torch.tensor(target), obstacles,
                        torch.full((K,), 0.05))




needs_native = pytest.mark.skipif(not native_available(), reason="the install could not build the native step (no C compiler)")


def make(fused, L=6, n=300, backend="sis", rounds=3, **kw):
    f = inference.compile(snake_model(L), backend=backend, particles=n, geometry=SnakeGeometry(n_joints=L), check=False,
                          fused=fused, seed=3, rounds=rounds, **kw)
    f.init(Prior(torch.full((L, 2), 0.3), torch.full((L, 2), 0.1)))
    return f


def step_both(a, b, q, s):
    """One step of each from the same particles, weights and generator state."""
    b.particles, b.log_weights = a.particles.clone(), a.log_weights.clone()
    b.generator.set_state(a.generator.get_state())
    return a.step(q, s), b.step(q, s)


def generic_log_factor(f, x_new, x_old, q, s):
    """What the generic filter adds for particles ``x_new``: its assembled terms, NaN/+inf as -inf."""
    if q is not None and not torch.isfinite(q).all():
        q = None
    total = sum(t.sign * t.fn(x_new, x_old, q, s) for t in f.terms)
    return torch.nan_to_num(total, nan=-math.inf, posinf=-math.inf, neginf=-math.inf)


def fused_log_factor(f, x_old, q, s):
    """(proposed particles, log-factors) of the fused form ``f`` for one step from ``x_old``."""
    if q is not None and not torch.isfinite(q).all():
        q = None
    if isinstance(f.fused, FusedStep):
        g = f.generator.get_state()
        x_new = f.proposal.sample(x_old, f.generator)
        f.generator.set_state(g)
        return x_new, f.fused.log_factor(x_new, q, s, x_old)
    f.particles = x_old
    f.step(q, s)
    return f.fused.last_log_factor()


def assert_agree(ea, eb, a, b):
    """Same step up to floating-point order: the same estimate and weights, and nearly all the same
    ancestors (a resampling point that falls within rounding of a CDF step may pick a neighbour, and
    its descendants follow it: at N = 2000 over three steps of J = 3 rounds about 4 % differ)."""
    torch.testing.assert_close(ea.state, eb.state, atol=2e-3, rtol=2e-3)
    assert ea.ess == pytest.approx(eb.ess, rel=2e-2)
    assert (ea.resampled, ea.recovered) == (eb.resampled, eb.recovered)
    same = torch.isclose(ea.particles, eb.particles, atol=1e-5, rtol=1e-5).all(dim=(1, 2))
    assert same.float().mean() > 0.95
    assert torch.equal(torch.isfinite(ea.log_weights), torch.isfinite(eb.log_weights))
    assert a.degenerate_steps == b.degenerate_steps


CASES = {
    "full": dict(s=scene(6), q=True),
    "no target": dict(s=scene(6, target=None), q=True),
    "no obstacles": dict(s=scene(6, K=0), q=True),
    "no objects": dict(s=None, q=True),
    "no observation": dict(s=scene(6), q=False),
    "lost observation": dict(s=scene(6), q="nan"),
}


def observation(kind, L=6):
    if kind is False:
        return None
    q = torch.full((L, 2), 0.3)
    if kind == "nan":
        q[2, 1] = float("nan")
    return q


FORMS = ["eager", pytest.param("native", marks=needs_native)]
OPTIONS = [dict(measurement="gaussian"), dict(resampler="stratified"), dict(dynamics=RandomWalk((0.05, 0.02))),
           dict(rounds=1, ess_threshold=1.0), dict(params={"sigma_a": 0.7, "alpha_r": 1.001, "radius": 0.5})]


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("case", list(CASES))
def test_fused_log_factors_equal_the_generic_terms(form, case):
    generic, fused = make(False), make(form)
    c = CASES[case]
    q = observation(c["q"])
    x_new, got = fused_log_factor(fused, generic.particles, q, c["s"])
    want = generic_log_factor(generic, x_new, generic.particles, q, c["s"])
    torch.testing.assert_close(got, want, atol=1e-3, rtol=1e-4)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("case", list(CASES))
def test_fused_steps_agree_with_the_generic_step(form, case):
    generic, fused = make(False), make(form)
    c = CASES[case]
    for _ in range(4):
        ea, eb = step_both(generic, fused, observation(c["q"]), c["s"])
        assert_agree(ea, eb, generic, fused)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("options", OPTIONS)
def test_fused_forms_follow_the_model_s_options(form, options):
    generic, fused = make(False, **options), make(form, **options)
    s, q = scene(6), torch.full((6, 2), 0.3)
    x_new, got = fused_log_factor(fused, generic.particles, q, s)
    torch.testing.assert_close(got, generic_log_factor(generic, x_new, generic.particles, q, s), atol=1e-3, rtol=1e-4)
    for _ in range(3):
        ea, eb = step_both(generic, fused, q, s)
        assert_agree(ea, eb, generic, fused)


@pytest.mark.parametrize("form", FORMS)
def test_fused_forms_apply_the_degeneracy_rule(form):
    # alpha_r = 1 and every obstacle on a link centre: every particle's (3.14) factor is 0
    L = 4
    params = {"alpha_r": 1.0, "radius": 5.0}
    generic, fused = make(False, L=L, n=64, params=params), make(form, L=L, n=64, params=params)
    xy = torch.stack([torch.tensor([-0.201 * i, 0.0]) for i in range(L + 1)])
    s = Surroundings(xy, torch.zeros(L + 1), 0.0, torch.tensor([2.0, 0.0]), xy.clone(), torch.full((L + 1,), 5.0))
    ea, eb = step_both(generic, fused, torch.full((L, 2), 0.3), s)
    assert ea.recovered and eb.recovered
    assert fused.degenerate_steps == generic.degenerate_steps == 3
    assert torch.isfinite(eb.state).all() and math.isfinite(eb.ess)
    assert_agree(ea, eb, generic, fused)


def near_scene(L, seed):
    """Obstacles beside the body, several links each: the MNSF forms groups of one and more objects."""
    g = torch.Generator().manual_seed(seed)
    xy = torch.stack([torch.tensor([-0.201 * i, 0.0]) for i in range(L + 1)])
    along = -0.201 * L * torch.rand(5, generator=g)
    side = torch.where(torch.rand(5, generator=g) < 0.5, -1.0, 1.0) * (0.12 + 0.1 * torch.rand(5, generator=g))
    obstacles = torch.cat([torch.stack([along, side], dim=1), torch.tensor([[9.0, 9.0]])])
    return Surroundings(xy, 0.05 * torch.randn(L + 1, generator=g), 0.2, torch.tensor([3.0, 0.2]), obstacles,
                        torch.full((6,), 0.05))


@needs_native
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_native_decbc_step_equals_the_generic_mnsf(seed):
    generic, fused = make(False, backend="decoupled", L=8), make("native", backend="decoupled", L=8)
    s, q = near_scene(8, seed), torch.full((8, 2), 0.3)
    x_new, got = fused_log_factor(fused, generic.particles, q, s)
    want = generic_log_factor(generic, x_new, generic.particles, q, s)
    groups = generic.terms[0].fn.mnsf.last_groups
    assert groups and groups == fused.fused.input_term.mnsf.last_groups
    assert any(len(g.objects) > 1 or len(g.links) > 1 for g in groups)
    torch.testing.assert_close(got, want, atol=1e-3, rtol=1e-4)
    for _ in range(3):
        ea, eb = step_both(generic, fused, q, s)
        assert_agree(ea, eb, generic, fused)


@needs_native
def test_native_decbc_without_interacting_objects_is_plain_propagation():
    generic, fused = make(False, backend="decoupled"), make("native", backend="decoupled")
    far = Surroundings(scene(6).link_xy, torch.zeros(7), 0.0, torch.tensor([2.0, 0.0]), torch.tensor([[50.0, 50.0]]),
                       torch.tensor([0.1]))
    ea, eb = step_both(generic, fused, torch.full((6, 2), 0.3), far)
    assert fused.fused.input_term.mnsf.last_groups == []
    assert_agree(ea, eb, generic, fused)


@needs_native
def test_native_step_matches_the_generic_one_at_larger_sizes():
    generic, fused = make(False, L=16, n=2000), make("native", L=16, n=2000)
    s = scene(16, K=30, seed=5)
    for _ in range(3):
        ea, eb = step_both(generic, fused, torch.full((16, 2), 0.25), s)
        assert_agree(ea, eb, generic, fused)


def test_compiled_step_equals_the_eager_one_and_compiles_once():
    pytest.importorskip("torch._inductor")
    from torch._dynamo.utils import counters

    eager, compiled = make("eager", L=5, n=128), make("compiled", L=5, n=128)
    assert isinstance(compiled.fused, FusedStep) and compiled.fused.compiled
    before = counters["stats"]["unique_graphs"]
    for seed, k in ((0, 10), (1, 3), (2, 25), (3, 0)):  # different numbers of near pairs
        s = scene(5, K=k, seed=seed)
        ea, eb = step_both(eager, compiled, torch.full((5, 2), 0.3), s)
        assert_agree(ea, eb, eager, compiled)
    assert counters["stats"]["unique_graphs"] - before == 1


def test_layout_matrix_is_the_cumulative_layout_of_predict_links():
    # centre_i - head = -(l/2) (2 S_i - d_i - d_0) with S the inclusive cumulative sum of directions d
    d = torch.randn(7, 6, generator=torch.Generator().manual_seed(0))
    expected = 2.0 * torch.cumsum(d, dim=1) - d - d[:, :1]
    torch.testing.assert_close(d @ layout_matrix(5), expected)


@pytest.mark.parametrize("form", [False, *FORMS])
def test_every_form_names_surroundings_of_another_robot(form):
    f = make(form, L=6)
    with pytest.raises(ValueError, match="the surroundings have 9 links; the filter's state has 6 joints"):
        f.step(torch.full((6, 2), 0.3), scene(8))


def test_fused_refuses_what_it_cannot_fuse_and_says_why():
    with pytest.raises(CompileError, match="not 'distributed'"):
        inference.compile(snake_model(4), backend="distributed", particles=10, geometry=SnakeGeometry(n_joints=4), fused=True)
    for form in ("eager", "compiled"):
        with pytest.raises(CompileError, match="MNSF .DecBC. has a native fused form only"):
            make(form, backend="decoupled")
    with pytest.raises(CompileError, match="resampler 'multinomial'"):
        make("eager", resampler="multinomial")
    with pytest.raises(CompileError, match="has no fused form"):
        make("eager", densities={"observation": lambda xn, xo, q, s: torch.zeros(xn.shape[0])})
    with pytest.raises(CompileError, match="fused must be"):
        make("fast")


def test_without_the_installed_library_native_is_refused_and_true_falls_back(monkeypatch):
    import inference.native as native

    monkeypatch.setattr(native, "library_path", lambda: None)  # an install without a C compiler
    native.load_kernel.cache_clear()
    try:
        with pytest.raises(CompileError, match="not built when pgm-snake was installed"):
            make("native")
        f = make(True)
        assert isinstance(f.fused, FusedStep) and "not built when pgm-snake was installed" in f.fused_fallback
    finally:
        native.load_kernel.cache_clear()


@needs_native
def test_a_library_built_from_another_source_is_refused(monkeypatch):
    import inference.native as native

    monkeypatch.setattr(native, "source_digest", lambda: "0123456789abcdef")  # the source changed since the install
    native.load_kernel.cache_clear()
    try:
        with pytest.raises(CompileError, match="built from another version of sis_step.c"):
            make("native")
    finally:
        native.load_kernel.cache_clear()


@needs_native
def test_the_native_step_is_the_library_the_install_built():
    import inference.native as native

    path = native.library_path()
    assert path is not None and path.parent == Path(native.__file__).parent and path.name.startswith("_sis_step")
    lib = native.load_kernel()
    lib.pgm_sis_source_digest.restype = ctypes.c_char_p
    assert lib.pgm_sis_source_digest().decode() == native.source_digest()


@needs_native
def test_native_step_same_seed_same_result():
    a, b = make("native"), make("native")
    s = scene(6)
    for _ in range(5):
        ea, eb = a.step(torch.full((6, 2), 0.3), s), b.step(torch.full((6, 2), 0.3), s)
        assert torch.equal(ea.state, eb.state) and torch.equal(ea.particles, eb.particles)


# ---------------------------------------------------------------- every parameter, randomly drawn
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_params = st.fixed_dictionaries({
    "sigma_a": st.floats(0.05, 3.0), "sigma_r": st.floats(0.03, 0.5), "alpha_r": st.floats(1.0005, 3.0),
    "radius": st.floats(0.05, 1.0), "sigma_m": st.floats(0.1, 2.0), "sigma_o": st.floats(0.03, 1.0),
    "sigma_c": st.floats(0.03, 0.5), "reach": st.floats(0.05, 1.0),
})
_geometry = st.builds(lambda link, omega, beta, speed, offset, turn, horizon: SnakeGeometry(
    n_joints=6, link_length=link, omega=omega, beta=beta, speed_gain=speed, speed_offset=offset, turn_gain=turn, horizon=horizon),
    st.floats(0.05, 0.3), st.floats(0.5, 6.0), st.one_of(st.none(), st.floats(-2.0, -0.3)), st.floats(0.0, 2.0),
    st.floats(0.0, 1.0), st.floats(0.5, 6.0), st.floats(0.1, 1.5))
_dynamics = st.one_of(st.floats(0.005, 0.2).map(RandomWalk),
                      st.tuples(st.floats(0.005, 0.2), st.floats(0.005, 0.2)).map(RandomWalk))


@pytest.mark.parametrize("form", FORMS)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(params=_params, geometry=_geometry, dynamics=_dynamics, measurement=st.sampled_from(["gaussian", "bhattacharyya"]),
       near=st.sampled_from(["current", "predicted"]), margin=st.floats(0.0, 0.5), seed=st.integers(0, 2**16))
def test_fused_sis_equals_the_generic_step_at_random_parameters(form, params, geometry, dynamics, measurement, near, margin, seed):
    """Every parameter of every density the fused step evaluates, drawn at random (a form that
    ignored one, e.g. a constant sigma_o in the kernel, fails here), with either near set."""
    kw = dict(params={**params, "near_margin": margin}, geometry=geometry, dynamics=dynamics, measurement=measurement, near=near)
    generic = inference.compile(snake_model(6), backend="sis", particles=200, check=False, seed=seed, **kw)
    fused = inference.compile(snake_model(6), backend="sis", particles=200, check=False, seed=seed, fused=form, **kw)
    for f in (generic, fused):
        f.init(Prior(torch.full((6, 2), 0.3), torch.full((6, 2), 0.1)))
    s, q = scene(6, seed=seed % 7), 0.3 + 0.1 * torch.randn(6, 2, generator=torch.Generator().manual_seed(seed))
    x_new, got = fused_log_factor(fused, generic.particles, q, s)
    want = generic_log_factor(generic, x_new, generic.particles, q, s)
    torch.testing.assert_close(got, want, atol=2e-3, rtol=2e-4)


@needs_native
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(params=_params, geometry=_geometry, seed=st.integers(0, 2**16))
def test_native_decbc_equals_the_generic_mnsf_at_random_parameters(params, geometry, seed):
    geometry = dataclasses.replace(geometry, n_joints=8)
    kw = dict(params=params, geometry=geometry, measurement="gaussian")
    generic = inference.compile(snake_model(8), backend="decoupled", particles=200, check=False, seed=seed, **kw)
    fused = inference.compile(snake_model(8), backend="decoupled", particles=200, check=False, seed=seed, fused="native", **kw)
    for f in (generic, fused):
        f.init(Prior(torch.full((8, 2), 0.3), torch.full((8, 2), 0.1)))
    s, q = near_scene(8, seed % 5), torch.full((8, 2), 0.3)
    x_new, got = fused_log_factor(fused, generic.particles, q, s)
    want = generic_log_factor(generic, x_new, generic.particles, q, s)
    torch.testing.assert_close(got, want, atol=2e-3, rtol=2e-4)
