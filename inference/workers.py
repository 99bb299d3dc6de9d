"""DisBC with one worker process per link (Section 5.1: "one controller for each link").

Each worker owns its link's particles, weights and random generator (seeded as link ``i`` of
:class:`~inference.distributed.DistributedFilter`, so both modes give the same numbers). A step
has two phases: every worker propagates and weighs by its own observation, then sends its
particles and weights to its neighbours (through the main process); every worker then computes
the messages it receives (5.17), adds its inputs, normalises and resamples. In each phase the
main process sends every worker its request before it waits for any reply, so the links compute
at the same time (as many at once as there are cores). A worker that does
not answer within ``timeout`` seconds is treated as failed: its neighbours carry on without its
message, the estimate reports it, and its last estimate is kept.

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
from inference.distributed import DistributedFilter, gaussian_message, message, subsampled_message
from models.densities import RandomWalk

__all__ = ["ProcessDistributedFilter", "link_filter", "weigh_link", "gather_estimate"]


def link_filter(n: int, seed: int, link: int, kwargs: dict[str, Any]) -> DistributedFilter:
    """The filter a worker hosting one link runs (seeded as link ``link`` of the batched filter)."""
    torch.set_num_threads(1)
    return DistributedFilter(n, {0: ()}, link_seeds=[seed], link_index=[link], **kwargs)


def weigh_link(f: DistributedFilter, neighbours: Iterable[tuple[torch.Tensor, torch.Tensor]],
               objects: Surroundings | None) -> tuple:
    """Phase 2 on a worker: the messages (5.17) from the neighbours' (particles, log-weights), in
    the filter's scheme, then :meth:`DistributedFilter.weigh`; returns the estimate as a tuple."""
    x_new = f._pending[0]
    msg = torch.zeros(1, f.n, dtype=x_new.dtype)
    for x_j, lw_j in neighbours:
        if f.message_scheme == "gaussian":
            msg = msg + gaussian_message(x_new, x_j[None], lw_j[None], f.sigma_c)
        elif f.message_scheme == "subsample":
            msg = msg + subsampled_message(x_new, x_j[None], lw_j[None], f.sigma_c, f.message_offsets([0]), f.message_samples)
        else:
            msg = msg + message(x_new, x_j[None], lw_j[None], f.sigma_c)
    est = f.weigh(msg, objects, [])
    return (est.state, est.ess, est.particles, est.log_weights, est.resampled, est.recovered)


def _worker(conn, n: int, seed: int, link: int, kwargs: dict[str, Any]) -> None:
    f = link_filter(n, seed, link, kwargs)
    while True:
        cmd, payload = conn.recv()
        if cmd == "init":
            est = f.init(payload)
            conn.send((est.state, est.ess, est.particles, est.log_weights))
        elif cmd == "propagate":
            x_new, prev, obs_lp = f.propagate(payload)
            conn.send((x_new[0], (prev + obs_lp)[0]))
        elif cmd == "weigh":
            neighbours, objects = payload
            conn.send(weigh_link(f, neighbours, objects))
        elif cmd == "close":
            conn.close()
            return


def gather_estimate(parts: list[tuple], missing: list[tuple[int, int]], failed: list[int]) -> Estimate:
    """The whole robot's estimate from the links' (state, ess, particles, log-weights, resampled,
    recovered) tuples, in link order."""
    state = torch.cat([p[0] for p in parts])
    ess = torch.cat([torch.as_tensor(p[1]).reshape(1) for p in parts])
    particles = torch.cat([p[2] for p in parts])
    log_w = torch.cat([p[3] for p in parts])
    return Estimate(state, ess, particles, log_w, any(p[4] for p in parts), any(p[5] for p in parts),
                    {"missing_messages": missing, "failed_links": failed})


