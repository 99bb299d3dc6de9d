"""pgm_snake.processes: parallel work in spawned workers, and the failures it reports."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from pgm_snake import cli
from pgm_snake.processes import WORKER_DIED, WorkerDied, in_processes

ROOT = Path(__file__).resolve().parents[2]


def _square(x: int) -> int:
    return x * x


def _pid(_: object) -> int:
    return os.getpid()


def _fail(x: int) -> int:
    raise ValueError(f"item {x} is bad")


def _sleep_after_noting_pid(job: tuple[str, float]) -> int:
    folder, seconds = job
    Path(folder, f"{os.getpid()}.pid").write_text("")
    time.sleep(seconds)
    return os.getpid()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _die(x: int) -> int:
    if x == 1:
        os._exit(9)  # as a worker killed by the kernel's OOM killer would vanish
    return x


@pytest.mark.parametrize("jobs", [1, 2])
def test_every_item_comes_back_with_its_index(jobs: int) -> None:
    got = dict(in_processes(_square, [3, -1, 4, 2], jobs))
    assert got == {0: 9, 1: 1, 2: 16, 3: 4}


def test_serial_work_runs_here_unless_asked_to_run_in_a_worker() -> None:
    assert dict(in_processes(_pid, [None], 1)) == {0: os.getpid()}
    [(_, pid)] = in_processes(_pid, [None], 1, serial_here=False)
    assert pid != os.getpid()


def test_an_error_raised_by_the_work_comes_back_as_it_is() -> None:
    with pytest.raises(ValueError, match=r"item [23] is bad"):
        list(in_processes(_fail, [2, 3], 2))


def test_a_worker_that_dies_raises_worker_died_naming_the_causes() -> None:
    with pytest.raises(WorkerDied, match="stopped before it returned its result") as caught:
        list(in_processes(_die, [0, 1, 2], 2))
    assert "__main__" in str(caught.value) and "out of memory" in str(caught.value)


def test_closing_the_generator_terminates_the_workers_still_running(tmp_path: Path) -> None:
    work = in_processes(_sleep_after_noting_pid, [(str(tmp_path), 0.0), (str(tmp_path), 120.0), (str(tmp_path), 120.0)], 2)
    next(work)  # the quick one; a worker now sleeps on a long one
    deadline = time.monotonic() + 60
    while len(list(tmp_path.glob("*.pid"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    work.close()
    pids = [int(p.stem) for p in tmp_path.glob("*.pid")]
    assert not any(_alive(pid) for pid in pids)


def test_a_script_without_the_main_guard_gets_the_error_not_a_hang(tmp_path: Path) -> None:
    script = tmp_path / "unguarded.py"
    script.write_text(textwrap.dedent("""
        from pgm_snake.processes import in_processes
        print(list(in_processes(abs, [1, -2, 3], 2)))
    """))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert done.returncode != 0
    assert WORKER_DIED in done.stderr


def test_the_cli_reports_a_dead_worker_in_one_line_with_status_4(monkeypatch, capsys) -> None:
    def dies(args):
        raise WorkerDied(WORKER_DIED)

    monkeypatch.setattr(cli, "_cmd_compare", dies)
    assert cli.main(["compare", "--controllers", "cenbc", "--seeds", "1"]) == 4
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"pgm-snake compare: {WORKER_DIED}"]
