"""Each filter update records how much every factor moves the weights (its spread over the
particles), so that a factor that never does is visible in metrics.json and in a plot."""

import json

import pytest
import torch

import inference
from inference import Prior
from inference.base import factor_spread, factor_spreads, named_spreads
from models.kinematics import SnakeGeometry
from models.zoo import controller_model
from pgm_snake.experiments import RunSpec, run_in_simulation, spread_metrics


def test_spread_is_max_minus_min_over_the_finite_log_values():
    assert factor_spread(torch.tensor([1.0, 1.0, 1.0])) == 0.0
    assert factor_spread(torch.tensor([0.0, -3.0, float("nan")])) == 3.0
    assert factor_spread(torch.tensor([[0.0, -1.0], [0.0, -4.0]])) == 4.0  # per link: the largest


@pytest.mark.parametrize("seed", range(6))
def test_the_spreads_taken_together_are_each_ones_alone(seed):
    """The batched form the filters record with (:func:`named_spreads`) against
    :func:`factor_spread` one factor at a time, at drawn shapes (per particle, per link) with
    infinite and NaN entries, a constant factor and a factor of another shape among them."""
    g = torch.Generator().manual_seed(seed)
    shape = [(50,), (4, 30)][seed % 2]
    values = {f"f{k}": 3.0 * torch.randn(shape, generator=g) for k in range(4)}
    values["f0"][..., :3] = float("-inf")
    values["f1"][..., 5] = float("nan")
    values["f2"] = torch.full(shape, -1.5)  # a factor that moves nothing
    values["f3"][..., 1:] = float("-inf")  # one finite value per row: no spread
    want = {k: factor_spread(v) for k, v in values.items()}
    assert named_spreads(values) == want
    assert factor_spreads(torch.stack(list(values.values()))) == list(want.values())
    assert want["f2"] == 0.0 and want["f3"] == 0.0 and want["f0"] > 0
    odd = {**values, "other": torch.randn(7, generator=g)}  # not of one shape: taken one by one
    assert named_spreads(odd) == {**want, "other": factor_spread(odd["other"])}
    assert named_spreads({}) == {}


@pytest.mark.parametrize("backend", ["sis", "decoupled", "distributed"])
def test_every_backend_reports_its_factors_spreads(backend):
    name = {"sis": "cenbc", "decoupled": "decbc", "distributed": "disbc"}[backend]
    f = inference.compile(controller_model(name, 4), backend=backend, particles=64, geometry=SnakeGeometry(n_joints=4))
    f.record_factors = True
    f.init(Prior(torch.full((4, 2), 0.3), torch.full((4, 2), 0.1)))
    xy = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(5)])
    s = inference.Surroundings(xy, torch.zeros(5), 0.0, torch.tensor([2.0, 0.0]), torch.tensor([[-0.3, 0.12]]), torch.tensor([0.05]))
    spreads = f.step(torch.full((4, 2), 0.3), s).info["factor_spread"]
    assert {"input", "input_target", "input_obstacles"} <= set(spreads)
    assert spreads["input_target"] > 0  # the particles' predicted heads differ: the target term moves the weights
    assert all(v >= 0 for v in spreads.values())


def test_a_run_records_the_spreads_in_its_metrics_and_draws_them(tmp_path):
    m = run_in_simulation(RunSpec("cenbc", "peg-array", seed=0, seconds=3.0), out=tmp_path / "run")
    assert 0 <= m["spread_input_obstacles_over_0.1"] <= 1 and m["spread_measurement_median"] > 0
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["spread_input_target_max"] >= m["spread_input_target_median"]
    assert (tmp_path / "run" / "factor_spread.png").stat().st_size > 0


def test_spread_metrics_summarise_each_factor():
    out = spread_metrics([(0.0, {"a": 0.05}), (0.1, {"a": 0.2}), (0.2, {"a": 0.3, "b": 1.0})])
    assert out["spread_a_max"] == 0.3 and out["spread_a_over_0.1"] == pytest.approx(2 / 3) and out["spread_b_median"] == 1.0
    assert spread_metrics(None) == {} and spread_metrics([]) == {}
