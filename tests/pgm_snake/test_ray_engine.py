"""``pgm-snake compare --engine ray``: the runs as Ray tasks on a local Ray, each kept as it completes."""

import pytest

pytest.importorskip("ray", reason="Ray is the optional [cluster] extra")



def test_compare_runs_on_ray_and_keeps_each_run(local_ray, tmp_path, capsys):
    from pgm_snake.cli import main

    out = tmp_path / "cmp"
    argv = ["compare", "--controllers", "serpenoid", "--robot", "jaw-i", "--scene", "open", "--seeds", "2", "--seconds", "0.1",
            "--jobs", "2", "--engine", "ray", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    assert "serpenoid" in capsys.readouterr().out
    assert len(list((out / "runs").glob("*.json"))) == 2
    assert main(argv) == 0  # resumed: nothing to run again
