"""The per-link environment with its coaches as a PettingZoo parallel environment
(:class:`pgm_snake.rl.links.CoachedLinksEnv`, tested everywhere) and its training with Ray RLlib's
APPO (:mod:`pgm_snake.rl.rllib`, tested where the ``rllib`` extra is installed: RLlib training
stays out of CI, whose ``dev`` extra does not install it)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from pgm_snake.controllers import BayesianSettings, CoachController
from pgm_snake.rl.links import CoachedLinksEnv
from pgm_snake.rl.rllib import rllib_available
from pgm_snake.rl.training import TrainConfig
from robots.sim.links_env import SnakeLinksEnv

SETTINGS = BayesianSettings(particles=20, seed=0)


def links(max_steps: int = 4) -> SnakeLinksEnv:
    return SnakeLinksEnv("jaw-i", "train-2", max_steps)


def test_the_coached_links_env_passes_pettingzoo_s_parallel_api_test():
    parallel_api_test(CoachedLinksEnv(links()), num_cycles=6)
    coached = CoachedLinksEnv(links(), CoachController(1.0, SETTINGS, per_link=True), "alternate", observe_coach=True)
    parallel_api_test(coached, num_cycles=6)
    coached.close()


def test_the_coached_links_env_coaches_by_schedule_and_says_so():
    coach = CoachController(1.0, SETTINGS, per_link=True)
    env = CoachedLinksEnv(links(), coach, "alternate", observe_coach=True)
    seen = []
    for episode in range(3):
        obs, infos = env.reset(seed=episode)
        flag = {float(o[-1]) for o in obs.values()}
        seen.append((infos["link_0"]["coached"], flag))
        assert env.env.driver is (coach if episode % 2 == 0 else None)
        obs, _, _, _, infos = env.step({a: np.array([1, 1]) for a in env.agents})
        assert all(i["coached"] == (episode % 2 == 0) for i in infos.values())
    assert seen == [(True, {1.0}), (False, {0.0}), (True, {1.0})]
    assert env.observation_space("link_0").shape == (env.env.observation_space("link_0").shape[0] + 1,)
    env.close()
    plain = CoachedLinksEnv(links(), None, "alternate")  # no coach: never coached
    assert plain.reset(seed=0)[1]["link_0"]["coached"] is False
    with pytest.raises(ValueError, match="schedule must be one of"):
        CoachedLinksEnv(links(), None, "sometimes")


def test_the_train_command_refuses_rllib_for_the_whole_body_methods_and_names_the_missing_extra(tmp_path, capsys):
    from pgm_snake.cli import main

    assert main(["train", "--engine", "rllib", "--method", "ccrl", "--out", str(tmp_path / "a")]) == 2
    assert "--engine rllib trains the per-link methods (dcrl, dldc), not ccrl" in capsys.readouterr().err
    if rllib_available() is not None:
        assert main(["train", "--engine", "rllib", "--method", "dldc", "--out", str(tmp_path / "b")]) == 2
        assert "pip install 'pgm-snake[rllib]'" in capsys.readouterr().err


needs_rllib = pytest.mark.skipif(rllib_available() is not None, reason="the rllib extra is not installed (pgm-snake[rllib])")


@needs_rllib
def test_rllib_config_maps_every_link_to_one_policy_and_refuses_bad_input():
    from pgm_snake.rl.rllib import POLICY, rllib_config

    cfg = rllib_config(TrainConfig(method="dldc", robot="jaw-i", scene="train-2", hidden=32, learning_rate=3e-4, entropy=0.02))
    assert cfg.policies.keys() == {POLICY} and cfg.policy_mapping_fn("link_3") == POLICY
    assert (cfg.lr, cfg.entropy_coeff) == (3e-4, 0.02)
    with pytest.raises(ValueError, match="per-link methods"):
        rllib_config(TrainConfig(method="ccrl"))
    with pytest.raises(ValueError, match="env_runners"):
        rllib_config(TrainConfig(method="dldc"), env_runners=-1)


@needs_rllib
@pytest.mark.filterwarnings("ignore:.*Overriding environment rllib-multi-agent-env:UserWarning")  # RLlib's own, on a second build
def test_a_short_rllib_run_writes_its_folder_and_resumes_from_its_checkpoint(tmp_path):
    from pgm_snake.rl.rllib import CHECKPOINT, train_rllib

    config = TrainConfig(method="dcrl", robot="jaw-i", scene="train-2", max_steps=8, particles=20, hidden=16)
    out = tmp_path / "dcrl"
    r = train_rllib(config, out, iterations=2, checkpoint_every=1)
    assert r.iterations == 2 and r.episodes > 0 and r.env_steps > 0 and not r.interrupted
    checks = list(csv.DictReader((out / "evaluations.csv").read_text().splitlines()))
    assert len(checks) == 2 and all(0 <= int(c["successes"]) <= int(c["of"]) == config.eval_seeds for c in checks)
    for name in ("config.json", "curve.csv", "learning_curve.png", "metrics.json", "state.json", "evaluations.csv"):
        assert (out / name).is_file(), name
    assert (out / CHECKPOINT).is_dir()
    assert json.loads((out / "config.json").read_text())["complete"] is True
    # an interrupted run: one iteration done, the checkpoint kept; the same call goes on from it
    saved = json.loads((out / "config.json").read_text())
    (out / "config.json").write_text(json.dumps({**saved, "complete": False}))
    state = json.loads((out / "state.json").read_text())
    state["iterations"], state["curve"], state["evaluations"] = 1, state["curve"][:1], state["evaluations"][:1]
    (out / "state.json").write_text(json.dumps(state))
    again = train_rllib(config, out, iterations=2, checkpoint_every=1)
    rows = list(csv.DictReader((out / "curve.csv").read_text().splitlines()))
    assert again.iterations == 2 and [int(r["iteration"]) for r in rows] == [1, 2]
    assert len(list(csv.DictReader((out / "evaluations.csv").read_text().splitlines()))) == 2


@needs_rllib
@pytest.mark.filterwarnings("ignore:.*Overriding environment rllib-multi-agent-env:UserWarning")
def test_an_rllib_trained_link_policy_runs_as_a_controller(tmp_path):
    from pgm_snake.controllers import make_controller
    from pgm_snake.loop import run_loop
    from pgm_snake.rl.rllib import train_rllib
    from robots.sim.simulation import SnakeSim

    folder = tmp_path / "dldc"
    train_rllib(TrainConfig(method="dldc", robot="jaw-i", scene="train-2", max_steps=8, hidden=16), folder, iterations=1,
                checks=False)
    assert not (folder / "evaluations.csv").exists()
    c = make_controller("policy", policy=str(folder))
    assert c.per_link
    states = np.zeros((3, 8), dtype=np.float32)
    actions, _ = c.model.predict(states, deterministic=True)
    assert actions.shape == (3, 2) and set(np.unique(actions)) <= {0, 1, 2}
    with SnakeSim("jaw-i", "train-2", seed=0) as sim:
        stats = run_loop(sim, c, seconds=1.0, reset_seed=0, stop_at_target=False)
    assert stats.steps > 0 and c.decisions >= 5 and np.isfinite(c.shape).all()
