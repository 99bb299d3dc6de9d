"""The kinematic model's gains: the fit, and the shipped gains measured again on the simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.kinematics import SnakeGeometry, forward_speed
from pgm_snake.controllers.base import GaitSettings
from pgm_snake.controllers.bayesian import geometry_for, robot_preset_name
from pgm_snake.gait_calibration import MEASURED_GAINS, GaitSample, fit_gait_model, fit_line, measure_gait, travel_headings


@settings(max_examples=50, deadline=None)
@given(intercept=st.floats(-2, 2), slope=st.floats(-3, 3),
       xs=st.lists(st.floats(-1, 1), min_size=3, max_size=12, unique=True).filter(lambda v: np.ptp(v) > 0.1))
def test_fit_line_recovers_an_exact_line(intercept, slope, xs):
    b, m = fit_line(xs, [intercept + slope * x for x in xs])
    assert math.isclose(b, intercept, abs_tol=2e-4) and math.isclose(m, slope, abs_tol=2e-4)


def test_fit_line_through_the_origin_and_bad_input():
    assert fit_line([0.1, -0.2], [-0.35, 0.7], through_origin=True) == (0.0, -3.5)
    with pytest.raises(ValueError, match="matching"):
        fit_line([0.1, 0.2], [1.0])
    with pytest.raises(ValueError, match="at least 2"):
        fit_line([0.1], [1.0])


def test_fit_gait_model_uses_the_straight_runs_inside_the_range_and_the_turning_runs():
    speed = lambda a: 0.6 + 0.1 * a  # noqa: E731
    samples = [GaitSample("x", a, 0.0, speed(a), 0.0) for a in (0.2, 0.4, 0.6)]
    samples.append(GaitSample("x", 0.9, 0.0, 0.1, 0.0))  # outside [0.2, 0.6]: left out of the fit
    samples += [GaitSample("x", 0.4, g, 0.3, -2.5 * g) for g in (-0.1, 0.1, 0.2)]
    assert fit_gait_model(samples) == {"speed_offset": 0.6, "speed_gain": 0.1, "turn_gain": 2.5}
    with pytest.raises(ValueError, match="turning run"):
        fit_gait_model(samples[:3])


def test_travel_headings_unwrap_a_body_turning_round():
    t = np.linspace(0, 2 * math.pi, 50)
    d = np.stack([np.cos(t), np.sin(t)], -1)
    xy = np.stack([d * 0.2 * (2 - k) for k in range(3)], axis=1)  # links along the direction, head first
    assert np.allclose(travel_headings(xy), t, atol=1e-6)


@pytest.mark.parametrize("robot", sorted(MEASURED_GAINS))
def test_the_shipped_gains_match_the_simulation(robot):
    """The speed at both ends of the controllers' amplitude range and the turn rate, measured again."""
    g = MEASURED_GAINS[robot]
    for a in (0.2, 0.6):
        s = measure_gait(robot, a, seconds=6.0)
        assert abs(s.speed - (g["speed_offset"] + g["speed_gain"] * a)) < 0.1 * s.speed, (robot, a, s)
    s = measure_gait(robot, 0.4, 0.1, seconds=6.0)
    assert math.isclose(-s.turn_rate / 0.1, g["turn_gain"], rel_tol=0.1), (robot, s)


def test_measure_gait_refuses_bad_input():
    with pytest.raises(ValueError, match="amplitude"):
        measure_gait("acm-r5", float("nan"))
    with pytest.raises(ValueError, match="settle"):
        measure_gait("acm-r5", 0.4, seconds=1.0, settle=2.0)


def test_geometry_for_takes_the_nominal_or_the_preset_s_measured_gains():
    from pgm_snake.controllers import ControllerError
    from robots.sim import SnakeSim

    gait = GaitSettings()
    for name in MEASURED_GAINS:
        sim = SnakeSim(name, "open", seed=0)
        try:
            assert robot_preset_name(sim) == name
            measured, nominal = geometry_for(sim, gait, 1.0, gains="measured"), geometry_for(sim, gait, 1.0)
        finally:
            sim.close()
        assert {k: getattr(measured, k) for k in MEASURED_GAINS[name]} == MEASURED_GAINS[name]
        base = SnakeGeometry(n_joints=nominal.n_joints)
        assert nominal.speed_offset == 0.0 and nominal.turn_gain == base.turn_gain
        assert math.isclose(nominal.speed_gain, base.speed_gain * nominal.link_length / base.link_length)

    class Unknown:
        n_joints, link_length = 4, 0.1005  # half the ACM-R5's link

    geo, base = geometry_for(Unknown(), gait, 1.0), SnakeGeometry(n_joints=4)
    assert math.isclose(geo.speed_gain, base.speed_gain / 2)
    assert float(forward_speed(np.float64(0.4), geo)) == pytest.approx(0.4 * base.speed_gain / 2)
    with pytest.raises(ControllerError, match="no gains were measured for robot 'Unknown'"):
        geometry_for(Unknown(), gait, 1.0, gains="measured")
    with pytest.raises(ControllerError, match="gains must be one of nominal, measured"):
        geometry_for(Unknown(), gait, 1.0, gains="fitted")


def test_the_controllers_take_the_gains_setting():
    from pgm_snake.controllers import ControllerError, make_controller
    from robots.sim import SnakeSim

    for name in ("pfc", "cenbc", "disbc"):
        c = make_controller(name, particles=16, gains="measured")
        sim = SnakeSim("jaw-i", "open", seed=0)
        try:
            c.reset(sim, sim.reset(seed=0))
            geo = c.geometry if name == "pfc" else c.filter_geometry
            assert geo.speed_offset == MEASURED_GAINS["jaw-i"]["speed_offset"], name
        finally:
            c.close()
            sim.close()
        with pytest.raises(ControllerError, match="gains must be one of"):
            make_controller(name, particles=16, gains="exact")


def test_the_jaw_i_hardware_names_its_preset():
    from robots.jaw_i.robot import JawI

    assert JawI.preset_name in MEASURED_GAINS


def test_the_controllers_take_the_sweep_setting():
    """``sweep`` reaches the kinematic model of PFC and the Bayesian controllers; a bad one, or one
    with the fused step (which scores the horizon's end only), is refused by name."""
    from pgm_snake.controllers import ControllerError, make_controller
    from robots.sim import SnakeSim

    for name in ("pfc", "cenbc", "decbc", "disbc"):
        c = make_controller(name, particles=16, sweep=3)
        sim = SnakeSim("acm-r5", "peg-array", seed=0)
        try:
            c.reset(sim, sim.reset(seed=0))
            geo = c.geometry if name == "pfc" else c.filter_geometry
            assert geo.sweep == 3, name
        finally:
            c.close()
            sim.close()
        for bad in (0, 2.5, True):
            with pytest.raises(ControllerError, match="sweep must be a whole number"):
                make_controller(name, particles=16, sweep=bad)
    with pytest.raises(ControllerError, match="no sweep"):
        make_controller("cenbc", particles=16, fused=True, sweep=2)
