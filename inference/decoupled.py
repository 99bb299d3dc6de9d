"""The decoupled multi-neural-stimulus function (DecBC, Table 4.1, (4.11)-(4.19)).

At each step the objects interacting with the robot (within ``radius`` of a link) are grouped by
the links they touch: the groups are the connected components of the bipartite link-object
interaction graph (Section 4.2's example: K=5 objects, M=3 groups). The MNSF is then

    prod over groups m of  sum over objects k in m of
        prod over consecutive links l' of L(k):  p(v^{l'+1} | v^{l'}, o^k) / p(v^{l'+1} | v^{l'})
        * p(o^k | v^0)                                                           (4.19)

with ``v^l = x^l_{t+1} - x^l_t`` the state increment of link ``l`` and ``v^0`` the first link of
``L(k)`` (from the head). With no interacting object the MNSF is 1: plain propagation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from inference.base import Surroundings
from models.densities import (
    link_constraint,
    object_link_stimulus,
    propagation_kernel_ratio,
    relative_posture,
    repulsion_log_factor,
    stimulus_log_factor,
    stimulus_propagation,
)
from models.kinematics import SnakeGeometry

__all__ = ["InteractionGroup", "group_interactions", "MNSF"]


@dataclass(frozen=True)
class InteractionGroup:
    """A group ``K^m`` of objects and the links ``L(K^m)`` they touch (0-based indices)."""

    objects: tuple[int, ...]
    links: tuple[int, ...]


def group_interactions(near: torch.Tensor) -> list[InteractionGroup]:
    """Groups from a ``[links, K]`` interaction mask: connected components of the bipartite graph
    (a union-find over its few nodes; each group's objects and links in increasing order, the
    groups by their first link).

    >>> import torch
    >>> near = torch.zeros(6, 5, dtype=torch.bool)
    >>> for k, ls in {0: [0], 1: [2], 2: [3, 4], 3: [4], 4: [4, 5]}.items():
    ...     near[ls, k] = True
    >>> [(g.objects, g.links) for g in group_interactions(near)]
    [((0,), (0,)), ((1,), (2,)), ((2, 3, 4), (3, 4, 5))]
    """
    m = near.cpu().numpy()
    n_links = m.shape[0]
    links, objects = np.nonzero(m)
    if links.size == 0:
        return []
    parent = list(range(n_links + m.shape[1]))  # union-find over links 0..L-1 and objects L..L+K-1

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for l, k in zip(links.tolist(), objects.tolist(), strict=True):
        parent[root(n_links + k)] = root(l)
    groups: dict[int, tuple[list[int], list[int]]] = {}
    for k in np.unique(objects).tolist():
        groups.setdefault(root(n_links + k), ([], []))[0].append(k)
    for l in np.unique(links).tolist():
        groups[root(l)][1].append(l)
    out = [InteractionGroup(tuple(o), tuple(ls)) for o, ls in groups.values()]
    return sorted(out, key=lambda g: g.links[0])


class MNSF:
    """The MNSF (4.19) on predicted workspace geometry, vectorised over objects and link pairs.

    Called by :class:`inference.terms.InputInfluence` with the predicted links and the
    ``[links, K]`` mask of objects near each link; ``last_groups`` keeps the step's grouping.
    ``stimulus`` (a learned object-link stimulus) replaces the (3.14) kernel of the object-link
    stimulus by ``log P(no contact)`` at the link's predicted posture (gap and bearing).
    ``stimulus_link="first"`` evaluates the stimulus on the head-most link of ``L(k)`` (the
    thesis's ``v^0``), ``"nearest"`` on each particle's link of ``L(k)`` nearest the object (Fig.
    4.5; the head link counts, and the propagation ratio is unchanged). ``constraint`` and
    ``propagation`` (learned densities of ``v^{l+1}`` given ``v^l``) replace the ratio's analytic
    link constraint and stimulus propagation. ``propagation_ratio="kernel"`` takes the analytic
    ratio's exponents only (:func:`models.densities.propagation_kernel_ratio`: it cannot reward
    nearness), ``"density"`` the two normalised Gaussians.
    """

    def __init__(self, geometry: SnakeGeometry, radius: float, sigma_c: float, sigma_r: float, alpha_r: float, reach: float,
                 stimulus=None, stimulus_link: str = "first", constraint=None, propagation=None, propagation_ratio: str = "density",
                 weight_r: float = 1.0, object_combine: str = "sum"):
        self.geometry, self.radius, self.stimulus, self.stimulus_link = geometry, radius, stimulus, stimulus_link
        self.constraint, self.propagation, self.propagation_ratio = constraint, propagation, propagation_ratio
        self.sigma_c, self.sigma_r, self.alpha_r, self.reach, self.weight_r = sigma_c, sigma_r, alpha_r, reach, weight_r
        self.object_combine = object_combine
        self.last_groups: list[InteractionGroup] = []
        self._plan_for: torch.Tensor | None = None

    def _plan(self, near_state: torch.Tensor):
        """Index tensors for a mask: first link of each object, consecutive link pairs, groups."""
        if self._plan_for is not None and self._plan_for.shape == near_state.shape and torch.equal(self._plan_for, near_state):
            return self._cached
        groups = group_interactions(near_state)
        objs = [k for g in groups for k in g.objects]
        first, pair_obj, pair_a, pair_b = [], [], [], []
        near_np = near_state.cpu().numpy()  # the mask once on the host: each object's links by plain indexing
        for col, k in enumerate(objs):
            ls = np.flatnonzero(near_np[:, k]).tolist()
            first.append(ls[0])
            for a, b in zip(ls[:-1], ls[1:], strict=True):
                pair_obj.append(col)
                pair_a.append(a)
                pair_b.append(b)
        member = torch.zeros(len(groups), len(objs), dtype=torch.bool)
        col = 0
        for gi, g in enumerate(groups):
            member[gi, col : col + len(g.objects)] = True
            col += len(g.objects)
        as_long = lambda v: torch.tensor(v, dtype=torch.long)  # noqa: E731
        self._cached = (groups, as_long(objs), as_long(first), as_long(pair_obj), as_long(pair_a), as_long(pair_b), member)
        self._plan_for = near_state.clone()
        return self._cached

    def groups_for(self, near: torch.Tensor, n_states: int):
        """The step's plan for a ``[links, K]`` mask: (groups, object columns, first state link of each,
        pair object, pair links a and b, group membership); sets ``last_groups``. State ``l`` (joint
        ``l + 1``) drives link ``l + 1``; the head link (0) has no joint and counts for the first."""
        if near.shape[0] == n_states + 1:
            near_state = near[1:, :].clone()
            near_state[0] |= near[0]
        else:
            near_state = near
        plan = self._plan(near_state)
        self.last_groups = plan[0]
        return plan

    def _stimulus(self, link_xy_pred: torch.Tensor, link_heading: torch.Tensor | None, near: torch.Tensor, L: int,
                  objs: torch.Tensor, first: torch.Tensor, centres: torch.Tensor, radii: torch.Tensor,
                  touching: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """The object-link stimulus (4.15) of each interacting object ``[N, K']`` on one predicted
        body: the (3.14) kernel or the learned one, on the group's first link or each particle's
        nearest (``touching``: the links that touch some object and their ``[links', K']`` mask,
        the same at every instant of the sweep). The (3.14) kernel on the nearest link also takes
        the sweep's instants in one batch (``link_xy_pred`` ``[S, N, links, 2]``: ``[S, N, K']``)."""
        if self.stimulus_link == "nearest" and self.stimulus is None:
            # per particle, the link of L(k) nearest the object k: (3.14) falls with the gap, so the
            # nearest link's factor is the one at the least gap
            rows, touch = touching
            link_xy_pred = link_xy_pred[..., rows, :]
            gap = torch.linalg.vector_norm(centres - link_xy_pred[..., None, :], dim=-1) - radii  # [(S,) N, links', K']
            gap = gap.masked_fill_(~touch, float("inf")).amin(-2)
            return repulsion_log_factor(gap, self.sigma_r, self.alpha_r, self.weight_r)
        xy = link_xy_pred[:, 1:, :] if near.shape[0] == L + 1 else link_xy_pred
        if self.stimulus_link == "nearest":  # the learned stimulus on the nearest link
            rows, touch = touching
            link_xy_pred = link_xy_pred[:, rows]
            gap, bearing = relative_posture(link_xy_pred[:, :, None, :], link_heading[:, rows, None], centres, radii)  # [N, links', K']
            gap = torch.where(touch[None], gap, torch.full_like(gap, float("inf")))
            nearest = gap.argmin(1, keepdim=True)  # [N, 1, K']
            gap, bearing = gap.gather(1, nearest)[:, 0], bearing.gather(1, nearest)[:, 0]
            return stimulus_log_factor(gap, bearing, self.sigma_r, self.alpha_r, self.stimulus, self.weight_r)
        if self.stimulus is None:
            return object_link_stimulus(xy[:, first, :], centres, radii, self.sigma_r, self.alpha_r, self.weight_r)
        hd = link_heading[:, 1:] if near.shape[0] == L + 1 else link_heading
        gap, bearing = relative_posture(xy[:, first, :], hd[:, first], centres, radii)
        return stimulus_log_factor(gap, bearing, self.sigma_r, self.alpha_r, self.stimulus, self.weight_r)

    def evaluate(self, x_new: torch.Tensor, x_old: torch.Tensor, link_xy_pred: torch.Tensor, objects: Surroundings,
                 near: torch.Tensor, link_heading: torch.Tensor | None = None,
                 earlier: Sequence[tuple[torch.Tensor, torch.Tensor]] = ()) -> torch.Tensor:
        """``log MNSF`` ``[N]``; ``link_xy_pred`` ``[N, links, 2]``, ``near`` ``[links, K]``; the
        predicted links' headings ``[N, links]`` (a learned stimulus needs them). ``earlier``: the
        links and headings predicted at the sweep's earlier instants
        (:func:`models.kinematics.swept`); the object-link stimulus is scored at each and they
        multiply, the propagation ratio stays on the horizon's end. The sweep may instead come as
        one batch: ``link_xy_pred`` ``[S, N, links, 2]`` and ``link_heading`` ``[S, N, links]``,
        the last instant the horizon's end (the same numbers as the others passed as ``earlier``)."""
        batch = None  # the sweep's instants in one batch, where the stimulus has a batched form
        if link_xy_pred.dim() == 4:
            if earlier:
                raise ValueError("the MNSF takes the sweep's instants either in one batch or as earlier=, not both")
            S = link_xy_pred.shape[0]
            if self.stimulus_link == "nearest" and self.stimulus is None:
                batch = link_xy_pred
            else:
                earlier = [(link_xy_pred[k], None if link_heading is None else link_heading[k]) for k in range(S - 1)]
            link_xy_pred, link_heading = link_xy_pred[-1], None if link_heading is None else link_heading[-1]
        n, L = x_new.shape[0], x_new.shape[1]
        xy = link_xy_pred[:, 1:, :] if near.shape[0] == L + 1 else link_xy_pred
        if self.stimulus is not None and link_heading is None:
            raise ValueError("the MNSF's learned object-link stimulus needs the predicted links' headings")
        if self.stimulus_link == "nearest" and link_heading is None:
            raise ValueError("the MNSF's stimulus on the nearest link needs the predicted links' headings")
        groups, objs, first, pair_obj, pair_a, pair_b, member = self.groups_for(near, L)
        if not groups:
            return torch.zeros(n, dtype=x_new.dtype, device=x_new.device)
        dev = x_new.device
        objs, first, member = objs.to(dev), first.to(dev), member.to(dev)
        centres, radii = objects.obstacles[objs], objects.radii[objs]  # [K']
        touching = None
        if self.stimulus_link == "nearest":  # the links of each L(k) (with the head link where the mask has it), once per step
            touch = near[:, objs]  # [links, K']
            rows = touch.any(1).nonzero().flatten()  # the links that touch some object: the others never are nearest
            touching = (rows, touch[rows])
        if batch is not None:
            per = self._stimulus(batch, None, near, L, objs, first, centres, radii, touching)  # [S, N, K']
            term = per[-1]
            for k in range(per.shape[0] - 1):  # in the order of one call per instant: the horizon's end, then the others
                term = term + per[k]
        else:
            term = self._stimulus(link_xy_pred, link_heading, near, L, objs, first, centres, radii, touching)
        for xy_k, heading_k in earlier:
            term = term + self._stimulus(xy_k, heading_k, near, L, objs, first, centres, radii, touching)
        if pair_obj.numel():
            pair_obj, pair_a, pair_b = pair_obj.to(dev), pair_a.to(dev), pair_b.to(dev)
            v = x_new - x_old
            va, vb = v[:, pair_a, :], v[:, pair_b, :]  # [N, P, D]
            gap = torch.linalg.vector_norm(xy[:, pair_b, :] - centres[pair_obj], dim=-1) - radii[pair_obj]
            if self.propagation_ratio == "kernel":
                ratio = propagation_kernel_ratio(vb, va, gap, self.sigma_c, self.reach)
            else:
                num = (stimulus_propagation(vb, va, gap, self.sigma_c, self.reach) if self.propagation is None
                       else self.propagation.log_prob(vb, va))
                den = link_constraint(vb, va, self.sigma_c) if self.constraint is None else self.constraint.log_prob(vb, va)
                ratio = num - den
            term = term.index_add(1, pair_obj, ratio)
        if self.object_combine == "product":  # every object's factor multiplies (beyond the thesis)
            return term.sum(-1)
        masked = torch.where(member[None, :, :], term[:, None, :], torch.full_like(term[:, None, :], float("-inf")))
        return torch.logsumexp(masked, dim=-1).sum(-1)  # product over groups of sums over their objects (4.13)
