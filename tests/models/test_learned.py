"""Learned densities (models.learned): the moment table, the fallback, storage, the factor forms."""

from __future__ import annotations

import json
import math
import pickle

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from models.learned import (
    DensityFileError,
    LearnedCoupling,
    LearnedGaussian,
    LearnedObservation,
    MomentTable,
    load_density,
    save_density,
)

finite = st.floats(-2.0, 2.0, allow_nan=False)


def affine_table(a: torch.Tensor, b: torch.Tensor, c: torch.Tensor, d: torch.Tensor, size=(7, 9)) -> MomentTable:
    """mean = x a + b and log std = x c + d: bilinear interpolation reproduces both exactly."""
    return MomentTable.from_function(lambda x: (x @ a + b, torch.exp(x @ c + d)), (-1.0, -0.5), (1.0, 0.5), size)


@settings(max_examples=30, deadline=None)
@given(st.lists(finite, min_size=14, max_size=14), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_lookup_is_exact_for_affine_moments_anywhere_in_the_box(v, u0, u1):
    a = torch.tensor(v[:4]).reshape(2, 2)
    b = torch.tensor(v[4:6])
    c = 0.3 * torch.tensor(v[6:10]).reshape(2, 2)
    d = 0.3 * torch.tensor(v[10:12])
    table = affine_table(a, b, c, d)
    x = torch.tensor([[-1.0 + 2.0 * u0, -0.5 + u1]])
    mean, std, inside = table.lookup(x)
    assert bool(inside.all())
    torch.testing.assert_close(mean, x @ a + b, atol=2e-5, rtol=1e-5)
    torch.testing.assert_close(std, torch.exp(x @ c + d), atol=2e-5, rtol=1e-4)


def test_lookup_keeps_leading_axes_and_reads_each_input_on_its_own_axis():
    # mean = (x0, 10 x1): swapping the axes would be visible
    table = MomentTable.from_function(lambda x: (x * torch.tensor([1.0, 10.0]), 0.1 + 0 * x), (0.0, 0.0), (1.0, 1.0), (5, 3))
    x = torch.tensor([[[0.25, 0.75], [0.5, 0.1]]])  # [1, 2, 2]
    mean, std, inside = table.lookup(x)
    assert mean.shape == (1, 2, 2) and std.shape == (1, 2, 2) and inside.shape == (1, 2)
    torch.testing.assert_close(mean, torch.tensor([[[0.25, 7.5], [0.5, 1.0]]]), atol=1e-5, rtol=0)


def test_one_dimensional_tables():
    table = MomentTable.from_function(lambda x: (2 * x, 0.2 + 0.1 * x), (0.0,), (1.0,), (11,))
    mean, std, _ = table.lookup(torch.tensor([[0.33], [0.9]]))
    torch.testing.assert_close(mean, torch.tensor([[0.66], [1.8]]), atol=1e-5, rtol=0)
    # the log std is interpolated: exact at the nodes
    torch.testing.assert_close(std[1], torch.tensor([0.29]), atol=1e-5, rtol=0)


def test_outside_the_box_the_analytic_stand_in_is_used_and_counted():
    table = affine_table(0.5 * torch.eye(2), torch.zeros(2), torch.zeros(2, 2), torch.full((2,), -3.0))
    d = LearnedGaussian("observation", table, fallback_std=0.3)
    x = torch.tensor([[0.2, 0.1], [1.5, 0.0], [0.0, -0.9]])
    mean, std = d.moments(x)
    torch.testing.assert_close(mean[0], 0.5 * x[0])
    torch.testing.assert_close(mean[1:], x[1:])  # the stand-in N(y; x, 0.3^2)
    torch.testing.assert_close(std[1:], torch.full((2, 2), 0.3))
    assert d.stats == {"evaluations": 3, "out_of_range": 2}
    assert d.out_of_range_fraction() == pytest.approx(2 / 3)


def test_log_prob_is_the_gaussian_of_the_moments():
    g = torch.Generator().manual_seed(3)
    table = affine_table(torch.randn(2, 2, generator=g), torch.randn(2, generator=g), 0.2 * torch.randn(2, 2, generator=g),
                         torch.full((2,), -1.0))
    d = LearnedGaussian("inter-link", table, fallback_std=0.1)
    x = torch.rand(5, 2, generator=g) - 0.5
    y = torch.randn(5, 2, generator=g)
    mean, std = d.moments(x)
    want = torch.distributions.Normal(mean, std).log_prob(y).sum(-1)
    torch.testing.assert_close(d.log_prob(y, x), want)


def test_factor_forms_shapes_and_the_symmetric_potential():
    g = torch.Generator().manual_seed(0)
    table = affine_table(0.8 * torch.eye(2), torch.tensor([0.05, 0.0]), torch.zeros(2, 2), torch.full((2,), -2.0))
    obs = LearnedObservation(LearnedGaussian("observation", table, 0.3))
    x = 0.3 * torch.rand(10, 4, 2, generator=g)
    q = 0.3 * torch.rand(4, 2, generator=g)
    assert obs.log_prob(q, x).shape == (10,)
    per_link = obs.log_prob(q[:, None, :], x.transpose(0, 1), event_dims=1)
    assert per_link.shape == (4, 10)
    torch.testing.assert_close(per_link.sum(0), obs.log_prob(q, x))
    cpl = LearnedCoupling(LearnedGaussian("inter-link", table, 0.1))
    a, b = x[:, :2], x[:, 2:]
    torch.testing.assert_close(cpl.log_prob(a, b), cpl.log_prob(b, a))
    with pytest.raises(ValueError, match="LearnedObservation takes a learned observation"):
        LearnedObservation(LearnedGaussian("inter-link", table, 0.1))
    tempered = LearnedObservation(obs.density, observation_weight=0.37)
    torch.testing.assert_close(tempered.log_prob(q, x), 0.37 * obs.log_prob(q, x))


@pytest.mark.parametrize("bad", [
    dict(low=(0.0, 0.0), high=(0.0, 1.0)),
    dict(low=(0.0,), high=(1.0, 1.0)),
    dict(low=(0.0, 0.0, 0.0), high=(1.0, 1.0, 1.0)),
])
def test_tables_refuse_bad_boxes(bad):
    with pytest.raises(ValueError, match="box"):
        MomentTable(mean=torch.zeros(2, 3, 3), log_std=torch.zeros(2, 3, 3), **bad)


def test_tables_refuse_non_finite_moments_and_wrong_kinds():
    m = torch.zeros(2, 3, 3)
    m[0, 1, 1] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        MomentTable((0.0, 0.0), (1.0, 1.0), m, torch.zeros(2, 3, 3))
    t = MomentTable((0.0, 0.0), (1.0, 1.0), torch.zeros(2, 3, 3), torch.zeros(2, 3, 3))
    with pytest.raises(ValueError, match="unknown learned density kind"):
        LearnedGaussian("image", t, 0.3)
    with pytest.raises(ValueError, match="fallback_std"):
        LearnedGaussian("observation", t, 0.0)


def test_save_and_load_round_trip(tmp_path):
    table = affine_table(0.9 * torch.eye(2), torch.zeros(2), torch.zeros(2, 2), torch.full((2,), -2.5))
    d = LearnedGaussian("observation", table, 0.3, {"name": "mine", "scores": {"learned": {"log_lik": 1.0}}})
    save_density(tmp_path / "d", d)
    back = load_density(tmp_path / "d")
    assert back.kind == "observation" and back.name == "mine" and back.table.size == (7, 9)
    x = torch.tensor([[0.1, 0.2], [-0.3, 0.4]])
    for a, b in zip(back.moments(x), d.moments(x), strict=False):
        torch.testing.assert_close(a, b)


def test_loading_refuses_missing_and_foreign_files(tmp_path):
    with pytest.raises(DensityFileError, match="not a folder"):
        load_density(tmp_path / "none")
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "manifest.json").write_text("{}")
    with pytest.raises(DensityFileError, match="missing moments.pt"):
        load_density(tmp_path / "half")

    class Evil:
        def __reduce__(self):
            return (print, ("unpickled!",))

    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "manifest.json").write_text('{"kind": "observation", "fallback_std": 0.3}')
    (bad / "moments.pt").write_bytes(pickle.dumps({"low": Evil()}, protocol=2))
    with pytest.raises(DensityFileError, match="not a learned density the toolkit can read"):
        load_density(bad)


