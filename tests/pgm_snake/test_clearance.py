"""The ``clearance`` setting (:func:`pgm_snake.controllers.bayesian.link_clearance`): with
``"surface"`` every controller's filter sees the obstacles grown by the robot's capsule radius,
so the obstacle factors' gaps run from the link's surface; a link touching an obstacle sideways
then costs its particle more weight than with the gaps from the centre, in every backend."""

import math
import sys

import numpy as np
import pytest
import torch

from pgm_snake.controllers import BayesianSettings, make_controller, surroundings_from
from pgm_snake.controllers.base import ControllerError
from pgm_snake.controllers.bayesian import CLEARANCES, INTERACTION_DEFAULTS, PLAIN_SETTINGS, link_clearance
from robots.sim import SnakeSim
from robots.sim.presets import PRESETS
from tests.inference.test_obstacle_tempering import weight_gap, where_left_goes


def test_the_default_is_the_centre_and_a_bad_clearance_is_named():
    assert INTERACTION_DEFAULTS["clearance"] == PLAIN_SETTINGS["clearance"] == "centre" and set(CLEARANCES) == {"centre", "surface"}
    assert make_controller("cenbc").settings.clearance == "centre" and make_controller("pfc").clearance_mode == "centre"
    for name in ("cenbc", "pfc"):
        with pytest.raises(ControllerError, match="clearance must be one of centre, surface, got 'edge'"):
            make_controller(name, clearance="edge")
    with pytest.raises(ControllerError, match="clearance must be"):
        BayesianSettings(clearance="surfaces")
    with pytest.raises(ControllerError, match="names no preset"):
        link_clearance(object(), "surface")
    assert link_clearance(object(), "centre") == 0.0


def test_the_learned_densities_refuse_the_surface():
    with pytest.raises(ControllerError, match="fitted on gaps from the links' centres"):
        make_controller("disbc", densities="thesis", clearance="surface")


def test_the_hardware_takes_its_preset_s_radius():
    class Hardware:
        preset_name = "jaw-i"

    assert link_clearance(Hardware(), "surface") == PRESETS["jaw-i"].capsule_radius == 0.0175


@pytest.mark.parametrize("name", ["pfc", "cenbc", "decbc", "disbc"])
@pytest.mark.parametrize("clearance", ["centre", "surface"])
def test_the_filter_sees_every_obstacle_grown_by_the_capsule_radius(name, clearance, monkeypatch):
    sim = SnakeSim("acm-r5", "peg-array", seed=0)
    obs = sim.reset(0)
    ctl = make_controller(name, particles=16, clearance=clearance)
    ctl.reset(sim, obs)
    seen = []
    module = sys.modules[type(ctl).__module__]  # the controller's module calls surroundings_from for its filter
    monkeypatch.setattr(module, "surroundings_from", lambda o, grow=0.0: seen.append(surroundings_from(o, grow)) or seen[-1])
    ctl.update(obs)
    grow = sim.robot.capsule_radius if clearance == "surface" else 0.0
    assert ctl.clearance == grow and len(seen) == 1
    np.testing.assert_allclose(seen[0].radii.numpy(), [o.radius + grow for o in obs.obstacles], rtol=1e-6)
    np.testing.assert_allclose(seen[0].obstacles.numpy(), surroundings_from(obs).obstacles.numpy())


@pytest.mark.parametrize("name", ["cenbc", "decbc", "disbc", "pfc"])
@pytest.mark.parametrize("seed", [0, 1])
def test_a_touching_link_costs_more_weight_with_the_gaps_from_the_surface(name, seed):
    """An obstacle touching the LEFT particles' predicted link sideways: its edge a capsule radius
    from the link's centre. Grown by that radius, as the surface setting passes it, the gap is 0
    and the LEFT particles lose more weight against the RIGHT ones, at drawn ``sigma_r``, radii."""
    g = torch.Generator().manual_seed(seed)
    sigma_r = float(0.1 + 0.1 * torch.rand((), generator=g))
    radius = float(0.03 + 0.04 * torch.rand((), generator=g))
    capsule = float(0.03 + 0.04 * torch.rand((), generator=g))
    obstacle = where_left_goes(name) + torch.tensor([0.0, radius + capsule])
    centre = weight_gap(name, 1.0, sigma_r, obstacle, radius)
    surface = weight_gap(name, 1.0, sigma_r, obstacle, radius + capsule)
    floor = math.log(1.0 - 1.0 / 1.001)  # (3.14) at gap 0 with the default alpha_r
    assert centre < 0 and surface < centre - 1.0, (centre, surface)
    assert surface <= 0.5 * floor, (surface, floor)  # the factor near its floor for the touching link
