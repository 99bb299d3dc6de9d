"""A kinematic forward model from shape parameters to predicted workspace geometry.

The thesis's input densities (3.13)-(3.14) write distances between objects and changes of
shape parameters, which mix spaces; we evaluate them on predicted link positions instead
(``docs/design.md``). Assumptions of this model, all stated in SI units:

- the robot follows the serpenoid curve (1.11): joint ``l`` (1-based from the head) has angle
  ``A^l sin(omega (t + h) + l beta) + gamma^l`` at the end of the horizon ``h``;
- the direction of travel is the body's mean heading (the circular mean of the link yaws,
  :func:`travel_heading`; the head's own yaw swings with the gait and is not it);
- over the horizon the head advances along the direction of travel by
  ``(speed_offset + speed_gain * mean(A)) * h`` (:func:`forward_speed`) while that direction turns by
  ``-turn_gain * mean(gamma) * h`` (a positive offset turns clockwise, as measured in the
  simulation);
- the body is then laid out from the head by chaining rigid links of length ``link_length``
  with the predicted joint angles (joint ``i`` turns link ``i`` relative to link ``i-1``),
  rotated so that the links' mean heading is the predicted direction of travel;
- ``sweep`` instants, evenly spaced over the horizon, at which the obstacle factors score the
  predicted body (:func:`swept`; 1, the default, is the horizon's end only);
- ``anchor`` says which point of the body moves as above: the head (``"head"``, the default),
  or the body's centroid (``"centroid"``): the centroid advances along the direction of travel
  and the predicted layout, head included, is placed around it, so the head swings with the
  gait's wave as it does on the robot. Measured in closed loop (CenBC on peg-array, 1 s ahead),
  this more than halves the links' median miss, 0.46 m to 0.17 m (``bench/prediction_accuracy.py``).

The defaults are the nominal model: a speed proportional to the amplitude, ``1.05 A`` m/s for
the ACM-R5, right at the gait's A = 0.6 only. Measured on the simulation
(``pgm_snake.gait_calibration``, ``bench/gait_calibration.py``), the speed is nearly flat over
A in [0.2, 0.6] (0.61-0.68 m/s); the controllers take either (their ``gains`` setting).

>>> import torch
>>> geo = SnakeGeometry(n_joints=3, link_length=0.2, omega=0.0, beta=0.0, horizon=0.0)
>>> xy = predict_links(torch.zeros(1, 3, 2), torch.tensor([0.0, 0.0]), 0.0, 0.0, geo)
>>> [round(v, 3) for v in xy[0, :, 0].tolist()]
[0.0, -0.2, -0.4, -0.6]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import lru_cache

import torch

__all__ = ["SnakeGeometry", "predict_links", "predicted_pose", "link_centres", "layout_matrix", "predict_head", "predict_link_local",
           "travel_heading", "forward_speed", "swept", "swept_horizons", "ANCHORS", "centroid_offset", "layout_centroid"]

#: which point of the body the kinematic model moves along the direction of travel
ANCHORS = ("head", "centroid")


@dataclass(frozen=True)
class SnakeGeometry:
    n_joints: int
    link_length: float = 0.201  # m
    omega: float = math.pi  # rad/s
    beta: float | None = None  # rad; None: -2 pi / n_joints
    speed_gain: float = 1.05  # m/s per rad of mean amplitude
    speed_offset: float = 0.0  # m/s at zero amplitude: the forward speed is speed_offset + speed_gain * A
    turn_gain: float = 3.7  # rad/s per rad of mean offset
    horizon: float = 0.5  # s
    anchor: str = "head"  # "head" or "centroid": the point that advances along the direction of travel
    sweep: int = 1  # instants, evenly spaced over the horizon, at which the obstacle factors score the body (1: its end)

    def __post_init__(self) -> None:
        if self.anchor not in ANCHORS:
            raise ValueError(f"SnakeGeometry anchor must be one of {', '.join(ANCHORS)}, got {self.anchor!r}")
        if isinstance(self.sweep, bool) or not isinstance(self.sweep, int) or self.sweep < 1:
            raise ValueError(f"SnakeGeometry sweep must be a whole number of instants, at least 1, got {self.sweep!r}")

    @property
    def phase_lag(self) -> float:
        return -2 * math.pi / self.n_joints if self.beta is None else self.beta


def swept(geo: SnakeGeometry) -> list[SnakeGeometry]:
    """The geometries of the sweep's instants: horizons ``h k / S`` for ``k = 1..S`` (``S =
    geo.sweep``), the last ``geo`` itself. The obstacle factors (3.14) score the body at each and
    multiply (the body must clear an obstacle all along the horizon, not only at its end: with
    ``S = 1``, the thesis's single prediction, a body predicted past a peg is not repelled by it,
    and a wider wave, whose links sweep a wider band, costs nothing).

    >>> [g.horizon for g in swept(SnakeGeometry(3, horizon=1.0, sweep=4))]
    [0.25, 0.5, 0.75, 1.0]
    """
    return [replace(geo, horizon=h) for h in swept_horizons(geo)[:-1]] + [geo]


def forward_speed(amplitude: torch.Tensor, geo: SnakeGeometry) -> torch.Tensor:
    """The forward speed (m/s) the model gives a (mean) amplitude ``A`` (rad):
    ``speed_offset + speed_gain * A``, an affine fit of the robot's measured speed over the
    gait's amplitude range.

    >>> round(float(forward_speed(torch.tensor(0.5), SnakeGeometry(3, speed_gain=0.1, speed_offset=0.6))), 6)
    0.65
    """
    return geo.speed_offset + geo.speed_gain * amplitude


@lru_cache(maxsize=32)
def _phases(n_joints: int, phase_lag: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``l * beta`` for joints ``l = 1..n`` (made once per robot; read-only)."""
    return torch.arange(1, n_joints + 1, dtype=dtype, device=device) * phase_lag


