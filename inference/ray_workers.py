"""DisBC with one Ray actor per link (``workers="ray"``): the per-link filters of Section 5.1 on a
Ray cluster, or on a local Ray started when none is given (``pip install pgm-snake[cluster]``).

A step has the two phases of the process mode (:mod:`inference.workers`): every actor
propagates its link and weighs it by its own observation; then every actor computes the messages
(5.17) it receives, adds its inputs, normalises and resamples. The neighbours' particles go from
actor to actor through Ray's object store: the driver hands each actor the references of its
neighbours' phase-1 results and never fetches those particles itself. Each actor is seeded as
link ``i`` of :class:`~inference.distributed.DistributedFilter`, so without faults the numbers are
the batched mode's.

Faults: a call that fails (the actor died) or does not finish within ``timeout`` seconds marks
the link failed for that step, as in the process mode (its neighbours carry on without its
message, the estimate reports it, its last estimate is kept). Ray restarts a dead actor (up to
``max_restarts`` times); before its next step the restarted actor is given its link's last
particles and weights back.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Any

import torch

from inference.base import Estimate, Prior, Surroundings, checked_prior, positive_int
from inference.distributed import check_link_action
from inference.workers import gather_estimate, link_filter, weigh_link
from models.densities import RandomWalk

__all__ = ["RayDistributedFilter", "ray_available"]


def ray_available() -> tuple[bool, str]:
    """Whether Ray can be imported here, and why not."""
    try:
        import ray  # noqa: F401
    except ImportError as err:
        return False, f"Ray is not installed ({err}); pip install 'pgm-snake[cluster]'"
    return True, ""


class _LinkActor:
    """One link's filter (the body of a Ray actor)."""

    def __init__(self, n: int, seed: int, link: int, kwargs: dict[str, Any]) -> None:
        self.f = link_filter(n, seed, link, kwargs)

    def init(self, prior: Prior) -> tuple:
        est = self.f.init(prior)
        return (est.state, est.ess, est.particles, est.log_weights, False, False)

    def restore(self, particles: torch.Tensor, log_weights: torch.Tensor) -> bool:
        self.f.particles, self.f.log_weights = particles.clone(), log_weights.clone()
        return True

    def propagate(self, observation: torch.Tensor | None, action: torch.Tensor | None = None
                  ) -> tuple[torch.Tensor, torch.Tensor, bool]:
        """Three returns: what the neighbours need (particles, log-weights), and a small flag the
        driver fetches to learn that the phase succeeded. ``action``: this link's ``[1, D]``."""
        x_new, prev, obs_lp = self.f.propagate(observation, action)
        return x_new[0], (prev + obs_lp)[0], True

    def weigh(self, objects: Surroundings | None, others: torch.Tensor, *flat: torch.Tensor) -> tuple:
        """``others``: every link's last estimate; ``flat``: the neighbours' particles and log-weights,
        alternating (Ray resolves each)."""
        return weigh_link(self.f, list(zip(flat[0::2], flat[1::2], strict=True)), objects, others)

    def pid(self) -> int:
        return os.getpid()


