import json

import numpy as np
import pytest

import pgm_snake.simulate as simulate
from pgm_snake.cli import main


def test_simulate_writes_a_complete_run_folder(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--robot", "jaw-i", "--scene", "train-1", "--seconds", "1", "--out", str(out), "--no-progress"]) == 0
    assert {p.name for p in out.iterdir()} == {"config.json", "metrics.json", "trajectory.npz", "top_view.png", "joints.png"}
    config = json.loads((out / "config.json").read_text())
    assert config["complete"] is True and config["robot"] == "jaw-i"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["duration"] == pytest.approx(1.0)
    with np.load(out / "trajectory.npz") as z:
        assert z["link_xy"].shape == (101, 7, 2)
    assert "unexpected collisions" in capsys.readouterr().out


def test_an_interrupted_run_is_written_and_marked_partial(tmp_path, monkeypatch, capsys):
    def interrupted(sim, seconds, gait, progress=False, on_step=None):
        for _ in range(10):
            sim.advance()
        raise KeyboardInterrupt

    monkeypatch.setattr(simulate, "run_open_loop", interrupted)
    out = tmp_path / "partial"
    assert main(["simulate", "--robot", "jaw-i", "--scene", "open", "--out", str(out), "--no-progress"]) == 130
    config = json.loads((out / "config.json").read_text())
    assert config["complete"] is False and config["interrupted_at"] == pytest.approx(0.1)
    assert (out / "trajectory.npz").exists() and json.loads((out / "metrics.json").read_text())["duration"] == pytest.approx(0.1)
    assert config["stopped_by"] == "SIGINT" and "not drawn" in config["plots"] and not (out / "top_view.png").exists()
    assert "partial run" in capsys.readouterr().err


def test_simulate_rejects_bad_input(capsys):
    assert main(["simulate", "--scene", "moon"]) == 2
    assert "unknown scene 'moon'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["simulate", "--seconds", "0"])
    with pytest.raises(SystemExit):
        main(["simulate", "--robot", "acm-r6"])


def test_video_when_a_rendering_backend_exists(tmp_path, capsys):
    from robots.sim.rendering import rendering_available

    ok, why = rendering_available()
    out = tmp_path / "video"
    assert main(["simulate", "--robot", "jaw-i", "--scene", "open", "--seconds", "0.3", "--out", str(out),
                 "--no-progress", "--video"]) == 0
    if not ok:
        assert "no video" in capsys.readouterr().err
        pytest.skip(why)
    from PIL import Image

    with Image.open(out / "video.gif") as gif:
        assert gif.n_frames == 6 and gif.size == (128, 128)
