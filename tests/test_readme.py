"""The README's "Using it" snippet runs as written."""

import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_readme_using_it_snippet_runs(capsys):
    text = open(os.path.join(ROOT, "README.md")).read()
    m = re.search(r"## Using it\n\n```python\n(.*?)```", text, re.S)
    assert m, "the README has no 'Using it' Python block"
    scope: dict = {}
    exec(compile(m.group(1), "README.md", "exec"), scope)  # noqa: S102
    cmd = scope["cmd"]
    assert cmd.status == "ok" and cmd.tau.shape == (scope["robot"].na,)
    assert "ok" in capsys.readouterr().out
