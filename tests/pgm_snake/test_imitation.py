"""The imitation term's aggregated dataset (pgm_snake.rl.imitation, TrainConfig.imitation_batch)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from pgm_snake.rl import TrainConfig, train
from pgm_snake.rl.experiment import _tags, applicable
from pgm_snake.rl.imitation import LabelStore, imitate, rollout_labels
from pgm_snake.runs import RunInterrupted


def _filled(sizes: list[int], seed: int = 0) -> tuple[LabelStore, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    store, states, actions = LabelStore(), [], []
    for n in sizes:
        s, a = rng.normal(size=(n, 5)).astype(np.float32), rng.integers(0, 3, size=(n, 2)).astype(np.float32)
        store.add(s, a)
        states.append(s)
        actions.append(a)
    return store, np.concatenate(states), np.concatenate(actions)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(1, 12), min_size=1, max_size=6), st.integers(1, 40), st.integers(0, 2**31 - 1))
def test_the_store_keeps_every_label_in_order_and_samples_only_them(sizes, n, seed):
    store, states, actions = _filled(sizes, seed)
    assert len(store) == len(states)
    got_s, got_a = store.arrays()
    np.testing.assert_array_equal(got_s, states)
    np.testing.assert_array_equal(got_a, actions)
    s, a = store.sample(n, np.random.default_rng(seed))
    assert len(s) == min(n, len(states))
    # every sampled pair is a stored pair (the state's row identifies it: continuous draws)
    rows = {tuple(r): tuple(b) for r, b in zip(states.tolist(), actions.tolist(), strict=True)}
    assert all(rows[tuple(r)] == tuple(b) for r, b in zip(s.tolist(), a.tolist(), strict=True))
    back = LabelStore.from_bytes(store.to_bytes())
    np.testing.assert_array_equal(back.arrays()[0], states)
    k = len(states) // 2
    first = store.first(k)
    assert len(first) == k
    if k:
        np.testing.assert_array_equal(first.arrays()[1], actions[:k])


def test_the_store_refuses_what_does_not_fit():
    store = LabelStore()
    with pytest.raises(ValueError, match="empty"):
        store.arrays()
    assert len(LabelStore.from_bytes(store.to_bytes())) == 0
    with pytest.raises(ValueError, match="one action per state"):
        store.add(np.zeros((3, 4)), np.zeros((2, 2)))
    store.add(np.zeros((3, 4)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="do not match"):
        store.add(np.zeros((1, 5)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="as many actions as states"):
        imitate(None, np.zeros((0, 4)), np.zeros((0, 2)), 1.0)


def test_an_imitation_step_on_a_sample_raises_its_probability():
    import torch

    from pgm_snake.rl.coach import make_nav_env
    from pgm_snake.rl.training import _agent

    rng = np.random.default_rng(3)
    model = _agent(TrainConfig(method="ccrl", learning_rate=1e-3), make_nav_env("jaw-i", "train-2", max_steps=3))
    buf = model.rollout_buffer
    buf.observations[:] = rng.normal(size=buf.observations.shape).astype(np.float32)
    store = LabelStore()
    store.add(*rollout_labels(model, {i: rng.integers(0, 3, size=2) for i in range(buf.buffer_size)}))
    s, a = store.sample(4, rng)

    def log_prob() -> float:
        with torch.no_grad():
            return float(model.policy.evaluate_actions(torch.as_tensor(s), torch.as_tensor(a))[1].mean())

    before = log_prob()
    assert imitate(model, s, a, 1.5) == pytest.approx(-1.5 * before, rel=1e-5)
    assert log_prob() > before


def small(**kw) -> TrainConfig:
    base = dict(method="ccrl", robot="jaw-i", scene="train-2", episodes=6, eval_every=3, eval_seeds=2, eval_needed=2,
                eval_streak=1, max_steps=30, checkpoint_every=3, particles=40, stop_at_convergence=False,
                imitation=1.0, imitate="all", imitation_batch=16)
    return TrainConfig(**{**base, **kw})


def test_a_run_keeps_its_labels_in_the_checkpoint_and_resumes_with_them(tmp_path, monkeypatch):
    import pgm_snake.rl.training as tr

    real = tr.evaluate_policy

    def interrupt(*args, **kwargs):
        raise RunInterrupted("SIGINT")

    monkeypatch.setattr(tr, "evaluate_policy", interrupt)
    first = train(small(), tmp_path / "run")
    assert first.interrupted and first.episodes == 3
    saved = LabelStore.from_bytes((tmp_path / "run" / "labels.npz").read_bytes())
    state = json.loads((tmp_path / "run" / "state.json").read_text())
    assert state["labels"] == len(saved) > 0  # every coached and watched step of the episodes so far, but the last rollout's
    monkeypatch.setattr(tr, "evaluate_policy", real)
    second = train(small(), tmp_path / "run")
    assert not second.interrupted and second.episodes == 6
    grown = LabelStore.from_bytes((tmp_path / "run" / "labels.npz").read_bytes())
    assert len(grown) > len(saved)
    np.testing.assert_array_equal(grown.arrays()[0][: len(saved)], saved.arrays()[0])  # the resumed run went on with them


def test_a_checkpoint_whose_labels_are_missing_is_not_resumed(tmp_path, monkeypatch):
    import pgm_snake.rl.training as tr

    monkeypatch.setattr(tr, "evaluate_policy", lambda *a, **k: (_ for _ in ()).throw(RunInterrupted("SIGINT")))
    train(small(), tmp_path / "run")
    assert tr._resume_state(tmp_path / "run", small()) is not None
    (tmp_path / "run" / "labels.npz").unlink()
    assert tr._resume_state(tmp_path / "run", small()) is None


def test_imitation_batch_is_refused_without_imitation_and_named_in_the_experiments():
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="imitation_batch must be a positive integer"):
            TrainConfig(imitation=1.0, imitation_batch=bad)
    with pytest.raises(ValueError, match="set imitation > 0"):
        TrainConfig(imitation_batch=8)
    assert _tags({"imitation": 1.0, "imitate": "all", "imitation_batch": 64}) == "-imitation1-dagger-aggregate64"
    assert applicable("mfrl", {"imitation_batch": 64})["imitation_batch"] is None
    assert applicable("ccrl", {"imitation_batch": 64})["imitation_batch"] == 64


def test_each_imitation_step_fits_a_minibatch_of_the_configured_size(tmp_path, monkeypatch):
    """With imitation_batch = N every imitation step after the first few rollouts sees N labelled
    steps, drawn from all the labels so far (not the rollout's own five)."""
    import pgm_snake.rl.training as tr

    sizes, stored = [], []
    real = tr.imitate

    def spy(model, states, actions, weight):
        sizes.append(len(states))
        return real(model, states, actions, weight)

    real_add = LabelStore.add

    def count(self, states, actions):
        real_add(self, states, actions)
        stored.append(len(self))

    monkeypatch.setattr(tr, "imitate", spy)
    monkeypatch.setattr(LabelStore, "add", count)
    train(small(episodes=2, eval_every=2, checkpoint_every=2, imitation_batch=12), tmp_path / "run")
    assert len(sizes) == len(stored) > 3
    assert sizes == [min(12, n) for n in stored]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-0.2, 0.2, allow_nan=False), min_size=2, max_size=2), st.floats(0.0, 0.05), st.floats(0.01, 0.2))
