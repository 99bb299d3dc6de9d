"""Run folders (pgm_snake.runs): checked before the work, present from the start, partial and valid
when SIGINT or SIGTERM ends a run, cleared when reused, and batches that resume."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from pgm_snake import experiments
from pgm_snake.cli import main
from pgm_snake.experiments import RunsInterrupted, RunSpec, run_many
from pgm_snake.runs import OutputError, check_output_file, check_output_folder, open_run_folder, safe_name


def test_safe_names_never_leave_their_folder():
    for evil in ("../../etc/evil", "/abs/path.json", "..", "a/../../b", "~root", "x\x00y", ""):
        name = safe_name("serpenoid", evil, "seed0")
        assert "/" not in name and ".." not in name and not name.startswith(".")
        assert (Path("runs") / name).resolve().parent == Path("runs").resolve()


@pytest.mark.parametrize("make, message", [
    (lambda tmp: tmp / "afile", "is an existing file"),
    (lambda tmp: tmp / "afile" / "sub", "which is a file"),
    (lambda tmp: Path("/proc/pgm-snake-run"), "system folder"),
    (lambda tmp: tmp / "ro" / "run", "cannot be written"),
])
def test_unusable_output_folders_are_named(tmp_path, make, message):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "ro").mkdir()
    os.chmod(tmp_path / "ro", 0o500)
    try:
        if message == "cannot be written" and os.access(tmp_path / "ro", os.W_OK):
            pytest.skip("running as a user who may write anywhere (root ignores the mode bits)")
        with pytest.raises(OutputError, match=message):
            check_output_folder(make(tmp_path))
    finally:
        os.chmod(tmp_path / "ro", 0o700)


def test_a_read_only_folder_is_refused_even_for_root(tmp_path):
    # root ignores mode bits; a folder under /proc/self cannot take files for anybody
    with pytest.raises(OutputError):
        check_output_folder("/proc/self/pgm-snake")
    with pytest.raises(OutputError, match="is a folder"):
        check_output_file(tmp_path)


def test_a_reused_run_folder_is_cleared_and_a_foreign_one_refused(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text('{"complete": true}')
    (run / "metrics.json").write_text('{"old": true}')
    (run / "top_view.png").write_bytes(b"old")
    open_run_folder(run, {"controller": "x"})
    assert sorted(p.name for p in run.iterdir()) == ["config.json"]
    assert json.loads((run / "config.json").read_text())["complete"] is False
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    with pytest.raises(OutputError, match="not a pgm-snake run folder.*thesis.tex"):
        open_run_folder(mine, {})
    assert (mine / "thesis.tex").read_text() == "precious"


def test_simulate_into_a_reused_folder_keeps_no_stale_file(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "--robot", "jaw-i", "--scene", "open", "--seconds", "0.2", "--out", str(out), "--no-progress"]) == 0
    (out / "video.gif").write_bytes(b"stale")  # as if an earlier run had recorded one
    assert main(["simulate", "--robot", "jaw-i", "--scene", "open", "--seconds", "0.1", "--out", str(out), "--no-progress"]) == 0
    assert not (out / "video.gif").exists()
    assert json.loads((out / "metrics.json").read_text())["duration"] == pytest.approx(0.1)


@pytest.mark.parametrize("argv", [
    ["simulate", "--seconds", "0.1"],
    ["run", "--controller", "serpenoid", "--seconds", "0.1"],
    ["compare", "--controllers", "serpenoid", "--seeds", "1", "--seconds", "0.1"],
    ["reproduce", "table-5.1", "--seeds", "1", "--seconds", "0.1"],
])
def test_commands_refuse_an_unusable_out_before_working(tmp_path, argv, capsys):
    (tmp_path / "afile").write_text("x")
    t0 = time.perf_counter()
    assert main([*argv, "--out", str(tmp_path / "afile" / "x"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "lies under" in err and "which is a file" in err and "Traceback" not in err
    assert time.perf_counter() - t0 < 30  # refused at the door, not after the runs


def test_verify_checks_its_files_before_printing_the_table(tmp_path, capsys):
    assert main(["verify", "--model", "cenbc", "--markdown", "/proc/nope/d.md"]) == 2
    out, err = capsys.readouterr()
    assert "system folder" in err and "(3.2a)" not in out


def _scene_far_away(tmp_path: Path) -> Path:
    scene = tmp_path / "far.json"
    scene.write_text(json.dumps({"arena": [40, 40], "start": {"position": [0, 0]}, "target": {"position": [-19, 19]},
                                 "duration": 600}))
    return scene


def _start(args: list[str], tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "pgm_snake.cli", *args, "--out", str(out), "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "config.json").exists():  # the folder exists from the start
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(3.0)  # well into the run (also on a loaded machine)
    return proc, out


@pytest.mark.parametrize("signals", [[signal.SIGTERM], [signal.SIGINT, signal.SIGINT]])
def test_a_signal_ends_a_run_at_once_with_a_valid_partial_folder(tmp_path, signals):
    scene = _scene_far_away(tmp_path)
    proc, out = _start(["run", "--controller", "serpenoid", "--robot", "jaw-i", "--scene", str(scene)], tmp_path)
    assert json.loads((out / "config.json").read_text())["complete"] is False
    t0 = time.monotonic()
    for s in signals:
        proc.send_signal(s)
        time.sleep(0.02)
    _, err = proc.communicate(timeout=30)
    ended = time.monotonic() - t0
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "partial run in" in err
    config = json.loads((out / "config.json").read_text())
    assert config["complete"] is False and config["stopped_by"] == signal.Signals(signals[0]).name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] is True and metrics["steps"] > 0
    with np.load(out / "trajectory.npz") as t:
        assert metrics["steps"] <= len(t["time"]) <= metrics["steps"] + 2  # the start, and a step the signal cut between counts
    assert not list(out.glob(".*.tmp"))
    assert ended < 10, f"took {ended:.1f} s to stop"  # a sanity bound; the README quotes the measured time


def test_an_interrupted_batch_keeps_its_finished_runs_and_resumes(tmp_path, monkeypatch):
    specs = [RunSpec("serpenoid", "open", "jaw-i", seed, 0.1) for seed in range(4)]
    ran: list[int] = []
    interrupt = {"at": 2}
    real = experiments.run_in_simulation

    def flaky(spec, *args, **kwargs):
        if interrupt.get("at") == spec.seed:
            del interrupt["at"]
            raise KeyboardInterrupt
        ran.append(spec.seed)
        return real(spec, *args, **kwargs)

    monkeypatch.setattr(experiments, "run_in_simulation", flaky)
    with pytest.raises(RunsInterrupted, match="2 of 4 runs finished; they are kept in") as stop:
        run_many(specs, progress=False, store=tmp_path / "runs")
    assert stop.value.done == 2 and len(list((tmp_path / "runs").glob("*.json"))) == 2
    ran.clear()
    runs = run_many(specs, progress=False, store=tmp_path / "runs")
    assert ran == [2, 3]  # only the runs that had not finished
    assert [r["label"] for r in runs] == [s.label() for s in specs]
    changed = [RunSpec("serpenoid", "open", "jaw-i", 0, 0.2)]  # another spec: not taken from the store
    ran.clear()
    run_many(changed, progress=False, store=tmp_path / "runs")
    assert ran == [0]
    # the same specs under other defaults (the controllers' interaction settings): not taken from the store either
    from pgm_snake.controllers import bayesian

    monkeypatch.setitem(bayesian.INTERACTION_DEFAULTS, "anchor", "head")
    ran.clear()
    run_many(specs[:1], progress=False, store=tmp_path / "runs")
    assert ran == [specs[0].seed]
    # nor under another MuJoCo (another physics: other figures per seed)
    import mujoco

    monkeypatch.setitem(bayesian.INTERACTION_DEFAULTS, "anchor", "centroid")  # back to the defaults it was stored under
    ran.clear()
    run_many(specs[:1], progress=False, store=tmp_path / "runs")
    assert ran == []
    monkeypatch.setattr(mujoco, "__version__", "0.0-other")
    ran.clear()
    run_many(specs[:1], progress=False, store=tmp_path / "runs")
    assert ran == [specs[0].seed]


def test_compare_resumes_from_the_runs_it_kept(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", "--controllers", "serpenoid", "--robot", "jaw-i", "--scene", "open", "--seeds", "2", "--seconds", "0.1",
            "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    kept = sorted((out / "runs").glob("*.json"))
    assert len(kept) == 2
    stamps = [p.stat().st_mtime_ns for p in kept]
    assert main(argv) == 0  # nothing to run again
    assert [p.stat().st_mtime_ns for p in kept] == stamps


def test_default_run_folders_stay_under_runs_whatever_the_scene_says(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    evil = tmp_path / "scenes" / "ok.json"
    evil.parent.mkdir()
    evil.write_text(json.dumps({"name": "../../etc/evil", "arena": [4, 4], "start": {"position": [0, 0]},
                                "target": {"position": [1.5, 1.5]}}))
    assert main(["simulate", "--robot", "jaw-i", "--scene", str(evil), "--seconds", "0.05", "--no-progress"]) == 0
    assert main(["run", "--controller", "serpenoid", "--robot", "jaw-i", "--scene", str(evil), "--seconds", "0.05",
                 "--no-progress"]) == 0
    made = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("config.json"))
    assert made == ["runs/etc-evil-jaw-i-seed0/config.json", "runs/serpenoid-ok-jaw-i-seed0/config.json"]
    assert not (tmp_path.parent / "etc").exists()


def test_sigterm_during_a_run_on_the_robot_disables_the_torque_and_keeps_the_folder(tmp_path):
    from pgm_snake.controllers import make_controller
    from pgm_snake.hardware import run_on_robot
    from pgm_snake.runs import RunInterrupted, interruptible
    from robots.jaw_i.emulator import BusEmulator
    from robots.jaw_i.robot import JawI

    with BusEmulator("desk", seed=0) as emu:
        robot = JawI(emu.port, pace=False)
        timer = threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGTERM))
        timer.start()
        try:
            with interruptible(), pytest.raises(RunInterrupted):
                run_on_robot(robot, make_controller("serpenoid"), 600.0, out=tmp_path / "hw")
        finally:
            timer.cancel()
        assert not any(emu.torque_states().values())  # closed: torque off everywhere
    config = json.loads((tmp_path / "hw" / "config.json").read_text())
    assert config["complete"] is False and config["stopped_by"] == "SIGTERM"
    assert json.loads((tmp_path / "hw" / "metrics.json").read_text())["steps"] > 0
