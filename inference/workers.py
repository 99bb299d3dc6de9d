"""DisBC in worker processes (Section 5.1: "one controller for each link"), each worker hosting a
contiguous group of links (``processes``: one per core by default, or one per link).

Each worker owns its links' particles, weights and random generators (each seeded as that link
of :class:`~inference.distributed.DistributedFilter`, so both modes give the same numbers). A
step has two phases: every worker propagates its links and weighs them by their own
observations, and writes the particles and weights of its boundary links (those with a neighbour
in another group) into shared-memory blocks that the neighbouring workers read: particles go
worker to worker, the main process only coordinates. Every worker then computes the messages its
links receive (5.17), from its own links and from the boundary links of its neighbouring groups,
adds the inputs, normalises and resamples. In each phase the main process sends every worker its
request before it waits for any reply, so the workers compute at the same time. A worker that
does not answer within ``timeout`` seconds is treated as failed: the neighbours of its links
carry on without their messages, the estimate reports it, and its links' last estimates are
kept.

>>> import torch
>>> from inference.base import Prior
>>> from models.densities import RandomWalk
>>> with ProcessDistributedFilter(16, {0: (1,), 1: (0,)}, RandomWalk(0.05)) as f:
...     _ = f.init(Prior(torch.zeros(2, 2), torch.full((2, 2), 0.1)))
...     f.step(torch.zeros(2, 2)).state.shape
torch.Size([2, 2])
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Iterable
from typing import Any

import torch

from inference.base import Estimate, Prior, Surroundings, checked_prior, positive_int
from inference.distributed import DistributedFilter, check_link_action, gaussian_message, message, subsampled_message
from models.densities import RandomWalk
from models.image_density import ImageObservation

__all__ = ["ProcessDistributedFilter", "link_filter", "group_filter", "receive_messages", "weigh_link", "gather_estimate",
           "link_groups"]


def link_filter(n: int, seed: int, link: int, kwargs: dict[str, Any]) -> DistributedFilter:
    """The filter a worker hosting one link runs (seeded as link ``link`` of the batched filter)."""
    return group_filter(n, [seed], [link], kwargs)


def group_filter(n: int, seeds: list[int], links: list[int], kwargs: dict[str, Any]) -> DistributedFilter:
    """The filter a worker hosting the links ``links`` runs: each seeded as that link of the batched
    filter; the messages between them are computed by :func:`receive_messages`, not by the filter."""
    torch.set_num_threads(1)
    return DistributedFilter(n, {k: () for k in range(len(links))}, link_seeds=seeds, link_index=links, **kwargs)


def receive_messages(f: DistributedFilter, x_new: torch.Tensor,
                     senders: list[list[tuple[torch.Tensor, torch.Tensor]]]) -> torch.Tensor:
    """``[links, N]``: for each of ``f``'s links, the sum of the messages (5.17) from its senders'
    (particles, log-weights), in the order given (the batched filter's: its neighbours in order,
    so that the subsampled scheme draws the same offsets), in ``f``'s scheme."""
    msg = torch.zeros(len(senders), f.n, dtype=x_new.dtype)
    for k, nbrs in enumerate(senders):
        for x_j, lw_j in nbrs:
            if f.message_scheme == "gaussian":
                m = gaussian_message(x_new[k : k + 1], x_j[None], lw_j[None], f.message_kernel)
            elif f.message_scheme == "subsample":
                m = subsampled_message(x_new[k : k + 1], x_j[None], lw_j[None], f.message_kernel, f.message_offsets([k]),
                                       f.message_samples)
            else:
                m = message(x_new[k : k + 1], x_j[None], lw_j[None], f.message_kernel)
            msg[k] += m[0]
    return msg


def weigh_link(f: DistributedFilter, neighbours: Iterable[tuple[torch.Tensor, torch.Tensor]],
               objects: Surroundings | None, others: torch.Tensor | None = None) -> tuple:
    """Phase 2 for a one-link filter: the messages from ``neighbours``, then
    :meth:`DistributedFilter.weigh` (``others``: every joint's last estimate); the estimate as a tuple."""
    est = f.weigh(receive_messages(f, f._pending[0], [list(neighbours)]), objects, [], others)
    return (est.state, est.ess, est.particles, est.log_weights, est.resampled, est.recovered)


def _link_tuples(est: Estimate, k: int) -> tuple:
    return (est.state[k : k + 1], torch.as_tensor(est.ess).reshape(-1)[k : k + 1], est.particles[k : k + 1],
            est.log_weights[k : k + 1], est.resampled, est.recovered)


def _attach(name: str):
    """A shared-memory block the main process made and unlinks; a spawned worker shares the main
    process's resource tracker, so attaching registers nothing new."""
    from multiprocessing import shared_memory

    return shared_memory.SharedMemory(name=name)


def _board(shm, n: int, dim: int, dtype: torch.dtype):
    """The ``[N, dim + 1]`` view of a boundary link's block: its particles, then its log-weights."""
    import numpy as np

    return np.ndarray((n, dim + 1), dtype=torch.empty(0, dtype=dtype).numpy().dtype, buffer=shm.buf)