def test_the_direction_label_is_the_sign_of_the_change_outside_the_deadband(change, deadband, increment):
    from pgm_snake.rl.coach import realised_action, suggested_action

    before = np.array([0.5, 0.0])
    after = before + np.array(change)
    assume(all(abs(abs(c) - deadband) > 1e-9 for c in after - before))  # not on the boundary, where rounding decides
    got = realised_action(before, after, increment, deadband)
    want = [1 if abs(c) <= deadband else (2 if c > 0 else 0) for c in after - before]
    assert got.tolist() == want
    nearest = realised_action(before, after, increment)
    assert nearest.tolist() == [int(np.clip(np.rint(c / increment), -1, 1)) + 1 for c in after - before]
    per_joint = np.tile(after, (3, 1))  # the coach's estimate per joint, averaged over the joints
    assert suggested_action(before, per_joint, increment, deadband).tolist() == want


def test_the_coach_labels_by_the_configured_rule_and_bad_rules_are_refused():
    from pgm_snake.controllers import BayesianSettings
    from pgm_snake.rl.coach import CoachWrapper, make_nav_env, realised_action

    env = CoachWrapper(make_nav_env("jaw-i", "train-2", 20), schedule="always", settings=BayesianSettings(particles=30),
                       label_deadband=0.001)
    try:
        env.reset(seed=0)
        base = env.unwrapped
        moved = 0
        for _ in range(4):
            before = np.asarray(base.shape, dtype=float)
            _, _, _, _, info = env.step(np.array([1, 1]))
            after = np.asarray(base.shape, dtype=float)
            np.testing.assert_array_equal(info["realised_action"], realised_action(before, after, base.increment, 0.001))
            moved += int(np.any(info["realised_action"] != realised_action(before, after, base.increment)))
        assert moved > 0  # the coach's small drifts are labelled by their direction, not rounded to "keep"
    finally:
        env.close()
    for bad in (-0.1, float("nan"), True, "0.01"):
        with pytest.raises(ValueError, match="label_deadband must be None or a finite number"):
            TrainConfig(label_deadband=bad)
    with pytest.raises(ValueError, match="MFRL has no coach"):
        TrainConfig(method="mfrl", label_deadband=0.01)
    assert _tags({"imitation": 1.0, "label_deadband": 0.0025}) == "-imitation1-direction0.0025"
    assert applicable("mfrl", {"label_deadband": 0.01})["label_deadband"] is None
