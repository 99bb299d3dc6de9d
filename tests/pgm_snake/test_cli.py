import json
import math

import pytest

from pgm_snake.cli import main


def test_verify_prints_the_table_and_writes_files(tmp_path, capsys):
    md, js = tmp_path / "out" / "d.md", tmp_path / "d.json"
    assert main(["verify", "--model", "cenbc", "--markdown", str(md), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "(3.2a)" in out and "checks" in out
    assert md.read_text().startswith("# The thesis's Markov properties")
    rows = json.loads(js.read_text())
    assert {r["model"] for r in rows} == {"cenbc"} and all("witness" in r for r in rows)


def test_verify_failing_only(capsys):
    assert main(["verify", "--model", "cenbc", "--reading", "derivation", "--failing"]) == 0
    out = capsys.readouterr().out
    assert "(3.2a)" not in out and "(3.10)" in out and "X[1] -> Q[1]" in out
    assert "5 checks, 4 hold, 1 fail." in out


def test_check_exit_codes_and_errors(capsys):
    assert main(["check", "cenbc", "p(X[t+1] | X[0:t]) = p(X[t+1] | X[t])"]) == 0
    assert "holds for t = 1..6" in capsys.readouterr().out
    assert main(["check", "cenbc", "X[t+1] _||_ Q[t]", "--times", "2:3"]) == 1
    assert "fails for t = 2..3" in capsys.readouterr().out
    assert main(["check", "cenbc", "X[t+1] _||_ "]) == 2
    assert "position" in capsys.readouterr().err
    assert main(["check", "cenbc", "Y[t] _||_ X[t]"]) == 2
    assert "no variable 'Y'" in capsys.readouterr().err


def test_bad_arguments_are_rejected(capsys):
    with pytest.raises(SystemExit):
        main(["check", "nomodel", "a _||_ b"])
    assert "invalid choice" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["check", "cenbc", "a _||_ b", "--times", "5:2"])
    assert "first <= last" in capsys.readouterr().err


def test_models_lists_every_model(capsys):
    assert main(["models"]) == 0
    assert "disbc-link" in capsys.readouterr().out


@pytest.mark.parametrize("command", ["verify", "check", "models", "simulate", "run", "compare", "reproduce", "emulate",
                                     "calibrate"])
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    assert "usage: pgm-snake " + command in capsys.readouterr().out


def test_run_writes_a_complete_folder_and_prints_a_summary(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--controller", "decbc", "--scene", "open", "--particles", "50", "--seconds", "2",
                 "--param", "sigma_a=0.3", "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "decbc on open" in text and "rejected commands 0" in text
    config = json.loads((out / "config.json").read_text())
    assert config["complete"] is True and config["particles"] == 50 and config["params"]["sigma_a"] == 0.3
    assert any("(4.9)" in c for c in config["checked_claims"])
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["steps"] == 200 and metrics["rejected"] == 0
    assert {"top_view.png", "joints.png", "shape.png", "trajectory.npz"} <= {p.name for p in out.iterdir()}


def test_run_fused_cenbc_records_the_setting(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--controller", "cenbc", "--scene", "open", "--particles", "100", "--seconds", "1", "--fused",
                 "--out", str(out), "--no-progress"]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["settings"]["fused"] is True and config["complete"] is True
    assert main(["run", "--controller", "disbc", "--fused", "--no-progress", "--out", str(tmp_path / "x")]) == 2
    assert "disbc has no fused step" in capsys.readouterr().err


def test_run_and_compare_take_the_shared_amplitude_where_it_has_a_form(tmp_path, capsys):
    """--shared-amplitude reaches CenBC and DecBC (recorded in config.json and in compare's specs),
    not BF, PFC or DisBC; a run asking DisBC for it is refused in one line."""
    out = tmp_path / "run"
    assert main(["run", "--controller", "cenbc", "--scene", "open", "--particles", "40", "--seconds", "1",
                 "--shared-amplitude", "--attraction-point", "centroid", "--param", "reach_a=0.5", "--out", str(out),
                 "--no-progress"]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["settings"]["shared_amplitude"] is True and config["params"]["reach_a"] == 0.5
    assert config["settings"]["attraction_point"] == "centroid"
    for flag in (["--shared-amplitude"], ["--attraction-point", "centroid"]):
        assert main(["run", "--controller", "disbc", *flag, "--no-progress", "--out", str(tmp_path / "x")]) == 2
        assert "DisBC filters each link apart" in capsys.readouterr().err
    cmp = tmp_path / "cmp"
    assert main(["compare", "--controllers", "pfc,cenbc,disbc", "--scene", "open", "--seeds", "1", "--seconds", "1",
                 "--particles", "30", "--shared-amplitude", "--out", str(cmp), "--no-progress"]) == 0
    specs = [r["spec"] for r in (json.loads(p.read_text()) for p in sorted((cmp / "runs").glob("*.json")))]
    assert {s["controller"]: s["settings"].get("shared_amplitude") for s in specs} == {"pfc": None, "cenbc": True, "disbc": None}


def test_run_and_compare_take_the_follow_prediction_for_the_head_filters(tmp_path, capsys):
    """--follow reaches PFC (config.json, compare's specs), not CenBC; a run asking CenBC for it is refused."""
    out = tmp_path / "run"
    assert main(["run", "--controller", "pfc", "--scene", "open", "--particles", "40", "--seconds", "1", "--follow",
                 "--out", str(out), "--no-progress"]) == 0
    assert json.loads((out / "config.json").read_text())["settings"]["follow"] is True
    assert main(["run", "--controller", "cenbc", "--follow", "--no-progress", "--out", str(tmp_path / "x")]) == 2
    assert "follow" in capsys.readouterr().err
    cmp = tmp_path / "cmp"
    assert main(["compare", "--controllers", "pfc,cenbc", "--scene", "open", "--seeds", "1", "--seconds", "1",
                 "--particles", "30", "--follow", "--out", str(cmp), "--no-progress"]) == 0
    specs = [r["spec"] for r in (json.loads(p.read_text()) for p in sorted((cmp / "runs").glob("*.json")))]
    assert {s["controller"]: s["settings"].get("follow") for s in specs} == {"pfc": True, "cenbc": None}


def test_run_and_compare_take_disbc_s_target_prediction(tmp_path):
    """--target-prediction reaches DisBC's settings in run's config.json and compare's specs."""
    out = tmp_path / "run"
    assert main(["run", "--controller", "disbc", "--scene", "open", "--particles", "20", "--seconds", "1",
                 "--target-prediction", "anchored", "--out", str(out), "--no-progress"]) == 0
    assert json.loads((out / "config.json").read_text())["settings"]["target_prediction"] == "anchored"
    cmp = tmp_path / "cmp"
    assert main(["compare", "--controllers", "disbc,cenbc", "--scene", "open", "--seeds", "1", "--seconds", "1",
                 "--particles", "20", "--target-prediction", "anchored", "--out", str(cmp), "--no-progress"]) == 0
    specs = [r["spec"] for r in (json.loads(p.read_text()) for p in sorted((cmp / "runs").glob("*.json")))]
    assert {s["settings"].get("target_prediction") for s in specs} == {"anchored"}


@pytest.mark.parametrize("argv, message", [
    (["run", "--param", "reach_a=-1"], "reach_a"),
    (["run", "--controller", "decbx"], "did you mean 'decbc'"),
    (["run", "--particles", "0"], "positive"),
    (["run", "--seconds", "nan"], "positive"),
    (["run", "--robot", "asimo"], "invalid choice"),
    (["run", "--param", "sigma_z=1"], "unknown density parameter"),
    (["run", "--param", "sigma_a=-1"], "positive"),
    (["compare", "--controllers", "bf,,xyz"], "unknown controller 'xyz'"),
    (["compare", "--param", "sigma_z=1"], "unknown density parameter"),
    (["compare", "--param", "weight_r=-1"], "weight_r"),
    (["reproduce", "table-9.9"], "invalid choice"),
])
def test_run_and_compare_reject_bad_arguments(argv, message, capsys):
    with pytest.raises(SystemExit):
        main(argv)
    assert message in capsys.readouterr().err


def test_unknown_scene_and_controller_errors_are_one_line(capsys):
    assert main(["run", "--scene", "moon", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "unknown scene 'moon'" in err and "Traceback" not in err
    assert main(["run", "--controller", "serpenoid", "--particles", "5", "--no-progress"]) == 2
    assert "no particles" in capsys.readouterr().err


def test_compare_prints_and_saves_a_table(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--controllers", "serpenoid,cenbc", "--scene", "open", "--seeds", "2", "--seconds", "2",
                 "--particles", "30", "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "serpenoid" in text and "cenbc" in text and "collisions" in text
    summary = json.loads((out / "summary.json").read_text())
    assert [r["controller"] for r in summary] == ["serpenoid", "cenbc"] and summary[0]["runs"] == 2
    assert (out / "table.md").read_text().count("|") > 20


def test_compare_passes_the_interaction_settings_to_the_controllers_that_take_them(tmp_path, capsys):
    """--anchor, --sweep and --clearance reach BF/PFC and the Bayesian controllers, --stimulus-link and
    --propagation-ratio only the Bayesian ones."""
    out = tmp_path / "cmp"
    assert main(["compare", "--controllers", "pfc,decbc", "--scene", "peg-array", "--seeds", "1", "--seconds", "1",
                 "--particles", "30", "--anchor", "centroid", "--stimulus-link", "nearest", "--near", "predicted",
                 "--sweep", "2", "--propagation-ratio", "kernel", "--object-combine", "sum", "--clearance", "surface",
                 "--out", str(out), "--no-progress"]) == 0
    specs = [r["spec"] for r in (json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json")))]
    by = {s["controller"]: s["settings"] for s in specs}
    assert by["pfc"] == {"near": "predicted", "anchor": "centroid", "sweep": 2, "clearance": "surface"}
    assert by["decbc"] == {"near": "predicted", "anchor": "centroid", "stimulus_link": "nearest", "sweep": 2,
                           "propagation_ratio": "kernel", "object_combine": "sum", "clearance": "surface"}
    run = tmp_path / "run"
    assert main(["run", "--controller", "pfc", "--scene", "open", "--particles", "30", "--seconds", "1",
                 "--clearance", "surface", "--out", str(run), "--no-progress"]) == 0
    assert json.loads((run / "config.json").read_text())["settings"]["clearance"] == "surface"


def test_compare_gives_a_density_parameter_to_every_filter_controller(tmp_path, capsys):
    """--param reaches the filters' run specs (which make their controllers) and the table's header,
    not the baselines that have no filter."""
    out = tmp_path / "cmp"
    assert main(["compare", "--controllers", "serpenoid,pfc,cenbc", "--scene", "open", "--seeds", "1", "--seconds", "1",
                 "--particles", "30", "--param", "weight_r=10", "--param", "reach_a=0.5", "--out", str(out), "--no-progress"]) == 0
    specs = [r["spec"] for r in (json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json")))]
    assert {s["controller"]: s["params"] for s in specs} == {"serpenoid": {}, "pfc": {"weight_r": 10.0, "reach_a": 0.5},
                                                             "cenbc": {"weight_r": 10.0, "reach_a": 0.5}}
    assert "`reach_a = 0.5`, `weight_r = 10`" in (out / "table.md").read_text().splitlines()[0]


def test_compare_and_run_sense_the_walls_unless_told_not_to(tmp_path, capsys):
    """The walls are sensed by default in every run spec of compare; --no-sense-walls reaches every
    spec and the table's header; on the JAW-I robot or its emulator, whose camera senses the
    obstacles, run refuses the option in one line."""
    for flag, sensed in (([], True), (["--no-sense-walls"], False)):
        out = tmp_path / f"cmp{sensed}"
        assert main(["compare", "--controllers", "serpenoid,pfc", "--scene", "corridor", "--seeds", "1", "--seconds", "0.5",
                     "--particles", "30", *flag, "--out", str(out), "--no-progress"]) == 0
        specs = [r["spec"] for r in (json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json")))]
        assert len(specs) == 2 and all(s.get("sense_walls", False) is sensed for s in specs)
        assert ("the walls unsensed" in (out / "table.md").read_text().splitlines()[0]) is not sensed
    run = tmp_path / "run"
    assert main(["run", "--controller", "pfc", "--scene", "corridor", "--particles", "30", "--seconds", "0.3", "--no-sense-walls",
                 "--out", str(run), "--no-progress"]) == 0
    assert json.loads((run / "config.json").read_text())["sense_walls"] is False
    assert main(["run", "--robot", "jaw-i", "--emulate", "--sense-walls", "--no-progress", "--out", str(tmp_path / "j")]) == 2
    assert "--sense-walls is the simulation's sensing" in capsys.readouterr().err


def test_reproduce_writes_markdown_json_and_a_plot(tmp_path, capsys):
    assert main(["reproduce", "table-5.1", "--seeds", "1", "--seconds", "1", "--out", str(tmp_path), "--no-progress"]) == 0
    md = (tmp_path / "table-5.1.md").read_text()
    assert "| disbc-90 | 1 |" in md and "17.11" in md  # ours beside the thesis's
    data = json.loads((tmp_path / "table-5.1.json").read_text())
    assert data["seeds"] == 1 and len(data["runs"]) == 3
    assert (tmp_path / "table-5.1.png").stat().st_size > 1000


def test_reproduce_with_a_density_parameter_writes_its_own_files(tmp_path, capsys):
    assert main(["reproduce", "table-5.1", "--seeds", "1", "--seconds", "0.5", "--param", "weight_r=3", "--out", str(tmp_path),
                 "--runs", str(tmp_path / "runs"), "--no-progress"]) == 0
    md = (tmp_path / "table-5.1-weight_r3.md").read_text()
    assert "`weight_r = 3`" in md.splitlines()[0] and "reproduce table-5.1 --param weight_r=3" in md
    assert json.loads((tmp_path / "table-5.1-weight_r3.json").read_text())["params"] == {"weight_r": 3.0}
    stored = [json.loads(f.read_text()) for f in (tmp_path / "runs").rglob("*.json")]
    assert stored and all(r["spec"]["params"] == {"weight_r": 3.0} for r in stored if "spec" in r), stored[:1]
    assert not (tmp_path / "table-5.1.md").exists()
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        main(["reproduce", "table-5.1", "--param", "weight_r=-1", "--out", str(tmp_path)])
    assert stop.value.code == 2 and "weight_r must be a finite number, at least 0" in capsys.readouterr().err


def test_run_on_the_jaw_i_emulator_writes_a_hardware_run(tmp_path, capsys):
    out = tmp_path / "hw"
    assert main(["run", "--robot", "jaw-i", "--emulate", "--controller", "decbc", "--particles", "100", "--seconds", "10",
                 "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "decbc on JAW-I (emulator)" in text and "reached target True" in text
    config = json.loads((out / "config.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    assert config["complete"] is True and config["emulated"] is True
    assert metrics["reached_target"] and metrics["safe_stops"] == 0
    assert {"log.npz", "joints.png"} <= {p.name for p in out.iterdir()}


def test_hardware_arguments_are_checked(tmp_path, capsys):
    assert main(["run", "--robot", "acm-r5", "--emulate", "--no-progress"]) == 2
    assert "--robot jaw-i" in capsys.readouterr().err
    assert main(["run", "--robot", "jaw-i", "--port", "/dev/ttyNOPE", "--no-progress", "--out", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert "/dev/ttyNOPE" in err and "does not open" in err and "Traceback" not in err
    with pytest.raises(SystemExit):
        main(["emulate", "jaw-i", "--drop", "1.5"])
    assert "probability" in capsys.readouterr().err


def test_emulate_prints_its_port_and_stops(capsys):
    assert main(["emulate", "jaw-i", "--seconds", "0.3", "--corrupt", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "/dev/pts/" in out and "stopped after" in out


def test_calibrate_records_the_straight_pose(tmp_path, capsys):
    from robots.jaw_i.emulator import BusEmulator
    from robots.jaw_i.robot import Calibration

    with BusEmulator("desk", seed=0) as emu:
        emu.servos[2].put("present_position", 2048 + 23)  # servo 2's horn is mounted 2 degrees off
        assert main(["calibrate", "jaw-i", "--port", emu.port, "--out", str(tmp_path / "cal.json")]) == 0
    assert "wrote" in capsys.readouterr().out
    cal = Calibration.load(tmp_path / "cal.json")
    assert abs(cal.offsets[1] - 23 * 2 * math.pi / 4096) < 1e-9 and all(abs(o) < 0.01 for o in cal.offsets[2:])


def test_derive_checks_a_derivation_file_and_exits_1_when_a_step_fails(tmp_path, capsys):
    from pgm_snake.cli import main

    good = tmp_path / "good.txt"
    good.write_text("p(X[t+1] | Q[1:t])\n= sum_{X[t]} (p(X[t+1] | X[t]) p(X[t] | Q[1:t]))   # (3.4)\n")
    assert main(["derive", "cenbc", str(good)]) == 0
    assert "holds" in capsys.readouterr().out
    bad = tmp_path / "bad.txt"
    bad.write_text("p(X[t+1] | Q[1:t])\n= sum_{X[t]} (p(X[t+1] | X[t]) p(X[t] | Q[1:t-1]))\n")
    assert main(["derive", "cenbc", str(bad)]) == 1
    assert "fails at" in capsys.readouterr().out


def test_the_train_commands_choices_are_the_training_layers():
    """The parser spells the choices out (so that building it imports no torch); they must be
    exactly the values TrainConfig accepts."""
    import argparse

    from pgm_snake.cli import build_parser
    from pgm_snake.rl.training import COACH_SETTINGS, IMITATE, IMITATION_UNTIL, METHODS

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    train = sub.choices["train"]
    choices = {a.dest: tuple(a.choices) for a in train._actions if a.choices}
    assert set(choices["method"]) == set(METHODS)
    assert choices["coach_settings"] == COACH_SETTINGS
    assert choices["imitate"] == IMITATE
    assert choices["imitation_until"] == IMITATION_UNTIL
