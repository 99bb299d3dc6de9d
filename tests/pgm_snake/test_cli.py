import json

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
