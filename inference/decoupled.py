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

from dataclasses import dataclass

import networkx as nx
import torch

from inference.base import Surroundings
from models.densities import link_constraint, near_obstacles, object_link_stimulus, stimulus_propagation
from models.kinematics import SnakeGeometry, predict_links

__all__ = ["InteractionGroup", "group_interactions", "MNSF"]


@dataclass(frozen=True)
class InteractionGroup:
    """A group ``K^m`` of objects and the links ``L(K^m)`` they touch (0-based indices)."""

    objects: tuple[int, ...]
    links: tuple[int, ...]


def group_interactions(near: torch.Tensor) -> list[InteractionGroup]:
    """Groups from a ``[links, K]`` interaction mask: connected components of the bipartite graph.

    >>> import torch
    >>> near = torch.zeros(6, 5, dtype=torch.bool)
    >>> for k, ls in {0: [0], 1: [2], 2: [3, 4], 3: [4], 4: [4, 5]}.items():
    ...     near[ls, k] = True
    >>> [(g.objects, g.links) for g in group_interactions(near)]
    [((0,), (0,)), ((1,), (2,)), ((2, 3, 4), (3, 4, 5))]
    """
    links, objects = near.nonzero(as_tuple=True)
    if links.numel() == 0:
        return []
    g = nx.Graph()
    g.add_edges_from((("l", int(a)), ("o", int(b))) for a, b in zip(links.tolist(), objects.tolist(), strict=True))
    groups = []
    for comp in nx.connected_components(g):
        objs = tuple(sorted(i for kind, i in comp if kind == "o"))
        ls = tuple(sorted(i for kind, i in comp if kind == "l"))
        groups.append(InteractionGroup(objs, ls))
    return sorted(groups, key=lambda gr: gr.links[0])


class MNSF:
    """The MNSF input term (4.19) on predicted workspace geometry; a weight term's callable."""

    def __init__(self, geometry: SnakeGeometry, radius: float = 0.3, sigma_c: float = 0.1, sigma_r: float = 0.15,
                 alpha_r: float = 1.05, reach: float = 0.3):
        self.geometry, self.radius = geometry, radius
        self.sigma_c, self.sigma_r, self.alpha_r, self.reach = sigma_c, sigma_r, alpha_r, reach
        self.last_groups: list[InteractionGroup] = []

    def __call__(self, x_new: torch.Tensor, x_old: torch.Tensor, observation: torch.Tensor | None,
                 objects: Surroundings | None) -> torch.Tensor:
        n = x_new.shape[0]
        zero = torch.zeros(n, dtype=x_new.dtype, device=x_new.device)
        if objects is None or objects.obstacles.numel() == 0:
            self.last_groups = []
            return zero
        near = near_obstacles(objects.link_xy, objects.obstacles, objects.radii, self.radius)  # [links, K]
        # state l (joint l, 1-based) drives link l; the head link (0) has no joint and counts for joint 1
        if near.shape[0] == x_new.shape[1] + 1:
            near_state = near[1:, :].clone()
            near_state[0] |= near[0]
        else:
            near_state = near
        groups = group_interactions(near_state)
        self.last_groups = groups
        if not groups:
            return zero
        xy = predict_links(x_new, objects.link_xy[0], float(objects.link_yaw[0]), objects.time, self.geometry)[:, 1:, :]
        v = x_new - x_old  # increments [N, L, D]
        total = zero
        for group in groups:
            per_object = []
            for k in group.objects:
                ls = [int(l) for l in near_state[:, k].nonzero().flatten().tolist()]
                o, r = objects.obstacles[k], float(objects.radii[k])
                term = object_link_stimulus(xy[:, ls[0], :], o, r, self.sigma_r, self.alpha_r)
                for a, b in zip(ls[:-1], ls[1:], strict=True):
                    gap = torch.linalg.vector_norm(xy[:, b, :] - o, dim=-1) - r
                    term = term + stimulus_propagation(v[:, b], v[:, a], gap, self.sigma_c, self.reach) \
                        - link_constraint(v[:, b], v[:, a], self.sigma_c)
                per_object.append(term)
            total = total + torch.logsumexp(torch.stack(per_object), dim=0)
        return total