# ------------------------------------------------------------------ the learned object-link stimulus
def _stimulus_table(prob, size=(33, 61), low=(-math.pi, -0.1), high=(math.pi, 0.6)):
    from models.learned import MomentTable

    return MomentTable.from_function(lambda x: (prob(x), torch.full_like(x[:, :1], 0.01)), low, high, size)


@settings(max_examples=40, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(0.0, 0.5), st.floats(0.0, 0.9))
def test_the_stimulus_reads_its_probability_and_weighs_by_no_contact(bearing, gap, top):
    """An affine probability is tabulated exactly; the log-factor is log(1 - p), never below log(MIN_FREE)."""
    from models.learned import MIN_FREE, LearnedStimulus

    d = LearnedStimulus(_stimulus_table(lambda x: top * (0.6 - x[:, 1:]) / 0.7))
    p, inside = d.contact_probability(torch.tensor([gap]), torch.tensor([bearing]))
    assert bool(inside[0])
    assert float(p[0]) == pytest.approx(top * (0.6 - gap) / 0.7, abs=1e-5)
    lf = d.log_free(torch.tensor([gap]), torch.tensor([bearing]), lambda g: torch.zeros_like(g))
    assert float(lf[0]) == pytest.approx(math.log(max(1 - float(p[0]), MIN_FREE)), abs=1e-5)


