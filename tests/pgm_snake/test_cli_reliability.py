"""The command line under inputs and events a user meets: top-level help, bad seeds and durations,
options that do not apply, Ctrl-C during start-up, MuJoCo's log file, long witnesses, a servo bus
that disappears mid-run."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from pgm_snake import cli
from pgm_snake.cli import MAX_SEED, WITNESS_SHOWN, main


def test_top_level_help_works(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert "compare" in out and "95 % confidence" in out and "exit status" in out


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--seed", "-1"], "argument --seed: a seed is an integer in 0..4294967295, got -1"),
    (["run", "--seed", str(10**30)], "argument --seed: a seed is an integer in 0..4294967295"),
    (["simulate", "--seed", "1.5"], "argument --seed: expected an integer seed"),
])
def test_seeds_are_checked_with_their_name(argv, message, capsys):
    with pytest.raises(SystemExit):
        main(argv)
    assert message in capsys.readouterr().err


def test_the_largest_seed_runs(tmp_path, capsys):
    assert main(["simulate", "--robot", "jaw-i", "--scene", "open", "--seconds", "0.05", "--seed", str(MAX_SEED),
                 "--out", str(tmp_path / "s"), "--no-progress"]) == 0


def test_a_duration_shorter_than_a_control_period_is_refused(tmp_path, capsys):
    assert main(["simulate", "--seconds", "1e-9", "--out", str(tmp_path / "s"), "--no-progress"]) == 2
    assert "shorter than one control period (0.01 s)" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()  # refused before the folder is made
    assert main(["run", "--controller", "serpenoid", "--seconds", "1e-9", "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    assert "shorter than one control period" in capsys.readouterr().err


@pytest.mark.parametrize("controller", ["bf", "pfc", "scc", "serpenoid", "disbc"])
def test_fused_is_refused_for_controllers_without_a_fused_step(controller, tmp_path, capsys):
    assert main(["run", "--controller", controller, "--fused", "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"{controller} has no fused step" in err and "unexpected keyword" not in err


def test_ctrl_c_during_start_up_is_not_a_traceback(monkeypatch, capsys):
    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert main(["run"]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "Traceback" not in err


@pytest.mark.skipif(not os.path.exists("/proc/self/maps"), reason="needs /proc to see the start-up's progress")
def test_sigint_while_a_real_start_up_imports_torch(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "pgm_snake.cli", "run", "--no-progress", "--out", str(tmp_path / "r")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:  # the heavy imports of the start-up have begun
        try:
            with open(f"/proc/{proc.pid}/maps") as maps:
                if "torch" in maps.read():
                    break
        except OSError:
            pass
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err


def test_mujoco_warnings_leave_no_log_file_in_the_working_directory(tmp_path, monkeypatch, caplog):
    import mujoco

    import robots.sim.simulation  # noqa: F401  (installs the handler)

    monkeypatch.chdir(tmp_path)
    m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>')
    d = mujoco.MjData(m)
    d.qvel[:] = float("nan")
    with caplog.at_level("WARNING", logger="robots.sim"):
        mujoco.mj_step(m, d)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert any("Nan, Inf or huge value" in r.getMessage() for r in caplog.records)


def test_reproduce_elsewhere_does_not_link_a_missing_readme(tmp_path, capsys):
    assert main(["reproduce", "table-5.1", "--seeds", "1", "--seconds", "0.1", "--out", str(tmp_path / "res"),
                 "--runs", str(tmp_path / "runs"), "--no-progress"]) == 0
    md = (tmp_path / "res" / "table-5.1.md").read_text()
    assert "](README.md)" not in md and "docs/results/README.md" in md
    assert len(list((tmp_path / "runs").glob("*.json"))) == 3  # each run kept, to resume from


def test_long_witnesses_are_shortened_and_whole_in_json(tmp_path, capsys):
    claim = "X[1] _||_ Q[40]"
    assert main(["check", "cenbc", claim, "--json", str(tmp_path / "w.json")]) == 1
    out = capsys.readouterr().out
    assert "more steps" in out and len(out) < 2000
    data = json.loads((tmp_path / "w.json").read_text())
    path = data["witness"]["path"]
    assert path[0] == "X[1]" and path[-1] == "Q[40]" and len(path) > WITNESS_SHOWN + 2
    assert data["holds"] is False


def test_check_refuses_members_and_slices_that_do_not_exist(capsys):
    for claim in ("q[t,9] _||_ q[t,1] | x[t,1]", "x[t,0] _||_ q[t,1] | x[t,1]"):
        assert main(["check", "disbc-full", claim]) == 2
        err = capsys.readouterr().err
        assert "plate 'l' has members 1..3" in err
    assert main(["check", "cenbc", "X[1] _||_ Q[100000]"]) == 2
    assert "at most 1000 slices" in capsys.readouterr().err
    assert main(["check", "cenbc", "X[t+99999999999999999999] _||_ Q[1]"]) == 2
    assert main(["check", "cenbc", "X[t] _||_ Q[t+1] | X[t+1]", "--times", "1:100000"]) == 2
    assert "at most 1000 slices" in capsys.readouterr().err


def test_a_servo_bus_that_disappears_mid_run_ends_in_a_safe_stop(tmp_path, capsys):
    """The issue's case: ``pgm-snake emulate jaw-i`` in its own process, a run on its port, and the
    emulator killed (SIGKILL) during the run: the pty vanishes as a pulled USB cable does."""
    emu = subprocess.Popen([sys.executable, "-m", "pgm_snake.cli", "emulate", "jaw-i"], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        line = emu.stdout.readline()
        port = line.split(" on ")[-1].strip()
        assert port.startswith("/dev/pts/"), line
        threading.Timer(3.5, lambda: os.kill(emu.pid, signal.SIGKILL)).start()
        out = tmp_path / "run"
        rc = main(["run", "--robot", "jaw-i", "--port", port, "--controller", "serpenoid", "--seconds", "30",
                   "--out", str(out), "--no-progress"])
    finally:
        emu.kill()
        emu.communicate()
    err = capsys.readouterr().err
    assert rc == 3, err
    assert "the servo bus was lost" in err and "safe stop" in err and "Traceback" not in err
    assert "SerialException" not in err.split("failed during")[0]
    config = json.loads((out / "config.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    assert config["complete"] is False and config["stopped_by"].startswith("BusLost")
    assert metrics["safe_stops"] == 1 and metrics["bus_counts"]["port"] >= 1
    assert any("safe stop" in e for e in metrics["safety_events"])
    assert metrics["steps"] > 10  # it ran before the bus went away