class ProcessDistributedFilter:
    """The distributed backend run as one process per link; the same interface and numbers as
    :class:`~inference.distributed.DistributedFilter` (CPU only)."""

    def __init__(self, n_particles: int, neighbours: dict[int, tuple[int, ...]], proposal: RandomWalk, seed: int = 0,
                 timeout: float = 30.0, **kwargs: Any) -> None:
        self.L, self.n, self.timeout = len(neighbours), positive_int("particles", n_particles), timeout
        if sorted(neighbours) != list(range(self.L)):
            raise ValueError(f"neighbours must map every link 0..L-1, got keys {sorted(neighbours)}")
        self.neighbours = {i: tuple(js) for i, js in neighbours.items()}
        ctx = mp.get_context("spawn")
        self._conns, self._procs = [], []
        for i in range(self.L):
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker, args=(child, n_particles, seed * 1009 + i, i, {"proposal": proposal, **kwargs}),
                            daemon=True, name=f"disbc-link-{i}")
            p.start()
            self._conns.append(parent)
            self._procs.append(p)
        self.dead: set[int] = set()
        self._last: list[tuple] = []

    def _ask(self, i: int, cmd: str, payload: Any) -> Any | None:
        return self._ask_all({i: (cmd, payload)}).get(i)

    def _ask_all(self, requests: dict[int, tuple[str, Any]]) -> dict[int, Any]:
        """Send every live worker its request first, then gather the replies: the links compute at
        the same time. A worker that fails to answer within ``timeout`` is marked dead."""
        import time
        from multiprocessing.connection import wait

        sent = []
        for i, request in requests.items():
            if i in self.dead:
                continue
            try:
                self._conns[i].send(request)
                sent.append(i)
            except (BrokenPipeError, EOFError, OSError):
                self.dead.add(i)
        replies: dict[int, Any] = {}
        waiting = {self._conns[i]: i for i in sent}
        deadline = time.monotonic() + self.timeout
        while waiting:
            ready = wait(list(waiting), timeout=max(0.0, deadline - time.monotonic()))
            if not ready:
                break
            for conn in ready:
                i = waiting.pop(conn)
                try:
                    replies[i] = conn.recv()
                except (EOFError, OSError):
                    self.dead.add(i)
        self.dead.update(waiting.values())
        return replies

    def kill(self, i: int) -> None:
        """Stop link ``i``'s worker (a fault, for tests and drills)."""
        self._procs[i].kill()
        self._procs[i].join(5)

    def init(self, prior: Prior) -> Estimate:
        prior = checked_prior(prior, self.L, prior.mean.shape[-1] if isinstance(prior, Prior) else 2)
        replies = self._ask_all({i: ("init", Prior(prior.mean[i : i + 1], prior.std[i : i + 1])) for i in range(self.L)})
        if len(replies) < self.L:
            raise RuntimeError(f"distributed workers {sorted(set(range(self.L)) - set(replies))} did not start")
        out = [replies[i] for i in range(self.L)]
        self._last = [o for o in out]
        return self._gather([(o[0], o[1], o[2], o[3], False, False) for o in out], [])

    def _gather(self, parts: list[tuple], missing: list[tuple[int, int]]) -> Estimate:
        return gather_estimate(parts, missing, sorted(self.dead))

    def step(self, observation: torch.Tensor | None, objects: Surroundings | None = None,
             failed: Iterable[int] = ()) -> Estimate:
        failed = {int(j) for j in failed}
        sent = self._ask_all({i: ("propagate", None if observation is None else observation[i : i + 1])
                              for i in range(self.L)})
        missing = []
        requests = {}
        for i in range(self.L):
            nbrs = []
            for j in self.neighbours[i]:
                if j in sent and j not in failed:
                    nbrs.append(sent[j])
                else:
                    missing.append((i, j))
            if i in sent:
                requests[i] = ("weigh", (nbrs, objects))
        weighed = self._ask_all(requests)
        parts = []
        for i in range(self.L):
            reply = weighed.get(i)
            if reply is None:  # this link's worker is gone: keep its last estimate
                last = self._last[i]
                reply = (last[0], last[1], last[2], last[3], False, False)
            self._last[i] = reply
            parts.append(reply)
        return self._gather(parts, sorted(missing))

    def close(self) -> None:
        for i, (c, p) in enumerate(zip(self._conns, self._procs, strict=True)):
            if i not in self.dead and p.is_alive():
                try:
                    c.send(("close", None))
                except (BrokenPipeError, OSError):
                    pass
            p.join(5)
            if p.is_alive():
                p.kill()
        self._conns, self._procs = [], []

    def __enter__(self) -> ProcessDistributedFilter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