def travel_heading(link_yaw: torch.Tensor) -> float:
    """The body's direction of travel (rad): the circular mean of the link yaws ``[links]``."""
    return float(torch.atan2(torch.sin(link_yaw).mean(), torch.cos(link_yaw).mean()))


def centroid_offset(link_xy: torch.Tensor) -> torch.Tensor:
    """The body's centroid minus its head centre ``[2]``, from the current links ``[L+1, 2]``."""
    return link_xy.mean(0) - link_xy[0]


def layout_centroid(link_heading: torch.Tensor, geo: SnakeGeometry) -> tuple[torch.Tensor, torch.Tensor]:
    """The centroid of :func:`link_centres`'s layout relative to its head, x and y ``[...]``
    (``link_heading`` ``[..., L+1]``): ``-(l/2) mean_i (2 S_i - d_i - d_0)``."""
    half = 0.5 * geo.link_length
    out = []
    for trig in (torch.cos, torch.sin):
        d = trig(link_heading)
        out.append(-half * (2.0 * torch.cumsum(d, dim=-1) - d - d[..., :1]).mean(-1))
    return out[0], out[1]


def predicted_pose(x: torch.Tensor, head_xy: tuple | torch.Tensor, heading: float | torch.Tensor, t: float | torch.Tensor,
                   geo: SnakeGeometry, phases: torch.Tensor | None = None, offset: torch.Tensor | None = None,
                   horizons: Sequence[float] | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The body ``geo.horizon`` seconds ahead for shape particles ``x`` ``[N, L, 2]``: the predicted
    head centre (x ``[N]``, y ``[N]``) and the link headings ``[N, L+1]``. The head moves
    ``forward_speed(mean(A)) * h`` along the mean of the current and the new heading, which turns by
    ``turn_gain * h * mean(gamma)``; the joint angles are the serpenoid's at ``t + h``. ``phases``
    (``l * beta``) may be given ready-made (the fused step does). With ``geo.anchor ==
    "centroid"`` the body's centroid moves so instead (``offset``: the current centroid minus the
    head, :func:`centroid_offset`) and the head is placed where the predicted layout puts it.

    ``horizons`` (seconds, e.g. those of :func:`swept`) predicts the body at each of ``S`` horizons
    in one batch, ``[S, N]``, ``[S, N]`` and ``[S, N, L+1]``: row ``k`` is, to the bit, the
    prediction with ``geo.horizon = horizons[k]`` (the per-horizon constants are formed in Python,
    as the one-horizon call forms them, then cast once)."""
    amp, off = x[..., 0], x[..., 1]
    means = x.mean(dim=1)  # [N, 2]: one reduction for both parameters
    if phases is None:
        phases = _phases(geo.n_joints, geo.phase_lag, x.dtype, x.device)
    if horizons is None:
        h = geo.horizon
        new_heading = heading - (geo.turn_gain * h) * means[:, 1]  # [N]
        step = forward_speed(means[:, 0], geo) * h
        wave = torch.sin(phases + geo.omega * (t + h))  # [L]
    else:  # [S, 1] columns of the same constants, each formed in Python as above
        column = lambda v: torch.tensor(v, dtype=x.dtype, device=x.device)[:, None]  # noqa: E731
        new_heading = heading - column([geo.turn_gain * h for h in horizons]) * means[:, 1]  # [S, N]
        step = forward_speed(means[:, 0], geo) * column(list(horizons))
        wave = torch.sin(phases + column([geo.omega * (t + h) for h in horizons]))[:, None, :]  # [S, 1, L]
    mid = 0.5 * (heading + new_heading)
    theta = torch.addcmul(off, amp, wave)  # amp * wave + off, [N, L] (or [S, N, L])
    relative = torch.nn.functional.pad(torch.cumsum(theta, dim=-1), (1, 0))  # [..., L+1], link 0 at 0
    link_heading = (new_heading[..., None] - relative.mean(dim=-1, keepdim=True)) + relative
    hx, hy = head_xy[0] + step * torch.cos(mid), head_xy[1] + step * torch.sin(mid)
    if geo.anchor == "centroid":
        if offset is None:
            raise ValueError("a centroid-anchored prediction needs the body's current centroid offset (offset=)")
        cx, cy = layout_centroid(link_heading, geo)
        hx, hy = hx + (offset[0] - cx), hy + (offset[1] - cy)
    return hx, hy, link_heading


def swept_horizons(geo: SnakeGeometry) -> list[float]:
    """The horizons (s) of :func:`swept`'s instants, for :func:`predicted_pose`'s ``horizons``.

    >>> swept_horizons(SnakeGeometry(3, horizon=1.0, sweep=4))
    [0.25, 0.5, 0.75, 1.0]
    """
    S = geo.sweep
    return [geo.horizon * k / S for k in range(1, S)] + [geo.horizon]  # no geometry built: the filters call it every step


def link_centres(head_x: torch.Tensor, head_y: torch.Tensor, link_heading: torch.Tensor, geo: SnakeGeometry,
                 columns: torch.Tensor | None = None, stacked: bool = True) -> torch.Tensor | list[torch.Tensor]:
    """The link layout: ``centre_i = head - (l/2) sum_{k<i} (d_k + d_{k+1}) = head - (l/2)(2 S_i - d_i - d_0)``
    with ``d`` the link directions and ``S`` their inclusive cumulative sum. ``[N, L+1, 2]`` for all
    links, or, with ``columns`` (those of :func:`layout_matrix` for some links, ``[L+1, P]``), the
    ``P`` chosen links' centres ``[N, P, 2]`` from one matrix product; ``stacked=False`` gives x and
    y apart (two contiguous ``[N, L+1]``)."""
    half = 0.5 * geo.link_length
    out = []
    for trig, head in ((torch.cos, head_x), (torch.sin, head_y)):
        d = trig(link_heading)
        if columns is None and not d.requires_grad:  # no concatenation, one cumsum per axis, the rest in place
            out.append(torch.cumsum(d, dim=-1).mul_(2.0).sub_(d).sub_(d[..., :1]).mul_(half).neg_().add_(head[..., None]))
        elif columns is None:
            out.append(head[..., None] - half * (2.0 * torch.cumsum(d, dim=-1) - d - d[..., :1]))
        else:
            out.append(head[:, None] - half * torch.mm(d, columns))
    return torch.stack(out, dim=-1) if stacked else out


def layout_matrix(n_joints: int, dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu") -> torch.Tensor:
    """``M`` ``[L+1, L+1]`` with ``2 S_i - d_i - d_0 = sum_k d_k M[k, i]``: the layout of
    :func:`link_centres` as a matrix.

    >>> layout_matrix(2).tolist()
    [[0.0, 1.0, 1.0], [0.0, 1.0, 2.0], [0.0, 0.0, 1.0]]
    """
    L = n_joints
    M = 2.0 * torch.triu(torch.ones(L + 1, L + 1, dtype=torch.float64))  # 2 S_i
    M -= torch.eye(L + 1, dtype=torch.float64)  # - d_i
    M[0, :] -= 1.0  # - d_0
    return M.to(device=device, dtype=dtype)


def predict_links(x: torch.Tensor, head_xy: torch.Tensor, heading: float, t: float, geo: SnakeGeometry,
                  offset: torch.Tensor | None = None) -> torch.Tensor:
    """Predicted link-centre positions ``[N, n_joints + 1, 2]`` for shape particles ``x`` ``[N, L, 2]``
    (``L = n_joints``; the last axis is amplitude, offset), from the current head centre and the
    direction of travel ``heading`` (rad, see :func:`travel_heading`): :func:`predicted_pose`, then
    :func:`link_centres` (``offset``: the centroid offset a centroid-anchored geometry needs)."""
    return link_centres(*predicted_pose(x, head_xy, heading, t, geo, offset=offset), geo)


def predict_head(x: torch.Tensor, head_xy: torch.Tensor, heading: float, geo: SnakeGeometry) -> torch.Tensor:
    """The head's predicted centre ``[..., 2]`` if every joint took the shape ``x`` ``[..., 2]``: what
    :func:`predict_links` gives for the head when all joints share one (A, gamma), in O(1) per
    particle (the head depends on the joints' mean shape only)."""
    h = geo.horizon
    new_heading = heading - (geo.turn_gain * h) * x[..., 1]
    mid = 0.5 * (heading + new_heading)
    step = forward_speed(x[..., 0], geo) * h
    return torch.stack([head_xy[0] + step * torch.cos(mid), head_xy[1] + step * torch.sin(mid)], dim=-1)


def predict_link_local(x: torch.Tensor, link_xy: torch.Tensor, link_yaw: torch.Tensor, geo: SnakeGeometry,
                       lateral_gain: float = 0.5) -> torch.Tensor:
    """Per-link prediction for the distributed backend: link ``i`` moves along its heading by
    ``forward_speed(A^i) * h`` and to its right by ``lateral_gain * gamma^i * h`` (m), from its own
    state only. ``x`` is ``[L, N, 2]``, ``link_xy`` ``[L, 2]``, ``link_yaw`` ``[L]``; returns ``[L, N, 2]``."""
    h = geo.horizon
    fwd = forward_speed(x[..., 0], geo) * h
    side = -lateral_gain * x[..., 1] * h  # a positive offset moves the link to its right
    c, s = torch.cos(link_yaw)[:, None], torch.sin(link_yaw)[:, None]
    dx = fwd * c - side * s
    dy = fwd * s + side * c
    return link_xy[:, None, :] + torch.stack([dx, dy], dim=-1)
