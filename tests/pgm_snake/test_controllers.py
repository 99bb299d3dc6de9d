"""Controllers: the observed-shape fit, clamping, the registry, and closed-loop behaviour."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pgm_snake.controllers import (
    ControllerError,
    GaitSettings,
    ShapeFitter,
    clamp_shape,
    make_controller,
    surroundings_from,
)
from pgm_snake.controllers.baselines import target_bearing
from pgm_snake.experiments import RunSpec, run_in_simulation
from robots.gaits import serpenoid
from robots.sim import SnakeSim


@given(st.lists(st.tuples(st.floats(0.05, 1.2), st.floats(-0.5, 0.5), st.floats(-math.pi, math.pi)), min_size=1, max_size=8),
       st.floats(0.5, 6.0))
def test_shape_fit_recovers_amplitude_and_offset_exactly(joints, omega):
    fit = ShapeFitter(len(joints), omega=omega)
    period = 2 * math.pi / omega
    for t in np.arange(0.0, period + 1e-9, period / 60):
        fit.add(t, np.array([a * math.sin(omega * t + p) + g for a, g, p in joints]))
    shape = fit.shape()
    np.testing.assert_allclose(shape, np.array([[a, g] for a, g, _ in joints]), atol=1e-7)


def test_shape_fit_waits_for_data_and_skips_lost_readings():
    fit = ShapeFitter(2, omega=math.pi)  # window: one period, 2 s
    for t in np.arange(0.0, 0.5, 0.01):
        fit.add(t, np.array([0.3, 0.1]))
    assert fit.shape() is None  # under half a window
    for t in np.arange(0.5, 2.0, 0.01):
        fit.add(t, np.array([np.nan, 0.0]) if 1.0 < t < 1.2 else np.array([0.3 * math.sin(math.pi * t), 0.0]))
    fit.add(1.5, np.array([5.0, 5.0]))  # a held, out-of-order reading is ignored
    assert fit.shape() is not None and np.all(np.isfinite(fit.shape()))
    with pytest.raises(ValueError, match="expected 2 joint angles"):
        fit.add(3.0, np.zeros(3))


_entry = st.one_of(st.floats(-5, 5), st.just(float("nan")), st.just(float("inf")))


@given(st.lists(st.tuples(_entry, _entry), min_size=2, max_size=8),
       st.floats(0.3, math.pi), st.floats(0, 20))
def test_clamped_shapes_never_leave_the_joint_limits(shape, limit, t):
    s = np.array(shape, dtype=float)
    limits = np.tile([-limit, limit], (len(s), 1))
    c = clamp_shape(s, GaitSettings(), limits)
    assert np.all(np.isfinite(c))
    q = serpenoid(t, c[:, 0], c[:, 1], len(s))
    assert np.all(np.abs(q) <= limit + 1e-9)


def test_registry_rejects_bad_configurations():
    with pytest.raises(ControllerError, match="did you mean 'decbc'"):
        make_controller("decbx")
    with pytest.raises(ControllerError, match="no particles"):
        make_controller("serpenoid", particles=10)
    with pytest.raises(ControllerError, match="positive integer"):
        make_controller("cenbc", particles=0)
    with pytest.raises(ControllerError, match="unknown density parameter 'sigma_z'"):
        make_controller("decbc", params={"sigma_z": 1.0})
    with pytest.raises(ControllerError, match="update_period"):
        make_controller("cenbc", update_period=-1.0)
    with pytest.raises(ControllerError, match="unexpected keyword"):
        make_controller("pfc", wings=2)
    with pytest.raises(ControllerError, match="disbc has no fused step"):
        make_controller("disbc", fused=True)
    with pytest.raises(ControllerError, match="fused must be"):
        make_controller("cenbc", fused="fast")
    assert make_controller("bf").particles == 2000 and make_controller("disbc").settings.particles == 90


def test_surroundings_and_bearing_follow_the_observation():
    sim = SnakeSim("acm-r5", "peg-array", seed=0)
    obs = sim.reset(0)
    s = surroundings_from(obs)
    assert s.link_xy.shape == (9, 2) and s.target is not None
    assert s.obstacles.shape[0] == len(obs.obstacles) == s.radii.shape[0]
    b = target_bearing(obs)
    head = obs.link_poses[0, :2]
    expected = math.atan2(0.2 - head[1], 3.0 - head[0])  # the body points along +x, give or take the jitter
    assert abs(b - expected) < 0.2


def test_act_before_reset_is_an_error():
    with pytest.raises(ControllerError, match="reset"):
        make_controller("decbc").act(None)


@pytest.mark.parametrize("name", ["cenbc", "decbc", "disbc"])
def test_bayesian_controllers_reach_the_target_on_open(name):
    for seed in (0, 1):
        m = run_in_simulation(RunSpec(name, "open", seed=seed, seconds=15, particles=100 if name != "disbc" else None))
        assert m["success"], f"{name} seed {seed}: {m}"
        assert m["rejected"] == 0 and m["unexpected_collisions"] == 0


@pytest.mark.parametrize("name", ["cenbc", "decbc", "disbc"])
def test_bayesian_controllers_reach_the_target_through_the_peg_array_in_most_seeds(name):
    runs = [run_in_simulation(RunSpec(name, "peg-array", seed=seed, seconds=20)) for seed in range(3)]
    assert sum(r["success"] for r in runs) >= 2, [(r["success"], r["unexpected_collisions"]) for r in runs]
    assert all(r["degenerate_steps"] == 0 or r["success"] for r in runs)


@pytest.mark.parametrize("name", ["cenbc", "decbc"])
def test_the_fused_step_reaches_the_target_like_the_generic_one(name):
    # as test_bayesian_controllers_reach_the_target_through_the_peg_array_in_most_seeds, with the fused step
    specs = [RunSpec(name, "peg-array", seed=seed, seconds=20, settings={"fused": True}) for seed in range(3)]
    fused = [run_in_simulation(s) for s in specs]
    assert sum(r["success"] for r in fused) >= 2, [(r["success"], r["unexpected_collisions"]) for r in fused]
    assert all(r["rejected"] == 0 for r in fused)


def test_same_seed_same_run():
    a = run_in_simulation(RunSpec("decbc", "peg-array", seed=3, seconds=3, particles=50))
    b = run_in_simulation(RunSpec("decbc", "peg-array", seed=3, seconds=3, particles=50))
    for key in ("path_length", "unexpected_collisions", "energy", "rmse_to_reference"):
        assert a[key] == b[key]


@pytest.mark.parametrize("name", ["scc", "bf", "pfc"])
def test_baselines_run_and_steer(name):
    m = run_in_simulation(RunSpec(name, "open", seed=0, seconds=12, particles=200 if name != "scc" else None))
    assert m["rejected"] == 0 and m["path_length"] > 2.0
    # the run got closer to the target than it started (2.9 m away)
    assert m["success"] or m["rmse_to_reference"] < 2.0


def test_density_lengths_scale_with_the_robot():
    from models.kinematics import SnakeGeometry
    from pgm_snake.controllers.bayesian import DEFAULT_PARAMS, scaled_params

    same = scaled_params(SnakeGeometry(n_joints=8))
    assert same == DEFAULT_PARAMS  # the ACM-R5's 0.201 m links: unchanged
    small = scaled_params(SnakeGeometry(n_joints=6, link_length=0.075))
    k = 0.075 / 0.201
    assert small["radius"] == pytest.approx(DEFAULT_PARAMS["radius"] * k)
    assert small["sigma_r"] == pytest.approx(DEFAULT_PARAMS["sigma_r"] * k)
    assert small["sigma_a"] == DEFAULT_PARAMS["sigma_a"] and small["reach_a"] == DEFAULT_PARAMS["reach_a"]  # the scene's
    assert small["sigma_o"] == DEFAULT_PARAMS["sigma_o"] and small["alpha_r"] == DEFAULT_PARAMS["alpha_r"]  # not lengths


@pytest.mark.parametrize("name", ["cenbc", "decbc", "disbc", "bf"])
def test_controllers_drive_jaw_i_to_the_target_in_the_desk_scene(name):
    m = run_in_simulation(RunSpec(name, "desk", robot="jaw-i", seed=0, seconds=15))
    assert m["success"] and m["unexpected_collisions"] <= 2, m


def test_decbc_multiplies_a_group_s_objects_by_default_and_the_fused_step_sums_them():
    """The interaction default object_combine='product' (bench/object_combine.py) reaches DecBC's
    compiled MNSF; the fused step takes the plain settings, (4.13)'s sum; asking for the product
    with fused is refused with the settings to give."""
    from pgm_snake.controllers.bayesian import BayesianController, BayesianSettings
    from robots.sim import SnakeSim

    sim = SnakeSim("acm-r5", "peg-array", seed=0)
    for fused, want in ((False, "product"), (True, "sum")):
        ctl = BayesianController("decbc", BayesianSettings(particles=20, fused=fused))
        assert ctl.settings.object_combine == want
        if not fused:
            ctl.reset(sim, sim.observe())
            mnsf = next(t.fn.mnsf for t in ctl.filter.terms if getattr(t.fn, "mnsf", None) is not None)
            assert mnsf.object_combine == "product"
    with pytest.raises(ControllerError, match="object_combine='sum'"):
        BayesianController("decbc", BayesianSettings(fused=True, object_combine="product"))


def test_cenbc_and_decbc_score_their_obstacles_along_the_horizon_by_default_and_a_given_setting_wins():
    """CONTROLLER_DEFAULTS: CenBC and DecBC take sweep = 4 where their settings leave it, DecBC its
    stimulus on each particle's nearest link too, the others INTERACTION_DEFAULTS' 1 and first
    link; a setting the user gives wins; the fused step keeps its plain sweep and first link."""
    from pgm_snake.controllers import make_controller
    from pgm_snake.controllers.bayesian import CONTROLLER_DEFAULTS, INTERACTION_DEFAULTS, interaction_defaults

    assert CONTROLLER_DEFAULTS["cenbc"]["sweep"] == 4 and INTERACTION_DEFAULTS["sweep"] == 1
    assert interaction_defaults("cenbc")["sweep"] == 4 and interaction_defaults("disbc") == INTERACTION_DEFAULTS
    assert interaction_defaults("decbc") == {**INTERACTION_DEFAULTS, "sweep": 4, "stimulus_link": "nearest"}
    assert make_controller("cenbc", particles=20).settings.sweep == 4
    assert make_controller("disbc", particles=20).settings.sweep == 1
    decbc = make_controller("decbc", particles=20).settings
    assert (decbc.sweep, decbc.stimulus_link) == (4, "nearest")
    assert make_controller("decbc", particles=20, stimulus_link="first").settings.stimulus_link == "first"
    fused = make_controller("decbc", particles=20, fused=True).settings
    assert (fused.sweep, fused.stimulus_link) == (1, "first")
    assert make_controller("cenbc", particles=20, sweep=2).settings.sweep == 2
    assert make_controller("cenbc", particles=20, fused=True).settings.sweep == 1


def test_pfc_takes_its_own_density_parameters_and_only_its_stored_runs_change():
    """CONTROLLER_PARAMS: PFC's attraction 0.5 m wide and its head repulsion tempered by 10
    (bench/pfc_balance.py); a parameter the user gives wins; BF keeps the shared defaults; the
    run store's digest changes for PFC's runs and for no other controller's."""
    from pgm_snake.controllers.bayesian import CONTROLLER_PARAMS, DEFAULT_PARAMS
    from pgm_snake.experiments import run_defaults

    assert CONTROLLER_PARAMS["pfc"] == {"sigma_a": 0.5, "weight_r": 10.0}
    pfc, mine, bf = make_controller("pfc"), make_controller("pfc", params={"weight_r": 2.0}), make_controller("bf")
    assert (pfc.params["sigma_a"], pfc.params["weight_r"]) == (0.5, 10.0)
    assert (mine.params["sigma_a"], mine.params["weight_r"]) == (0.5, 2.0)
    assert (bf.params["sigma_a"], bf.params["weight_r"]) == (DEFAULT_PARAMS["sigma_a"], DEFAULT_PARAMS["weight_r"])
    assert all(run_defaults(c) == run_defaults() for c in ("bf", "cenbc", "decbc", "disbc", "policy"))
    assert run_defaults("pfc") == {**run_defaults(), "controller_params": {"sigma_a": 0.5, "weight_r": 10.0}}
