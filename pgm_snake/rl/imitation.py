"""The imitation term of the coached methods, beyond the thesis (``TrainConfig.imitation``).

After each A2C rollout one gradient step raises the policy's log-probability of the coach's
actions at labelled states. The states are either the rollout's own labelled steps
(:func:`imitation_step`) or, with ``TrainConfig.imitation_batch``, a minibatch drawn from every
step labelled so far (:class:`LabelStore`): the aggregated dataset of DAgger (Ross et al., 2011,
Algorithm 3.1 trains each policy on the union of all the labelled datasets, not on the last one).

>>> store = LabelStore()
>>> store.add(np.zeros((3, 4), np.float32), np.ones((3, 2), np.float32))
>>> len(store), store.sample(2, np.random.default_rng(0))[0].shape
(3, (2, 4))
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import torch

__all__ = ["imitate", "imitation_step", "rollout_labels", "LabelStore"]


def imitate(model: Any, states: np.ndarray, actions: np.ndarray, weight: float) -> float:
    """One gradient step of ``model``'s policy on ``-weight`` x the mean log-probability it gives
    ``actions`` (``[n, 2]`` action indices) at ``states`` (``[n, *obs]``); SB3's optimiser and
    gradient clipping. Returns the loss."""
    if len(states) == 0 or len(states) != len(actions):
        raise ValueError(f"imitation needs as many actions as states, at least one: got {len(states)} and {len(actions)}")
    policy = model.policy
    policy.set_training_mode(True)
    _, log_prob, _ = policy.evaluate_actions(torch.as_tensor(states, dtype=torch.float32),
                                             torch.as_tensor(actions, dtype=torch.float32))
    loss = -float(weight) * log_prob.mean()
    policy.optimizer.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(policy.parameters(), model.max_grad_norm)
    policy.optimizer.step()
    return float(loss.detach())


def rollout_labels(model: Any, demo: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The states and actions of ``demo`` (rollout-buffer position -> action indices, ``[2]``, or
    ``[envs, 2]`` for the links as sub-environments), the states read from ``model``'s rollout
    buffer: ``([n, *obs], [n, 2])``, one row per sub-environment and position."""
    if not demo:
        raise ValueError("the imitation term needs at least one demonstrated step")
    buf = model.rollout_buffer
    where = np.array(sorted(demo))
    if where.min() < 0 or where.max() >= buf.buffer_size:
        raise ValueError(f"demonstrated positions must lie in the rollout buffer (0..{buf.buffer_size - 1}), got {where.tolist()}")
    states = np.asarray(buf.observations[where], dtype=np.float32).reshape(-1, *buf.obs_shape)
    actions = np.stack([np.asarray(demo[i], dtype=np.float32).reshape(buf.n_envs, -1) for i in where]).reshape(len(states), -1)
    return states, actions


def imitation_step(model: Any, demo: dict[int, np.ndarray], weight: float) -> float:
    """One imitation step on the rollout's labelled steps ``demo`` (:func:`rollout_labels`): the
    coach's realised actions, imitated (``TrainConfig.imitation``). Returns the loss."""
    states, actions = rollout_labels(model, demo)
    return imitate(model, states, actions, weight)


class LabelStore:
    """Every labelled step of a run (DAgger's aggregated dataset): states ``[n, *obs]`` and the
    coach's actions ``[n, 2]``, grown by :meth:`add`, sampled uniformly by :meth:`sample`, and
    saved with a checkpoint (:meth:`to_bytes`, :meth:`from_bytes`) so that a resumed run goes on
    with the same data."""

    def __init__(self) -> None:
        self._states: list[np.ndarray] = []
        self._actions: list[np.ndarray] = []
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def add(self, states: np.ndarray, actions: np.ndarray) -> None:
        states, actions = np.asarray(states, dtype=np.float32), np.asarray(actions, dtype=np.float32)
        if len(states) != len(actions):
            raise ValueError(f"a label store needs one action per state, got {len(states)} states and {len(actions)} actions")
        if self._states and (states.shape[1:] != self._states[0].shape[1:] or actions.shape[1:] != self._actions[0].shape[1:]):
            raise ValueError(f"labels of shape {states.shape[1:]} / {actions.shape[1:]} do not match the store's "
                             f"{self._states[0].shape[1:]} / {self._actions[0].shape[1:]}")
        self._states.append(states)
        self._actions.append(actions)
        self._n += len(states)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """All labelled states and actions so far."""
        if not self._n:
            raise ValueError("the label store is empty")
        if len(self._states) > 1:  # keep one block, so that sampling stays cheap
            self._states, self._actions = [np.concatenate(self._states)], [np.concatenate(self._actions)]
        return self._states[0], self._actions[0]

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` labelled steps drawn uniformly with replacement (all of them, once each, where the
        store holds no more than ``n``)."""
        states, actions = self.arrays()
        if len(states) <= n:
            return states, actions
        pick = rng.integers(0, len(states), size=n)
        return states[pick], actions[pick]

    def first(self, n: int) -> LabelStore:
        """A store of the first ``n`` labelled steps."""
        out = LabelStore()
        if n:
            states, actions = self.arrays()
            out.add(states[:n], actions[:n])
        return out

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        if self._n:
            states, actions = self.arrays()
            np.savez(buf, states=states, actions=actions)
        else:
            np.savez(buf, states=np.zeros((0,), np.float32), actions=np.zeros((0,), np.float32))
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> LabelStore:
        store = cls()
        with np.load(io.BytesIO(data)) as z:
            if len(z["states"]):
                store.add(z["states"], z["actions"])
        return store