def _worker(conn, n: int, seeds: list[int], links: list[int], neighbours: dict[int, tuple[int, ...]],
            kwargs: dict[str, Any], boards: dict[int, str]) -> None:
    """A worker hosting ``links`` (global indices) of a chain with ``neighbours`` (global);
    ``boards`` names the shared-memory blocks of the boundary links it writes or reads."""
    f = group_filter(n, seeds, links, kwargs)
    local = {i: k for k, i in enumerate(links)}
    shms = {i: _attach(name) for i, name in boards.items()}
    views = {i: _board(shm, n, f.D, f.dtype) for i, shm in shms.items()}
    while True:
        cmd, payload = conn.recv()
        if cmd == "init":
            est = f.init(payload)
            conn.send([_link_tuples(est, k) for k in range(len(links))])
        elif cmd == "propagate":
            observation, action = payload
            x_new, prev, obs_lp = f.propagate(observation, action)
            sent = prev + obs_lp
            for i in links:  # the boundary links, for the neighbouring workers: worker to worker
                if i in views:
                    views[i][:, : f.D] = x_new[local[i]].numpy()
                    views[i][:, f.D] = sent[local[i]].numpy()
            conn.send(True)
        elif cmd == "weigh":
            up, failed, objects, others = payload
            x_new, prev, obs_lp = f._pending
            sent = prev + obs_lp
            senders = []
            for i in links:
                nbrs = []
                for j in neighbours[i]:
                    if j in failed:
                        continue
                    if j in local:
                        nbrs.append((x_new[local[j]], sent[local[j]]))
                    elif j in up:  # written by its worker in phase 1 (the main process waited for all)
                        board = views[j]
                        nbrs.append((torch.from_numpy(board[:, : f.D].copy()), torch.from_numpy(board[:, f.D].copy())))
                senders.append(nbrs)
            est = f.weigh(receive_messages(f, x_new, senders), objects, [], others)
            conn.send([_link_tuples(est, k) for k in range(len(links))])
        elif cmd == "close":
            for shm in shms.values():
                shm.close()
            conn.close()
            return


def gather_estimate(parts: list[tuple], missing: list[tuple[int, int]], failed: list[int]) -> Estimate:
    """The whole robot's estimate from the links' (state, ess, particles, log-weights, resampled,
    recovered) tuples, in link order."""
    state = torch.cat([p[0] for p in parts])
    ess = torch.cat([torch.as_tensor(p[1]).reshape(-1) for p in parts])
    particles = torch.cat([p[2] for p in parts])
    log_w = torch.cat([p[3] for p in parts])
    return Estimate(state, ess, particles, log_w, any(p[4] for p in parts), any(p[5] for p in parts),
                    {"missing_messages": missing, "failed_links": failed})


def link_groups(n_links: int, processes: int) -> list[list[int]]:
    """``processes`` contiguous groups of links, as even as possible.

    >>> link_groups(8, 3)
    [[0, 1, 2], [3, 4, 5], [6, 7]]
    """
    size, extra = divmod(n_links, processes)
    out, start = [], 0
    for w in range(processes):
        stop = start + size + (w < extra)
        out.append(list(range(start, stop)))
        start = stop
    return out


