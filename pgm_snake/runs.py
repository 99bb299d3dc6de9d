"""Run folders: where a run's files go, checked before the work starts, marked partial until it ends,
and the signals that end a run early.

Life of a run folder (``pgm-snake simulate``, ``run``, and each run of ``compare`` / ``reproduce``):

1. :func:`open_run_folder` checks the location before any work (it must be a folder that can be
   created and written; an existing file, a path under a file, a read-only place or ``/proc``
   is refused with :class:`OutputError`), clears the files of an earlier run in the same folder
   (a folder holding anything else is refused, nothing is deleted), and writes ``config.json``
   with ``"complete": false``: the folder exists from the start.
2. The run writes its files (each atomically: a temporary file, then a rename).
3. ``config.json`` is rewritten with ``"complete": true`` last; an interrupted run leaves it at
   ``false`` with ``"stopped_by"`` saying why.

Signals (:func:`interruptible`): SIGINT (Ctrl-C) and SIGTERM both raise :class:`RunInterrupted`
where the run is, so it ends within a control step; while the partial folder is written
(:func:`deferred_signals`), further signals are noted and ignored, so a second Ctrl-C cannot
leave it half-written.

>>> safe_name("decbc", "../../etc/evil", "seed0")
'decbc-etc-evil-seed0'
>>> safe_name("serpenoid", scene_label("/some/dir/ok.json"))
'serpenoid-ok'
"""

from __future__ import annotations

import json
import os
import re
import signal
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from pgm_snake.files import write_text_atomic

__all__ = ["OutputError", "RunInterrupted", "RUN_FILES", "safe_name", "scene_label", "check_output_folder",
           "check_output_file", "open_run_folder", "interruptible", "deferred_signals"]

#: the files a run folder may hold; an earlier run's are cleared when its folder is reused
RUN_FILES = ("config.json", "metrics.json", "trajectory.npz", "log.npz", "top_view.png", "joints.png", "shape.png",
             "factor_spread.png", "video.gif",
             # a training run (pgm-snake train)
             "curve.csv", "evaluations.csv", "state.json", "checkpoint.zip", "labels.npz", "policy.zip",
             "learning_curve.png")

_SPECIAL_ROOTS = ("/proc", "/sys", "/dev")


class OutputError(ValueError):
    """An output location that cannot be used; the message names it and says why."""


class RunInterrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived during a run; ``signal`` names it (``"SIGINT"``, ``"SIGTERM"``)."""

    def __init__(self, signal_name: str = "SIGINT"):
        super().__init__(signal_name)
        self.signal = signal_name


def safe_name(*parts: object) -> str:
    """A folder name from ``parts``: letters, digits, ``_`` and ``+`` kept, anything else (``/``,
    ``..``, spaces) turned into single dashes, so that the name never leaves its parent folder."""
    cleaned = [re.sub(r"[^A-Za-z0-9_+]+", "-", str(p)).strip("-") for p in parts]
    return "-".join(c for c in cleaned if c)[:120].strip("-") or "run"


def scene_label(scene: str | os.PathLike[str]) -> str:
    """A shipped scene's name, or a scene file's stem (``/a/b/ok.json`` -> ``ok``)."""
    text = str(scene)
    return Path(text).stem if text.endswith(".json") or os.sep in text else text


def _special_root(path: Path) -> str | None:
    text = str(path)
    return next((root for root in _SPECIAL_ROOTS if text == root or text.startswith(root + "/")), None)


def check_output_folder(path: str | os.PathLike[str], what: str = "--out") -> Path:
    """Make sure ``path`` is (or can be made) a writable folder: create it and write a probe file.

    Raises :class:`OutputError` naming the path and the reason; returns the path.
    """
    folder = Path(path)
    resolved = folder.resolve()
    root = _special_root(resolved)
    if root is not None:
        raise OutputError(f"{what} {str(folder)!r} lies under {root}, a system folder, not a place for files")
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{what} {str(folder)!r} is an existing file, not a folder")
    for parent in resolved.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"{what} {str(folder)!r} lies under {str(parent)!r}, which is a file")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".probe-", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise OutputError(f"{what} {str(folder)!r} cannot be written: {err.strerror or err}") from None
    return folder


def check_output_file(path: str | os.PathLike[str], what: str = "--out") -> Path:
    """Make sure a file can be written at ``path`` (its folder writable, the path not a folder)."""
    file = Path(path)
    if file.is_dir():
        raise OutputError(f"{what} {str(file)!r} is a folder; give a file name")
    check_output_folder(file.parent if str(file.parent) else ".", what=f"{what} {str(file)!r}: its folder")
    return file


def open_run_folder(path: str | os.PathLike[str], config: dict[str, Any], what: str = "--out") -> Path:
    """Check ``path`` (:func:`check_output_folder`), clear an earlier run's files there, and write
    ``config.json`` with ``"complete": false``. A non-empty folder that is not a run folder (no
    ``config.json``, or files a run does not write) is refused and left untouched."""
    folder = check_output_folder(path, what)
    entries = [p for p in folder.iterdir() if not (p.name.startswith(".") and p.name.endswith(".tmp"))]
    if entries:
        foreign = sorted(p.name for p in entries if p.name not in RUN_FILES)
        if "config.json" not in {p.name for p in entries} or foreign:
            shown = ", ".join(foreign[:5] or sorted(p.name for p in entries)[:5])
            raise OutputError(f"{what} {str(folder)!r} is not empty and is not a pgm-snake run folder (it holds {shown}); "
                              "choose a new or empty folder")
    for p in folder.iterdir():
        if p.name in RUN_FILES or (p.name.startswith(".") and p.name.endswith(".tmp")):
            p.unlink()
    write_text_atomic(folder / "config.json", json.dumps({**config, "complete": False, "status": "running"}, indent=1))
    return folder


class _SignalState:
    def __init__(self) -> None:
        self.deferring = 0
        self.pending: list[str] = []


_STATE = _SignalState()


def _handler(signum: int, frame: object) -> None:
    name = signal.Signals(signum).name
    if _STATE.deferring:
        if not _STATE.pending:
            print(f"\n{name}: still writing the partial run folder; it ends in a moment", file=sys.stderr, flush=True)
        _STATE.pending.append(name)
        return
    raise RunInterrupted(name)


@contextmanager
def interruptible() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`RunInterrupted` (in the main thread;
    elsewhere the block runs with the handlers it has)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextmanager
def deferred_signals() -> Iterator[list[str]]:
    """Within the block (writing a partial run), SIGINT and SIGTERM are noted in the yielded list,
    not raised."""
    main = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)} if main else {}
    _STATE.deferring += 1
    try:
        yield _STATE.pending
    finally:
        _STATE.deferring -= 1
        if not _STATE.deferring:
            _STATE.pending.clear()
        for s, h in old.items():
            signal.signal(s, h)
