"""The coach RL layer (issue 13): the shape-action environment, the coach as a driver and a
wrapper, and a short CCRL training run that writes its folder and resumes after an interruption."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pgm_snake.controllers import BayesianController, BayesianSettings, CoachController
from pgm_snake.loop import run_loop
from pgm_snake.rl import CoachWrapper, TrainConfig, make_nav_env, train
from pgm_snake.runs import OutputError, RunInterrupted
from robots.sim import ENV_ID, SnakeNavEnv
from robots.sim.simulation import SensorConfig, SnakeSim

SETTINGS = BayesianSettings(particles=60, seed=4, near="current", reflect=False, anchor="head")  # the coach's, for CenBC too


def test_the_shape_action_environment_passes_the_checker_and_applies_increments():
    made = gym.make(ENV_ID, robot="jaw-i", action_mode="shape", increment=0.05)
    check_env(made.unwrapped)
    env = made.unwrapped
    obs, _ = env.reset(seed=1)
    amp0 = env.shape[0]
    obs, *_ = env.step(np.array([2, 1]))  # amplitude up, offset kept
    assert env.shape == pytest.approx((min(amp0 + 0.05, env.max_amplitude), 0.0))
    assert obs[4] == pytest.approx(env.shape[0] / env.max_amplitude)
    with pytest.raises(ValueError, match="two indices"):
        env.step(np.array([3, 0]))
    with pytest.raises(TypeError, match="reset\\(robot, observation\\)"):
        env.set_driver(object())


def test_a_coached_episode_with_k_zero_reproduces_the_cenbc_controller():
    """The coach with k = 0 driving the environment, against CenBC in the closed loop: the same
    simulation seed, the same filter seed, the same shapes update for update."""
    seed = 11
    sim = SnakeSim("acm-r5", "train-1", seed=0, sensors=SensorConfig(sensing_radius=3.0))
    cenbc = BayesianController("cenbc", SETTINGS)
    run_loop(sim, cenbc, seconds=1.5, reset_seed=seed, stop_at_target=False)
    env = SnakeNavEnv(scene="train-1", action_mode="shape")
    coach = CoachController(0.0, SETTINGS)
    env.set_driver(coach)
    env.reset(seed=0, options={"sim_seed": seed})
    for _ in range(15):
        env.step(np.array([2, 0]))  # whatever the agent does, k = 0 ignores it
    a = np.array([s for _, s in cenbc.history])
    b = np.array([s for _, s in coach.history])
    assert len(a) == len(b) == 15 and coach.actions_taken == 15
    np.testing.assert_array_equal(a, b)
    coach.close()


@pytest.mark.parametrize("per_link, which", [(False, "defaults"), (True, "defaults"), (False, "controller"), (True, "controller")])
def test_a_coach_at_the_interaction_defaults_with_k_zero_is_the_controller_at_them(per_link, which):
    """``coach_settings="defaults"``: the coach's settings are the controllers' interaction
    defaults, its modulated walk reflected into the gait's range; ``"controller"``: those of the
    controller the coach is (CenBC's own sweep; DisBC's, the same as "defaults"). With k = 0 it
    drives the environment with CenBC's (per link: DisBC's) shapes at those settings, update for update."""
    from pgm_snake.controllers.bayesian import INTERACTION_DEFAULTS, interaction_defaults
    from pgm_snake.rl.training import coach_settings

    settings = coach_settings(TrainConfig(method="dcrl" if per_link else "ccrl", particles=60, seed=4, coach_settings=which))
    expected = interaction_defaults("disbc" if per_link else "cenbc") if which == "controller" else INTERACTION_DEFAULTS
    assert {k: getattr(settings, k) for k in expected} == expected and settings.reflect
    assert settings.sweep == (4 if which == "controller" and not per_link else 1)
    seed = 11
    sim = SnakeSim("acm-r5", "train-coach", seed=0, sensors=SensorConfig(sensing_radius=3.0))
    controller = BayesianController("disbc" if per_link else "cenbc", settings)
    run_loop(sim, controller, seconds=1.0, reset_seed=seed, stop_at_target=False)
    coach = CoachController(0.0, settings, per_link=per_link)
    if per_link:
        from robots.sim.links_env import SnakeLinksEnv

        env = SnakeLinksEnv(scene="train-coach")
        env.set_driver(coach)
        env.reset(seed=0, options={"sim_seed": seed})
        for _ in range(10):
            env.step({a: np.array([2, 0]) for a in env.agents})
    else:
        env = SnakeNavEnv(scene="train-coach", action_mode="shape")
        env.set_driver(coach)
        env.reset(seed=0, options={"sim_seed": seed})
        for _ in range(10):
            env.step(np.array([2, 0]))
    a = np.array([s for _, s in controller.history])
    b = np.array([s for _, s in coach.history])
    assert len(a) == len(b) == 10
    np.testing.assert_array_equal(a, b)
    particles = coach.filter.particles[..., 0]
    assert float(particles.max()) <= coach.gait.max_amplitude + 1e-6  # reflected into the gait's range
    coach.close()


def test_with_k_positive_the_agents_increments_move_the_coachs_shape():
    env = SnakeNavEnv(scene="train-1", action_mode="shape")
    shapes = {}
    for k in (0.0, 4.0):
        coach = CoachController(k, SETTINGS)
        env.set_driver(coach)
        env.reset(seed=0, options={"sim_seed": 3})
        for _ in range(10):
            env.step(np.array([1, 2]))  # offset up every decision
        shapes[k] = env.shape
        coach.close()
    assert shapes[4.0][1] > shapes[0.0][1] + 0.05  # the offset follows the agent's increments


def test_the_schedule_alternates_and_info_says_which():
    env = CoachWrapper(make_nav_env("jaw-i", "train-2", max_steps=3), schedule="alternate", settings=SETTINGS)
    seen = []
    for i in range(4):
        _, info = env.reset(seed=i)
        _, _, _, _, info2 = env.step(np.array([1, 1]))
        seen.append((info["coached"], info2["coached"]))
    assert seen == [(True, True), (False, False), (True, True), (False, False)]
    never = CoachWrapper(make_nav_env("jaw-i", "train-2", max_steps=3), schedule="never")
    assert never.coach is None and never.reset(seed=0)[1]["coached"] is False
    with pytest.raises(ValueError, match="schedule must be one of"):
        CoachWrapper(make_nav_env("jaw-i", "train-2"), schedule="sometimes")
    with pytest.raises(ValueError, match="action_mode='shape'"):
        CoachWrapper(SnakeNavEnv(robot="jaw-i"))
    env.close()


def small(**kw):
    base = dict(method="ccrl", robot="jaw-i", scene="train-2", episodes=6, eval_every=3, eval_seeds=2, eval_needed=2,
                eval_streak=1, max_steps=30, checkpoint_every=3, particles=40, stop_at_convergence=False)
    return TrainConfig(**{**base, **kw})


def test_a_short_ccrl_run_writes_its_folder(tmp_path):
    r = train(small(), tmp_path / "run")
    files = {p.name for p in (tmp_path / "run").iterdir()}
    assert {"config.json", "curve.csv", "evaluations.csv", "learning_curve.png", "metrics.json", "policy.zip"} <= files
    assert r.episodes == 6 and [row["coached"] for row in r.curve] == [1, 0, 1, 0, 1, 0]
    assert [e["episode"] for e in r.evaluations] == [3, 6]
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["episodes"] == 6 and m["coached_episodes"] == 3
    assert json.loads((tmp_path / "run" / "config.json").read_text())["complete"] is True
    with pytest.raises(OutputError, match="holds a finished training run"):  # nothing is overwritten by accident
        train(small(), tmp_path / "run")


def test_an_interrupted_run_resumes_where_it_stopped(tmp_path, monkeypatch):
    import pgm_snake.rl.training as tr

    real = tr.evaluate_policy
    calls = []

    def interrupt(*args, **kwargs):
        calls.append(1)
        raise RunInterrupted("SIGINT")

    monkeypatch.setattr(tr, "evaluate_policy", interrupt)
    first = train(small(), tmp_path / "run")
    assert first.interrupted and first.episodes == 3 and calls == [1]
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["complete"] is False and saved["status"] == "interrupted"
    monkeypatch.setattr(tr, "evaluate_policy", real)
    second = train(small(), tmp_path / "run")
    assert not second.interrupted and second.episodes == 6
    assert [row["episode"] for row in second.curve] == [1, 2, 3, 4, 5, 6]
    assert [row["coached"] for row in second.curve] == [1, 0, 1, 0, 1, 0]  # the schedule went on


def test_bad_training_configs_are_refused_by_name():
    with pytest.raises(ValueError, match="method must be one of"):
        TrainConfig(method="ppo")
    with pytest.raises(ValueError, match="MFRL trains without a coach"):
        TrainConfig(method="mfrl", schedule="always")
    with pytest.raises(ValueError, match="eval_needed"):
        TrainConfig(eval_seeds=3, eval_needed=5)
    with pytest.raises(ValueError, match="modulation"):
        TrainConfig(modulation=float("nan"))
    for bad in (1.5, -0.1, True, "0.9"):
        with pytest.raises(ValueError, match="gae_lambda"):
            TrainConfig(gae_lambda=bad)
    with pytest.raises(ValueError, match="normalize_advantage"):
        TrainConfig(normalize_advantage=1)
    with pytest.raises(ValueError, match="coach_settings must be one of"):
        TrainConfig(coach_settings="best")
    with pytest.raises(ValueError, match="MFRL has no coach"):
        TrainConfig(method="mfrl", coach_settings="defaults")


def test_the_agent_takes_the_update_settings_and_the_experiment_names_them():
    """TrainConfig's update settings reach SB3's A2C, and UPDATES' "stable" is what the
    convergence experiment's ``update="stable"`` trains with (an unknown one is refused)."""
    from pgm_snake.rl.experiment import UPDATES, convergence_experiment
    from pgm_snake.rl.training import _agent

    config = TrainConfig(method="mfrl", **UPDATES["stable"])
    model = _agent(config, make_nav_env("jaw-i", "train-2", max_steps=3))
    assert (model.n_steps, model.gae_lambda, model.normalize_advantage) == (16, 0.95, True)
    plain = _agent(TrainConfig(method="mfrl"), make_nav_env("jaw-i", "train-2", max_steps=3))
    assert (plain.n_steps, plain.gae_lambda, plain.normalize_advantage) == (5, 1.0, False)  # SB3's A2C defaults
    with pytest.raises(ValueError, match="update must be one of"):
        convergence_experiment(("mfrl",), seeds=1, update="ppo")


