"""Weight terms that the compiler assembles from a model's factors (callables for ``WeightTerm``).

Each is ``term(x_new, x_old, observation, objects) -> [N]`` log-factor. The input influence
predicts the workspace geometry once per call and evaluates the target (3.13) and obstacle
(3.14) factors on it; the obstacles near the robot are found once per step (they depend on the
current geometry only).
"""

from __future__ import annotations

import numpy as np
import torch

from inference.base import Surroundings
from models.densities import (
    BhattacharyyaMeasurement,
    GaussianObservation,
    attraction_log_factor,
    near_obstacles,
    near_predicted_obstacles,
    obstacle_repulsion_xy,
    relative_posture,
    stimulus_log_factor,
)
from models.image_density import ImageObservation
from models.kinematics import SnakeGeometry, centroid_offset, layout_centroid, link_centres, predicted_pose, swept_horizons, travel_heading
from models.learned import LearnedObservation

__all__ = ["InputInfluence", "Measurement", "distinct_particles", "body_obstacle_log_factor"]


def distinct_particles(x: torch.Tensor) -> torch.Tensor:
    """The distinct particles of ``x`` ``[N, ...]``, each once, in the order of their first copy:
    after resampling most particles are copies, and a set that depends only on which particles
    there are (the near set's union) needs each once. Rows are compared byte for byte, so only
    exact copies merge.

    >>> import torch
    >>> distinct_particles(torch.tensor([[1.0, 2.0], [3.0, 4.0], [1.0, 2.0]])).tolist()
    [[1.0, 2.0], [3.0, 4.0]]
    """
    n = x.shape[0]
    flat = np.ascontiguousarray(x.detach().reshape(n, -1).cpu().numpy())
    rows = flat.view(np.dtype((np.void, flat.dtype.itemsize * flat.shape[1])))[:, 0]
    first = np.unique(rows, return_index=True)[1]
    return x if first.size == n else x[torch.as_tensor(np.sort(first), device=x.device)]


def body_obstacle_log_factor(poses: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] | tuple[torch.Tensor, torch.Tensor, torch.Tensor],
                             geo: SnakeGeometry, s: Surroundings, pairs: tuple[torch.Tensor, torch.Tensor], sigma_r: float,
                             alpha_r: float, weight_r: float = 1.0, stimulus=None) -> torch.Tensor:
    """``[N]``: the obstacle factor (3.14) of predicted bodies, summed over the near (link, obstacle)
    ``pairs`` and over the sweep's instants; the factors multiply. ``poses``: the instants in one
    batch (head x ``[S, N]``, head y ``[S, N]``, link headings ``[S, N, L+1]``, as
    ``predicted_pose(..., horizons=)`` makes them), or a list of one such triple per instant
    (``[N]``, ``[N]``, ``[N, L+1]``). With ``stimulus`` (a learned object-link stimulus) each
    pair's kernel is ``log P(no contact)`` at the link's posture (Fig. 4.5). CenBC's repulsion and
    DisBC's conditional prediction both call it."""
    if isinstance(poses, list):  # one triple per instant, stacked (a single instant as views, no copy)
        poses = tuple(v[None] for v in poses[0]) if len(poses) == 1 else tuple(torch.stack(v) for v in zip(*poses, strict=True))
    px, py, ph = poses
    S, n = px.shape
    if not pairs[0].numel():
        return torch.zeros(n, dtype=px.dtype, device=px.device)
    if stimulus is not None:
        li, ki = pairs
        per = []
        for k in range(S):
            gap, bearing = relative_posture(link_centres(px[k], py[k], ph[k], geo)[:, li], ph[k][:, li], s.obstacles[ki], s.radii[ki])
            per.append(stimulus_log_factor(gap, bearing, sigma_r, alpha_r, stimulus, weight_r).sum(-1))
    else:  # x and y apart (contiguous gathers), every instant at once
        cx, cy = link_centres(px, py, ph, geo, stacked=False)  # [S, N, L+1] each
        per = obstacle_repulsion_xy(cx.reshape(S * n, -1), cy.reshape(S * n, -1), s.obstacles, s.radii, pairs, sigma_r, alpha_r,
                                    weight_r).view(S, n)
    rep = per[0]
    for k in range(1, S):  # the instants' factors multiply, added in the sweep's order
        rep = rep + per[k]
    return rep


