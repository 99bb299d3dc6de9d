"""The README's example runs and says what the README says it says."""

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_example_runs_and_prints_what_it_claims():
    text = README.read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), {})
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("fails for l = 2, t = 1..6: q[1,1] <- x[1,1] <- x[0,1] -- x[0,2] -- x[0,3] -> x[1,3] -> q[1,3]")
    assert lines[1] == "holds for l = 1..3, t = 1..6"


def test_readme_shows_the_two_commands():
    text = README.read_text(encoding="utf-8")
    assert "make demo" in text and "make test" in text


def test_every_python_example_in_the_readme_runs():
    """Not only the first: each block runs in a fresh namespace (the filters' example compiles a
    user's model and steps it)."""
    text = README.read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 3
    for i, code in enumerate(blocks):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(code, f"{README}:block{i}", "exec"), {})
        if "torch.Size([4])" in code:
            assert "torch.Size([4])" in out.getvalue()