class RayDistributedFilter:
    """The distributed backend as one Ray actor per link; the interface and numbers of
    :class:`~inference.distributed.DistributedFilter` (CPU). ``address`` is a Ray cluster's
    (default: ``RAY_ADDRESS``, else a local Ray on this machine's cores)."""

    def __init__(self, n_particles: int, neighbours: dict[int, tuple[int, ...]], proposal: RandomWalk, seed: int = 0,
                 timeout: float = 60.0, address: str | None = None, max_restarts: int = 3, **kwargs: Any) -> None:
        ok, why = ray_available()
        if not ok:
            raise RuntimeError(why)
        import ray

        self.L, self.n, self.timeout = len(neighbours), positive_int("particles", n_particles), timeout
        self.takes_action = bool(kwargs.get("takes_action", False))
        self.D, self.dtype = int(kwargs.get("state_dim", 2)), kwargs.get("dtype", torch.float32)
        if sorted(neighbours) != list(range(self.L)):
            raise ValueError(f"neighbours must map every link 0..L-1, got keys {sorted(neighbours)}")
        self.neighbours = {i: tuple(js) for i, js in neighbours.items()}
        from inference.distributed import message_scheme_for

        kwargs["messages"] = message_scheme_for(kwargs.get("messages", "auto"), self.n, self.L)  # an actor sees one link
        from models.image_density import ImageObservation

        self._image = isinstance(kwargs.get("observation_density"), ImageObservation)  # an image goes whole to every actor
        if not ray.is_initialized():
            address = address or os.environ.get("RAY_ADDRESS")
            local = {} if address else {"num_cpus": os.cpu_count() or 1, "object_store_memory": 256 * 2**20}
            ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False, **local)
        actor = ray.remote(num_cpus=0)(_LinkActor).options(max_restarts=max_restarts, max_task_retries=0)
        self._actors = [actor.remote(n_particles, seed * 1009 + i, i, {"proposal": proposal, **kwargs}) for i in range(self.L)]
        self.dead: set[int] = set()  # links that failed in the last step (restored before their next)
        self._last: list[tuple] = []

    # ---------------------------------------------------------------- calls with fault handling
    def _results(self, refs: dict[int, Any]) -> dict[int, Any]:
        """The results of ``refs`` (link -> object reference) that arrive in time; a link whose call
        failed or timed out is left out and marked dead."""
        import ray

        out: dict[int, Any] = {}
        if not refs:
            return out
        ready, _ = ray.wait(list(refs.values()), num_returns=len(refs), timeout=self.timeout)
        ready_set = set(ready)
        for i, ref in refs.items():
            if ref not in ready_set:
                self.dead.add(i)
                continue
            try:
                out[i] = ray.get(ref)
            except (ray.exceptions.RayActorError, ray.exceptions.RayTaskError):
                self.dead.add(i)
        return out

    def _restore(self) -> None:
        """Give links that failed last step (and were restarted by Ray) their last particles back."""
        import ray

        for i in sorted(self.dead):
            last = self._last[i]
            try:
                ray.get(self._actors[i].restore.remote(last[2][None] if last[2].dim() == 2 else last[2],
                                                       last[3][None] if last[3].dim() == 1 else last[3]),
                        timeout=self.timeout)
                self.dead.discard(i)
            except (ray.exceptions.RayActorError, ray.exceptions.RayTaskError, ray.exceptions.GetTimeoutError):
                pass  # still down: failed again this step

    # ---------------------------------------------------------------- the filter protocol
    def init(self, prior: Prior) -> Estimate:
        prior = checked_prior(prior, self.L, prior.mean.shape[-1] if isinstance(prior, Prior) else 2)
        replies = self._results({i: a.init.remote(Prior(prior.mean[i : i + 1], prior.std[i : i + 1]))
                                 for i, a in enumerate(self._actors)})
        if len(replies) < self.L:
            raise RuntimeError(f"the Ray actors of links {sorted(set(range(self.L)) - set(replies))} did not start")
        self.dead.clear()
        self._last = [replies[i] for i in range(self.L)]
        return gather_estimate(self._last, [], [])

    def step(self, observation: torch.Tensor | None, objects: Surroundings | None = None,
             failed: Iterable[int] = (), action: object = None) -> Estimate:
        """As :meth:`DistributedFilter.step`; ``action`` ``[L, D]`` (a model with an action) goes to
        each link's actor."""
        failed = {int(j) for j in failed}
        act = check_link_action(action, self.takes_action, self.L, self.D, self.dtype)
        self._restore()
        calls = {i: self._actors[i].propagate.options(num_returns=3).remote(
            None if observation is None else observation if self._image else observation[i : i + 1],
            None if act is None else act[i : i + 1])
            for i in range(self.L) if i not in self.dead}
        done = set(self._results({i: c[2] for i, c in calls.items()}))  # the flags only: the particles stay put
        missing, phase2 = [], {}
        others = torch.cat([part[0] for part in self._last])  # every link's last estimate ("conditional")
        for i in range(self.L):
            refs = []
            for j in self.neighbours[i]:
                if j in done and j not in failed:
                    refs += [calls[j][0], calls[j][1]]  # actor to actor through the object store
                else:
                    missing.append((i, j))
            if i in done:
                phase2[i] = self._actors[i].weigh.remote(objects, others, *refs)
        weighed = self._results(phase2)
        parts = []
        for i in range(self.L):
            if i in weighed:
                self._last[i] = weighed[i]
            else:
                self.dead.add(i)
                last = self._last[i]
                self._last[i] = (last[0], last[1], last[2], last[3], False, False)
            parts.append(self._last[i])
        return gather_estimate(parts, sorted(missing), sorted(self.dead))

    def kill(self, i: int, restart: bool = True) -> None:
        """Kill link ``i``'s actor (a fault, for tests and drills) and wait until it is gone; Ray
        restarts it, without its state, when ``restart``."""
        import time

        import ray

        old = ray.get(self._actors[i].pid.remote(), timeout=self.timeout)
        ray.kill(self._actors[i], no_restart=not restart)
        deadline = time.monotonic() + self.timeout
        while restart and time.monotonic() < deadline:
            try:
                if ray.get(self._actors[i].pid.remote(), timeout=self.timeout) != old:
                    return
            except ray.exceptions.RayActorError:
                time.sleep(0.05)

    def close(self) -> None:
        import ray

        for a in self._actors:
            ray.kill(a, no_restart=True)
        self._actors = []

    def __enter__(self) -> RayDistributedFilter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