def test_the_train_command(tmp_path, capsys):
    from pgm_snake.cli import main

    out = tmp_path / "mfrl"
    code = main(["train", "--method", "mfrl", "--robot", "jaw-i", "--scene", "train-2", "--episodes", "2", "--max-steps", "10",
                 "--out", str(out), "--no-progress"])
    assert code == 0 and (out / "policy.zip").is_file()
    assert "mfrl on train-2, seed 0: 2 episodes, not converged" in capsys.readouterr().out
    stable = tmp_path / "stable"
    assert main(["train", "--method", "mfrl", "--robot", "jaw-i", "--scene", "train-2", "--episodes", "1", "--max-steps", "10",
                 "--update", "stable", "--out", str(stable), "--no-progress"]) == 0
    saved = json.loads((stable / "config.json").read_text())
    assert (saved["n_steps"], saved["gae_lambda"], saved["normalize_advantage"]) == (16, 0.95, True)
    capsys.readouterr()
    assert main(["train", "--method", "mfrl", "--schedule", "always", "--out", str(tmp_path / "x")]) == 2
    assert "MFRL never coaches" in capsys.readouterr().err
    assert main(["train", "--method", "mfrl", "--observe-coach", "--out", str(tmp_path / "y")]) == 2
    assert "observe_coach adds the coach's presence to the agent's state; MFRL has no coach" in capsys.readouterr().err
    assert main(["train", "--method", "ccrl", "--imitate", "all", "--out", str(tmp_path / "z")]) == 2
    assert "set imitation > 0" in capsys.readouterr().err
    dagger = tmp_path / "dagger"
    assert main(["train", "--method", "ccrl", "--robot", "jaw-i", "--scene", "train-2", "--episodes", "2", "--max-steps", "6",
                 "--particles", "30", "--imitation", "1", "--imitate", "all", "--out", str(dagger), "--no-progress"]) == 0
    assert json.loads((dagger / "config.json").read_text())["imitate"] == "all"
    assert json.loads((dagger / "metrics.json").read_text())["imitated_uncoached_steps"] > 0
    assert main(["train", "--method", "ccrl", "--imitation-batch", "8", "--out", str(tmp_path / "w")]) == 2
    assert "imitation_batch sizes the imitation term's minibatch; set imitation > 0" in capsys.readouterr().err
    aggregate = tmp_path / "aggregate"
    assert main(["train", "--method", "ccrl", "--robot", "jaw-i", "--scene", "train-2", "--episodes", "2", "--max-steps", "6",
                 "--particles", "30", "--imitation", "1", "--imitate", "all", "--imitation-batch", "8", "--out", str(aggregate),
                 "--no-progress"]) == 0
    assert json.loads((aggregate / "config.json").read_text())["imitation_batch"] == 8
    assert main(["train", "--method", "mfrl", "--label-deadband", "0.01", "--out", str(tmp_path / "v")]) == 2
    assert "label_deadband is the rule of the coach's labels; MFRL has no coach" in capsys.readouterr().err
    assert main(["train", "--method", "ccrl", "--imitation", "1", "--imitation-until", "convergence",
                 "--out", str(tmp_path / "u")]) == 2
    assert "set imitation > 0 and stop_at_convergence=False (--keep-going)" in capsys.readouterr().err


