"""The kinematic model's anchor: with ``anchor="centroid"`` the body's centroid, not its head,
advances along the direction of travel, and the predicted layout is placed around it."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from models.kinematics import SnakeGeometry, centroid_offset, link_centres, predict_links, predicted_pose


@settings(max_examples=30, deadline=None)
@given(st.floats(0.0, 0.8), st.floats(-0.4, 0.4), st.floats(-3.0, 3.0), st.floats(0.0, 10.0), st.floats(0.2, 1.5))
def test_the_centroid_moves_along_the_direction_of_travel_and_the_head_moves_with_the_layout(a, g, heading, t, h):
    head_geo = SnakeGeometry(n_joints=6, horizon=h)
    geo = SnakeGeometry(n_joints=6, horizon=h, anchor="centroid")
    x = torch.tensor([[a, g]], dtype=torch.float64).expand(1, 6, 2)
    now = torch.stack([torch.tensor([0.3 - 0.2 * i, 0.05 * math.sin(i)], dtype=torch.float64) for i in range(7)])
    off = centroid_offset(now)
    by_head = predict_links(x, now[0], heading, t, head_geo)[0]
    by_centroid = predict_links(x, now[0], heading, t, geo, offset=off)[0]
    # the same layout (same link headings), moved so that its centroid goes where the head went from the current centroid
    moved = by_head[0] - now[0]
    assert torch.allclose(by_centroid.mean(0), now.mean(0) + moved, atol=1e-9)
    assert torch.allclose(by_centroid - by_centroid.mean(0), by_head - by_head.mean(0), atol=1e-9)


def test_a_straight_body_that_does_not_move_is_predicted_where_it_is():
    geo = SnakeGeometry(n_joints=3, link_length=0.2, omega=0.0, beta=0.0, horizon=0.0, anchor="centroid")
    now = torch.tensor([[0.0, 0.0], [-0.2, 0.0], [-0.4, 0.0], [-0.6, 0.0]])
    hx, hy, heading = predicted_pose(torch.zeros(1, 3, 2), now[0], 0.0, 0.0, geo, offset=centroid_offset(now))
    assert torch.allclose(link_centres(hx, hy, heading, geo)[0], now, atol=1e-6)


def test_the_anchor_is_checked_and_the_centroid_needs_its_offset():
    with pytest.raises(ValueError, match="anchor"):
        SnakeGeometry(n_joints=3, anchor="tail")
    with pytest.raises(ValueError, match="offset"):
        predicted_pose(torch.zeros(1, 3, 2), torch.zeros(2), 0.0, 0.0, SnakeGeometry(n_joints=3, anchor="centroid"))


def test_the_fused_forms_refuse_a_centroid_anchored_model_and_the_controllers_take_the_anchor():
    import inference
    from models.zoo import controller_model
    from pgm_snake.controllers import ControllerError, make_controller

    with pytest.raises(ValueError, match="centroid"):
        inference.compile(controller_model("cenbc", 6), particles=16, geometry=SnakeGeometry(n_joints=6, anchor="centroid"),
                          fused="eager")
    assert make_controller("cenbc", anchor="centroid").settings.anchor == "centroid"
    with pytest.raises(ControllerError, match="anchor"):
        make_controller("decbc", anchor="tail")
    with pytest.raises(ControllerError, match="anchor"):
        make_controller("pfc", anchor="tail")


def test_decbc_defaults_to_the_kernel_propagation_ratio_except_where_a_step_has_no_form_for_it():
    """The kernel form (issue 12, docs/results/mnsf-propagation.md) is DecBC's interaction default;
    the fused step and learned MNSF terms take the density form, and an explicit kernel with the
    fused step is refused by name."""
    from pgm_snake.controllers import ControllerError, make_controller

    decbc = make_controller("decbc")
    assert decbc.settings.propagation_ratio == "kernel"
    assert make_controller("decbc", fused=True).settings.propagation_ratio == "density"
    assert make_controller("decbc", propagation_ratio="density").settings.propagation_ratio == "density"
    assert make_controller("decbc", densities="thesis-mnsf").settings.propagation_ratio == "density"
    assert make_controller("decbc", densities="thesis-stimulus").settings.propagation_ratio == "kernel"  # no learned ratio terms
    with pytest.raises(ControllerError, match="no kernel propagation ratio"):
        make_controller("decbc", fused=True, propagation_ratio="kernel")
    with pytest.raises(ControllerError, match="propagation_ratio must be one of"):
        make_controller("decbc", propagation_ratio="flat")