def test_the_stimulus_depends_on_the_bearing_and_falls_back_outside_its_box():
    from models.learned import LearnedStimulus

    left = lambda x: 0.9 * (x[:, :1] > 0).float() * (x[:, 1:] < 0.3).float()  # noqa: E731
    d = LearnedStimulus(_stimulus_table(left, size=(129, 71)))
    gap = torch.tensor([0.1, 0.1, 2.0])
    lf = d.log_free(gap, torch.tensor([1.5, -1.5, 1.5]), lambda g: torch.full_like(g, -3.0))
    assert float(lf[0]) == pytest.approx(math.log(0.1), abs=1e-4)  # the obstacle on the left: contact likely
    assert float(lf[1]) == pytest.approx(0.0, abs=1e-6)  # on the right: no contact
    assert float(lf[2]) == -3.0  # beyond the box: the fallback (the (3.14) kernel in the filters)
    assert d.stats == {"evaluations": 3, "out_of_range": 1}
    assert d.out_of_range_fraction() == pytest.approx(1 / 3)


def test_the_stimulus_refuses_tables_that_are_not_probabilities():
    from models.learned import LearnedStimulus, MomentTable

    with pytest.raises(ValueError, match="probabilities"):
        LearnedStimulus(_stimulus_table(lambda x: 1.5 + 0 * x[:, :1]))
    two = MomentTable.from_function(lambda x: (x, 0.1 + 0 * x), (-1.0, 0.0), (1.0, 1.0), (3, 3))
    with pytest.raises(ValueError, match="bearing, gap"):
        LearnedStimulus(two)


def test_the_stimulus_saves_and_loads_as_tensors(tmp_path):
    from models.learned import LearnedStimulus, load_density, save_density

    d = LearnedStimulus(_stimulus_table(lambda x: 0.5 * torch.exp(-x[:, 1:] / 0.1).clamp(max=1.0)), {"name": "s"})
    save_density(tmp_path / "s", d)
    back = load_density(tmp_path / "s")
    assert isinstance(back, LearnedStimulus) and back.name == "s" and back.kind == "object-link"
    assert torch.equal(back.table.mean, d.table.mean)
    assert "fallback_std" not in json.loads((tmp_path / "s" / "manifest.json").read_text())


@settings(max_examples=50, deadline=None)
@given(st.floats(-2, 2), st.floats(-2, 2), st.floats(-3.1, 3.1), st.floats(-2, 2), st.floats(-2, 2), st.floats(0.0, 0.5))
def test_relative_posture_is_the_gap_to_the_edge_and_the_bearing_from_the_heading(px, py, yaw, cx, cy, r):
    from models.densities import relative_posture

    gap, bearing = relative_posture(torch.tensor([px, py], dtype=torch.float64), torch.tensor(yaw, dtype=torch.float64),
                                    torch.tensor([cx, cy], dtype=torch.float64), torch.tensor(r, dtype=torch.float64))
    d = math.hypot(cx - px, cy - py)
    assert float(gap) == pytest.approx(d - r, abs=1e-9)
    assert -math.pi <= float(bearing) < math.pi
    if d > 1e-6:  # the obstacle's centre lies at that bearing from the link's heading
        assert px + d * math.cos(yaw + float(bearing)) == pytest.approx(cx, abs=1e-7)
        assert py + d * math.sin(yaw + float(bearing)) == pytest.approx(cy, abs=1e-7)