def test_a_trained_policy_runs_as_a_controller(tmp_path, capsys):
    from pgm_snake.cli import main
    from pgm_snake.controllers import ControllerError, make_controller

    folder = tmp_path / "agent"
    train(small(method="mfrl", episodes=2, eval_every=10), folder)
    c = make_controller("policy", policy=str(folder))
    sim = SnakeSim("jaw-i", "train-2", seed=0)
    stats = run_loop(sim, c, seconds=1.0, reset_seed=0, stop_at_target=False)
    assert stats.steps == 100 and c.decisions == 10  # one decision per 0.1 s, as in training
    assert main(["run", "--controller", "policy", "--policy", str(folder), "--robot", "jaw-i", "--scene", "train-2",
                 "--seconds", "1", "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    from pgm_snake.experiments import compare

    _, rows = compare(["policy"], scene="train-2", seeds=1, robot="jaw-i", seconds=1.0, progress=False, policy=str(folder))
    assert rows[0]["controller"] == "policy" and rows[0]["runs"] == 1
    # and on JAW-I through the bus emulator (hardware in the loop)
    assert main(["run", "--controller", "policy", "--policy", str(folder), "--robot", "jaw-i", "--emulate",
                 "--seconds", "1", "--out", str(tmp_path / "jaw"), "--no-progress"]) == 0
    assert "policy on JAW-I (emulator)" in capsys.readouterr().out
    with pytest.raises(ControllerError, match="policy needs policy=RUN_FOLDER"):
        make_controller("policy")
    with pytest.raises(ControllerError, match="no trained policy"):
        make_controller("policy", policy=str(tmp_path / "nowhere"))
    (tmp_path / "bad.zip").write_bytes(b"not a zip")
    with pytest.raises(ControllerError, match="is not a policy saved by pgm-snake train"):
        make_controller("policy", policy=str(tmp_path / "bad.zip"))


def test_a_short_dldc_run_shares_one_policy_over_the_links(tmp_path):
    from stable_baselines3 import A2C

    from pgm_snake.rl import LinksVecEnv
    from robots.sim.links_env import SnakeLinksEnv

    venv = LinksVecEnv(SnakeLinksEnv(robot="jaw-i", scene="train-2", max_steps=4))
    assert venv.num_envs == len(venv.env.possible_agents)
    obs = venv.reset()
    venv.step_async(np.ones((venv.num_envs, 2), dtype=int))
    obs, rewards, dones, infos = venv.step_wait()
    assert obs.shape == (venv.num_envs, 8) and rewards.shape == (venv.num_envs,) and not dones.any()
    r = train(small(method="dldc", episodes=3, eval_every=3, eval_seeds=1, eval_needed=1, max_steps=8), tmp_path / "dldc")
    assert r.episodes == 3 and [row["coached"] for row in r.curve] == [0, 0, 0] and len(r.evaluations) == 1
    model = A2C.load(tmp_path / "dldc" / "policy.zip")
    assert model.observation_space.shape == (8,)  # one policy, the link's state (7.1) and its own shape
    from pgm_snake.controllers import make_controller

    c = make_controller("policy", policy=str(tmp_path / "dldc"))  # a per-link policy runs as a controller too
    stats = run_loop(SnakeSim("jaw-i", "train-2", seed=0), c, seconds=0.5, reset_seed=0, stop_at_target=False)
    assert c.per_link and c.decisions == 5 and stats.rejected == 0


def test_reproduce_table_6_1_takes_the_training_options_only(capsys):
    from pgm_snake.cli import main

    assert main(["reproduce", "table-6.1", "--seconds", "5"]) == 2
    assert "table-6.1 trains agents" in capsys.readouterr().err
    for name, says in (("table-7.1", "trains agents"), ("table-7.2", "runs trained policies"), ("fig-7.7", "episodes per setting")):
        assert main(["reproduce", name, "--densities", "thesis"]) == 2
        assert f"{name} " in (err := capsys.readouterr().err) and says in err
        assert main(["reproduce", name, "--param", "weight_r=3"]) == 2
        assert f"{name} " in (err := capsys.readouterr().err) and says in err


def test_dcrls_coaches_with_k_zero_are_disbc_and_a_short_dcrl_run_alternates(tmp_path):
    from robots.sim.links_env import SnakeLinksEnv

    seed = 7
    sim = SnakeSim("acm-r5", "train-coach", seed=0, sensors=SensorConfig(sensing_radius=3.0))
    disbc = BayesianController("disbc", SETTINGS)
    run_loop(sim, disbc, seconds=1.0, reset_seed=seed, stop_at_target=False)
    env = SnakeLinksEnv(scene="train-coach")
    coaches = CoachController(0.0, SETTINGS, per_link=True)
    env.set_driver(coaches)
    env.reset(seed=0, options={"sim_seed": seed})
    for _ in range(10):
        env.step({a: np.array([2, 0]) for a in env.agents})
    np.testing.assert_array_equal(np.array([s for _, s in disbc.history]), np.array([s for _, s in coaches.history]))
    with pytest.raises(Exception, match="per joint"):
        coaches.set_action([0.1, 0.0])
    r = train(small(method="dcrl", episodes=4, eval_every=4, eval_seeds=1, eval_needed=1, max_steps=6), tmp_path / "dcrl")
    assert [row["coached"] for row in r.curve] == [1, 0, 1, 0]


def test_trained_policies_are_evaluated_on_another_scene(tmp_path):
    from pgm_snake.rl.experiment import evaluate_policies, routing_summary

    train(small(), tmp_path / "run")
    rows = evaluate_policies([tmp_path / "run"], "peg-array", 2, seconds=2.0)
    assert [r["eval_seed"] for r in rows] == [0, 1] and all(r["policy"] == str(tmp_path / "run") for r in rows)
    assert all(isinstance(r["success"], bool) and r["collisions"] >= 0 for r in rows)
    from robots.sim.env import MAX_AMPLITUDE, MIN_AMPLITUDE

    assert all(MIN_AMPLITUDE <= r["mean_amplitude"] <= MAX_AMPLITUDE for r in rows)  # what the policy commanded
    s = routing_summary(rows)
    assert s["runs"] == 2 and 0.0 <= s["success"] <= 1.0
    assert s["amplitude_mean"] == pytest.approx(np.mean([r["mean_amplitude"] for r in rows]))
    assert routing_summary([{**r, "mean_amplitude": None} for r in rows])["amplitude_mean"] is None  # older rows have none


@pytest.mark.parametrize("amplitude_action, narrower", [(0, True), (2, False)])
def test_the_routing_rows_record_the_amplitude_the_policy_commanded(tmp_path, monkeypatch, amplitude_action, narrower):
    """A policy that always lowers the amplitude (or always raises it) gives a run's mean
    commanded amplitude below (above) the start's."""
    from stable_baselines3 import A2C

    from pgm_snake.rl.experiment import evaluate_policies
    from robots.sim.env import START_AMPLITUDE

    train(small(), tmp_path / "run")
    monkeypatch.setattr(A2C, "predict", lambda self, state, deterministic=True: (np.array([amplitude_action, 1]), None))
    (row,) = evaluate_policies([tmp_path / "run"], "peg-array", 1, seconds=2.0)
    assert (row["mean_amplitude"] < START_AMPLITUDE - 0.2) if narrower else (row["mean_amplitude"] > START_AMPLITUDE + 0.1)


def test_coached_steps_report_the_realised_action_and_can_be_credited_with_it(tmp_path):
    from pgm_snake.rl.coach import realised_action

    env = CoachWrapper(make_nav_env("jaw-i", "train-2", 20), schedule="always", settings=BayesianSettings(particles=30))
    try:
        env.reset(seed=0)
        base = env.unwrapped
        before = np.asarray(base.shape, dtype=float)
        _, _, _, _, info = env.step(np.array([2, 1]))
        assert info["coached"]
        np.testing.assert_array_equal(info["realised_action"], realised_action(before, np.asarray(base.shape), base.increment))
    finally:
        env.close()
    r = train(small(credit="realised", episodes=2, eval_every=2, checkpoint_every=2), tmp_path / "run")
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert r.episodes == 2 and m["relabelled_steps"] > 0  # the coach's correction differs from the sampled action
    with pytest.raises(ValueError, match="credit='realised' relabels CCRL"):
        TrainConfig(method="mfrl", credit="realised")
    with pytest.raises(ValueError, match="credit must be one of"):
        TrainConfig(credit="coach")


def test_fig_7_7_times_training_on_snakes_of_several_sizes(tmp_path):
    from pgm_snake.rl.experiment import link_scaling_experiment

    md, js, png = link_scaling_experiment(methods=("dcrl",), joints=(6, 12), episodes=1, runs=tmp_path / "runs", out=tmp_path)
    data = json.loads(js.read_text())
    assert [r["joints"] for r in data["runs"]] == [6, 12] and all(r["seconds_per_episode"] > 0 for r in data["runs"])
    assert data["ratio_12_to_6"]["dcrl"]["ms_per_decision"] > 0 and png.stat().st_size > 0
    cfg = json.loads((tmp_path / "runs" / "dcrl-joints12-seed0" / "config.json").read_text())
    assert cfg["joints"] == 12
    with pytest.raises(ValueError, match="n_joints must be between"):
        TrainConfig(method="dcrl", joints=2)


def test_a_finished_coached_run_counts_only_while_the_coach_s_defaults_are_unchanged(monkeypatch):
    """A coached run is read back only if its coach would still be built the same way (the
    kinematic model's measured gains, the density parameters); an uncoached run does not care."""
    from dataclasses import asdict

    import pgm_snake.gait_calibration as gc
    from pgm_snake.rl.training import _same_config, coach_defaults

    for method in ("ccrl", "mfrl"):
        config = TrainConfig(method=method, scene="train-1", episodes=4, seed=0)
        saved = {"kind": "train", **asdict(config), "complete": True, "coach_defaults": coach_defaults(config)}
        assert _same_config(saved, config)
        monkeypatch.setitem(gc.MEASURED_GAINS, "acm-r5", {**gc.MEASURED_GAINS["acm-r5"], "speed_gain": 1.05})
        assert _same_config(saved, config) == (method == "mfrl")
        monkeypatch.undo()
    assert coach_defaults(TrainConfig(method="mfrl", scene="train-1")) is None


def test_the_agent_can_observe_whether_the_coach_is_there(tmp_path):
    """``observe_coach``: the state's last component is 1 in coached episodes and 0 in the others
    and in the evaluation; a policy trained so runs as a controller (uncoached, the flag 0)."""
    from pgm_snake.controllers import make_controller

    env = CoachWrapper(make_nav_env("jaw-i", "train-2", max_steps=3), schedule="alternate", settings=SETTINGS, observe_coach=True)
    plain = make_nav_env("jaw-i", "train-2", max_steps=3)
    assert env.observation_space.shape == (plain.observation_space.shape[0] + 1,)
    flags = []
    for i in range(4):
        obs, _ = env.reset(seed=i)
        obs2, *_ = env.step(np.array([1, 1]))
        assert env.observation_space.contains(obs) and env.observation_space.contains(obs2)
        flags.append((obs[-1], obs2[-1]))
    assert flags == [(1.0, 1.0), (0.0, 0.0), (1.0, 1.0), (0.0, 0.0)]
    env.close()
    with pytest.raises(ValueError, match="observe_coach"):
        TrainConfig(method="mfrl", observe_coach=True)
    folder = tmp_path / "flagged"
    r = train(small(observe_coach=True, episodes=2, eval_every=2), folder)
    assert r.episodes == 2 and len(r.evaluations) == 1
    c = make_controller("policy", policy=str(folder))
    assert c.coach_flag
    stats = run_loop(SnakeSim("jaw-i", "train-2", seed=0), c, seconds=0.5, reset_seed=0, stop_at_target=False)
    assert stats.steps == 50 and c.decisions == 5


def test_dcrl_s_links_can_observe_whether_the_coach_is_there(tmp_path):
    from pgm_snake.controllers import make_controller
    from pgm_snake.rl.links import LinksVecEnv
    from robots.sim.links_env import SnakeLinksEnv

    vec = LinksVecEnv(SnakeLinksEnv("jaw-i", "train-2", 4), coach=CoachController(1.0, SETTINGS, per_link=True),
                      schedule="alternate", observe_coach=True)
    vec.seed(0)
    first = vec.reset()
    assert first.shape == (vec.num_envs, vec.observation_space.shape[0]) and np.all(first[:, -1] == 1.0)
    for _ in range(4):  # the coached episode ends at its time limit; the next one is uncoached
        obs, _, done, _ = vec.step(np.ones((vec.num_envs, 2), dtype=np.int64))
    assert done.all() and np.all(obs[:, -1] == 0.0)
    vec.close()
    folder = tmp_path / "dcrl"
    train(small(method="dcrl", observe_coach=True, episodes=2, eval_every=2, eval_seeds=1, eval_needed=1, max_steps=6), folder)
    c = make_controller("policy", policy=str(folder))
    assert c.per_link and c.coach_flag
    stats = run_loop(SnakeSim("jaw-i", "train-2", seed=0), c, seconds=0.3, reset_seed=0, stop_at_target=False)
    assert stats.steps == 30 and c.decisions == 3


def test_the_imitation_step_raises_the_probability_of_the_coach_s_actions():
    """One imitation step (TrainConfig.imitation) makes the demonstrated actions more likely at
    their states, at random states and actions; bad positions are refused."""
    import torch

    from pgm_snake.rl.training import _agent, imitation_step

    rng = np.random.default_rng(11)
    model = _agent(TrainConfig(method="ccrl", learning_rate=1e-3), make_nav_env("jaw-i", "train-2", max_steps=3))
    buf = model.rollout_buffer
    buf.observations[:] = rng.normal(size=buf.observations.shape).astype(np.float32)
    demo = {i: rng.integers(0, 3, size=2) for i in (0, 2, 3)}

    def log_prob() -> float:
        where = sorted(demo)
        with torch.no_grad():
            _, lp, _ = model.policy.evaluate_actions(torch.as_tensor(buf.observations[where, 0]),
                                                     torch.as_tensor(np.stack([demo[i] for i in where]), dtype=torch.float32))
        return float(lp.mean())

    before = log_prob()
    loss = imitation_step(model, demo, 2.0)
    assert loss == pytest.approx(-2.0 * before, rel=1e-5)
    assert log_prob() > before
    with pytest.raises(ValueError, match="rollout buffer"):
        imitation_step(model, {buf.buffer_size: np.array([1, 1])}, 1.0)
    with pytest.raises(ValueError, match="at least one"):
        imitation_step(model, {}, 1.0)


def test_a_ccrl_run_with_imitation_imitates_its_coached_steps_only(tmp_path):
    from stable_baselines3 import A2C

    r = train(small(episodes=2, eval_every=2, checkpoint_every=2, imitation=1.0), tmp_path / "imitate")
    m = json.loads((tmp_path / "imitate" / "metrics.json").read_text())
    coached_steps = r.curve[0]["decisions"]  # episode 1 is coached, episode 2 is not
    assert 0 < m["imitated_steps"] <= coached_steps
    train(small(episodes=2, eval_every=2, checkpoint_every=2), tmp_path / "plain")
    assert json.loads((tmp_path / "plain" / "metrics.json").read_text())["imitated_steps"] == 0
    a, b = (A2C.load(tmp_path / d / "policy.zip").policy.state_dict() for d in ("imitate", "plain"))
    assert any(not np.allclose(a[k].numpy(), b[k].numpy()) for k in a)  # the same seed, another policy
    with pytest.raises(ValueError, match="MFRL has no coach"):
        TrainConfig(method="mfrl", imitation=1.0)
    with pytest.raises(ValueError, match="imitation must be"):
        TrainConfig(imitation=-1.0)


def test_dldc_trains_on_its_own_progress_reward(tmp_path):
    r = train(small(method="dldc", episodes=2, eval_every=2, eval_seeds=1, eval_needed=1, max_steps=8, reward="progress"),
              tmp_path / "dldc")
    assert r.episodes == 2 and json.loads((tmp_path / "dldc" / "config.json").read_text())["reward"] == "progress"
    with pytest.raises(ValueError, match="per-link methods"):
        TrainConfig(method="mfrl", reward="progress")
    with pytest.raises(ValueError, match="reward must be one of"):
        TrainConfig(method="dldc", reward="speed")


def test_training_leaves_no_logger_folders_in_the_temporary_directory(tmp_path, monkeypatch):
    import tempfile

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    train(small(method="mfrl", episodes=1, eval_every=1, eval_seeds=1, eval_needed=1, max_steps=5), tmp_path / "run")
    assert list(scratch.iterdir()) == []


def test_dcrl_s_links_report_their_coach_s_actions_and_imitate_them(tmp_path):
    """In a coached step every link's info holds what its own coach executed, on its action grid;
    DCRL with imitation imitates the coached steps of all links at once."""
    from pgm_snake.rl.coach import realised_action
    from pgm_snake.rl.links import CoachedLinksEnv
    from robots.sim.links_env import SnakeLinksEnv

    env = CoachedLinksEnv(SnakeLinksEnv("jaw-i", "train-2", 6), coach=CoachController(1.0, SETTINGS, per_link=True),
                          schedule="always")
    try:
        env.reset(seed=2)
        before = env.env.shape.copy()
        _, _, _, _, infos = env.step({a: np.array([2, 0]) for a in env.agents})
        for i, a in enumerate(env.possible_agents):
            assert infos[a]["coached"]
            np.testing.assert_array_equal(infos[a]["realised_action"], realised_action(before[i], env.env.shape[i], env.env.increment))
    finally:
        env.close()
    r = train(small(method="dcrl", episodes=2, eval_every=2, eval_seeds=1, eval_needed=1, max_steps=8, imitation=1.0),
              tmp_path / "dcrl")
    m = json.loads((tmp_path / "dcrl" / "metrics.json").read_text())
    assert r.episodes == 2 and 0 < m["imitated_steps"] <= r.curve[0]["decisions"]


def test_the_experiments_hand_each_method_only_the_settings_that_apply_to_it(monkeypatch, tmp_path):
    """The convergence and routing experiments pass the imitation weight to the coached methods
    and the per-link reward to the per-link methods only, and name the runs after them."""
    from pgm_snake.rl import experiment as rx

    seen = []

    def fake(job):
        seen.append(job)
        return {"method": job[0], "seed": job[1], "modulation": job[2], "error": "not trained in this test"}

    monkeypatch.setattr(rx, "_one", fake)
    with pytest.raises(RuntimeError, match="not trained in this test"):
        rx.routing_experiment((("ccrl", 1.0), ("mfrl", 1.0), ("dldc", 1.0)), training_seeds=1, runs=tmp_path, out=tmp_path,
                              imitation=2.0, reward="progress", echo=False)
    options = {job[0]: job[4] for job in seen}
    assert options["ccrl"]["imitation"] == 2.0 and options["ccrl"]["reward"] == "route"
    assert options["mfrl"]["imitation"] == 0.0 and options["mfrl"]["reward"] == "route"
    assert options["dldc"]["imitation"] == 0.0 and options["dldc"]["reward"] == "progress"
    assert rx.applicable("ccrl", {"coach_settings": "defaults"})["coach_settings"] == "defaults"
    assert rx.applicable("mfrl", {"coach_settings": "defaults"})["coach_settings"] == "plain"
    assert rx._tags({"coach_settings": "defaults"}) == "-coachdefaults"
    assert rx._tags({"imitation": 2.0, "reward": "progress"}) == "-imitation2-progress"
    assert rx._tags({}) == rx._tags(rx.PROTOCOL) == ""  # the protocol's own runs keep their names


@pytest.mark.parametrize("per_link", [False, True])
def test_recentring_the_coach_moves_its_estimate_and_keeps_its_spread(per_link):
    """recentre translates the particles: the coach's estimate becomes the given shape, at a
    random shape and a random moment of an episode, and the particles' spread is unchanged."""
    from pgm_snake.controllers.base import clamp_shape

    rng = np.random.default_rng(11)
    sim = SnakeSim("jaw-i", "train-2", seed=3, sensors=SensorConfig(sensing_radius=3.0))
    coach = CoachController(1.0, SETTINGS, per_link=per_link)
    obs = sim.observe()
    coach.reset(sim, obs)
    with pytest.raises(Exception, match="a shape is"):
        coach.recentre([0.1, 0.2, 0.3])
    for _ in range(int(rng.integers(5, 40))):
        sim.command(coach.act(obs))
        sim.advance()
        obs = sim.observe()
    x = coach.filter.particles.clone()
    target = np.column_stack([rng.uniform(0.2, 0.8, 6), rng.uniform(-0.4, 0.4, 6)])
    coach.recentre(target)
    axis = 1 if per_link else 0  # the particles: [N, joints, 2] jointly, [joints, N, 2] per link
    w = np.exp(coach.filter.log_weights.numpy())
    x_new = coach.filter.particles.numpy()
    mean = np.einsum("ln,lnd->ld", w, x_new) if per_link else np.einsum("n,nld->ld", w, x_new)
    np.testing.assert_allclose(mean, target, atol=1e-5)  # the filter's own estimate, from its particles
    np.testing.assert_allclose(coach.shape, clamp_shape(target, coach.gait, coach.limits))  # what it commands
    np.testing.assert_allclose(x_new.std(axis), x.numpy().std(axis), atol=1e-5)
    coach.recentre((0.5, -0.1))  # one whole-body shape for every joint
    np.testing.assert_allclose(coach.shape, clamp_shape(np.tile([0.5, -0.1], (6, 1)), coach.gait, coach.limits))
    coach.close()


def test_a_watching_coach_labels_the_uncoached_steps_and_changes_nothing_else():
    """With shadow=True an uncoached step's info holds the action toward the watching coach's
    estimate after the step, from the shape executed before it; the episode itself (the joints'
    commands) is the one without the watcher; coached steps report what the coach executed."""
    from pgm_snake.rl.coach import suggested_action

    def episode(shadow):
        env = CoachWrapper(make_nav_env("jaw-i", "train-2", max_steps=12), schedule="alternate", settings=SETTINGS, shadow=shadow)
        env.episodes = 1  # an uncoached episode first
        env.reset(seed=8)
        infos, labels = [], []
        for i in range(12):
            before = np.asarray(env.unwrapped.shape, dtype=float)
            _, _, term, trunc, info = env.step(np.array([i % 3, (i + 1) % 3]))
            infos.append(info)
            if shadow:
                labels.append(suggested_action(before, env.watcher.shape, env.unwrapped.increment))
            if term or trunc:
                break
        commands = np.array(env.unwrapped.sim.trajectory.commands)
        env.reset(seed=9)  # the coached episode after it
        _, _, _, _, coached = env.step(np.array([2, 2]))
        env.close()
        return commands, infos, labels, coached

    plain, plain_infos, _, _ = episode(False)
    watched, infos, labels, coached = episode(True)
    np.testing.assert_array_equal(watched, plain)
    assert all("suggested_action" not in i for i in plain_infos)
    for info, label in zip(infos, labels, strict=True):
        assert not info["coached"]
        np.testing.assert_array_equal(info["suggested_action"], label)
    assert len({tuple(i["suggested_action"]) for i in infos}) > 1  # the labels are not one constant
    assert coached["coached"] and "realised_action" in coached and "suggested_action" not in coached
    with pytest.raises(ValueError, match="there is no coach"):
        CoachWrapper(make_nav_env("jaw-i", "train-2"), schedule="never", shadow=True)


def test_the_watching_coach_s_labels_steer_to_the_target():
    """A snake that takes at each step the watching coach's label of the step before reaches
    train-coach's target, where holding the start shape does not: the labels carry the coach's skill."""
    env = CoachWrapper(make_nav_env("acm-r5", "train-coach", max_steps=150), schedule="alternate",
                       settings=BayesianSettings(particles=100, seed=0), shadow=True)
    try:
        reached = {}
        for follow in (False, True):
            env.episodes = 1  # uncoached: the agent's shape is executed, the coach only watches
            env.reset(seed=100_000)
            action, done = np.array([1, 1]), False
            while not done:
                _, _, term, trunc, info = env.step(action)
                action = info["suggested_action"] if follow else np.array([1, 1])
                done = term or trunc
            reached[follow] = info["reached"]
    finally:
        env.close()
    assert reached == {False: False, True: True}


def test_a_run_that_imitates_all_steps_learns_from_the_uncoached_ones_too(tmp_path):
    r = train(small(episodes=2, eval_every=2, checkpoint_every=2, imitation=1.0, imitate="all"), tmp_path / "dagger")
    m = json.loads((tmp_path / "dagger" / "metrics.json").read_text())
    coached, uncoached = r.curve[0]["decisions"], r.curve[1]["decisions"]
    # every step is imitated at the end of its rollout; the run stops inside its last one (5 steps)
    assert uncoached - 5 <= m["imitated_uncoached_steps"] <= uncoached and m["imitated_uncoached_steps"] > 0
    assert m["imitated_steps"] - m["imitated_uncoached_steps"] == coached
    with pytest.raises(ValueError, match="set imitation > 0"):
        TrainConfig(imitate="all")
    with pytest.raises(ValueError, match="imitate must be one of"):
        TrainConfig(imitation=1.0, imitate="some")
    r = train(small(method="dcrl", episodes=2, eval_every=2, eval_seeds=1, eval_needed=1, max_steps=8, imitation=1.0,
                    imitate="all"), tmp_path / "dcrl")
    m = json.loads((tmp_path / "dcrl" / "metrics.json").read_text())
    assert 0 < m["imitated_uncoached_steps"] <= r.curve[1]["decisions"]


def test_each_link_s_watching_coach_labels_its_own_link():
    from pgm_snake.rl.coach import suggested_action
    from pgm_snake.rl.links import CoachedLinksEnv
    from robots.sim.links_env import SnakeLinksEnv

    env = CoachedLinksEnv(SnakeLinksEnv("jaw-i", "train-2", 6), coach=CoachController(1.0, SETTINGS, per_link=True),
                          schedule="alternate", shadow=True)
    try:
        env.episodes = 1
        env.reset(seed=2)
        for _ in range(3):
            before = env.env.shape.copy()
            _, _, _, _, infos = env.step({a: np.array([2, 0]) for a in env.agents})
            shape = np.asarray(env.watcher.shape).reshape(-1, 2)
            for i, a in enumerate(env.possible_agents):
                assert not infos[a]["coached"]
                np.testing.assert_array_equal(infos[a]["suggested_action"], suggested_action(before[i], shape[i], env.env.increment))
    finally:
        env.close()


def test_the_experiments_refuse_unknown_settings():
    from pgm_snake.rl import experiment as rx

    with pytest.raises(ValueError, match="unknown training settings"):
        rx.convergence_experiment(("mfrl",), seeds=1, imitaton=1.0)
    assert rx.applicable("dldc", {"imitation": 1.0, "imitate": "all", "reward": "progress"}) == {
        **rx.PROTOCOL, "reward": "progress"}


def test_fig_7_7_s_episodes_side_is_the_ratio_of_the_two_sizes_medians(monkeypatch, tmp_path):
    from pgm_snake.rl import experiment as rx

    asked = []

    def fake(methods, seeds, modulation, jobs, runs, out, echo, **settings):
        asked.append(settings)
        n = settings["joints"]
        js = tmp_path / f"conv-{n}.json"
        js.write_text(json.dumps({"summary": [{"method": "dcrl", "runs": 10, "converged": 9, "median": 20.0 * (n - 3),
                                               "q25": 10.0, "q75": 90.0}]}))
        return [tmp_path / f"conv-{n}.md", js]

    monkeypatch.setattr(rx, "convergence_experiment", fake)
    md, js = rx.link_episodes_experiment((5, 11), seeds=10, runs=tmp_path, out=tmp_path, imitation=1.0, imitate="all")
    assert [a["joints"] for a in asked] == [5, 11] and all(a["imitate"] == "all" for a in asked)
    assert json.loads(js.read_text())["ratio"]["dcrl"] == pytest.approx(160 / 40)
    assert md.name == "fig-7.7-episodes-imitation1-dagger.md" and "| DCRL | 12 | 9/10 | 160 [10, 90] |" in md.read_text()


def test_keep_going_trains_every_method_the_whole_budget(tmp_path, monkeypatch):
    """keep_going applies to every method, names its folders and files, and reaches TrainConfig."""
    from pgm_snake.rl import experiment as rx

    seen = []

    def fake(config, folder):
        seen.append((config, Path(folder)))
        raise RuntimeError("not trained in this test")

    monkeypatch.setattr(rx, "train", fake)
    for method in ("mfrl", "ccrl"):
        r = rx._one((method, 0, 1.0, str(tmp_path), {"keep_going": True, "imitation": 1.0}))
        assert "not trained in this test" in r["error"]
    (mfrl, mfolder), (ccrl, cfolder) = seen
    assert not mfrl.stop_at_convergence and not ccrl.stop_at_convergence
    assert mfolder.name == "mfrl-k1-wholebudget-seed0" and cfolder.name == "ccrl-k1-imitation1-wholebudget-seed0"
    assert rx._one(("mfrl", 0, 1.0, str(tmp_path), {}))["error"] and seen[-1][0].stop_at_convergence
    assert "whole budget" in rx._describe({"keep_going": True})


def test_the_imitation_term_stops_at_convergence_when_asked(tmp_path, monkeypatch):
    """imitation_until="convergence": the steps after the check that completes the streak are not
    imitated (every check passes here, so the run converges at its first, after episode 2); the
    run trains on to its budget."""
    import pgm_snake.rl.training as tr

    monkeypatch.setattr(tr, "evaluate_policy", lambda model, config, env=None: config.eval_seeds)
    kw = dict(episodes=4, eval_every=2, checkpoint_every=2, max_steps=12, imitation=1.0, imitate="all")
    until = train(small(**kw, imitation_until="convergence"), tmp_path / "until")
    end = train(small(**kw), tmp_path / "end")
    m_until = json.loads((tmp_path / "until" / "metrics.json").read_text())
    m_end = json.loads((tmp_path / "end" / "metrics.json").read_text())
    assert until.converged_at == end.converged_at == 2 and until.episodes == end.episodes == 4
    first_two = sum(r["decisions"] for r in until.curve[:2])
    assert 0 < m_until["imitated_steps"] <= first_two < m_end["imitated_steps"]
    for bad, match in (({"imitation_until": "never"}, "imitation_until must be one of"),
                       ({"imitation_until": "convergence", "imitation": 0.0, "imitate": "coached"}, "set imitation > 0"),
                       ({"imitation_until": "convergence", "stop_at_convergence": True}, "stop_at_convergence=False")):
        with pytest.raises(ValueError, match=match):
            small(**{**kw, **bad})


def test_the_whole_body_state_frame_trains_runs_as_a_controller_and_names_its_runs(tmp_path, capsys):
    """``--state-frame body``: the training environment, the saved config and the policy run as a
    controller all measure the state (6.1) from the whole body; the per-link methods refuse it."""
    from pgm_snake.cli import main
    from pgm_snake.controllers import make_controller
    from pgm_snake.rl import experiment as rx
    from robots.sim.env import MAX_AMPLITUDE, MAX_OFFSET, MAX_RANGE, shape_observation

    folder = tmp_path / "body"
    assert main(["train", "--method", "mfrl", "--robot", "jaw-i", "--scene", "train-2", "--episodes", "1", "--max-steps", "5",
                 "--state-frame", "body", "--out", str(folder), "--no-progress"]) == 0
    assert json.loads((folder / "config.json").read_text())["state_frame"] == "body"
    c = make_controller("policy", policy=str(folder))
    seen = []

    class Recorder:  # the trained model's interface, recording what the controller hands it
        observation_space, action_space = c.model.observation_space, c.model.action_space

        def predict(self, state, deterministic=True):
            seen.append(np.array(state))
            return np.array([1, 1]), None

    sim = SnakeSim("jaw-i", "train-2", seed=0)
    obs = sim.reset(seed=0)
    c.reset(sim, obs)
    c.model = Recorder()
    c.update(obs)
    shape = (float(c.shape[:, 0].mean()), float(c.shape[:, 1].mean()))
    body = shape_observation(obs, shape, MAX_RANGE, MAX_AMPLITUDE, MAX_OFFSET, "body")
    np.testing.assert_array_equal(seen[0], body)
    assert not np.array_equal(body, shape_observation(obs, shape, MAX_RANGE, MAX_AMPLITUDE, MAX_OFFSET, "head"))
    with pytest.raises(ValueError, match="state_frame must be one of"):
        TrainConfig(state_frame="tail")
    with pytest.raises(ValueError, match="DCRL's state \\(7.1\\) is each link's"):
        TrainConfig(method="dcrl", state_frame="body")
    assert rx.applicable("ccrl", {"state_frame": "body"})["state_frame"] == "body"
    assert rx.applicable("mfrl", {"state_frame": "body"})["state_frame"] == "body"
    assert rx.applicable("dcrl", {"state_frame": "body"})["state_frame"] == "head"
    assert rx._tags({"state_frame": "body"}) == "-bodyframe"
    from pgm_snake.controllers import ControllerError

    config = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps({**config, "state_frame": "tail"}))
    with pytest.raises(ControllerError, match="unknown state frame 'tail'"):
        make_controller("policy", policy=str(folder))
    capsys.readouterr()
    assert main(["train", "--method", "dldc", "--state-frame", "body", "--out", str(tmp_path / "x")]) == 2
    assert "DLDC's state (7.1) is each link's" in capsys.readouterr().err