class InputInfluence:
    """(3.12): ``p(O | X_{t+1}, X_t) = p(O_a | .) p(O_r | .)``, target attraction and obstacle repulsion,
    on links predicted by :func:`models.kinematics.predict_links`; ``mnsf`` (DecBC) replaces the
    obstacle factor by the multi-neural-stimulus function (4.19). ``stimulus`` (a learned
    object-link stimulus) replaces the (3.14) kernel on each near (link, obstacle) pair by ``log
    P(no contact)`` at the predicted link's posture (gap and bearing, Fig. 4.5). With
    ``geometry.sweep = S > 1`` the obstacle factor is scored on the body predicted at ``S``
    instants over the horizon (:func:`models.kinematics.swept`) and the factors multiply; the
    target factor stays on the horizon's end."""

    def __init__(self, geometry: SnakeGeometry, sigma_a: float, sigma_r: float, alpha_r: float, radius: float,
                 mnsf=None, near: str = "current", near_margin: float = 0.0, stimulus=None, reach_a: float = 0.0,
                 attraction_point: str = "head", weight_r: float = 1.0):
        self.geometry, self.sigma_a, self.sigma_r, self.alpha_r, self.radius = geometry, sigma_a, sigma_r, alpha_r, radius
        self.reach_a, self.attraction_point, self.weight_r = reach_a, attraction_point, weight_r
        self.mnsf, self.stimulus = mnsf, stimulus
        self.near, self.near_margin = near, near_margin
        self._mask_x: torch.Tensor | None = None
        #: the last call's parts (``"target"``, ``"obstacles"``: log-factors ``[N]``), for the factor spreads
        self.last_parts: dict[str, torch.Tensor] = {}
        self._mask_for: Surroundings | None = None
        self._mask: torch.Tensor | None = None
        self._heading_for: Surroundings | None = None

    def heading(self, s: Surroundings) -> float:
        """The body's direction of travel, computed once per step."""
        if self._heading_for is not s:
            self._heading, self._heading_for = travel_heading(s.link_yaw), s
            self._offset = centroid_offset(s.link_xy)  # the body's centroid from its head (a centroid-anchored model)
        return self._heading

    def offset(self, s: Surroundings) -> torch.Tensor:
        """The current centroid minus the head (:func:`models.kinematics.centroid_offset`), once per step."""
        self.heading(s)
        return self._offset

    def mask(self, s: Surroundings, x_old: torch.Tensor | None = None) -> torch.Tensor:
        """``[links, K]``: the obstacles near each link, around the links' current centres
        (``near="current"``) or within ``radius + near_margin`` of the links the previous particles
        ``x_old`` predict (``near="predicted"``: the proposal then moves them by less than the
        margin; every form of the step computes this same set before it draws). Computed once per
        surroundings (and particles)."""
        if self.near == "predicted" and x_old is None:
            raise ValueError("the predicted near set needs the previous particles")
        if self._mask_for is not s or (self.near == "predicted" and self._mask_x is not x_old):
            if self.near == "predicted":  # around the links predicted at any of the sweep's instants
                distinct = distinct_particles(x_old)  # the union over the particles: a resampled particle's copies count once
                geo = self.geometry
                xy = link_centres(*predicted_pose(distinct, s.link_xy[0], self.heading(s), s.time, geo, offset=self.offset(s),
                                                  horizons=swept_horizons(geo)), geo)  # [S, N', L+1, 2]: every instant at once
                self._mask = near_predicted_obstacles(xy.reshape(-1, *xy.shape[2:]), s.obstacles, s.radii, self.radius + self.near_margin)
            else:
                self._mask = near_obstacles(s.link_xy, s.obstacles, s.radii, self.radius)
            self._pairs = self._mask.nonzero(as_tuple=True)
            self._mask_for, self._mask_x = s, x_old
        return self._mask

    def near_pairs(self, s: Surroundings, x_old: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(link, obstacle) index pairs of :meth:`mask`."""
        self.mask(s, x_old)
        return self._pairs

    def __call__(self, xn: torch.Tensor, xo: torch.Tensor, q: torch.Tensor | None, s: Surroundings | None) -> torch.Tensor:
        if s is None:
            return torch.zeros(xn.shape[0], dtype=xn.dtype, device=xn.device)
        if s.link_xy.shape[0] != xn.shape[1] + 1:
            raise ValueError(f"the surroundings have {s.link_xy.shape[0]} links; the filter's state has {xn.shape[1]} joints "
                             f"({xn.shape[1] + 1} links)")
        geo = self.geometry
        # the sweep's instants (only the horizon's end without obstacles), the last the horizon's end,
        # in one batch ([S, N], [S, N], [S, N, L+1])
        horizons = swept_horizons(geo) if s.obstacles.numel() else [geo.horizon]
        instants = predicted_pose(xn, s.link_xy[0], self.heading(s), s.time, geo, offset=self.offset(s), horizons=horizons)
        hx, hy, heading = (v[-1] for v in instants)
        if s.target is None:
            out = torch.zeros(xn.shape[0], dtype=xn.dtype, device=xn.device)
        else:  # (3.13) on the predicted head: the first link's centre of predict_links, exactly
            px, py = hx, hy
            if self.attraction_point == "centroid":  # or on the predicted body's centroid (SnakeInput.attraction_point)
                cx, cy = layout_centroid(heading, geo)
                px, py = hx + cx, hy + cy
            dx, dy = px - s.target[0], py - s.target[1]
            out = attraction_log_factor(dx * dx + dy * dy, self.sigma_a, self.reach_a)
        self.last_parts = {"target": out}
        if s.obstacles.numel():
            mask = self.mask(s, xo)
            rep = None
            if self.mnsf is not None:
                rep = self.mnsf.evaluate(xn, xo, link_centres(*instants, geo), s, mask, instants[2])
            elif self._pairs[0].numel():
                rep = body_obstacle_log_factor(instants, geo, s, self._pairs, self.sigma_r, self.alpha_r, self.weight_r, self.stimulus)
            if rep is not None:
                out = out + rep
                self.last_parts["obstacles"] = rep
        return out


#: the observation densities a Measurement term evaluates
MEASUREMENT_DENSITIES = (GaussianObservation, BhattacharyyaMeasurement, LearnedObservation, ImageObservation)


class Measurement:
    """``p(Q_t | X)``: the snake observation density the model carries, the Bhattacharyya
    likelihood (3.15), the Gaussian (5.2.3), a learned one (:mod:`models.learned`) or an image
    model's (:mod:`models.image_density`, the observation then an image); a missing observation
    contributes nothing."""

    def __init__(self, density: GaussianObservation | BhattacharyyaMeasurement | LearnedObservation | ImageObservation):
        if not isinstance(density, MEASUREMENT_DENSITIES):
            raise TypeError(f"Measurement takes a GaussianObservation, a BhattacharyyaMeasurement, a LearnedObservation or an "
                            f"ImageObservation, got {type(density).__name__}")
        self.density = density
        self.kind = {GaussianObservation: "gaussian", BhattacharyyaMeasurement: "bhattacharyya"}.get(type(density), "learned")
        self.sigma_m = getattr(density, "sigma_m", None)
        self.sigma_o = getattr(density, "sigma_o", None)

    def __call__(self, xn: torch.Tensor, xo: torch.Tensor, q: torch.Tensor | None, s: Surroundings | None) -> torch.Tensor:
        if q is None:
            return torch.zeros(xn.shape[0], dtype=xn.dtype, device=xn.device)
        return self.density.log_prob(q, xn)