class ProcessDistributedFilter:
    """The distributed backend run in worker processes, each hosting a contiguous group of links
    (``processes`` of them; default one per core, at most one per link); the same interface and
    numbers as :class:`~inference.distributed.DistributedFilter` (CPU only). Only the particles of
    links with a neighbour in another group leave a worker, through shared memory."""

    def __init__(self, n_particles: int, neighbours: dict[int, tuple[int, ...]], proposal: RandomWalk, seed: int = 0,
                 timeout: float = 30.0, processes: int | None = None, **kwargs: Any) -> None:
        self.L, self.n, self.timeout = len(neighbours), positive_int("particles", n_particles), timeout
        self.takes_action = bool(kwargs.get("takes_action", False))
        self.D, self.dtype = int(kwargs.get("state_dim", 2)), kwargs.get("dtype", torch.float32)
        self._image = isinstance(kwargs.get("observation_density"), ImageObservation)
        if sorted(neighbours) != list(range(self.L)):
            raise ValueError(f"neighbours must map every link 0..L-1, got keys {sorted(neighbours)}")
        self.neighbours = {i: tuple(js) for i, js in neighbours.items()}
        import os

        from inference.distributed import message_scheme_for

        # "auto" resolved for the whole chain here: a worker sees only its own links
        kwargs["messages"] = message_scheme_for(kwargs.get("messages", "auto"), self.n, self.L)
        workers = min(self.L, positive_int("processes", processes) if processes is not None else (os.cpu_count() or 1))
        self.groups = link_groups(self.L, workers)
        self._worker_of = {i: w for w, g in enumerate(self.groups) for i in g}
        # a boundary link (a neighbour in another group) has a shared-memory block that its worker
        # writes after propagating and the neighbouring workers read: particles never pass through here
        from multiprocessing import shared_memory

        dim = int(kwargs.get("state_dim", 2))
        itemsize = torch.empty(0, dtype=kwargs.get("dtype", torch.float32)).element_size()
        boundary = sorted({i for i in range(self.L) for j in self.neighbours[i] if self._worker_of[j] != self._worker_of[i]})
        self._shms = {i: shared_memory.SharedMemory(create=True, size=max(1, self.n * (dim + 1) * itemsize)) for i in boundary}
        ctx = mp.get_context("spawn")
        self._conns, self._procs = [], []
        for w, g in enumerate(self.groups):
            parent, child = ctx.Pipe()
            near = {i for i in boundary if self._worker_of[i] == w or any(self._worker_of[j] == w for j in self.neighbours[i])}
            args = (child, n_particles, [seed * 1009 + i for i in g], g, {i: self.neighbours[i] for i in g},
                    {"proposal": proposal, **kwargs}, {i: self._shms[i].name for i in sorted(near)})
            p = ctx.Process(target=_worker, args=args, daemon=True, name=f"disbc-links-{g[0]}-{g[-1]}")
            p.start()
            self._conns.append(parent)
            self._procs.append(p)
        self.dead: set[int] = set()  # workers
        self._last: list[tuple] = []

    def _ask_all(self, requests: dict[int, tuple[str, Any]]) -> dict[int, Any]:
        """Send every live worker its request first, then gather the replies: the workers compute at
        the same time. A worker that fails to answer within ``timeout`` is marked dead."""
        import time
        from multiprocessing.connection import wait

        sent = []
        for w, request in requests.items():
            if w in self.dead:
                continue
            try:
                self._conns[w].send(request)
                sent.append(w)
            except (BrokenPipeError, EOFError, OSError):
                self.dead.add(w)
        replies: dict[int, Any] = {}
        waiting = {self._conns[w]: w for w in sent}
        deadline = time.monotonic() + self.timeout
        while waiting:
            ready = wait(list(waiting), timeout=max(0.0, deadline - time.monotonic()))
            if not ready:
                break
            for conn in ready:
                w = waiting.pop(conn)
                try:
                    replies[w] = conn.recv()
                except (EOFError, OSError):
                    self.dead.add(w)
        self.dead.update(waiting.values())
        return replies

    @property
    def failed_links(self) -> list[int]:
        return sorted(i for w in self.dead for i in self.groups[w])

    def kill(self, i: int) -> None:
        """Stop the worker hosting link ``i`` (a fault, for tests and drills)."""
        w = self._worker_of[i]
        self._procs[w].kill()
        self._procs[w].join(5)

    def init(self, prior: Prior) -> Estimate:
        prior = checked_prior(prior, self.L, prior.mean.shape[-1] if isinstance(prior, Prior) else 2)
        replies = self._ask_all({w: ("init", Prior(prior.mean[g], prior.std[g])) for w, g in enumerate(self.groups)})
        if len(replies) < len(self.groups):
            raise RuntimeError(f"distributed workers for links {self.failed_links} did not start")
        self._last = [part for w in range(len(self.groups)) for part in replies[w]]
        return gather_estimate(self._last, [], [])

    def step(self, observation: torch.Tensor | None, objects: Surroundings | None = None,
             failed: Iterable[int] = (), action: object = None) -> Estimate:
        """As :meth:`DistributedFilter.step`; ``action`` ``[L, D]`` (a model with an action) goes to
        each worker for its links."""
        failed = {int(j) for j in failed}
        act = check_link_action(action, self.takes_action, self.L, self.D, self.dtype)
        whole = observation is not None and self._image  # an image goes whole to every worker: each decodes it
        phase1 = self._ask_all({w: ("propagate", (None if observation is None else observation if whole else observation[g],
                                                  None if act is None else act[g]))
                                for w, g in enumerate(self.groups)})
        up = {i for w in phase1 for i in self.groups[w]}
        missing = sorted((i, j) for i in range(self.L) for j in self.neighbours[i] if j in failed or j not in up)
        others = torch.cat([part[0] for part in self._last])  # every link's last estimate: "conditional" holds the others there
        weighed = self._ask_all({w: ("weigh", (up, failed, objects, others)) for w in phase1})
        for w, g in enumerate(self.groups):
            if w in weighed:
                for i, part in zip(g, weighed[w], strict=True):
                    self._last[i] = part
            else:  # this worker is gone: keep its links' last estimates
                for i in g:
                    last = self._last[i]
                    self._last[i] = (last[0], last[1], last[2], last[3], False, False)
        return gather_estimate(self._last, missing, self.failed_links)

    def close(self) -> None:
        for w, (c, p) in enumerate(zip(self._conns, self._procs, strict=True)):
            if w not in self.dead and p.is_alive():
                try:
                    c.send(("close", None))
                except (BrokenPipeError, OSError):
                    pass
            p.join(5)
            if p.is_alive():
                p.kill()
        self._conns, self._procs = [], []
        for shm in getattr(self, "_shms", {}).values():
            shm.close()
            shm.unlink()
        self._shms = {}

    def __enter__(self) -> ProcessDistributedFilter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
