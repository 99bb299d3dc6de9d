"""Diagnostic (issue 13): are the watching coach's labels a function of the agent's state?

A CCRL agent sees (6.1) and the executed shape; the coach decides from its particles, which have
filtered the joint angles of the whole episode. If the coach's label is not a function of the
agent's state, no policy can imitate it exactly. Protocol (fixed before it ran, 2026-12-20):

- collect (state, label) pairs from ``--episodes`` uncoached episodes on ``train-coach`` (training
  seeds 0.., never the evaluation seeds) of a snake that takes at each step the watching coach's
  label of the step before (:class:`pgm_snake.rl.coach.CoachWatcher`, 100 particles);
- fit the actor's network (two hidden layers of 64, ReLU, a softmax per component) to the labels
  on the pairs of 80 % of the episodes, and report the accuracy per component on the other 20 %
  (whole episodes held out), beside always predicting the most common label;
- the same with the gait's phase at the decision (``sin``, ``cos`` of ``omega t``) added to the
  state: if the accuracy then rises, the phase is what the agent's state lacks.

    python bench/coach_labels.py [--episodes 40] [--out docs/results]

After the run (``docs/results/coach-labels.md``): 70 % of the offset labels are "keep"; the
network predicts the held-out offset labels in 76 % of the steps, the constant "keep" in 75 %,
and with the phase in 78 %. The whole-body coach's steering is not a function of what the CCRL
agent sees.

``--deadband D`` collects with the labels of ``TrainConfig.label_deadband = D``: the direction of
the coach's change of the shape, keep only within D rad, where the default rounds the change to
the nearest action (keep within half an increment, 0.025 rad). The snake follows those labels.
Added 2026-12-21 (session 20) after a probe on this bench's states had found the coach's
one-step offset change below 0.025 rad in most steps (median 0.019 rad) but its sign predictable
(D = 0.0025: 78 % of held-out steps against 47 % for the most common label); written to
``coach-labels-directionD.md``.

``--joints N`` asks it of the ACM-R5 with N joints (added for Fig. 7.7's sizes, after CCRL on the
direction labels had failed to converge at 6 links), written to ``coach-labels[-directionD]-jointsN.md``.

``--run RUN_FOLDER`` asks the same of a training run's own labels: a run with
``imitation_batch`` keeps every labelled step in ``labels.npz`` (with ``imitate="all"``, every
step of every episode, in order), and the episodes of ``curve.csv`` split them; the gait's phase
at each decision is ``omega`` times its time in the episode. The first 80 % of the episodes are
fitted, the rest held out. Written to ``coach-labels-RUN.md`` (added 2026-12-21 for the aggregated
DAgger runs of ``bench/coach_rl.py``, after they had been seen).

    python bench/coach_labels.py --run runs/coach-rl-session12/ccrl-k1-imitation1-dagger-aggregate64-seed1
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from pgm_snake.files import write_text_atomic  # noqa: E402


def watched_env(deadband: float | None = None, joints: int | None = None):
    """``train-coach``'s shape-action world with a 100-particle coach that watches (the two
    diagnostics' setting), labelling by ``deadband`` (``TrainConfig.label_deadband``); reset it
    with :func:`watched_reset`."""
    from pgm_snake.controllers import BayesianSettings
    from pgm_snake.rl.coach import CoachWrapper, make_nav_env
    from pgm_snake.rl.training import TrainConfig

    robot = TrainConfig(joints=joints).robot_spec  # the ACM-R5, with ``joints`` joints where given
    return CoachWrapper(make_nav_env(robot, "train-coach", 150), schedule="alternate",
                        settings=BayesianSettings(particles=100, seed=0), shadow=True, label_deadband=deadband)


def watched_reset(env, seed: int):
    """Start an uncoached episode of :func:`watched_env`: the agent's shapes are executed and the
    coach only watches (the alternation's uncoached turn)."""
    env.episodes = 1
    return env.reset(seed=seed)


def collect(episodes: int, deadband: float | None = None, joints: int | None = None) -> list[dict[str, np.ndarray]]:
    """Per episode: the agent's states, the gait's phase and the watching coach's labels."""
    env = watched_env(deadband, joints)
    out = []
    try:
        for e in range(episodes):
            obs, _ = watched_reset(env, e)
            base = env.unwrapped
            states, phases, labels, changes, action, done = [], [], [], [], np.array([1, 1]), False
            while not done:
                phase = base.omega * base.sim.time
                before = np.asarray(base.shape, dtype=float)
                obs_next, _, term, trunc, info = env.step(action)
                states.append(obs)
                phases.append([math.sin(phase), math.cos(phase)])
                labels.append(info["suggested_action"])
                changes.append(np.asarray(env.watcher.shape, dtype=float).reshape(-1, 2).mean(0) - before)  # what the label encodes
                action, obs, done = info["suggested_action"], obs_next, term or trunc
            out.append({"states": np.array(states, dtype=np.float32), "phases": np.array(phases, dtype=np.float32),
                        "labels": np.array(labels, dtype=np.int64), "changes": np.array(changes), "reached": bool(info["reached"])})
    finally:
        env.close()
    return out


def run_pairs(folder: Path) -> list[dict[str, np.ndarray]]:
    """Per episode of a training run with ``imitation_batch`` and ``imitate="all"``: the agent's
    states, the gait's phase and the labels kept in its ``labels.npz`` (see the docstring)."""
    import csv

    from pgm_snake.rl.imitation import LabelStore
    from robots.sim.env import CONTROL_PERIOD, DECISION_STEPS

    store = LabelStore.from_bytes((folder / "labels.npz").read_bytes())
    states, labels = store.arrays()
    config = json.loads((folder / "config.json").read_text())
    if config.get("imitate") != "all" or not config.get("imitation_batch"):
        raise SystemExit(f"{folder}: not a run that labels every step (imitate='all' with imitation_batch)")
    decisions = [int(r["decisions"]) for r in csv.DictReader((folder / "curve.csv").open())]
    agents = max(1, round(len(states) / max(1, sum(decisions))))  # DCRL: one row per link agent and step
    if not 0 <= sum(decisions) * agents - len(states) < config["n_steps"] * agents:  # all but the last rollout's
        raise SystemExit(f"{folder}: {len(states)} labels for {sum(decisions)} steps: the labels are not one per step")
    omega = math.pi  # the environment's gait frequency (robots.sim.env.SnakeNavEnv's default)
    out, start = [], 0
    for n in decisions:
        k = np.arange(min(n, (len(states) - start) // agents))
        if not len(k):
            break
        phase = np.repeat(omega * k * DECISION_STEPS * CONTROL_PERIOD, agents)
        rows = slice(start, start + len(phase))
        out.append({"states": states[rows], "phases": np.stack([np.sin(phase), np.cos(phase)], 1).astype(np.float32),
                    "labels": labels[rows].astype(np.int64), "reached": False})
        start += len(phase)
    return out


def held_out_accuracy(train_x: np.ndarray, train_y: np.ndarray, test_x: np.ndarray, test_y: np.ndarray,
                      epochs: int = 300, seed: int = 0) -> list[float]:
    """The actor's network fitted to ``train_y`` (two three-way labels) by cross-entropy; its
    accuracy per component on the held-out pairs."""
    torch.manual_seed(seed)
    mean, std = train_x.mean(0), train_x.std(0) + 1e-6
    xt = torch.as_tensor((train_x - mean) / std)
    xv = torch.as_tensor((test_x - mean) / std)
    net = torch.nn.Sequential(torch.nn.Linear(xt.shape[1], 64), torch.nn.ReLU(), torch.nn.Linear(64, 64), torch.nn.ReLU(),
                              torch.nn.Linear(64, 6))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    yt = torch.as_tensor(train_y)
    for _ in range(epochs):
        logits = net(xt).reshape(-1, 2, 3)
        loss = torch.nn.functional.cross_entropy(logits.reshape(-1, 3), yt.reshape(-1))
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        pred = net(xv).reshape(-1, 2, 3).argmax(-1).numpy()
    return [float((pred[:, c] == test_y[:, c]).mean()) for c in range(2)]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--out", default="docs/results")
    ap.add_argument("--run", default=None, help="a training run's own labels instead (see the docstring)")
    ap.add_argument("--deadband", type=float, default=None, help="label by the direction of the coach's change (see the docstring)")
    ap.add_argument("--joints", type=int, default=None, help="the ACM-R5's joints (default: the preset's 8)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    data = collect(a.episodes, a.deadband, a.joints) if a.run is None else run_pairs(Path(a.run))
    cut = int(round(0.8 * len(data)))
    train, test = data[:cut], data[cut:]
    cat = lambda part, key: np.concatenate([d[key] for d in part])  # noqa: E731
    y_tr, y_te = cat(train, "labels"), cat(test, "labels")
    common = [float((y_te[:, c] == np.bincount(y_tr[:, c], minlength=3).argmax()).mean()) for c in range(2)]
    plain = held_out_accuracy(cat(train, "states"), y_tr, cat(test, "states"), y_te)
    x_tr = np.concatenate([cat(train, "states"), cat(train, "phases")], axis=1)
    x_te = np.concatenate([cat(test, "states"), cat(test, "phases")], axis=1)
    phased = held_out_accuracy(x_tr, y_tr, x_te, y_te)
    shares = [np.bincount(y_tr[:, c], minlength=3) / len(y_tr) for c in range(2)]
    rows = [("the most common label", common), ("the agent's state (6.1) and shape", plain),
            ("the same and the gait's phase", phased)]
    rule = ("" if a.deadband is None else f", labelled by the direction of its change (keep within {a.deadband:g} rad)") \
        + ("" if a.joints is None else f", the ACM-R5 with {a.joints} joints")
    source = (f"{len(data)} episodes of a snake following the watching coach's labels{rule} ({sum(d['reached'] for d in data)} "
              "reached the target)" if a.run is None else
              f"the {len(data)} episodes of the training run `{a.run}` (coached and uncoached; its labels.npz)")
    lines = ["# Are the watching coach's labels a function of the agent's state? (train-coach)", "",
             f"Generated by `python bench/coach_labels.py{'' if a.run is None else ' --run ' + a.run}"
             f"{'' if a.deadband is None else f' --deadband {a.deadband:g}'}{'' if a.joints is None else f' --joints {a.joints}'}` "
             "(its docstring gives the "
             "protocol).",
             f"{source}; {len(y_tr)} pairs from {len(train)} episodes to fit, {len(y_te)} from {len(test)} held out.",
             f"Labels in the fitted pairs (decrease, keep, increase): amplitude {np.round(shares[0], 2).tolist()}, "
             f"offset {np.round(shares[1], 2).tolist()}.", "",
             "| predictor | held-out accuracy, amplitude | held-out accuracy, offset |", "|---|---|---|"]
    lines += [f"| {name} | {100 * acc[0]:.0f} % | {100 * acc[1]:.0f} % |" for name, acc in rows]
    changes = np.abs(np.concatenate([d["changes"] for d in data])) if "changes" in data[0] else None
    if changes is not None:  # the coach's change of the shape in a decision, which the label encodes
        q = np.quantile(changes, [0.5, 0.9], axis=0)
        lines += ["", f"The watching coach's change of the shape in one decision (the label's input), median / 90th percentile: "
                      f"amplitude {q[0, 0]:.4f} / {q[1, 0]:.4f} rad, offset {q[0, 1]:.4f} / {q[1, 1]:.4f} rad (an action's increment: "
                      "0.05 rad)."]
    out = Path(a.out)
    name = ("coach-labels" + ("" if a.deadband is None else f"-direction{a.deadband:g}")
            + ("" if a.joints is None else f"-joints{a.joints}") if a.run is None
            else f"coach-labels-{Path(a.run).name}")
    write_text_atomic(out / f"{name}.md", "\n".join(lines) + "\n")
    write_text_atomic(out / f"{name}.json", json.dumps({"episodes": len(data), "train_pairs": len(y_tr), "test_pairs": len(y_te),
                                                            "accuracy": {name: acc for name, acc in rows},
                                                            "label_shares": [s.tolist() for s in shares]}, indent=1))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
